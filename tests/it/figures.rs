//! The claims behind each reproduced figure, checked on the data of the
//! recordings `rhplan figures` writes (decoded again), not on pictures.

use std::sync::OnceLock;

use rerun::sink::MemorySinkStorage;
use rhplan::app::figures::{record_figures, FiguresReport};
use rhplan::config::Scenario;
use rhplan::paths;
use rhplan::sim::Outcome;
use rhplan::viz::figures::Figure;

use crate::decode::{decode, number_after, Decoded};

struct Figures {
    report: FiguresReport,
    decoded: Vec<(Figure, Decoded)>,
}

impl Figures {
    fn get(&self, f: Figure) -> &Decoded {
        &self.decoded.iter().find(|d| d.0 == f).unwrap().1
    }
}

/// One recording of the five figures, shared by the tests below.
fn figures() -> &'static Figures {
    static FIGS: OnceLock<Figures> = OnceLock::new();
    FIGS.get_or_init(|| {
        let scenario = Scenario::builtin("riverine").unwrap();
        let mut storages: Vec<(Figure, MemorySinkStorage)> = Vec::new();
        let report = record_figures(&scenario, scenario.load_assets().unwrap(), |f| {
            let (rec, storage) = rerun::RecordingStreamBuilder::new("rhplan").memory()?;
            storages.push((f, storage));
            Ok(rec)
        })
        .unwrap();
        assert!(report.errors.is_empty(), "{:?}", report.errors);
        let decoded = storages
            .into_iter()
            .map(|(f, s)| (f, decode(s.take())))
            .collect();
        Figures { report, decoded }
    })
}

fn matching(d: &Decoded) -> &[String] {
    d.texts(paths::EVENTS_MATCHING)
}

#[test]
fn fig2_is_the_prior_level_set_with_its_global_path_and_arrows() {
    let d = figures().get(Figure::Fig2);
    assert_eq!(d.picture_logs(paths::LEVEL_SET), 1);
    assert_eq!(d.rows(paths::LEVEL_SET_GRADIENT), 1);
    assert_eq!(d.rows(paths::PLAN_GLOBAL), 1);
    assert_eq!(d.rows(paths::PLAN_LOCAL), 0);
    assert!(matching(d).is_empty());
}

#[test]
fn fig3_ends_on_a_failed_check_at_new_shore_on_the_old_level_set() {
    let figs = figures();
    let d = figs.get(Figure::Fig3);
    let k = figs.report.moments.fail_step;
    let last = matching(d).last().expect("fig3 has matching events");
    assert!(last.starts_with("FAIL"), "{last}");
    assert!(last.contains(&format!("step={k} attempt=0")), "{last}");
    let margin = number_after(last, "margin=").unwrap();
    let max_angle = number_after(last, "(max ").unwrap();
    let q_max = number_after(last, "q_max=").unwrap();
    assert!(margin < 0.0, "{last}");
    assert!(max_angle > 90.0 || q_max > 0.0, "{last}");
    // Only the prior's level set: the update comes after the figure.
    assert_eq!(d.picture_logs(paths::LEVEL_SET), 1);
    assert_eq!(d.rows(paths::LEVEL_SET_UPDATES), 0);
    // The trajectory shown is the rejected one; the shore was sensed.
    assert_eq!(d.rows(paths::PLAN_REJECTED), 1);
    assert!(d.picture_logs(paths::MAP_BELIEF) >= 2);
    // Every earlier check passed (this is the first failure).
    let fails = matching(d).iter().filter(|t| t.starts_with("FAIL")).count();
    assert_eq!(fails, 1);
}

#[test]
fn fig4_is_the_same_step_passing_after_exactly_one_more_update() {
    let figs = figures();
    let d = figs.get(Figure::Fig4);
    let k = figs.report.moments.fail_step;
    let ev = matching(d);
    let (fail, pass) = (&ev[ev.len() - 2], &ev[ev.len() - 1]);
    assert!(
        fail.starts_with("FAIL") && fail.contains(&format!("step={k} attempt=0")),
        "{fail}"
    );
    assert!(
        pass.starts_with("PASS") && pass.contains(&format!("step={k} attempt=1")),
        "{pass}"
    );
    assert!(number_after(pass, "margin=").unwrap() >= 0.0);
    // The level set of fig 3 plus exactly one update, marked once.
    assert_eq!(d.picture_logs(paths::LEVEL_SET), 2);
    assert_eq!(d.boxes[paths::LEVEL_SET_UPDATES], vec![1]);
    // It ends at that step: one applied trajectory per step 0..=k.
    assert_eq!(d.rows(paths::PLAN_LOCAL), k as usize + 1);
}

#[test]
fn fig5_passes_with_new_shore_in_range_and_no_update() {
    let figs = figures();
    let m = &figs.report.moments;
    let d = figs.get(Figure::Fig5);
    let scenario = Scenario::builtin("riverine").unwrap();
    // Newly sensed obstacle within sensor range, the old global path runs
    // into its band, the local trajectory keeps farther away.
    assert!(m.circumvent_range_m <= scenario.sensor.range, "{m:?}");
    assert!(m.circumvent_global_m <= 6.0, "{m:?}");
    assert!(
        m.circumvent_clearance_m > m.circumvent_global_m + 2.0,
        "{m:?}"
    );
    assert!(
        m.circumvent_clearance_m >= scenario.cost.near_land_distance - 1.0,
        "{m:?}"
    );
    assert!(m.circumvent_step < m.fail_step);
    // Up to that moment: every check passed, Q never recomputed.
    assert!(!matching(d).is_empty());
    assert!(
        matching(d).iter().all(|t| t.starts_with("PASS")),
        "{:?}",
        matching(d)
    );
    assert_eq!(d.picture_logs(paths::LEVEL_SET), 1);
    assert_eq!(d.rows(paths::LEVEL_SET_UPDATES), 0);
    assert!(d.picture_logs(paths::MAP_BELIEF) >= 2);
    assert_eq!(d.rows(paths::PLAN_LOCAL), m.circumvent_step as usize + 1);
}

#[test]
fn fig6_reaches_the_goal_without_collision_with_one_marker_per_update() {
    let figs = figures();
    let s = &figs.report.moments.summary;
    let d = figs.get(Figure::Fig6);
    assert_eq!(s.result, Outcome::Reached, "{s:?}");
    assert_eq!(s.collisions, 0);
    // The paper reports 2 updates; between 1 and 3 here.
    assert!((1..=3).contains(&s.level_set_updates), "{s:?}");
    assert_eq!(
        d.picture_logs(paths::LEVEL_SET),
        1 + s.level_set_updates as usize
    );
    let markers = &d.boxes[paths::LEVEL_SET_UPDATES];
    assert_eq!(markers.len(), s.level_set_updates as usize);
    assert_eq!(*markers.last().unwrap(), s.level_set_updates as usize);
    let end = d.texts(paths::EVENTS_RUN).last().unwrap();
    assert!(
        end.starts_with("END Reached") && end.contains("0 collisions"),
        "{end}"
    );
    // The obstacles absent from the prior are in the recording (gray layer).
    assert_eq!(d.picture_logs(paths::MAP_UNSEEN), 1);
}
