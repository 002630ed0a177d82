//! A 2-D laser line scanner cast on the true map.
//!
//! Each beam is traced through the grid cell by cell with the Amanatides–Woo
//! voxel traversal: the distance along the beam to the next row boundary and
//! to the next column boundary are kept, and the beam always steps across the
//! nearer one (the row on a tie). The beam stops in the first land cell (a
//! return), at its range, or at the edge of the grid. Boundary distances are
//! computed directly from the boundary index, not accumulated, so entry points
//! are exact to a few ulp however long the beam.

use rayon::prelude::*;

use crate::grid::{Land, Pos};
use crate::map::belief::Mass;

/// A planar laser line scanner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserScanner {
    /// Maximum range in meters.
    pub range: f64,
    /// Field of view in radians, centered on the heading.
    pub fov: f64,
    /// Number of beams, spread evenly over the field of view (both ends included).
    pub beams: usize,
}

impl Default for LaserScanner {
    /// Range 80 m, field of view 180° (±90° about the heading), 181 beams 1° apart.
    ///
    /// Why: the local trajectory spans about 90 m (T = 60 s at 1.5 m/s), so a
    /// shoreline that is missing from the prior map has to be seen roughly that
    /// far ahead for the optimizer and the matching condition to react to it
    /// before the plan runs into it; 80 m is the reach of a typical marine 2-D
    /// lidar on a small boat. ±90° covers every direction the vessel can turn to
    /// within one implementation horizon. 1° spacing leaves gaps of 1.4 m
    /// between beams at 80 m, about one cell, so a shore is seen as a
    /// continuous line.
    fn default() -> Self {
        LaserScanner {
            range: 80.0,
            fov: std::f64::consts::PI,
            beams: 181,
        }
    }
}

/// One sweep of the scanner.
#[derive(Clone, Debug, PartialEq)]
pub struct Scan {
    /// Where the scan was taken.
    pub origin: Pos,
    /// The course angle the field of view was centered on (0 = north, π/2 = east).
    pub heading: f64,
    /// Per beam: where it ended (entry point of the hit cell, range, or grid edge).
    pub endpoints: Vec<Pos>,
    /// Per beam: whether it ended on land.
    pub hit: Vec<bool>,
    /// Per beam: the cells it traversed, from the origin's, in order; when the
    /// beam hit, the last one is the land cell it hit. Kept so that
    /// [`Scan::evidence`] needs no re-traversal, which could disagree with the
    /// scan at cell corners through rounding.
    pub cells: Vec<Vec<(usize, usize)>>,
}

/// How one beam ended.
#[derive(Clone, Debug, PartialEq)]
struct Beam {
    end: Pos,
    hit: bool,
    cells: Vec<(usize, usize)>,
}

/// Per-axis state of the traversal: the cell index, its step direction, and
/// the next boundary to cross.
#[derive(Clone, Copy, Debug)]
struct Axis {
    index: isize,
    step: isize,
    origin: f64,
    dir: f64,
    cell: f64,
}

impl Axis {
    fn new(origin: f64, dir: f64, index: usize, cell: f64) -> Axis {
        let step = if dir > 0.0 {
            1
        } else if dir < 0.0 {
            -1
        } else {
            0
        };
        Axis {
            index: index as isize,
            step,
            origin,
            dir,
            cell,
        }
    }

    /// Distance along the beam at which it leaves the current cell on this axis.
    fn next_boundary(&self) -> f64 {
        match self.step {
            1 => ((self.index + 1) as f64 * self.cell - self.origin) / self.dir,
            -1 => (self.index as f64 * self.cell - self.origin) / self.dir,
            _ => f64::INFINITY,
        }
    }
}

/// Traces one beam of unit direction `dir` from `origin` (inside cell `start`).
fn cast(truth: &impl Land, origin: Pos, start: (usize, usize), dir: Pos, range: f64) -> Beam {
    let at = |t: f64| origin + dir * t;
    if truth.is_land(start.0, start.1) {
        return Beam {
            end: origin,
            hit: true,
            cells: vec![start],
        };
    }
    if range.is_nan() || range <= 0.0 || !dir.iter().all(|x| x.is_finite()) {
        return Beam {
            end: origin,
            hit: false,
            cells: Vec::new(),
        };
    }
    let h = truth.cell();
    let mut row = Axis::new(origin.x, dir.x, start.0, h);
    let mut col = Axis::new(origin.y, dir.y, start.1, h);
    let mut cells = vec![start];
    loop {
        let (tr, tc) = (row.next_boundary(), col.next_boundary());
        let t = tr.min(tc);
        if t > range {
            return Beam {
                end: at(range),
                hit: false,
                cells,
            };
        }
        if tr <= tc {
            row.index += row.step;
        } else {
            col.index += col.step;
        }
        if !truth.contains(row.index, col.index) {
            return Beam {
                end: at(t),
                hit: false,
                cells,
            };
        }
        let cell = (row.index as usize, col.index as usize);
        if truth.is_land(cell.0, cell.1) {
            cells.push(cell);
            return Beam {
                end: at(t),
                hit: true,
                cells,
            };
        }
        if t == range {
            // Entered exactly at the range: crossed for zero length.
            return Beam {
                end: at(range),
                hit: false,
                cells,
            };
        }
        cells.push(cell);
    }
}

impl LaserScanner {
    /// The absolute course angle of every beam: `heading + linspace(−fov/2, fov/2, beams)`
    /// (a single beam points along the heading).
    pub fn angles(&self, heading: f64) -> Vec<f64> {
        match self.beams {
            0 => Vec::new(),
            1 => vec![heading],
            n => {
                let step = self.fov / (n - 1) as f64;
                (0..n)
                    .map(|k| heading - 0.5 * self.fov + step * k as f64)
                    .collect()
            }
        }
    }

    /// Casts every beam from `origin` at [`LaserScanner::angles`]`(heading)` (a
    /// course angle: direction `(cos a, sin a)` in `(s, e)`) through `truth`
    /// (`true` = land) until the first land cell (`hit = true`, endpoint where
    /// the beam enters that cell), the range, or the grid edge (`hit = false`).
    ///
    /// If the origin is in a land cell every beam hits there, at the origin; if
    /// it is outside the grid every beam ends at the origin without a hit.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::sensor::LaserScanner;
    /// // Water with a land row at north 30..31 m.
    /// let mut truth = Grid::new(40, 40, 1.0, false);
    /// for j in 0..40 {
    ///     truth.set(30, j, true);
    /// }
    /// let scanner = LaserScanner { range: 50.0, fov: 0.0, beams: 1 };
    /// let scan = scanner.scan(&truth, Pos::new(10.5, 20.5), 0.0);
    /// assert!(scan.hit[0]);
    /// assert!((scan.endpoints[0] - Pos::new(30.0, 20.5)).norm() < 1e-9);
    /// ```
    pub fn scan(&self, truth: &(impl Land + Sync), origin: Pos, heading: f64) -> Scan {
        let angles = self.angles(heading);
        let beams: Vec<Beam> = match truth.cell_of(origin) {
            // The beams are independent: cast in parallel, collected in order.
            Some(start) => angles
                .par_iter()
                .map(|&a| cast(truth, origin, start, Pos::new(a.cos(), a.sin()), self.range))
                .collect(),
            None => angles
                .iter()
                .map(|_| Beam {
                    end: origin,
                    hit: false,
                    cells: Vec::new(),
                })
                .collect(),
        };
        let mut scan = Scan {
            origin,
            heading,
            endpoints: Vec::with_capacity(beams.len()),
            hit: Vec::with_capacity(beams.len()),
            cells: Vec::with_capacity(beams.len()),
        };
        for b in beams {
            scan.endpoints.push(b.end);
            scan.hit.push(b.hit);
            scan.cells.push(b.cells);
        }
        scan
    }
}

impl Scan {
    /// Evidence for the belief map: `free` for every cell a beam crossed before
    /// its endpoint, `hit` for each cell a beam hit; one entry per cell per scan
    /// (a hit wins over free), sorted by linear index in `grid` (which supplies
    /// only the geometry and must match the scanned map; cells outside it are dropped).
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::map::belief::FusionParams;
    /// use rhplan::sensor::LaserScanner;
    /// let mut truth = Grid::new(10, 10, 1.0, false);
    /// truth.set(5, 2, true);
    /// let scanner = LaserScanner { range: 20.0, fov: 0.0, beams: 1 };
    /// let scan = scanner.scan(&truth, Pos::new(1.5, 2.5), 0.0); // due north
    /// let p = FusionParams::default();
    /// let ev = scan.evidence(&truth, p.free, p.hit);
    /// let cells: Vec<_> = ev.iter().map(|&(r, c, _)| (r, c)).collect();
    /// assert_eq!(cells, vec![(1, 2), (2, 2), (3, 2), (4, 2), (5, 2)]);
    /// assert_eq!(ev[4].2, p.hit);
    /// ```
    pub fn evidence(&self, grid: &impl Land, free: Mass, hit: Mass) -> Vec<(usize, usize, Mass)> {
        // One key a mark: the linear index, then 0 for a hit and 1 for a
        // pass, so that sorting puts a cell's hit first and dedup keeps it.
        let mut marks: Vec<u64> = Vec::with_capacity(self.cells.iter().map(Vec::len).sum());
        for (b, cells) in self.cells.iter().enumerate() {
            let beam_hit = self.hit.get(b).copied().unwrap_or(false);
            let last = cells.len().wrapping_sub(1);
            for (k, &(r, c)) in cells.iter().enumerate() {
                if grid.contains(r as isize, c as isize) {
                    let pass = !(beam_hit && k == last);
                    marks.push(((r * grid.cols() + c) as u64) << 1 | u64::from(pass));
                }
            }
        }
        // Equal keys are equal marks, so the unstable (parallel) sort gives
        // one order.
        marks.par_sort_unstable();
        marks.dedup_by_key(|m| *m >> 1);
        marks
            .into_iter()
            .map(|m| {
                let k = (m >> 1) as usize;
                let (r, c) = (k / grid.cols(), k % grid.cols());
                (r, c, if m & 1 == 0 { hit } else { free })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use std::f64::consts::PI;

    /// Water everywhere except the rows from `from` northwards.
    fn north_wall(n: usize, h: f64, from: usize) -> Grid<bool> {
        let mut g = Grid::new(n, n, h, false);
        for i in from..n {
            for j in 0..n {
                g.set(i, j, true);
            }
        }
        g
    }

    fn one_beam(range: f64) -> LaserScanner {
        LaserScanner {
            range,
            fov: 0.0,
            beams: 1,
        }
    }

    #[test]
    fn beam_hits_wall_at_known_distance() {
        // Wall face at s = 60·0.5 = 30 m; origin at s = 7.3. A beam at course a
        // (|a| < 90°) enters the wall after (30 − 7.3)/cos a meters, at s = 30.
        // The grid (320 m square) and range (200 m) are wide enough for ±80°.
        let (h, origin) = (0.5, Pos::new(7.3, 160.2));
        let truth = north_wall(640, h, 60);
        for deg in [0.0f64, 1.0, -13.0, 30.0, 45.0, -45.0, 60.0, 75.0, -80.0] {
            let a = deg.to_radians();
            let scan = one_beam(200.0).scan(&truth, origin, a);
            let want_t = (30.0 - origin.x) / a.cos();
            let end = scan.endpoints[0];
            assert!(scan.hit[0], "{deg}°");
            // Direct boundary arithmetic: errors of a few ulp of 200 m ≈ 1e-13.
            assert!((end.x - 30.0).abs() < 1e-9, "{deg}°: {end:?}");
            assert!(((end - origin).norm() - want_t).abs() < 1e-9, "{deg}°");
            assert!(
                (end.y - (origin.y + want_t * a.sin())).abs() < 1e-9,
                "{deg}°"
            );
            // The hit cell is the wall cell entered, the one before it is water.
            let cells = &scan.cells[0];
            let &(r, c) = cells.last().unwrap();
            assert_eq!(r, 60, "{deg}°");
            // At −45° the beam meets the wall exactly at a cell corner
            // (e = 160.2 − 22.7 = 137.5 = 275·h): either neighbour is right.
            let (lo, hi) = (c as f64 * h, (c + 1) as f64 * h);
            assert!(end.y > lo - 1e-9 && end.y < hi + 1e-9, "{deg}°: {c}");
            assert!(cells[..cells.len() - 1]
                .iter()
                .all(|&(r, c)| !truth.get(r, c)));
        }
    }

    #[test]
    fn open_water_ends_exactly_at_range() {
        let truth = Grid::new(400, 400, 1.0, false);
        let origin = Pos::new(200.2, 199.9);
        let scan = LaserScanner::default().scan(&truth, origin, 0.3);
        assert_eq!(scan.endpoints.len(), 181);
        for (end, hit) in scan.endpoints.iter().zip(&scan.hit) {
            assert!(!hit);
            // |origin + 80·(cos, sin) − origin| = 80 up to ulp-level rounding.
            assert!(((end - origin).norm() - 80.0).abs() < 1e-9);
        }
        // Beams are 1° apart, first at heading − 90°.
        let angles = LaserScanner::default().angles(0.3);
        assert!((angles[0] - (0.3 - PI / 2.0)).abs() < 1e-15);
        assert!((angles[180] - (0.3 + PI / 2.0)).abs() < 1e-12);
        assert!((angles[1] - angles[0] - 1f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn beam_stops_at_grid_edge() {
        let truth = Grid::new(20, 30, 1.0, false);
        let scan = one_beam(100.0).scan(&truth, Pos::new(5.5, 10.5), PI / 2.0);
        assert!(!scan.hit[0]);
        // East edge at e = 30 m.
        assert!((scan.endpoints[0] - Pos::new(5.5, 30.0)).norm() < 1e-9);
        assert_eq!(scan.cells[0].len(), 20);
    }

    #[test]
    fn axis_aligned_beams() {
        // Land only at cell (10, 10); origin at its row, 6 cells west, and at
        // its column, 6 cells south. Beams exactly along +e (90°) and +s (0°)
        // traverse a single row or column (sin 0 = 0 exactly; cos 90° = 6e-17,
        // whose boundary is ~1e16 m away), and the opposite beams miss.
        let mut truth = Grid::new(21, 21, 1.0, false);
        truth.set(10, 10, true);
        let s = one_beam(30.0);
        let east = s.scan(&truth, Pos::new(10.5, 4.5), PI / 2.0);
        assert!(east.hit[0]);
        assert!((east.endpoints[0] - Pos::new(10.5, 10.0)).norm() < 1e-9);
        assert_eq!(east.cells[0], (4..=10).map(|j| (10, j)).collect::<Vec<_>>());
        let north = s.scan(&truth, Pos::new(4.5, 10.5), 0.0);
        assert!(north.hit[0]);
        assert!((north.endpoints[0] - Pos::new(10.0, 10.5)).norm() < 1e-9);
        assert_eq!(
            north.cells[0],
            (4..=10).map(|i| (i, 10)).collect::<Vec<_>>()
        );
        // West (−90°) and south (180°) reach the grid edge at e = 0 and s = 0.
        let west = s.scan(&truth, Pos::new(10.5, 4.5), -PI / 2.0);
        assert!(!west.hit[0] && (west.endpoints[0] - Pos::new(10.5, 0.0)).norm() < 1e-9);
        let south = s.scan(&truth, Pos::new(4.5, 10.5), PI);
        assert!(!south.hit[0] && (south.endpoints[0] - Pos::new(0.0, 10.5)).norm() < 1e-9);
        // A beam along a cell boundary (origin on e = 4 exactly, heading north)
        // stays in one column and still stops at the wall row.
        let wall = north_wall(21, 1.0, 15);
        let edge = s.scan(&wall, Pos::new(2.25, 4.0), 0.0);
        assert!(edge.hit[0] && (edge.endpoints[0] - Pos::new(15.0, 4.0)).norm() < 1e-9);
        assert!(edge.cells[0].iter().all(|&(_, c)| c == 4));
    }

    #[test]
    fn origin_on_land_hits_at_origin_and_outside_grid_is_empty() {
        let truth = north_wall(10, 1.0, 5);
        let o = Pos::new(6.2, 3.3);
        let scan = LaserScanner::default().scan(&truth, o, 1.0);
        assert!(scan.hit.iter().all(|&h| h));
        assert!(scan.endpoints.iter().all(|&e| e == o));
        let p = crate::map::belief::FusionParams::default();
        assert_eq!(scan.evidence(&truth, p.free, p.hit), vec![(6, 3, p.hit)]);
        let away = LaserScanner::default().scan(&truth, Pos::new(-1.0, 3.0), 0.0);
        assert!(away.hit.iter().all(|&h| !h));
        assert!(away.evidence(&truth, p.free, p.hit).is_empty());
    }

    /// A river-like truth: banks plus scattered islands, from a fixed formula.
    fn islands(n: usize, h: f64) -> Grid<bool> {
        let mut g = Grid::new(n, n, h, false);
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (i as f64, j as f64);
                let bank = j < 8 || j + 8 >= n;
                let blob = ((x * 0.37).sin() * (y * 0.23).cos()) > 0.85;
                g.set(i, j, bank || blob);
            }
        }
        g
    }

    #[test]
    fn evidence_is_consistent_with_truth_and_deterministic() {
        let truth = islands(160, 1.0);
        let p = crate::map::belief::FusionParams::default();
        let scanner = LaserScanner::default();
        let mut hits_seen = 0;
        for k in 0..25 {
            let origin = Pos::new(20.0 + 4.7 * k as f64, 60.0 + 1.3 * k as f64);
            if truth.cell_of(origin).is_some_and(|(r, c)| *truth.get(r, c)) {
                continue;
            }
            let heading = 0.37 * k as f64;
            let scan = scanner.scan(&truth, origin, heading);
            let ev = scan.evidence(&truth, p.free, p.hit);
            for &(r, c, m) in &ev {
                // Free is only ever given to true water; hit only to true land.
                assert_eq!(*truth.get(r, c), m == p.hit, "({r}, {c})");
            }
            // Every hit beam's endpoint lies on the boundary of its land cell.
            for (b, &hit) in scan.hit.iter().enumerate() {
                if hit {
                    hits_seen += 1;
                    let &(r, c) = scan.cells[b].last().unwrap();
                    let e = scan.endpoints[b];
                    let (lo, hi) = (
                        truth.center(r, c).add_scalar(-0.5),
                        truth.center(r, c).add_scalar(0.5),
                    );
                    let on_x = (e.x - lo.x).abs() < 1e-9 || (e.x - hi.x).abs() < 1e-9;
                    let on_y = (e.y - lo.y).abs() < 1e-9 || (e.y - hi.y).abs() < 1e-9;
                    assert!(on_x || on_y, "{e:?} not on cell ({r}, {c})");
                    assert!(ev
                        .binary_search_by_key(&truth.idx(r, c), |&(r, c, _)| truth.idx(r, c))
                        .is_ok());
                }
            }
            // Sorted, unique, and identical when recomputed.
            assert!(ev
                .windows(2)
                .all(|w| truth.idx(w[0].0, w[0].1) < truth.idx(w[1].0, w[1].1)));
            let again = scanner.scan(&truth, origin, heading);
            assert_eq!(again, scan);
            assert_eq!(again.evidence(&truth, p.free, p.hit), ev);
        }
        assert!(
            hits_seen > 500,
            "the scene should produce many returns: {hits_seen}"
        );
    }
}
