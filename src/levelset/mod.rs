//! The level set Q (cost-to-go) of the paper, computed by fast marching.
//!
//! Q solves the Eikonal equation `|∇Q| = F(z)` with `Q = 0` at the goal,
//! where `F` is the *slowness* (cost per meter of travel, `1 + g` for a risk
//! map `g`). Q(z) is the cost of the cheapest path from `z` to the goal, and
//! `−∇Q(z)` is the direction of that path (the paper's "global path").
//!
//! - [`fast_marching`] is the solver: Sethian's fast marching method,
//!   first- or second-order upwind differences. The narrow band is an
//!   exact bucketed priority queue and the grid is padded, 9 bytes a cell;
//!   this is about 2.5× the speed of the textbook binary heap, with the
//!   same result bit for bit (see `Marcher` and `Band` in the source).
//! - [`LevelSet`] holds Q (8 bytes a cell, and nothing else per cell but
//!   the slowness it was marched on); the per-cell upwind gradients are
//!   computed from Q's neighbours where they are read
//!   ([`LevelSet::cell_gradient`]). It samples Q and the gradients
//!   bilinearly and follows `−∇Q` to produce the global path.
//! - [`LevelSet::update`] (and [`LevelSet::update_in_place`]) bring a level
//!   set to a changed map exactly — the same bits as a full
//!   [`LevelSet::compute`] — recomputing only the cells whose value can
//!   change ([`UpdateStats`] says how many, or why it recomputed in full).
//!
//! Slowness conventions: finite non-negative values are costs per meter;
//! `f64::INFINITY` (and any NaN or negative value) marks an obstacle, a cell
//! that is never reached and keeps `Q = +∞`.

mod band;
mod classes;
mod march;
mod parts;
mod repair;
mod sample;
mod stencil;
#[cfg(test)]
mod tests;

pub use crate::grid::ClassGrid;
pub use march::fast_marching;
#[doc(hidden)]
pub use march::{MarchAnatomy, MarchPart};

use crate::grid::{Grid, Pos};

use classes::{Classes, Field};
use march::march;
use repair::{
    changed_q_cells, fast_marching_repair, scan_classes, scan_maps, Failed, NewMap, Scan,
};
use sample::{clamped_rc, upwind_derivative};

/// Accuracy of the upwind finite differences used by [`fast_marching`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// First-order upwind differences (Sethian's original scheme).
    First,
    /// Second-order upwind differences wherever the upwind data allows them,
    /// first order elsewhere.
    Second,
}

/// The range of the step cost `F·h` (slowness × cell size) of the grid's
/// costliest passable cell within which [`fast_marching`] is exact to
/// rounding. Its update squares `F·h` (and the gap between two upwind
/// neighbours, which is below `F·h` there) with coefficients up to
/// `1.5² + 1.5² = 4.5`: from `F·h ≈ 6e153` the square overflows to `+∞`
/// and reachable cells come out wrong or unreachable; below `≈ 1e-154`
/// it underflows and Q loses its digits. The limits leave a margin of a
/// thousand on either side. Q itself stays far from `f64::MAX`: it is at
/// most about `F·h` × the number of cells on the cheapest path, and with
/// `F·h ≤ 1e150` even `2^64` cells give `2e169`.
pub const STEP_COST_RANGE: std::ops::RangeInclusive<f64> = 1e-150..=1e150;

/// The largest slowness of a passable cell of `slowness` (`None` when no
/// cell is passable): times the cell size, the step cost to check against
/// [`STEP_COST_RANGE`].
pub fn max_passable_slowness(slowness: &Grid<f64>) -> Option<f64> {
    slowness
        .data()
        .iter()
        .copied()
        .filter(|&f| passable(f))
        .reduce(f64::max)
}

/// True when a cell of slowness `f` can be traversed.
#[inline]
fn passable(f: f64) -> bool {
    f.is_finite() && f >= 0.0
}

/// Why [`LevelSet::update`] fell back to a full recompute (the values of
/// [`UpdateStats::full_recompute`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Fallback {
    /// The level set was not made by [`LevelSet::compute`] (or by an
    /// update of one), so the march it came from is unknown.
    NotMarched,
    /// The grids differ in rows, columns or cell size.
    Shape,
    /// `old_slowness` is not the map the level set was computed on (checked
    /// against the level set's record of it: exactly, or as f32 for a map of
    /// more than 256 distinct values).
    OldMap,
    /// The previous march did not accept its cells in increasing (Q, index)
    /// order (a tentative value fell below the last accepted one, which
    /// ties at slowness 0 can cause), so acceptance times are not known from
    /// Q alone.
    OldOrder,
    /// A change near the source alters the disc of cells the source
    /// initialization sets to their exact distance.
    SourceDisc,
    /// The new march would not accept its cells in increasing (Q, index)
    /// order.
    NewOrder,
    /// A recomputed value came out NaN (never seen; a guard).
    Nan,
    /// The repair region grew past half of a large grid (65,536 cells or
    /// more), where a full recompute costs less than the rest of the
    /// repair; for a repair split into parts repaired in parallel, one part
    /// grew past what was left of that at the split (parts that all finish
    /// are kept, however large together).
    Large,
}

impl std::fmt::Display for Fallback {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Fallback::NotMarched => "the level set was not computed by LevelSet::compute",
            Fallback::Shape => "the slowness grids differ in size or cell size from the level set",
            Fallback::OldMap => "old_slowness is not the map the level set was computed on",
            Fallback::OldOrder => {
                "the previous march did not accept cells in increasing (Q, index) order"
            }
            Fallback::SourceDisc => "a change alters the source initialization disc",
            Fallback::NewOrder => {
                "the new march would not accept cells in increasing (Q, index) order"
            }
            Fallback::Nan => "a recomputed value is NaN",
            Fallback::Large => "the repair region grew past half of the grid",
        })
    }
}

/// What [`LevelSet::update`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UpdateStats {
    /// Cells whose slowness differs (bit for bit) between the two maps.
    pub changed_cells: usize,
    /// Cells whose Q was recomputed: the repair region, or every cell when
    /// the update fell back to a full recompute.
    pub recomputed_cells: usize,
    /// Cells whose Q differs (bit for bit) from the previous level set's.
    pub changed_q_cells: usize,
    /// Why the update fell back to a full recompute; `None` when it
    /// repaired.
    pub full_recompute: Option<Fallback>,
}

/// The level set Q (cost-to-go to a goal). Its per-cell upwind gradient is
/// a function of Q's 4-neighbours ([`LevelSet::cell_gradient`]), computed
/// where it is read rather than stored: two more f64 grids would double the
/// level set's memory on a large map, for a few loads a sample.
#[derive(Clone, Debug)]
pub struct LevelSet {
    /// Q per cell (cost units), `+∞` where unreachable.
    q: Grid<f64>,
    /// Center of the source (goal) cell.
    source: Pos,
    /// The slowness Q was marched on (when known), one byte a cell: the
    /// gradient at a point blends only the corners of its own cell's
    /// slowness, so a land neighbour's huge gradient does not bend −∇Q next
    /// to a shore; an update checks its `old_slowness` against it.
    slowness: Option<Classes>,
    /// How Q was marched, when [`LevelSet::compute`] (or an update) made it.
    march: Option<MarchInfo>,
}

/// How a [`LevelSet`]'s Q was marched, for [`LevelSet::update`].
#[derive(Clone, Copy, Debug)]
struct MarchInfo {
    /// The goal [`LevelSet::compute`] was given.
    goal: Pos,
    /// The source cell.
    cell: (usize, usize),
    /// Whether the march accepted its cells in increasing (Q, index) order.
    monotone: bool,
}

impl LevelSet {
    /// Computes Q by second-order fast marching from the cell containing
    /// `goal` (clamped into the grid), for the given slowness (cost per
    /// meter).
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(50, 50, 2.0, 1.0), Pos::new(51.0, 51.0));
    /// assert_eq!(ls.source(), Pos::new(51.0, 51.0));
    /// assert_eq!(ls.value(ls.source()), 0.0);
    /// // 30 m due north of the goal costs 30 at unit slowness.
    /// assert!((ls.value(Pos::new(81.0, 51.0)) - 30.0).abs() < 1e-9);
    /// ```
    pub fn compute(slowness: &Grid<f64>, goal: Pos) -> LevelSet {
        let mut ls = Self::compute_on(slowness, goal);
        if ls.march.is_some() {
            ls.slowness = Some(Classes::of(slowness));
        }
        ls
    }

    /// [`LevelSet::compute`] on a palette map, one byte a cell: the same
    /// bits as `LevelSet::compute(&slowness.to_grid(), goal)`, without the
    /// f64 grid. The level set keeps `slowness` as its record of the map,
    /// which [`LevelSet::update_classes`] compares the next map with.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::{ClassGrid, LevelSet};
    /// let mut f = Grid::new(40, 50, 0.5, 1.0);
    /// f.set(20, 30, f64::INFINITY);
    /// let goal = Pos::new(3.0, 4.0);
    /// let ls = LevelSet::compute_classes(ClassGrid::of(&f).unwrap(), goal);
    /// assert_eq!(ls.q(), LevelSet::compute(&f, goal).q());
    /// ```
    pub fn compute_classes(slowness: ClassGrid, goal: Pos) -> LevelSet {
        let mut ls = Self::compute_on(&slowness, goal);
        if ls.march.is_some() {
            ls.slowness = Some(Classes::Palette(slowness));
        }
        ls
    }

    /// The march of [`LevelSet::compute`] on any slowness field (the caller
    /// adds the record of the map when it was marched).
    fn compute_on<S: Field + Sync>(slowness: &S, goal: Pos) -> LevelSet {
        let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
        if rows == 0 || cols == 0 {
            return Self::from_parts(Grid::new(rows, cols, h, f64::INFINITY), goal);
        }
        let (i, j) = clamped_rc(rows, cols, h, goal);
        let (q, monotone) = march(slowness, (i, j), Order::Second);
        let source = q.center(i, j);
        let mut ls = Self::from_parts(q, source);
        ls.march = Some(MarchInfo {
            goal,
            cell: (i, j),
            monotone,
        });
        ls
    }

    /// The level set of `new_slowness` for the same goal, from this one
    /// (computed on `old_slowness`): equal to
    /// `LevelSet::compute(new_slowness, goal)` bit for bit — Q and
    /// everything sampled from it — but only the cells whose value can
    /// change are recomputed.
    ///
    /// The repair replays the fast march restricted to a region R with
    /// every other cell frozen at its old value and acceptance time (an
    /// exact, E*-style repair, after Philippsen & Siegwart's dynamic
    /// navigation functions and Xu, Stilwell & Kurdila's local level-set
    /// recomputation). R starts as the cells whose slowness changed and
    /// grows, as the replay goes, by every cell whose stencil (the cells at
    /// distance 1 and 2 along the axes) reads a cell whose (Q, index) key
    /// changed and that was accepted after the moment the change became
    /// known. Its cost is about that of marching R, plus a few linear passes
    /// (comparing the maps, copying the grids).
    ///
    /// It recomputes in full instead, and says why in
    /// [`UpdateStats::full_recompute`] (see [`Fallback`]), when the level
    /// set did not come from [`LevelSet::compute`], the grids do not match,
    /// a change lies within 5 cells (the exactly initialized disc's box) of
    /// the source, or the old or new march does not accept its cells in
    /// increasing (Q, index) order (ties at slowness 0 can do that).
    /// `old_slowness` must be the map this level set was computed on; that
    /// is checked against its record of the map (exact for up to 256
    /// distinct values, else as f32). [`LevelSet::marched_slowness`] gives
    /// that map back.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let old = Grid::new(60, 60, 1.0, 1.0);
    /// let goal = Pos::new(10.5, 10.5);
    /// let ls = LevelSet::compute(&old, goal);
    /// // A 5×5 island.
    /// let mut new = old.clone();
    /// for i in 30..35 {
    ///     for j in 40..45 {
    ///         new.set(i, j, f64::INFINITY);
    ///     }
    /// }
    /// let (updated, stats) = ls.update(&old, &new);
    /// assert_eq!(stats.full_recompute, None);
    /// assert_eq!(stats.changed_cells, 25);
    /// assert!(stats.recomputed_cells < 3600);
    /// assert_eq!(updated.q(), LevelSet::compute(&new, goal).q());
    /// ```
    pub fn update(
        &self,
        old_slowness: &Grid<f64>,
        new_slowness: &Grid<f64>,
    ) -> (LevelSet, UpdateStats) {
        let mut ls = self.clone();
        let stats = ls.update_in_place(old_slowness, new_slowness);
        (ls, stats)
    }

    /// [`LevelSet::update`] in place: the same result, without copying the
    /// grids (on a small repair, copying them is most of the work).
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let old = Grid::new(60, 60, 1.0, 1.0);
    /// let goal = Pos::new(10.5, 10.5);
    /// let mut ls = LevelSet::compute(&old, goal);
    /// let mut new = old.clone();
    /// new.set(40, 40, 1e6);
    /// let stats = ls.update_in_place(&old, &new);
    /// assert_eq!(stats.full_recompute, None);
    /// assert_eq!(ls.q(), LevelSet::compute(&new, goal).q());
    /// ```
    pub fn update_in_place(
        &mut self,
        old_slowness: &Grid<f64>,
        new_slowness: &Grid<f64>,
    ) -> UpdateStats {
        let n = new_slowness.len();
        let full = |ls: &mut LevelSet, reason: Failed, changed: usize| {
            let new = LevelSet::compute(new_slowness, ls.goal());
            ls.replace(new, reason, changed)
        };
        if !(self.same_shape(old_slowness) && self.same_shape(new_slowness)) {
            return full(self, Fallback::Shape.into(), n);
        }
        let info = match self.repairable() {
            Ok(info) => info,
            Err(reason) => return full(self, reason.into(), n),
        };
        let record = self
            .slowness
            .as_ref()
            .expect("a marched level set has its record");
        let (Scan { changed, new_map }, same) =
            scan_maps(old_slowness.data(), new_slowness.data(), record);
        if !same {
            return full(self, Fallback::OldMap.into(), changed.len());
        }
        match self.repair(info, old_slowness, new_slowness, &changed, new_map) {
            Ok(stats) => {
                if let Some(copy) = &mut self.slowness {
                    if !copy.set_all(&changed, new_slowness.data()) {
                        *copy = Classes::of(new_slowness);
                    }
                }
                stats
            }
            Err(reason) => full(self, reason, changed.len()),
        }
    }

    /// [`LevelSet::update_in_place`] from the map this level set was
    /// computed on (its record) to the palette map `new_slowness`, which
    /// becomes the record: the same bits as `LevelSet::compute_classes(
    /// new_slowness, goal)`, and no f64 grid is made. It recomputes in full
    /// ([`Fallback::OldMap`]) when the record is not a palette (a level set
    /// of [`LevelSet::compute`] on a map of more than 256 values).
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::{ClassGrid, LevelSet};
    /// let old = Grid::new(60, 60, 1.0, 1.0);
    /// let goal = Pos::new(10.5, 10.5);
    /// let mut ls = LevelSet::compute_classes(ClassGrid::of(&old).unwrap(), goal);
    /// let mut new = old.clone();
    /// new.set(40, 40, f64::INFINITY);
    /// let stats = ls.update_classes(ClassGrid::of(&new).unwrap());
    /// assert_eq!((stats.full_recompute, stats.changed_cells), (None, 1));
    /// assert_eq!(ls.q(), LevelSet::compute(&new, goal).q());
    /// ```
    pub fn update_classes(&mut self, new_slowness: ClassGrid) -> UpdateStats {
        let n = new_slowness.len();
        let full = |ls: &mut LevelSet, reason: Failed, changed: usize, new: ClassGrid| {
            let fresh = LevelSet::compute_classes(new, ls.goal());
            ls.replace(fresh, reason, changed)
        };
        if !self.same_shape(&new_slowness) {
            return full(self, Fallback::Shape.into(), n, new_slowness);
        }
        let info = match self.repairable() {
            Ok(info) => info,
            Err(reason) => return full(self, reason.into(), n, new_slowness),
        };
        // Taken out for the repair; the new map replaces it either way.
        let Some(Classes::Palette(old)) = self.slowness.take() else {
            return full(self, Fallback::OldMap.into(), n, new_slowness);
        };
        let Scan { changed, new_map } = scan_classes(&old, &new_slowness);
        match self.repair(info, &old, &new_slowness, &changed, new_map) {
            Ok(stats) => {
                self.slowness = Some(Classes::Palette(new_slowness));
                stats
            }
            Err(reason) => full(self, reason, changed.len(), new_slowness),
        }
    }

    /// The goal this level set was computed for.
    fn goal(&self) -> Pos {
        self.march.map_or(self.source, |m| m.goal)
    }

    /// True when `g` has Q's shape (rows, columns and cell size, bit for
    /// bit).
    fn same_shape(&self, g: &impl Field) -> bool {
        g.rows() == self.q.rows()
            && g.cols() == self.q.cols()
            && g.cell().to_bits() == self.q.cell().to_bits()
    }

    /// How this level set was marched, when it can be repaired.
    fn repairable(&self) -> Result<MarchInfo, Fallback> {
        let (Some(info), Some(_)) = (self.march, &self.slowness) else {
            return Err(Fallback::NotMarched);
        };
        let h = self.q.cell();
        if self.q.is_empty() || !(h.is_finite() && h >= 0.0) {
            return Err(Fallback::NotMarched);
        }
        Ok(info)
    }

    /// Replaces this level set by `new`, recomputed in full for `reason`
    /// (`changed` cells of the map differ). A failed repair has already
    /// set the cells it accepted to their new Q (`reason.changed_q` of them
    /// changed), so Q differs from `new` only at the cells it left.
    fn replace(&mut self, new: LevelSet, reason: Failed, changed: usize) -> UpdateStats {
        let stats = UpdateStats {
            changed_cells: changed,
            recomputed_cells: new.q.len(),
            changed_q_cells: changed_q_cells(&self.q, &new.q) + reason.changed_q,
            full_recompute: Some(reason.why),
        };
        *self = new;
        stats
    }

    /// Repairs Q in place from the map `old` to `new`, which differ at the
    /// cells `changed` (`flags` from the scan); the caller updates the
    /// record when it succeeds, and recomputes Q in full when it fails
    /// (Q then holds the new values of the cells the repair accepted).
    fn repair(
        &mut self,
        info: MarchInfo,
        old: &impl Field,
        new: &(impl Field + Sync),
        changed: &[usize],
        new_map: NewMap,
    ) -> Result<UpdateStats, Failed> {
        if changed.is_empty() {
            return Ok(UpdateStats::default());
        }
        if !info.monotone {
            return Err(Fallback::OldOrder.into());
        }
        let (region, changed_q) = fast_marching_repair(
            self.q.data_mut(),
            old,
            new,
            info.cell,
            Order::Second,
            changed,
            new_map,
        )?;
        // The repair checked that the new march is monotone.
        self.march = Some(MarchInfo {
            monotone: true,
            ..info
        });
        Ok(UpdateStats {
            changed_cells: changed.len(),
            recomputed_cells: region,
            changed_q_cells: changed_q,
            full_recompute: None,
        })
    }

    /// Wraps an already computed Q; the source
    /// is the center of the first cell with the smallest Q.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// // Q = distance east of column 0 on a 1 m grid.
    /// let q = Grid::from_vec(1, 4, 1.0, vec![0.0, 1.0, 2.0, 3.0]).unwrap();
    /// let ls = LevelSet::from_q(q);
    /// assert_eq!(ls.source(), Pos::new(0.5, 0.5));
    /// assert_eq!(ls.gradient(Pos::new(0.5, 2.5)), nalgebra::Vector2::new(0.0, 1.0));
    /// ```
    pub fn from_q(q: Grid<f64>) -> LevelSet {
        let best = q
            .data()
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_nan())
            .fold(None, |best: Option<(usize, f64)>, (k, &v)| match best {
                Some((_, bv)) if v >= bv => best,
                _ => Some((k, v)),
            });
        let source = match best {
            Some((k, _)) => {
                let (i, j) = q.rc(k);
                q.center(i, j)
            }
            None => Pos::zeros(),
        };
        Self::from_parts(q, source)
    }

    /// Wraps `q` with its `source`.
    fn from_parts(q: Grid<f64>, source: Pos) -> LevelSet {
        LevelSet {
            q,
            source,
            slowness: None,
            march: None,
        }
    }

    /// The slowness grid this level set was computed on, rebuilt from its
    /// one-byte-a-cell record (the map to pass as `old_slowness` to
    /// [`LevelSet::update_in_place`], so the caller need not keep it):
    /// `None` when it was not marched ([`LevelSet::from_q`]) or its map had
    /// more than 256 distinct values.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let mut f = Grid::new(20, 30, 1.0, 1.0);
    /// f.set(5, 5, f64::INFINITY);
    /// f.set(6, 9, 2001.0);
    /// let ls = LevelSet::compute(&f, Pos::new(10.5, 10.5));
    /// assert_eq!(ls.marched_slowness(), Some(f));
    /// ```
    pub fn marched_slowness(&self) -> Option<Grid<f64>> {
        self.slowness.as_ref()?.grid()
    }

    /// The Q grid.
    pub fn q(&self) -> &Grid<f64> {
        &self.q
    }

    /// The upwind gradient `(∂Q/∂s, ∂Q/∂e)` of cell `(i, j)`: along each
    /// axis, `±(Q − Q_nb)/h` towards the lower 4-neighbour when that is below
    /// Q here (signed to point uphill), else 0; 0 on unreachable cells and
    /// off the grid.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// // Q = distance east of column 0 on a 1 m grid.
    /// let q = Grid::from_vec(1, 4, 1.0, vec![0.0, 1.0, 2.0, 3.0]).unwrap();
    /// let ls = LevelSet::from_q(q);
    /// assert_eq!(ls.cell_gradient(0, 2), (0.0, 1.0));
    /// assert_eq!(ls.cell_gradient(0, 0), (0.0, 0.0));
    /// ```
    pub fn cell_gradient(&self, i: usize, j: usize) -> (f64, f64) {
        let (rows, cols) = (self.q.rows(), self.q.cols());
        if i >= rows || j >= cols {
            return (0.0, 0.0);
        }
        self.gradient_at(i * cols + j)
    }

    /// Every cell's [`LevelSet::cell_gradient`] as two grids `(∂Q/∂s,
    /// ∂Q/∂e)`, newly allocated (16 bytes a cell: for tests and exports, not
    /// for the planner's hot paths).
    pub fn gradient_grids(&self) -> (Grid<f64>, Grid<f64>) {
        let (rows, cols, h) = (self.q.rows(), self.q.cols(), self.q.cell());
        let (gs, ge): (Vec<f64>, Vec<f64>) = (0..self.q.len()).map(|k| self.gradient_at(k)).unzip();
        let grid =
            |v| Grid::from_vec(rows, cols, h, v).unwrap_or_else(|| Grid::new(rows, cols, h, 0.0));
        (grid(gs), grid(ge))
    }

    /// [`LevelSet::cell_gradient`] of the cell at flat index `k` (in the
    /// grid).
    #[inline]
    fn gradient_at(&self, k: usize) -> (f64, f64) {
        let (rows, cols, h) = (self.q.rows(), self.q.cols(), self.q.cell());
        let (i, j) = (k / cols, k % cols);
        let q = self.q.data();
        (
            upwind_derivative(q, k, i, rows, cols, h),
            upwind_derivative(q, k, j, cols, 1, h),
        )
    }

    /// The center of the source (goal) cell, where `Q = 0`.
    pub fn source(&self) -> Pos {
        self.source
    }
}
