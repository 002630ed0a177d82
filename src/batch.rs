//! Batch runs: many scenarios (generated rivers, or one scenario with many
//! seeds) in parallel, one row each, and the aggregate.

use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::config::{Assets, Scenario};
use crate::grid::Grid;
use crate::levelset::{fast_marching, Order};
use crate::sim::{self, NoopObserver, Observer, Outcome, RunOptions, Summary};

/// Records a batch's runs (`rhplan batch --save-failures`): opened before
/// each run, on the thread that runs it.
pub trait Recorder: Sync {
    /// The observer of run `index`, `scenario` on `assets`.
    fn open(
        &self,
        index: usize,
        scenario: &Scenario,
        assets: &Assets,
    ) -> anyhow::Result<Box<dyn RunRecording>>;
}

/// One run's recording.
pub trait RunRecording: Observer {
    /// After the run: keep the recording or drop it, given the run's
    /// summary; returns where it was kept (empty when dropped).
    fn close(self: Box<Self>, summary: &Summary) -> anyhow::Result<String>;
}

/// A run that a batch counts as bad: it did not reach the goal, or it
/// entered true land on the way.
pub fn failed(summary: &Summary) -> bool {
    summary.result != Outcome::Reached || summary.collisions > 0
}

/// One run of a batch.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    /// Position in the batch.
    pub index: usize,
    /// The run's summary (its `seed`, `scenario` and `policy` included).
    #[serde(flatten)]
    pub summary: Summary,
    /// Length of the shortest water path from the start into the goal
    /// radius on the true map (fast marching on water, land an obstacle,
    /// minus the goal radius), m; `inf` when none.
    pub shortest_path_m: f64,
    /// `path_length_m / shortest_path_m` (NaN when there is no path).
    pub path_ratio: f64,
    /// The true map has a water path from start to goal.
    pub truth_has_path: bool,
    /// Set when the scenario could not be built (then the summary is empty).
    pub error: String,
}

/// The shortest water path from `start` to `goal` on `truth` (true = land):
/// Q at the start of a first-order-free, second-order fast-marching solve
/// with unit slowness on water and land impassable. `inf` when cut off.
pub fn shortest_path(truth: &Grid<bool>, start: crate::grid::Pos, goal: crate::grid::Pos) -> f64 {
    let (Some(s), Some(g)) = (truth.cell_of(start), truth.cell_of(goal)) else {
        return f64::INFINITY;
    };
    let mut slow = Grid::new(truth.rows(), truth.cols(), truth.cell(), 1.0);
    for (v, &land) in slow.data_mut().iter_mut().zip(truth.data()) {
        if land {
            *v = f64::INFINITY;
        }
    }
    *fast_marching(&slow, g, Order::Second).get(s.0, s.1)
}

/// Runs `scenario` to its end and makes its row; recorded when `recorder`
/// is given (the row's `recording` says where a kept recording went).
///
/// With `stop`, a run still going when it is set ends `interrupted` at its
/// next step boundary.
pub fn run_one(
    index: usize,
    scenario: anyhow::Result<Scenario>,
    recorder: Option<&dyn Recorder>,
    stop: Option<&AtomicBool>,
) -> Row {
    let opts = || RunOptions {
        stop,
        ..RunOptions::default()
    };
    let built = scenario.and_then(|s| {
        let assets = s.load_assets()?;
        let shortest =
            (shortest_path(&assets.truth, s.start(), s.goal()) - s.mission.goal_radius).max(0.0);
        let recording = recorder.map(|r| r.open(index, &s, &assets)).transpose()?;
        Ok((s.simulation(assets)?, shortest, recording))
    });
    match built {
        Ok((mut sim, shortest, recording)) => {
            let mut error = String::new();
            let summary = match recording {
                Some(mut rec) => {
                    let mut summary = sim::run(&mut sim, rec.as_mut(), opts());
                    match rec.close(&summary) {
                        Ok(kept) => summary.recording = kept,
                        Err(e) => error = format!("recording: {e:#}"),
                    }
                    summary
                }
                None => sim::run(&mut sim, &mut NoopObserver, opts()),
            };
            Row {
                index,
                path_ratio: if shortest.is_finite() {
                    summary.path_length_m / shortest
                } else {
                    f64::NAN
                },
                shortest_path_m: shortest,
                truth_has_path: shortest.is_finite(),
                summary,
                error,
            }
        }
        Err(e) => Row {
            index,
            summary: Summary::default(),
            shortest_path_m: f64::NAN,
            path_ratio: f64::NAN,
            truth_has_path: false,
            error: format!("{e:#}"),
        },
    }
}

/// Runs `scenarios` in parallel (on the current rayon pool), unrecorded,
/// calling `done` as each finishes (in completion order); returns the rows
/// in batch order.
pub fn run_all(scenarios: Vec<anyhow::Result<Scenario>>, done: &(dyn Fn(&Row) + Sync)) -> Vec<Row> {
    run_all_recorded(scenarios, None, None, done)
}

/// [`run_all`], each run recorded by `recorder` when given. Once `stop` is
/// set, no further run starts, and the runs still going end at their next
/// step boundary and are left out: the rows returned (and given to
/// `done`) are the runs that finished.
pub fn run_all_recorded(
    scenarios: Vec<anyhow::Result<Scenario>>,
    recorder: Option<&dyn Recorder>,
    stop: Option<&AtomicBool>,
    done: &(dyn Fn(&Row) + Sync),
) -> Vec<Row> {
    let stopped = || stop.is_some_and(|s| s.load(Ordering::SeqCst));
    let mut rows: Vec<Row> = scenarios
        .into_par_iter()
        .enumerate()
        .filter_map(|(k, s)| {
            if stopped() {
                return None;
            }
            let row = run_one(k, s, recorder, stop);
            if row.summary.result == Outcome::Interrupted {
                return None;
            }
            done(&row);
            Some(row)
        })
        .collect();
    rows.sort_by_key(|r| r.index);
    rows
}

/// The aggregate of a batch.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Aggregate {
    /// Runs.
    pub runs: usize,
    /// Runs whose scenario could not be built.
    pub errors: usize,
    /// Runs whose true map has a path from start to goal.
    pub with_path: usize,
    /// Of those, runs that reached the goal.
    pub reached: usize,
    /// `reached / with_path`.
    pub success_rate: f64,
    /// Runs that ended `unreachable`, `timeout`.
    pub unreachable: usize,
    /// See `unreachable`.
    pub timeout: usize,
    /// Steps that entered true land, over all runs.
    pub collisions: u32,
    /// Runs with at least one collision.
    pub runs_with_collisions: usize,
    /// Level-set updates: mean per run.
    pub updates_mean: f64,
    /// Path-length ratio to the shortest path, over the reached runs.
    pub path_ratio_mean: f64,
    /// See `path_ratio_mean`.
    pub path_ratio_median: f64,
    /// See `path_ratio_mean`.
    pub path_ratio_max: f64,
}

impl Aggregate {
    /// The aggregate of `rows`.
    pub fn of(rows: &[Row]) -> Aggregate {
        let ok: Vec<&Row> = rows.iter().filter(|r| r.error.is_empty()).collect();
        let with_path = ok.iter().filter(|r| r.truth_has_path).count();
        let reached = ok
            .iter()
            .filter(|r| r.truth_has_path && r.summary.result == Outcome::Reached)
            .count();
        let count = |o: Outcome| ok.iter().filter(|r| r.summary.result == o).count();
        let ratios: Vec<f64> = ok
            .iter()
            .filter(|r| r.summary.result == Outcome::Reached && r.path_ratio.is_finite())
            .map(|r| r.path_ratio)
            .collect();
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let updates: Vec<f64> = ok
            .iter()
            .map(|r| f64::from(r.summary.level_set_updates))
            .collect();
        Aggregate {
            runs: rows.len(),
            errors: rows.len() - ok.len(),
            with_path,
            reached,
            success_rate: if with_path > 0 {
                reached as f64 / with_path as f64
            } else {
                f64::NAN
            },
            unreachable: count(Outcome::Unreachable),
            timeout: count(Outcome::Timeout),
            collisions: ok.iter().map(|r| r.summary.collisions).sum(),
            runs_with_collisions: ok.iter().filter(|r| r.summary.collisions > 0).count(),
            updates_mean: mean(&updates),
            path_ratio_mean: mean(&ratios),
            path_ratio_median: if ratios.is_empty() {
                f64::NAN
            } else {
                sim::percentile(&ratios, 0.5)
            },
            path_ratio_max: ratios.iter().copied().fold(f64::NAN, f64::max),
        }
    }

    /// The table `rhplan batch` prints (`n/a` where no run gives a value).
    pub fn table(&self) -> String {
        let rate = if self.success_rate.is_finite() {
            format!("{:.1}%", 100.0 * self.success_rate)
        } else {
            "n/a".into()
        };
        let ratio = if self.path_ratio_mean.is_finite() {
            format!(
                "mean {:.3}, median {:.3}, max {:.3}",
                self.path_ratio_mean, self.path_ratio_median, self.path_ratio_max
            )
        } else {
            "n/a (no run reached the goal)".into()
        };
        let updates = if self.updates_mean.is_finite() {
            format!("{:.2}", self.updates_mean)
        } else {
            "n/a".into()
        };
        format!(
            "runs {}  (errors {})\n\
             reached {} of {} with a true path: success rate {rate}\n\
             unreachable {}, timeout {}\n\
             collisions {} (in {})\n\
             level-set updates per run {updates}\n\
             path / shortest path (reached runs): {ratio}",
            self.runs,
            self.errors,
            self.reached,
            self.with_path,
            self.unreachable,
            self.timeout,
            self.collisions,
            plural(self.runs_with_collisions as u64, "run", "runs"),
        )
    }
}

/// `n` and the noun, singular for 1: `1 update`, `2 updates`.
pub fn plural(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// The rows as CSV: a header of every field (the summary's flattened), one
/// line per row; text fields are quoted when they need it.
pub fn csv(rows: &[Row]) -> String {
    let mut out = String::new();
    for (k, row) in rows.iter().enumerate() {
        let value = serde_json::to_value(row).expect("rows serialize");
        let obj = value.as_object().expect("a row is an object");
        if k == 0 {
            out.push_str(&obj.keys().cloned().collect::<Vec<_>>().join(","));
            out.push('\n');
        }
        let cells: Vec<String> = obj
            .values()
            .map(|v| match v {
                serde_json::Value::String(s) => csv_text(s),
                serde_json::Value::Null => String::new(),
                other => other.to_string(),
            })
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

fn csv_text(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Pos;

    #[test]
    fn shortest_path_goes_around_a_wall() {
        // 1 m cells, a wall at column 50 from row 0 to 79: the water path
        // from (10, 10) to (10, 90) goes through the gap above row 80.
        let mut truth = Grid::new(100, 100, 1.0, false);
        for r in 0..80 {
            truth.set(r, 50, true);
        }
        let d = shortest_path(&truth, Pos::new(10.5, 10.5), Pos::new(10.5, 90.5));
        // Two straight legs to the wall's corner (80, 50) ~ (80.5, 50.5).
        let corner = Pos::new(80.0, 50.5);
        let exact = (corner - Pos::new(10.5, 10.5)).norm() + (corner - Pos::new(10.5, 90.5)).norm();
        assert!((d - exact).abs() < 2.0, "{d} vs {exact}");
        for r in 80..100 {
            truth.set(r, 50, true);
        }
        assert!(shortest_path(&truth, Pos::new(10.5, 10.5), Pos::new(10.5, 90.5)).is_infinite());
    }

    #[test]
    fn aggregate_counts_and_csv_has_a_row_per_run() {
        let mk = |k: usize, result: Outcome, path: bool, coll: u32| Row {
            index: k,
            summary: Summary {
                result,
                collisions: coll,
                path_length_m: 110.0,
                ..Summary::default()
            },
            shortest_path_m: if path { 100.0 } else { f64::INFINITY },
            path_ratio: if path { 1.1 } else { f64::NAN },
            truth_has_path: path,
            error: String::new(),
        };
        let rows = vec![
            mk(0, Outcome::Reached, true, 0),
            mk(1, Outcome::Timeout, true, 1),
            mk(2, Outcome::Unreachable, false, 0),
        ];
        let a = Aggregate::of(&rows);
        assert_eq!(
            (a.runs, a.with_path, a.reached, a.unreachable, a.timeout),
            (3, 2, 1, 1, 1)
        );
        assert_eq!((a.collisions, a.runs_with_collisions), (1, 1));
        assert!((a.success_rate - 0.5).abs() < 1e-12);
        assert!((a.path_ratio_mean - 1.1).abs() < 1e-12);
        let text = csv(&rows);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4);
        let header: Vec<&str> = lines[0].split(',').collect();
        for key in [
            "index",
            "seed",
            "policy",
            "result",
            "level_set_updates",
            "path_ratio",
            "shortest_path_m",
        ] {
            assert!(header.contains(&key), "{key}: {}", lines[0]);
        }
        assert!(lines
            .iter()
            .skip(1)
            .all(|l| l.split(',').count() == header.len()));
    }
}
