//! The level set Q (cost-to-go) of the paper, computed by fast marching.
//!
//! Q solves the Eikonal equation `|∇Q| = F(z)` with `Q = 0` at the goal,
//! where `F` is the *slowness* (cost per meter of travel, `1 + g` for a risk
//! map `g`). Q(z) is the cost of the cheapest path from `z` to the goal, and
//! `−∇Q(z)` is the direction of that path (the paper's "global path").
//!
//! - [`fast_marching`] is the solver: Sethian's fast marching method with a
//!   binary-heap narrow band, first- or second-order upwind differences.
//! - [`LevelSet`] holds Q together with per-cell upwind gradients, samples
//!   both bilinearly and follows `−∇Q` to produce the global path.
//!
//! Slowness conventions: finite non-negative values are costs per meter;
//! `f64::INFINITY` (and any NaN or negative value) marks an obstacle, a cell
//! that is never reached and keeps `Q = +∞`.

use nalgebra::Vector2;

use crate::grid::{Grid, Pos};

/// Accuracy of the upwind finite differences used by [`fast_marching`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    /// First-order upwind differences (Sethian's original scheme).
    First,
    /// Second-order upwind differences wherever the upwind data allows them,
    /// first order elsewhere.
    Second,
}

/// Cell not yet touched by the front.
const FAR: u8 = 0;
/// Cell in the narrow band, with a tentative value.
const TRIAL: u8 = 1;
/// Cell whose value is final.
const ACCEPTED: u8 = 2;
/// Cell that is never updated: an obstacle, or a ghost cell of the padding.
const BLOCKED: u8 = 3;

/// Width of the ring of ghost cells around the marcher's padded grids. The
/// second-order stencil reads up to two cells away along each axis, so with
/// two ghost rings every stencil read of a grid cell stays inside the padded
/// arrays, and the inner loop needs no coordinate tests.
const PAD: usize = 2;

/// Radius (in cells, between centers) of the disc around the source that is
/// initialized with the exact distance `F_source · |z − source|`.
const SOURCE_INIT_RADIUS: f64 = 2.0;

/// A gradient with a norm below this (cost per meter) is treated as zero.
const GRADIENT_EPS: f64 = 1e-12;

/// How many times [`LevelSet::descent_path`] halves a step that failed to
/// decrease Q before it gives up.
const MAX_STEP_HALVINGS: usize = 6;

/// Hard cap on the points of a descent path, so it always terminates.
const MAX_PATH_POINTS: usize = 1 << 20;

/// True when a cell of slowness `f` can be traversed.
#[inline]
fn passable(f: f64) -> bool {
    f.is_finite() && f >= 0.0
}

/// Maps `q` to a `u64` whose unsigned order is [`f64::total_cmp`]'s order
/// (non-negative values get their sign bit set, negative ones all bits
/// flipped).
#[inline]
fn ordered_bits(q: f64) -> u64 {
    let b = q.to_bits();
    b ^ ((((b as i64) >> 63) as u64) | (1 << 63))
}

/// The inverse of [`ordered_bits`].
#[inline]
fn from_ordered_bits(u: u64) -> f64 {
    f64::from_bits(if u >> 63 == 1 { u ^ (1 << 63) } else { !u })
}

/// experiment: std heap
#[derive(Debug, Default)]
struct Band {
    heap: std::collections::BinaryHeap<std::cmp::Reverse<u128>>,
}
impl Band {
    #[inline]
    fn key(q: f64, idx: usize) -> u128 {
        (u128::from(ordered_bits(q)) << 64) | idx as u128
    }
    #[inline(never)]
    fn push(&mut self, q: f64, idx: usize) {
        self.heap.push(std::cmp::Reverse(Self::key(q, idx)));
    }
    #[inline(never)]
    fn pop(&mut self) -> Option<(f64, usize)> {
        let top = self.heap.pop()?.0;
        Some((from_ordered_bits((top >> 64) as u64), top as u64 as usize))
    }
}

/// One axis of the discrete Eikonal equation: its one-sided derivative is
/// `a · (Q − v) / h`. First order: `a = 1, v = Q₁`. Second order:
/// `(3Q − 4Q₁ + Q₂) / 2h = 1.5 · (Q − (4Q₁ − Q₂)/3) / h`. An axis with no
/// accepted neighbour has `v = +∞`.
#[derive(Clone, Copy, Debug)]
struct AxisTerm {
    /// Coefficient of the difference.
    a: f64,
    /// Offset value.
    v: f64,
}

impl AxisTerm {
    /// The first-order term for the accepted first neighbour `q1`.
    #[inline]
    fn first(q1: f64) -> AxisTerm {
        AxisTerm { a: 1.0, v: q1 }
    }

    /// The second-order term when the second neighbour `q2` is accepted
    /// (finite) and not above the first (Sethian's condition), else the
    /// first-order term.
    #[inline]
    fn second(q1: f64, q2: f64) -> AxisTerm {
        // `q2 ≤ min(q1, f64::MAX)` is "q2 accepted and q2 ≤ q1"; with q1 = +∞
        // (no axis) it gives v = +∞ again.
        if q2 <= q1.min(f64::MAX) {
            AxisTerm {
                a: 1.5,
                v: (4.0 * q1 - q2) / 3.0,
            }
        } else {
            Self::first(q1)
        }
    }
}

/// Solves `Σ aₖ² (Q − vₖ)² = (F h)²` over the two axes, an absent axis
/// having `v = +∞` (at least one must be present).
///
/// An axis takes part only if the solution lies above its `v` (upwind
/// condition): the one-axis solution of the smaller `v` is used when it does
/// not exceed the other `v`. `None` when the quadratic has a negative
/// discriminant.
#[inline]
fn solve_terms(x: AxisTerm, y: AxisTerm, fh: f64) -> Option<f64> {
    let (lo, hi) = if x.v <= y.v { (x, y) } else { (y, x) };
    let single = lo.v + fh / lo.a;
    if single <= hi.v {
        return Some(single);
    }
    // Shifted unknown t = Q − lo.v, gap d = hi.v − lo.v ≥ 0, which avoids
    // cancellation when Q is large:
    // (a² + b²) t² − 2 b² d t + b² d² − (F h)² = 0.
    let (a2, b2) = (lo.a * lo.a, hi.a * hi.a);
    let d = hi.v - lo.v;
    let disc = (a2 + b2) * fh * fh - a2 * b2 * d * d;
    (disc >= 0.0).then(|| lo.v + (b2 * d + disc.sqrt()) / (a2 + b2))
}

/// The fast-marching state, on grids padded with [`PAD`] rings of ghost
/// cells (row stride `width = cols + 2·PAD`); ghost cells are [`BLOCKED`]
/// with `Q = +∞`, so they are never upwind and never updated.
struct Marcher<'a> {
    /// The slowness grid (unpadded), for the source initialization.
    slowness: &'a Grid<f64>,
    /// Difference order.
    order: Order,
    /// Row stride of the padded grids.
    width: usize,
    /// `F · h` per padded cell (`+∞` on ghost cells).
    fh: Vec<f64>,
    /// Current values (tentative for Trial cells, final for Accepted ones),
    /// `+∞` elsewhere.
    q: Vec<f64>,
    /// Final values of Accepted cells, `+∞` on every other cell: the
    /// upwind stencil reads this alone, with no state test.
    accepted: Vec<f64>,
    /// Far / Trial / Accepted / Blocked per padded cell.
    state: Vec<u8>,
    /// The narrow band.
    band: Band,
}

impl<'a> Marcher<'a> {
    /// A marcher over `slowness` with every passable cell Far at `Q = +∞`
    /// and every other cell (obstacles and ghosts) Blocked.
    fn new(slowness: &'a Grid<f64>, order: Order) -> Self {
        let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
        let width = cols + 2 * PAD;
        let n = (rows + 2 * PAD) * width;
        let mut fh = vec![f64::INFINITY; n];
        let mut state = vec![BLOCKED; n];
        for (i, row) in slowness.data().chunks_exact(cols).enumerate() {
            let base = (i + PAD) * width + PAD;
            for (j, &f) in row.iter().enumerate() {
                fh[base + j] = f * h;
                if passable(f) {
                    state[base + j] = FAR;
                }
            }
        }
        Self {
            slowness,
            order,
            width,
            fh,
            q: vec![f64::INFINITY; n],
            accepted: vec![f64::INFINITY; n],
            state,
            band: Band::default(),
        }
    }

    /// Padded index of grid cell `(i, j)`.
    #[inline]
    fn pidx(&self, i: usize, j: usize) -> usize {
        (i + PAD) * self.width + j + PAD
    }

    /// Sets `k` Accepted at `q`.
    #[inline]
    fn accept(&mut self, k: usize, q: f64) {
        self.q[k] = q;
        self.accepted[k] = q;
        self.state[k] = ACCEPTED;
    }

    /// Accepts the source and the disc of radius [`SOURCE_INIT_RADIUS`]
    /// around it at their exact distance, then seeds the band around them.
    ///
    /// A disc cell is initialized only when its slowness equals the source's
    /// and so does the slowness of every cell in the row/column box spanned
    /// by it and the source (that box contains the straight segment between
    /// the two centers, so `F_source · distance` is the cost of that
    /// segment). Other cells are left to the marcher. This keeps the
    /// point-source singularity (where Q is a cone, not smooth) out of the
    /// second-order stencil.
    fn init_source(&mut self, (si, sj): (usize, usize)) {
        let (rows, cols, h) = (
            self.slowness.rows(),
            self.slowness.cols(),
            self.slowness.cell(),
        );
        let fs = *self.slowness.get(si, sj);
        self.accept(self.pidx(si, sj), 0.0);
        let r = SOURCE_INIT_RADIUS as usize;
        let (i_range, j_range) = (
            si.saturating_sub(r)..(si + r + 1).min(rows),
            sj.saturating_sub(r)..(sj + r + 1).min(cols),
        );
        if passable(fs) {
            for i in i_range.clone() {
                for j in j_range.clone() {
                    let (di, dj) = (i as f64 - si as f64, j as f64 - sj as f64);
                    let dist = (di * di + dj * dj).sqrt();
                    if dist <= SOURCE_INIT_RADIUS && self.box_uniform((si, sj), (i, j), fs) {
                        self.accept(self.pidx(i, j), fs * dist * h);
                    }
                }
            }
        }
        for i in i_range {
            for j in j_range.clone() {
                let k = self.pidx(i, j);
                if self.state[k] == ACCEPTED {
                    self.relax_neighbours(k);
                }
            }
        }
    }

    /// True when every cell in the box spanned by `a` and `b` has slowness
    /// exactly `f`.
    fn box_uniform(&self, a: (usize, usize), b: (usize, usize), f: f64) -> bool {
        let (i0, i1) = (a.0.min(b.0), a.0.max(b.0));
        let (j0, j1) = (a.1.min(b.1), a.1.max(b.1));
        (i0..=i1).all(|i| (j0..=j1).all(|j| *self.slowness.get(i, j) == f))
    }

    /// Pops the band until it is empty, accepting the smallest cell each time.
    fn run(&mut self) {
        while let Some((q, k)) = self.band.pop() {
            // Lazy deletion: the entry is stale when the cell has been
            // accepted or its tentative value has changed since the push.
            if self.state[k] == ACCEPTED || q != self.q[k] {
                continue;
            }
            self.accept(k, q);
            self.relax_neighbours(k);
        }
    }

    /// Recomputes the tentative values of the 4-neighbours of `k` (ghost
    /// cells included: they are Blocked and ignored).
    #[inline]
    fn relax_neighbours(&mut self, k: usize) {
        self.relax(k - self.width);
        self.relax(k + self.width);
        self.relax(k - 1);
        self.relax(k + 1);
    }

    /// Recomputes the tentative value of a Far or Trial cell from its
    /// accepted neighbours and (re)inserts it into the band.
    ///
    /// The value is *replaced*, not only lowered: a second-order stencil that
    /// becomes available later may give a (more accurate) larger value than
    /// the first-order one computed before.
    #[inline]
    fn relax(&mut self, k: usize) {
        if self.state[k] >= ACCEPTED {
            return;
        }
        let c = self.candidate(k);
        if c != self.q[k] {
            self.q[k] = c;
            self.state[k] = TRIAL;
            self.band.push(c, k);
        }
    }

    /// Upwind data of cell `k` along the axis of flat step `stride`: the
    /// smaller accepted first neighbour `q1` (the minus side on ties) and the
    /// cell behind it, `q2`; `+∞` for cells not accepted.
    #[inline]
    fn axis_upwind(&self, k: usize, stride: usize) -> (f64, f64) {
        let acc = &self.accepted;
        let (minus, plus) = (acc[k - stride], acc[k + stride]);
        if minus <= plus {
            (minus, acc[k - 2 * stride])
        } else {
            (plus, acc[k + 2 * stride])
        }
    }

    /// The Eikonal update of cell `k` from its accepted neighbours (it has
    /// at least one).
    ///
    /// Second order first (when asked); if that quadratic has no admissible
    /// root, first order; if that fails too, the one-dimensional update
    /// `min(Q_x, Q_y) + F h`. The result is never below an upwind neighbour.
    #[inline]
    fn candidate(&self, k: usize) -> f64 {
        let fh = self.fh[k];
        let (n1, n2) = self.axis_upwind(k, self.width);
        let (e1, e2) = self.axis_upwind(k, 1);
        let second = match self.order {
            Order::Second => solve_terms(AxisTerm::second(n1, n2), AxisTerm::second(e1, e2), fh),
            Order::First => None,
        };
        let lo = n1.min(e1);
        // The larger first neighbour among the axes present.
        let hi = if n1 == f64::INFINITY {
            e1
        } else if e1 == f64::INFINITY {
            n1
        } else {
            n1.max(e1)
        };
        let value = second
            .or_else(|| solve_terms(AxisTerm::first(n1), AxisTerm::first(e1), fh))
            .unwrap_or(lo + fh);
        value.max(hi)
    }

    /// The values of the grid cells (the padding stripped), row-major.
    fn into_values(self) -> Vec<f64> {
        let (rows, cols) = (self.slowness.rows(), self.slowness.cols());
        let mut out = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            let base = (i + PAD) * self.width + PAD;
            out.extend_from_slice(&self.q[base..base + cols]);
        }
        out
    }
}

/// Solves `|∇Q| = F` on the grid by fast marching from the center of cell
/// `source` (clamped into the grid), where `F = slowness` is the cost per
/// meter. Returns Q in cost units (meters × slowness), `+∞` on obstacle cells
/// (infinite, negative or NaN slowness) and cells they cut off.
///
/// Source initialization: the cells whose centers lie within 2 cells of
/// the source center are accepted at the exact `F_source · distance`, but
/// only those whose slowness — and that of every cell in the row/column box
/// between them and the source — equals the source's, so the straight
/// segment is known to cost exactly that. This keeps the point-source
/// singularity out of the second-order stencil; the rest is marched.
///
/// ```
/// use rhplan::grid::Grid;
/// use rhplan::levelset::{fast_marching, Order};
/// let slowness = Grid::new(41, 41, 0.5, 1.0);
/// let q = fast_marching(&slowness, (20, 20), Order::Second);
/// assert_eq!(*q.get(20, 20), 0.0);
/// // 15 cells of 0.5 m due east: 7.5 m at unit slowness.
/// assert!((q.get(20, 35) - 7.5).abs() < 1e-9);
/// // A diagonal: the Euclidean 10·√2·0.5 m to within 0.4 of a cell.
/// assert!((q.get(30, 30) - 50f64.sqrt()).abs() < 0.2);
/// ```
pub fn fast_marching(slowness: &Grid<f64>, source: (usize, usize), order: Order) -> Grid<f64> {
    let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
    if slowness.is_empty() {
        return Grid::new(rows, cols, h, f64::INFINITY);
    }
    let source = (source.0.min(rows - 1), source.1.min(cols - 1));
    let mut marcher = Marcher::new(slowness, order);
    marcher.init_source(source);
    marcher.run();
    Grid::from_vec(rows, cols, h, marcher.into_values())
        .unwrap_or_else(|| Grid::new(rows, cols, h, f64::INFINITY))
}

/// The cell containing `p`, clamped into a non-empty grid.
fn clamped_cell<T>(grid: &Grid<T>, p: Pos) -> (usize, usize) {
    let h = grid.cell();
    let r = (p.x / h).floor().clamp(0.0, (grid.rows() - 1) as f64);
    let c = (p.y / h).floor().clamp(0.0, (grid.cols() - 1) as f64);
    // `as` saturates and maps NaN to 0, so this never panics.
    (r as usize, c as usize)
}

/// The four flat indices and bilinear weights around `p` between cell
/// centers (positions outside the grid are clamped to its border), matching
/// [`Grid::bilinear`]. The grid must not be empty.
fn bilinear_corners<T>(grid: &Grid<T>, p: Pos) -> [(usize, f64); 4] {
    let (rows, cols, h) = (grid.rows(), grid.cols(), grid.cell());
    let y = (p.x / h - 0.5).clamp(0.0, (rows - 1) as f64);
    let x = (p.y / h - 0.5).clamp(0.0, (cols - 1) as f64);
    let (i0, j0) = (
        (y.floor() as usize).min(rows - 1),
        (x.floor() as usize).min(cols - 1),
    );
    let (i1, j1) = ((i0 + 1).min(rows - 1), (j0 + 1).min(cols - 1));
    let (fr, fc) = (y - i0 as f64, x - j0 as f64);
    [
        (grid.idx(i0, j0), (1.0 - fr) * (1.0 - fc)),
        (grid.idx(i0, j1), (1.0 - fr) * fc),
        (grid.idx(i1, j0), fr * (1.0 - fc)),
        (grid.idx(i1, j1), fr * fc),
    ]
}

/// The upwind one-sided derivative of `q` at `idx` along one axis
/// (`pos`/`len` the coordinate and size along it, `stride` the flat step).
///
/// Takes the neighbour with the smaller Q; if it is below Q here the
/// derivative is `±(Q − Q_nb)/h`, signed so it points uphill, else 0.
/// Infinite or NaN values give 0, never NaN.
fn upwind_derivative(q: &[f64], idx: usize, pos: usize, len: usize, stride: usize, h: f64) -> f64 {
    let qc = q[idx];
    if !qc.is_finite() || h.is_nan() || h <= 0.0 {
        return 0.0;
    }
    let minus = (pos >= 1).then(|| q[idx - stride]);
    let plus = (pos + 1 < len).then(|| q[idx + stride]);
    let (qn, sign) = match (minus, plus) {
        (Some(m), Some(p)) if p < m => (p, -1.0),
        (Some(m), _) => (m, 1.0),
        (None, Some(p)) => (p, -1.0),
        (None, None) => return 0.0,
    };
    if qn < qc {
        sign * (qc - qn) / h
    } else {
        0.0
    }
}

/// The per-cell upwind gradient grids `(∂Q/∂s, ∂Q/∂e)` of `q`.
fn upwind_gradients(q: &Grid<f64>) -> (Grid<f64>, Grid<f64>) {
    let (rows, cols, h) = (q.rows(), q.cols(), q.cell());
    let data = q.data();
    let mut gs = Vec::with_capacity(data.len());
    let mut ge = Vec::with_capacity(data.len());
    for k in 0..data.len() {
        let (i, j) = (k / cols, k % cols);
        gs.push(upwind_derivative(data, k, i, rows, cols, h));
        ge.push(upwind_derivative(data, k, j, cols, 1, h));
    }
    let grid =
        |v| Grid::from_vec(rows, cols, h, v).unwrap_or_else(|| Grid::new(rows, cols, h, 0.0));
    (grid(gs), grid(ge))
}

/// The level set Q (cost-to-go to a goal) with its upwind gradient.
#[derive(Clone, Debug)]
pub struct LevelSet {
    /// Q per cell (cost units), `+∞` where unreachable.
    q: Grid<f64>,
    /// Upwind `∂Q/∂s` (north) per cell.
    grad_s: Grid<f64>,
    /// Upwind `∂Q/∂e` (east) per cell.
    grad_e: Grid<f64>,
    /// Center of the source (goal) cell.
    source: Pos,
    /// Slowness per cell (when known): the gradient at a point blends only
    /// the corners of its own cell's slowness, so a land neighbour's huge
    /// gradient does not bend −∇Q next to a shore.
    slowness: Option<Vec<f32>>,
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
        if slowness.is_empty() {
            return Self::from_parts(
                Grid::new(
                    slowness.rows(),
                    slowness.cols(),
                    slowness.cell(),
                    f64::INFINITY,
                ),
                goal,
            );
        }
        let (i, j) = clamped_cell(slowness, goal);
        let q = fast_marching(slowness, (i, j), Order::Second);
        let mut ls = Self::from_parts(q, slowness.center(i, j));
        ls.slowness = Some(slowness.data().iter().map(|&f| f as f32).collect());
        ls
    }

    /// Wraps an already computed Q and builds its gradient grids; the source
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

    /// Builds the gradient grids of `q` and stores `source`.
    fn from_parts(q: Grid<f64>, source: Pos) -> LevelSet {
        let (grad_s, grad_e) = upwind_gradients(&q);
        LevelSet {
            q,
            grad_s,
            grad_e,
            source,
            slowness: None,
        }
    }

    /// The Q grid.
    pub fn q(&self) -> &Grid<f64> {
        &self.q
    }

    /// The per-cell upwind gradient grids `(∂Q/∂s, ∂Q/∂e)`.
    pub fn gradient_grids(&self) -> (&Grid<f64>, &Grid<f64>) {
        (&self.grad_s, &self.grad_e)
    }

    /// The center of the source (goal) cell, where `Q = 0`.
    pub fn source(&self) -> Pos {
        self.source
    }

    /// Q at `p`, bilinear between cell centers (clamped at the border).
    /// `+∞` when a corner with non-zero weight is unreachable or the grid is
    /// empty.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(20, 20, 1.0, 1.0), Pos::new(10.5, 10.5));
    /// // Halfway between the centers 3 m and 4 m due east.
    /// assert!((ls.value(Pos::new(10.5, 14.0)) - 3.5).abs() < 1e-12);
    /// ```
    pub fn value(&self, p: Pos) -> f64 {
        if self.q.is_empty() {
            return f64::INFINITY;
        }
        let data = self.q.data();
        let mut acc = 0.0;
        for (k, w) in bilinear_corners(&self.q, p) {
            if w != 0.0 {
                if data[k].is_infinite() {
                    return f64::INFINITY;
                }
                acc += w * data[k];
            }
        }
        acc
    }

    /// `∇Q = (∂Q/∂s, ∂Q/∂e)` at `p`: the bilinear interpolation of the
    /// per-cell upwind gradients. Zero on unreachable cells; never NaN for a
    /// finite `p`.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(30, 30, 1.0, 2.0), Pos::new(15.5, 15.5));
    /// // Due south of the goal, Q grows southward at 2 per meter.
    /// let g = ls.gradient(Pos::new(5.5, 15.5));
    /// assert!((g.x + 2.0).abs() < 1e-9 && g.y.abs() < 1e-9);
    /// ```
    pub fn gradient(&self, p: Pos) -> Vector2<f64> {
        if self.q.is_empty() {
            return Vector2::zeros();
        }
        let (gs, ge) = (self.grad_s.data(), self.grad_e.data());
        let corners = bilinear_corners(&self.q, p);
        let blend = |keep: &dyn Fn(usize) -> bool| {
            let (mut g, mut wsum) = (Vector2::zeros(), 0.0);
            for &(k, w) in corners.iter().filter(|(k, w)| *w != 0.0 && keep(*k)) {
                g += Vector2::new(gs[k], ge[k]) * w;
                wsum += w;
            }
            (g, wsum)
        };
        if let Some(f) = &self.slowness {
            let (r, c) = clamped_cell(&self.q, p);
            let own = f[self.q.idx(r, c)];
            let (g, wsum) = blend(&|k| f[k] == own);
            if wsum > 0.0 {
                return g / wsum;
            }
        }
        blend(&|_| true).0
    }

    /// The global path: gradient descent on Q from `from`.
    ///
    /// Each step goes `step` meters along `−∇Q/|∇Q|` (clamped to the grid);
    /// a step that does not decrease Q is halved a few times. When no such
    /// step decreases Q — next to a shore, where the bilinear Q mixes in the
    /// land cells' huge values and has local minima at water cell centers —
    /// the path takes one discrete step instead: to the center of the cell
    /// it is in if that is lower, else to the center of that cell's lowest
    /// 4-neighbour (fast marching guarantees every reached cell but the
    /// source has a lower 4-neighbour). Both segments stay inside those two
    /// cells, so they never cut through a third (land) cell.
    ///
    /// The path stops when it comes within one cell of the source (the
    /// source center is then appended), when neither kind of step decreases
    /// Q, when `|∇Q| ≈ 0` away from any lower cell, or when its length
    /// reaches `max_len` (the last gradient step is shortened to fit). The
    /// returned polyline starts at `from`, and Q strictly decreases along its
    /// vertices.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(40, 40, 1.0, 1.0), Pos::new(5.5, 5.5));
    /// let path = ls.descent_path(Pos::new(30.5, 20.5), 0.5, 100.0);
    /// assert_eq!(path[0], Pos::new(30.5, 20.5));
    /// assert_eq!(*path.last().unwrap(), ls.source());
    /// ```
    pub fn descent_path(&self, from: Pos, step: f64, max_len: f64) -> Vec<Pos> {
        let mut path = vec![from];
        let valid_step = step.is_finite() && step > 0.0;
        if self.q.is_empty() || !valid_step || max_len.is_nan() || max_len <= 0.0 {
            return path;
        }
        let h = self.q.cell();
        let mut p = from;
        let mut qp = self.value(p);
        let mut len = 0.0;
        while path.len() < MAX_PATH_POINTS {
            if (p - self.source).norm() <= h {
                if p != self.source {
                    path.push(self.source);
                }
                break;
            }
            let remaining = max_len - len;
            if remaining.is_nan() || remaining <= 0.0 {
                break;
            }
            let next = self
                .gradient_step(p, qp, step.min(remaining))
                .or_else(|| self.cell_step(p, qp));
            let Some((next, qn)) = next else {
                break;
            };
            len += (next - p).norm();
            path.push(next);
            p = next;
            qp = qn;
        }
        path
    }

    /// One gradient step from `p` (where Q is `qp`): the first of
    /// `step, step/2, …` along `−∇Q/|∇Q|` whose end (clamped to the grid)
    /// has a smaller Q. `None` when none does or `|∇Q| ≈ 0`.
    fn gradient_step(&self, p: Pos, qp: f64, step: f64) -> Option<(Pos, f64)> {
        let g = self.gradient(p);
        let gn = g.norm();
        if gn.is_nan() || gn <= GRADIENT_EPS {
            return None;
        }
        let dir = -g / gn;
        let extent = self.q.extent();
        let mut s = step;
        for _ in 0..=MAX_STEP_HALVINGS {
            let raw = p + dir * s;
            let next = Pos::new(raw.x.clamp(0.0, extent.x), raw.y.clamp(0.0, extent.y));
            let qn = self.value(next);
            if qn < qp {
                return Some((next, qn));
            }
            s *= 0.5;
        }
        None
    }

    /// One discrete step from `p` (where Q is `qp`): to the center of the
    /// cell containing `p` if its Q is smaller, else to the center of that
    /// cell's lowest 4-neighbour if its Q is smaller. `None` otherwise.
    fn cell_step(&self, p: Pos, qp: f64) -> Option<(Pos, f64)> {
        let (i, j) = clamped_cell(&self.q, p);
        // Q is sampled with `value` (not read from the cell) so that the
        // vertices' Q, as a caller measures it, strictly decreases.
        let at = |r: usize, c: usize| {
            let center = self.q.center(r, c);
            (center, self.value(center))
        };
        let here = at(i, j);
        if here.1 < qp {
            return Some(here);
        }
        self.q
            .neighbours4(i, j)
            .map(|(r, c)| at(r, c))
            .filter(|&(_, v)| v < qp)
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `rows × cols` grid of cell `h` and uniform slowness `f`.
    fn uniform(rows: usize, cols: usize, h: f64, f: f64) -> Grid<f64> {
        Grid::new(rows, cols, h, f)
    }

    /// Max and mean of `|q − exact(center)|` over the finite cells of `q`.
    fn errors(q: &Grid<f64>, exact: impl Fn(Pos) -> f64) -> (f64, f64) {
        let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
        for i in 0..q.rows() {
            for j in 0..q.cols() {
                let v = *q.get(i, j);
                if v.is_finite() {
                    let e = (v - exact(q.center(i, j))).abs();
                    max = max.max(e);
                    sum += e;
                    n += 1;
                }
            }
        }
        (max, sum / n.max(1) as f64)
    }

    /// Errors of `fast_marching` against the Euclidean distance from the
    /// source center on a uniform unit-slowness grid.
    fn point_source_errors(n: usize, h: f64, src: (usize, usize), order: Order) -> (f64, f64) {
        let g = uniform(n, n, h, 1.0);
        let q = fast_marching(&g, src, order);
        let c = g.center(src.0, src.1);
        errors(&q, |p| (p - c).norm())
    }

    #[test]
    fn heap_pops_smallest_then_lowest_index() {
        let mut heap = Band::default();
        for (q, idx) in [(3.0, 1), (1.0, 7), (1.0, 2), (2.0, 0)] {
            heap.push(q, idx);
        }
        let order: Vec<usize> = std::iter::from_fn(|| heap.pop().map(|e| e.1)).collect();
        assert_eq!(order, vec![2, 7, 0, 1]);
    }

    #[test]
    fn point_source_second_order_beats_first_order() {
        for src in [(100, 100), (40, 150)] {
            let (max1, mean1) = point_source_errors(201, 1.0, src, Order::First);
            let (max2, mean2) = point_source_errors(201, 1.0, src, Order::Second);
            println!(
                "src {src:?}: 1st max {max1:.4} mean {mean1:.4}; 2nd max {max2:.4} mean {mean2:.4}"
            );
            // First order overestimates off the axes by O(h·log(r/h)):
            // measured max 1.42 h / 1.56 h, mean 0.80 h / 0.76 h.
            assert!(max1 < 2.0 && mean1 < 1.0, "1st: {max1} {mean1}");
            // Second order with the exact radius-2 disc: measured max 0.30 h,
            // mean 0.16 h / 0.14 h. What is left is the point-source
            // singularity: the stencil's truncation error ~h²·κ², κ = 1/r
            // the front curvature, integrated outward from r₀ = 2 h gives
            // ~h²/r₀ — a constant underestimate picked up within ~10 cells of
            // the source (measured 0.19 h with r₀ = 3 h, 0.10 h with 5 h).
            assert!(max2 < 0.4 && mean2 < 0.2, "2nd: {max2} {mean2}");
            // Second order is clearly better: measured ratios 4.8–5.4.
            assert!(
                max2 * 4.0 < max1 && mean2 * 4.0 < mean1,
                "{max2} {mean2} vs {max1} {mean1}"
            );
        }
    }

    #[test]
    fn point_source_error_in_meters_shrinks_with_finer_cells() {
        // Same 201 m (resp. 200.5 m) extent at h = 1 and h = 0.5.
        let (c1, c2) = ((100, 100), (200, 200));
        for order in [Order::First, Order::Second] {
            let (max_a, mean_a) = point_source_errors(201, 1.0, c1, order);
            let (max_b, mean_b) = point_source_errors(401, 0.5, c2, order);
            println!("{order:?}: h=1 max {max_a:.4} mean {mean_a:.4}; h=0.5 max {max_b:.4} mean {mean_b:.4}");
            // Errors in meters must not grow; both orders converge about
            // linearly here (first order by O(h log h), second order because
            // the singularity term ~h²/r₀ with r₀ = 2h is ∝ h): measured
            // ratios 0.58–0.59 (first) and 0.50–0.51 (second).
            assert!(
                max_b <= 0.7 * max_a && mean_b <= 0.7 * mean_a,
                "{order:?}: {max_b} {mean_b}"
            );
        }
        // And the values are meters: 100 cells of 0.5 m due north is 50 m.
        let q = fast_marching(&uniform(401, 401, 0.5, 1.0), c2, Order::Second);
        assert!((q.get(300, 200) - 50.0).abs() < 1e-9);
    }

    #[test]
    fn upwind_gradient_ignores_the_land_side() {
        // Water cells with Q 3 and 4, then a land cell with Q 1005.
        let ls = LevelSet::from_q(Grid::from_vec(1, 3, 1.0, vec![3.0, 4.0, 1005.0]).unwrap());
        let (gs, ge) = ls.gradient_grids();
        assert!(gs.data().iter().all(|&g| g == 0.0));
        // The middle cell's east derivative comes from the lower (west)
        // neighbour, not the land one: −∇Q points west, along the water.
        assert_eq!(ge.data(), &[0.0, 1.0, 1001.0]);
        // The minimum cell has no downhill neighbour: zero, not NaN.
        assert_eq!(ls.gradient(Pos::new(0.5, 0.5)), Vector2::zeros());
    }

    /// The wall-with-a-gap scene: 101×101 unit cells, row 50 is a wall
    /// (slowness `wall`) except the gap columns 60..70.
    fn wall_with_gap(wall: f64) -> Grid<f64> {
        let mut g = uniform(101, 101, 1.0, 1.0);
        for j in 0..101 {
            if !(60..70).contains(&j) {
                g.set(50, j, wall);
            }
        }
        g
    }

    #[test]
    fn wall_with_gap_matches_exact_detour() {
        for wall in [f64::INFINITY, 1e9] {
            let g = wall_with_gap(wall);
            let (src, tgt) = ((20, 30), (80, 80));
            let q = fast_marching(&g, src, Order::Second);
            // The straight line from the source center (20.5, 30.5) to the
            // target center (80.5, 80.5) crosses the wall at e ≈ 55.5, so the
            // shortest path bends around the gap's near edge point (50, 60):
            // source → (50, 60) is below the wall, and (50, 60) → target
            // crosses the wall band s ∈ [50, 51] at e ∈ [60, 60.7], inside
            // the gap.
            let corner = Pos::new(50.0, 60.0);
            let exact =
                (g.center(src.0, src.1) - corner).norm() + (corner - g.center(tgt.0, tgt.1)).norm();
            let got = *q.get(tgt.0, tgt.1);
            println!(
                "wall {wall:e}: Q {got:.4} exact {exact:.4} diff {:.4}",
                got - exact
            );
            // Measured −0.08 h. Cell-center sampling puts the corner's
            // effective position anywhere within half a cell of (50, 60)
            // (up to ±0.5·√2 h on the length), plus the first-order fallback
            // next to the wall (a few tenths of h): bound 1 h.
            assert!((got - exact).abs() < 1.0, "{got} vs {exact}");
            // Wall cells are obstacles (or cost ~1e9 to cross).
            let w = *q.get(50, 10);
            assert!(w == f64::INFINITY || w > 1e8, "{w}");
            // Gradients never NaN, also next to the wall.
            let ls = LevelSet::from_q(q);
            for s in [49.6, 50.5, 51.4] {
                for e in [10.0, 59.9, 60.1, 65.0] {
                    let gr = ls.gradient(Pos::new(s, e));
                    assert!(gr.x.is_finite() && gr.y.is_finite(), "{s},{e}: {gr}");
                }
            }
        }
    }

    #[test]
    fn obstacle_cells_are_never_accepted() {
        // A closed box of infinite cells around (5, 5): inside is unreachable.
        let mut g = uniform(20, 20, 1.0, 1.0);
        for k in 3..8 {
            for &(i, j) in &[(3, k), (7, k), (k, 3), (k, 7)] {
                g.set(i, j, f64::INFINITY);
            }
        }
        let q = fast_marching(&g, (15, 15), Order::Second);
        for i in 3..8 {
            for j in 3..8 {
                assert_eq!(*q.get(i, j), f64::INFINITY, "({i},{j})");
            }
        }
        assert!(q.get(0, 0).is_finite());
        let ls = LevelSet::from_q(q);
        assert_eq!(ls.gradient(Pos::new(5.5, 5.5)), Vector2::zeros());
        assert_eq!(ls.value(Pos::new(5.5, 5.5)), f64::INFINITY);
        assert_eq!(ls.descent_path(Pos::new(5.5, 5.5), 0.5, 50.0).len(), 1);
    }

    /// Asserts the descent path from `from` ends within 1.5 cells of the
    /// source with Q non-increasing along it; returns it.
    fn assert_reaches_goal(ls: &LevelSet, from: Pos, step: f64) -> Vec<Pos> {
        let h = ls.q().cell();
        let path = ls.descent_path(from, step, 1e5);
        let end = *path.last().unwrap();
        assert!(
            (end - ls.source()).norm() <= 1.5 * h,
            "from {from}: ended at {end}"
        );
        for w in path.windows(2) {
            assert!(
                ls.value(w[1]) <= ls.value(w[0]),
                "Q rose from {} to {}",
                w[0],
                w[1]
            );
        }
        path
    }

    #[test]
    fn goal_is_zero_q_nonnegative_and_paths_reach_goal() {
        let g = uniform(80, 120, 2.0, 1.0);
        let goal = Pos::new(30.0, 170.0);
        let ls = LevelSet::compute(&g, goal);
        assert_eq!(ls.source(), g.center(15, 85));
        assert_eq!(*ls.q().get(15, 85), 0.0);
        assert_eq!(ls.value(ls.source()), 0.0);
        assert!(ls.q().data().iter().all(|&v| v >= 0.0 && v.is_finite()));
        for from in [
            Pos::new(1.0, 1.0),
            Pos::new(159.0, 239.0),
            Pos::new(150.0, 20.0),
            Pos::new(31.0, 173.0),
        ] {
            let path = assert_reaches_goal(&ls, from, 1.0);
            // On a uniform grid the path is straight: its length is within
            // a cell of the distance (the last hop snaps to the center).
            let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let d = (from - ls.source()).norm();
            assert!(len <= d + 2.0, "from {from}: len {len} vs {d}");
        }
    }

    /// A river scene with finite huge land: 60×100 unit cells of water
    /// (slowness 1) with a land peninsula (1001) from the south bank up to
    /// row 44 across columns 45..55; the goal is east of it, starts west.
    fn peninsula() -> Grid<f64> {
        let mut g = uniform(60, 100, 1.0, 1.0);
        for i in 0..45 {
            for j in 45..55 {
                g.set(i, j, 1001.0);
            }
        }
        g
    }

    #[test]
    fn descent_path_stays_on_water_around_finite_land() {
        let g = peninsula();
        let ls = LevelSet::compute(&g, Pos::new(10.5, 80.5));
        assert!(ls.q().data().iter().all(|&v| v >= 0.0 && v.is_finite()));
        for from in [
            Pos::new(10.5, 20.5),
            Pos::new(40.5, 40.0),
            Pos::new(2.0, 44.0),
        ] {
            let path = assert_reaches_goal(&ls, from, 0.5);
            for p in &path {
                let (i, j) = g.cell_of(*p).unwrap();
                assert_eq!(*g.get(i, j), 1.0, "from {from}: {p} is on land");
            }
            // It must round the tip (row 44 → north of s = 45).
            assert!(path.iter().any(|p| p.x > 45.0), "from {from}");
            // On water Q is the length of the optimal route, so the path is
            // about that long: measured |len − Q| ≤ 0.5 m (it keeps to the
            // first water row's centers at the tip); bound 2 cells.
            let len: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let q0 = ls.value(from);
            assert!((len - q0).abs() < 2.0, "from {from}: len {len} vs Q {q0}");
        }
    }

    #[test]
    fn two_region_slowness() {
        // Rows 0..100 have slowness 1, rows 100..200 slowness 2.
        let mut g = uniform(200, 200, 1.0, 1.0);
        for i in 100..200 {
            for j in 0..200 {
                g.set(i, j, 2.0);
            }
        }
        let src = (170, 50);
        let q = fast_marching(&g, src, Order::Second);
        let sc = g.center(src.0, src.1);
        // Same region, far from the interface: 2 · distance (any path
        // through region 1 costs at least 2·(2·60) > 2·distance here).
        for &(i, j) in &[(150, 80), (190, 20), (170, 150), (130, 10)] {
            let exact = 2.0 * (g.center(i, j) - sc).norm();
            let got = *q.get(i, j);
            // Twice the unit-slowness second-order error bound (0.3 h).
            assert!((got - exact).abs() < 0.6, "({i},{j}): {got} vs {exact}");
        }
        // Straight down the interface normal: 70 cells at 2, 70 at 1. The
        // discrete interface lies between centers 99.5 and 100.5, so the
        // continuum answer 2·70.5 + 69.5 = 210.5 and the discrete 210 differ
        // by half a cell of ΔF; allow that plus the scheme error.
        let got = *q.get(30, 50);
        assert!((got - 210.0).abs() < 0.7, "{got}");
        // A refracted (Snell) path: minimize over the crossing point x on
        // the interface s = 100 by golden-section search.
        let tgt = g.center(30, 150);
        let cost =
            |x: f64| 2.0 * (sc - Pos::new(100.0, x)).norm() + (Pos::new(100.0, x) - tgt).norm();
        let (mut a, mut b) = (sc.y, tgt.y);
        let r = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..200 {
            let (c, d) = (b - r * (b - a), a + r * (b - a));
            if cost(c) < cost(d) {
                b = d;
            } else {
                a = c;
            }
        }
        let exact = cost(0.5 * (a + b));
        let got = *q.get(30, 150);
        println!("snell: Q {got:.4} exact {exact:.4}");
        // Interface position ambiguity (±0.5 h × ΔF = ±0.5) plus the
        // second-order error at this range (~0.3): 1.0.
        assert!((got - exact).abs() < 1.0, "{got} vs {exact}");
    }

    #[test]
    fn gradient_next_to_land_ignores_the_land_cells() {
        // Water below row 20, land (slowness 1e6) from row 20 up; goal due
        // east. Half a cell from the shore the bilinear stencil straddles
        // land cells whose upwind gradient is ~1e6, yet |∇Q| stays ≈ 1 and
        // points east.
        let mut slow = Grid::new(40, 80, 1.0, 1.0);
        for r in 20..40 {
            for c in 0..80 {
                slow.set(r, c, 1e6);
            }
        }
        let ls = LevelSet::compute(&slow, Pos::new(10.5, 75.5));
        let g = ls.gradient(Pos::new(19.9, 30.0));
        assert!((g.norm() - 1.0).abs() < 0.05, "{g:?}");
        assert!(g.y < -0.9, "{g:?}");
    }
}
