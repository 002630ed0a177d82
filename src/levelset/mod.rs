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
//! - [`LevelSet`] holds Q together with per-cell upwind gradients, samples
//!   both bilinearly and follows `−∇Q` to produce the global path.
//! - [`LevelSet::update`] (and [`LevelSet::update_in_place`]) bring a level
//!   set to a changed map exactly — the same bits as a full
//!   [`LevelSet::compute`] — recomputing only the cells whose value can
//!   change ([`UpdateStats`] says how many, or why it recomputed in full).
//!
//! Slowness conventions: finite non-negative values are costs per meter;
//! `f64::INFINITY` (and any NaN or negative value) marks an obstacle, a cell
//! that is never reached and keeps `Q = +∞`.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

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
/// The state bits of a cell's state byte (see [`Marcher::state`]).
const STATE_MASK: u8 = 0b0000_0011;
/// The state and push-count bits of a cell's state byte.
const ENTRY_MASK: u8 = 0b0000_1111;
/// Shift of the push count (mod 4) in a cell's state byte.
const PUSH_SHIFT: u32 = 2;
/// State-byte bit: the neighbour at `k − width` (south) is accepted.
const UP_S: u8 = 1 << 4;
/// State-byte bit: the neighbour at `k + width` (north) is accepted.
const UP_N: u8 = 1 << 5;
/// State-byte bit: the neighbour at `k − 1` (west) is accepted.
const UP_W: u8 = 1 << 6;
/// State-byte bit: the neighbour at `k + 1` (east) is accepted.
const UP_E: u8 = 1 << 7;
/// Bits of a band key that hold the push count of its entry.
const PUSH_BITS: u32 = 2;
/// Padded index of a ghost cell, whose accepted value is always `+∞`: the
/// stencil reads it in place of a neighbour that is not accepted, so it
/// touches only cache lines the front has just written.
const ABSENT: usize = 0;

/// Width of the ring of ghost cells around the marcher's padded grids. The
/// second-order stencil reads up to two cells away along each axis, so with
/// two ghost rings every stencil read of a grid cell stays inside the padded
/// arrays, and the inner loop needs no coordinate tests.
const PAD: usize = 2;

/// Number of buckets in the band's window (see [`Band`]).
const BUCKETS: usize = 128;
/// A bucket of more entries than this (of different values), or as many
/// entries pushed below the band's cursor, are spread over a finer window.
const SPLIT: usize = 128;
/// Entries sampled to size the band's window.
const SAMPLE: usize = 64;
/// Entries more than this many window widths above the window's origin wait
/// in the band's `far` list.
const FAR_WINDOWS: f64 = 16.0;

/// Radius (in cells, between centers) of the disc around the source that is
/// initialized with the exact distance `F_source · |z − source|`.
const SOURCE_INIT_RADIUS: f64 = 5.0;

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

/// A narrow-band entry packed into one integer: the order-preserving bits
/// of Q above the cell index above the cell's push count. Comparing two
/// keys compares Q ([`f64::total_cmp`]), then the index, so the band pops
/// in a fully deterministic order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct BandKey(u128);

impl BandKey {
    /// The key of the `pushes`-th entry (mod 4) of cell `idx` at value `q`.
    #[inline]
    fn new(q: f64, idx: usize, pushes: u8) -> Self {
        let low = ((idx as u64) << PUSH_BITS) | u64::from(pushes);
        BandKey((u128::from(ordered_bits(q)) << 64) | u128::from(low))
    }

    /// The value Q.
    #[inline]
    fn q(self) -> f64 {
        from_ordered_bits((self.0 >> 64) as u64)
    }

    /// The cell index.
    #[inline]
    fn idx(self) -> usize {
        (self.0 as u64 >> PUSH_BITS) as usize
    }

    /// The push count the entry was made with.
    #[inline]
    fn pushes(self) -> u8 {
        (self.0 as u64 & ((1 << PUSH_BITS) - 1)) as u8
    }
}

/// The narrow band: an exact min-priority queue of [`BandKey`]s with lazy
/// deletion (a cell whose value changes is pushed again; stale entries are
/// recognised by the `live` test the caller passes to [`Band::pop`]).
///
/// A binary heap over the whole band spends most of the solve sifting
/// entries, half of them stale. Here entries wait in unsorted vectors and
/// only the smallest few dozen are ever sorted:
/// - `near` and `below`: every entry of the buckets below `cursor` — the
///   last bucket moved in, sorted, and the few entries pushed below the
///   cursor since, in a small heap;
/// - `buckets`: a window of [`BUCKETS`] unsorted buckets, value `q` in bucket
///   `⌊(q − t0) · inv_delta⌋`;
/// - `overflow`: unsorted, every entry beyond the window up to `t_far`;
/// - `far`: unsorted, every entry above `t_far` (say, land cells while the
///   front is still on water), left alone until everything else is popped.
///
/// The bucket number is a composition of correctly rounded monotone
/// operations, so it never decreases with `q`: every entry in `near` and
/// `below` is below every entry elsewhere, and so on down the list, which
/// makes popping the smaller of their fronts exact (ties in Q are ordered
/// by index, as equal values always share a place). When both are empty
/// the next non-empty bucket moves in; when the window is used up a new one
/// is built over `overflow` (or, when that is empty too, over `far`):
/// origin at the smallest live entry, [`BUCKETS`] buckets up to about the
/// 7/8 quantile of the rest, `t_far` [`FAR_WINDOWS`] widths above the
/// origin. A window too coarse for the front (a bucket of more than
/// [`SPLIT`] entries, or as many pushed below the cursor) is rebuilt over
/// those entries alone. Windows only affect speed, never the order of the
/// pops.
#[derive(Debug)]
struct Band {
    /// The entries of the last bucket moved in, sorted, largest first.
    near: Vec<BandKey>,
    /// Entries pushed below `cursor` since (a heap: they are few, unless the
    /// window is too coarse, which refines it).
    below: BinaryHeap<Reverse<BandKey>>,
    /// The window's buckets.
    buckets: Vec<Vec<BandKey>>,
    /// The next bucket to move into `near`.
    cursor: u32,
    /// Value at the lower edge of bucket 0.
    t0: f64,
    /// Buckets per unit of value.
    inv_delta: f64,
    /// Entries beyond the window, up to `t_far`.
    overflow: Vec<BandKey>,
    /// Entries above `t_far`.
    far: Vec<BandKey>,
    /// Every entry above this value is in `far`, every other one below.
    t_far: f64,
    /// Spare storage reused by [`Band::window`].
    spare: Vec<BandKey>,
}

impl Default for Band {
    /// An empty band whose window is used up, so that every entry goes to
    /// `overflow` until the first pop builds a window.
    fn default() -> Self {
        Band {
            near: Vec::new(),
            below: BinaryHeap::new(),
            buckets: vec![Vec::new(); BUCKETS],
            cursor: BUCKETS as u32,
            t0: f64::NEG_INFINITY,
            inv_delta: 1.0,
            overflow: Vec::new(),
            far: Vec::new(),
            t_far: f64::INFINITY,
            spare: Vec::new(),
        }
    }
}

impl Band {
    /// Inserts `key`, of value `q`, where its value belongs.
    #[inline(always)]
    fn push(&mut self, key: BandKey, q: f64) {
        let x = (q - self.t0) * self.inv_delta;
        if x >= f64::from(self.cursor) {
            if x < BUCKETS as f64 {
                // 0 ≤ cursor ≤ x < BUCKETS, where truncation is ⌊x⌋.
                self.buckets[x as usize].push(key);
            } else if q > self.t_far {
                self.far.push(key);
            } else {
                self.overflow.push(key);
            }
        } else {
            // Below the cursor (rare once the window is fine enough: the
            // front seldom pushes below its own bucket), or NaN: q and t0
            // the same infinity (an extreme of the band); `near` orders
            // them exactly.
            let spread = self.below.peek().is_some_and(|m| {
                let lo = m.0.q();
                lo.is_finite() && lo < q
            });
            if self.below.len() >= SPLIT && spread {
                // The window is too coarse for this part of the band.
                let mut items = std::mem::take(&mut self.near);
                items.extend(self.below.drain().map(|r| r.0));
                items.push(key);
                self.refine(items);
            } else {
                self.below.push(Reverse(key));
            }
        }
    }

    /// Removes and returns the smallest entry, dropping on the way stale
    /// entries that `live` rejects; `None` when nothing live is left.
    /// Entries in `near` are returned without the test, so the caller must
    /// test the result as well.
    #[inline]
    fn pop(&mut self, live: impl Fn(BandKey) -> bool) -> Option<BandKey> {
        loop {
            match (self.near.last(), self.below.peek()) {
                (Some(&a), Some(&Reverse(b))) if b < a => return self.below.pop().map(|r| r.0),
                (Some(_), _) => return self.near.pop(),
                (None, Some(_)) => return self.below.pop().map(|r| r.0),
                (None, None) => {}
            }
            while (self.cursor as usize) < BUCKETS && self.buckets[self.cursor as usize].is_empty()
            {
                self.cursor += 1;
            }
            if let Some(bucket) = self.buckets.get_mut(self.cursor as usize) {
                self.cursor += 1;
                bucket.retain(|&k| live(k));
                if bucket.len() > SPLIT && spans_values(bucket) {
                    // Too coarse a window: refine it over this bucket.
                    let items = std::mem::take(bucket);
                    self.refine(items);
                } else {
                    self.near.append(bucket);
                    self.near.sort_unstable_by(|a, b| b.cmp(a));
                }
                continue;
            }
            self.overflow.retain(|&k| live(k));
            if self.overflow.is_empty() {
                self.far.retain(|&k| live(k));
                if self.far.is_empty() {
                    return None;
                }
                std::mem::swap(&mut self.overflow, &mut self.far);
                self.t_far = f64::INFINITY;
            }
            let items = std::mem::replace(&mut self.overflow, std::mem::take(&mut self.spare));
            self.window(items);
        }
    }

    /// The smallest entry, left in the band: the next [`Band::pop`] returns
    /// it, unless a smaller one is pushed first. Like `pop`, it drops stale
    /// entries on the way but may return one.
    fn peek(&mut self, live: impl Fn(BandKey) -> bool) -> Option<BandKey> {
        loop {
            match (self.near.last(), self.below.peek()) {
                (Some(&a), Some(&Reverse(b))) => return Some(a.min(b)),
                (Some(&a), None) | (None, Some(&Reverse(a))) => return Some(a),
                (None, None) => {}
            }
            if !self.advance(&live) {
                return None;
            }
        }
    }

    /// With `near` and `below` empty: moves the next bucket into `near`
    /// (building a new window when this one is used up); false when no live
    /// entry is left. The same steps as the slow path of [`Band::pop`],
    /// which keeps its own copy inline, untouched: it is the full march's
    /// hot loop.
    #[inline]
    fn advance(&mut self, live: &impl Fn(BandKey) -> bool) -> bool {
        while (self.cursor as usize) < BUCKETS && self.buckets[self.cursor as usize].is_empty() {
            self.cursor += 1;
        }
        if let Some(bucket) = self.buckets.get_mut(self.cursor as usize) {
            self.cursor += 1;
            bucket.retain(|&k| live(k));
            if bucket.len() > SPLIT && spans_values(bucket) {
                // Too coarse a window: refine it over this bucket.
                let items = std::mem::take(bucket);
                self.refine(items);
            } else {
                self.near.append(bucket);
                self.near.sort_unstable_by(|a, b| b.cmp(a));
            }
            return true;
        }
        self.overflow.retain(|&k| live(k));
        if self.overflow.is_empty() {
            self.far.retain(|&k| live(k));
            if self.far.is_empty() {
                return false;
            }
            std::mem::swap(&mut self.overflow, &mut self.far);
            self.t_far = f64::INFINITY;
        }
        let items = std::mem::replace(&mut self.overflow, std::mem::take(&mut self.spare));
        self.window(items);
        true
    }

    /// Rebuilds the window over `items`, entries below every other entry of
    /// the band (`near` is empty): the rest of the window moves to
    /// `overflow`, and what of `overflow` lies above the new `t_far` to
    /// `far`.
    fn refine(&mut self, items: Vec<BandKey>) {
        for bucket in &mut self.buckets[self.cursor as usize..] {
            self.overflow.append(bucket);
        }
        self.window(items);
        let t_far = self.t_far;
        let far = &mut self.far;
        self.overflow.retain(|&k| {
            let keep = k.q() <= t_far;
            if !keep {
                far.push(k);
            }
            keep
        });
    }

    /// Builds a new window over `items` (non-empty, and below every entry
    /// left in `overflow` and `far`): origin at its smallest value,
    /// [`BUCKETS`] buckets up to about its 7/8 quantile, and lowers `t_far` to
    /// [`FAR_WINDOWS`] window widths above the origin. (The caller moves
    /// what is left in `overflow` above `t_far`.)
    fn window(&mut self, mut items: Vec<BandKey>) {
        let min = items.iter().copied().min().map_or(0.0, BandKey::q);
        // The 7/8 quantile of up to SAMPLE evenly spaced entries.
        let mut sample = [0.0; SAMPLE];
        let mut n = 0;
        for (slot, key) in sample
            .iter_mut()
            .zip(items.iter().step_by(items.len().div_ceil(SAMPLE)))
        {
            *slot = key.q();
            n += 1;
        }
        let top = *sample[..n]
            .select_nth_unstable_by(n * 7 / 8, f64::total_cmp)
            .1;
        let spread = top - min;
        self.t0 = min;
        self.cursor = 0;
        if spread > 0.0 && spread.is_finite() {
            self.inv_delta = BUCKETS as f64 / spread;
            self.t_far = self.t_far.min(min + FAR_WINDOWS * spread);
        } else {
            // Only ties at `min` (or infinite values): bucket 0 takes them.
            self.inv_delta = f64::MAX;
        }
        for key in items.drain(..) {
            self.push(key, key.q());
        }
        if items.capacity() > self.spare.capacity() {
            self.spare = items;
        }
    }
}

/// True when the smallest value of the entries is finite and below the
/// largest (so that a window over them spreads them out).
fn spans_values(keys: &[BandKey]) -> bool {
    let lo = keys.iter().map(|k| k.q()).fold(f64::INFINITY, f64::min);
    let hi = keys.iter().map(|k| k.q()).fold(f64::NEG_INFINITY, f64::max);
    lo.is_finite() && lo < hi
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
fn solve_terms(x: AxisTerm, y: AxisTerm, fh: FhOver) -> Option<f64> {
    let (lo, hi) = if x.v <= y.v { (x, y) } else { (y, x) };
    let single = lo.v + fh.over(lo.a);
    if single <= hi.v {
        return Some(single);
    }
    // Shifted unknown t = Q − lo.v, gap d = hi.v − lo.v ≥ 0, which avoids
    // cancellation when Q is large:
    // (a² + b²) t² − 2 b² d t + b² d² − (F h)² = 0.
    let (a2, b2) = (lo.a * lo.a, hi.a * hi.a);
    let d = hi.v - lo.v;
    let fh = fh.fh;
    let disc = (a2 + b2) * fh * fh - a2 * b2 * d * d;
    (disc >= 0.0).then(|| {
        let num = b2 * d + disc.sqrt();
        // Halving is exact, so it may be a product.
        lo.v + if a2 + b2 == 2.0 {
            num * 0.5
        } else {
            num / (a2 + b2)
        }
    })
}

/// `F h` and `F h / 1.5`, computed once per update so that `F h / a` for
/// the two coefficients `a ∈ {1, 1.5}` is a selection, not a division on
/// the critical path.
#[derive(Clone, Copy, Debug)]
struct FhOver {
    /// `F h`.
    fh: f64,
    /// `F h / 1.5`.
    fh_15: f64,
}

impl FhOver {
    /// Both quotients of `fh`.
    #[inline]
    fn new(fh: f64) -> Self {
        FhOver {
            fh,
            fh_15: fh / 1.5,
        }
    }

    /// `F h / a` for `a ∈ {1, 1.5}` (bit-identical to the division).
    #[inline]
    fn over(self, a: f64) -> f64 {
        if a == 1.0 {
            self.fh
        } else {
            self.fh_15
        }
    }
}

/// The Eikonal update of a cell from its upwind data along each axis
/// (`(q1, q2)`: the smaller accepted first neighbour and the cell behind
/// it, `+∞` where not accepted; at least one axis present), `fh = F h`.
///
/// Second order first (when asked); if that quadratic has no admissible
/// root, first order; if that fails too, the one-dimensional update
/// `min(Q_x, Q_y) + F h`. The result is never below an upwind neighbour.
/// The full march and the repair both use it, so they agree bit for bit.
#[inline(always)]
fn two_axis_update(
    order: Order,
    (n1, n2): (f64, f64),
    (e1, e2): (f64, f64),
    fh: f64,
    fho: FhOver,
) -> f64 {
    let second = match order {
        Order::Second => solve_terms(AxisTerm::second(n1, n2), AxisTerm::second(e1, e2), fho),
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
        .or_else(|| solve_terms(AxisTerm::first(n1), AxisTerm::first(e1), fho))
        .unwrap_or(lo + fh);
    value.max(hi)
}

/// A cell's entry in [`Marcher::value`] read as an upwind value: Q if the
/// cell is accepted, `+∞` if not (those hold `−F h ≤ −0`, or `+∞`).
#[inline]
fn accepted_or_inf(v: f64) -> f64 {
    if v.is_sign_positive() {
        v
    } else {
        f64::INFINITY
    }
}

/// The fast-marching state, on grids padded with [`PAD`] rings of ghost
/// cells (row stride `width = cols + 2·PAD`); ghost cells are [`BLOCKED`]
/// with `+∞` in `value`, so they are never upwind and never updated.
///
/// The whole grid is two arrays, 9 bytes a cell, because on large grids the
/// front's memory traffic bounds the speed: `value` holds Q once a cell is
/// accepted and `−F h` (sign bit set) while it is Far or Trial, `+∞` on
/// obstacles and ghosts; `state` holds the rest. The update of a cell reads
/// its own `F h`, and the values of its accepted neighbours only — which
/// the front has just written, so they are in the cache. Accepted values
/// are never negative (`h ≥ 0`, `F ≥ 0`), so the sign tells a second
/// neighbour that is accepted from one that is not without another load.
///
/// Tentative values live only in the band: a cell's state byte counts the
/// entries pushed for it, each entry carries the count it was pushed with,
/// and only the latest one is live. A cell is relaxed at most once per
/// accepted 4-neighbour, so it gets at most 4 entries and the count mod 4
/// ([`PUSH_BITS`]) tells them apart.
struct Marcher<'a> {
    /// The slowness grid (unpadded), for the source initialization.
    slowness: &'a Grid<f64>,
    /// Cell side in meters (a non-negative finite number, never −0).
    h: f64,
    /// Difference order.
    order: Order,
    /// Row stride of the padded grids.
    width: usize,
    /// Per padded cell: Q if Accepted, `−F h` if Far or Trial, `+∞` if
    /// Blocked.
    value: Vec<f64>,
    /// Per padded cell: the state (Far / Trial / Accepted / Blocked) in the
    /// [`STATE_MASK`] bits, the number of entries pushed (mod 4) above them,
    /// and in the top four bits which 4-neighbours are accepted
    /// ([`UP_S`], [`UP_N`], [`UP_W`], [`UP_E`]). Those bits are set before a
    /// neighbour's relaxation reads them, so the stencil of a non-accepted
    /// cell reads exactly the accepted neighbours and nothing else.
    state: Vec<u8>,
    /// The narrow band.
    band: Band,
    /// Number of passable cells.
    passable: usize,
    /// Number of passable cells accepted so far (all of them, unless
    /// obstacles cut some off).
    reached: usize,
    /// The last entry accepted by [`Marcher::run`].
    last: BandKey,
    /// True while every cell [`Marcher::run`] accepted came after the one
    /// before it in (Q, index) order: then a cell is accepted before another
    /// exactly when its key is smaller, which [`fast_marching_repair`]
    /// relies on.
    monotone: bool,
}

impl<'a> Marcher<'a> {
    /// A marcher over `slowness` with every passable cell Far at `Q = +∞`
    /// and every other cell (obstacles and ghosts) Blocked.
    fn new(slowness: &'a Grid<f64>, order: Order) -> Self {
        let (rows, cols) = (slowness.rows(), slowness.cols());
        // `+ 0.0` turns a cell size of −0 into +0, so that −F h ≤ −0.
        let h = slowness.cell() + 0.0;
        let width = cols + 2 * PAD;
        let n = (rows + 2 * PAD) * width;
        // Built row by row (ghost rings included), each row grown and then
        // filled while it is in the cache: one pass over the memory.
        let mut value = Vec::with_capacity(n);
        let mut state = Vec::with_capacity(n);
        let ghosts = |value: &mut Vec<f64>, state: &mut Vec<u8>, count: usize| {
            value.resize(value.len() + count, f64::INFINITY);
            state.resize(state.len() + count, BLOCKED);
        };
        let mut passable_cells = 0;
        ghosts(&mut value, &mut state, PAD * width + PAD);
        for row in slowness.data().chunks_exact(cols) {
            let start = value.len();
            ghosts(&mut value, &mut state, cols);
            let cells = value[start..].iter_mut().zip(&mut state[start..]);
            for ((v, s), &f) in cells.zip(row) {
                // An obstacle keeps +∞, which the stencil reads as "not
                // accepted" as well (it is never a first neighbour).
                if passable(f) {
                    // `+ 0.0` turns −0 (a slowness of −0) into +0, so that
                    // the cell reads as not accepted (−F h ≤ −0).
                    *v = -(f * h + 0.0);
                    *s = FAR;
                    passable_cells += 1;
                }
            }
            ghosts(&mut value, &mut state, 2 * PAD);
        }
        let rest = n - value.len();
        ghosts(&mut value, &mut state, rest);
        Self {
            slowness,
            h,
            order,
            width,
            value,
            state,
            passable: passable_cells,
            reached: 0,
            band: Band::default(),
            last: BandKey(0),
            monotone: true,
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
        // Only the source can be accepted while Blocked.
        self.reached += usize::from(self.state[k] != BLOCKED);
        self.value[k] = q;
        self.state[k] = ACCEPTED;
    }

    /// Records in the state bytes of the 4-neighbours of `k` that `k` is
    /// accepted.
    #[inline]
    fn mark_neighbours(&mut self, k: usize) {
        let w = self.width;
        self.state[k - w] |= UP_N;
        self.state[k + w] |= UP_S;
        self.state[k - 1] |= UP_E;
        self.state[k + 1] |= UP_W;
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
        let (rows, cols, h) = (self.slowness.rows(), self.slowness.cols(), self.h);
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
                    if dist > 0.0
                        && dist <= SOURCE_INIT_RADIUS
                        && self.box_uniform((si, sj), (i, j), fs)
                    {
                        // `+ 0.0`: never −0 (which reads as not accepted).
                        self.accept(self.pidx(i, j), fs * dist * h + 0.0);
                    }
                }
            }
        }
        // Every accepted cell marks itself in its neighbours' bits before
        // any of them is relaxed, so each stencil sees the whole disc.
        for pass in [Self::mark_neighbours, Self::relax_neighbours] {
            for i in i_range.clone() {
                for j in j_range.clone() {
                    let k = self.pidx(i, j);
                    if self.state[k] & STATE_MASK == ACCEPTED {
                        pass(self, k);
                    }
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
        loop {
            // Lazy deletion: an entry is stale when its cell has been
            // accepted or pushed again since (the state byte has moved on).
            let state = &self.state;
            let live = |key: BandKey| {
                state[key.idx()] & ENTRY_MASK == TRIAL | (key.pushes() << PUSH_SHIFT)
            };
            let Some(key) = self.band.pop(live) else {
                break;
            };
            let k = key.idx();
            if !live(key) {
                continue;
            }
            self.monotone &= self.last < key;
            self.last = key;
            self.accept(k, key.q());
            self.relax_neighbours(k);
        }
    }

    /// Marks the accepted `k` in its 4-neighbours and recomputes their
    /// tentative values (ghost cells included: they are Blocked and ignored).
    #[inline]
    fn relax_neighbours(&mut self, k: usize) {
        let w = self.width;
        self.relax(k - w, UP_N);
        self.relax(k + w, UP_S);
        self.relax(k - 1, UP_E);
        self.relax(k + 1, UP_W);
    }

    /// Recomputes the tentative value of a Far or Trial cell from its
    /// accepted neighbours and pushes it into the band.
    ///
    /// The value is *replaced*, not only lowered: a second-order stencil that
    /// becomes available later may give a (more accurate) larger value than
    /// the first-order one computed before. A Far cell whose value stays
    /// `+∞` (or NaN) is left Far, as it can never be accepted.
    #[inline]
    fn relax(&mut self, k: usize, up: u8) {
        let s = self.state[k] | up;
        let st = s & STATE_MASK;
        if st >= ACCEPTED {
            return;
        }
        self.state[k] = s;
        let c = self.candidate(k, s);
        if st == FAR && (c.is_nan() || c == f64::INFINITY) {
            return;
        }
        let pushes = ((s >> PUSH_SHIFT) + 1) & 0b11;
        self.state[k] = (s & !ENTRY_MASK) | TRIAL | (pushes << PUSH_SHIFT);
        self.band.push(BandKey::new(c, k, pushes), c);
    }

    /// Upwind data of cell `k` along the axis of flat step `stride`: the
    /// smaller accepted first neighbour `q1` (the minus side on ties) and the
    /// cell behind it, `q2`; `+∞` for cells not accepted. `minus`/`plus`
    /// say which first neighbours are accepted; only the values of accepted
    /// cells are read (a ghost cell stands in for the others).
    #[inline(always)]
    fn axis_upwind(&self, k: usize, stride: usize, minus: bool, plus: bool) -> (f64, f64) {
        let at = |on: bool, i: usize| self.value[if on { i } else { ABSENT }];
        let (q_minus, q_plus) = (at(minus, k - stride), at(plus, k + stride));
        if q_minus <= q_plus {
            (q_minus, accepted_or_inf(at(minus, k - 2 * stride)))
        } else {
            (q_plus, accepted_or_inf(at(plus, k + 2 * stride)))
        }
    }

    /// The Eikonal update of cell `k`, of state byte `s`, from its accepted
    /// neighbours (it has at least one).
    ///
    /// Second order first (when asked); if that quadratic has no admissible
    /// root, first order; if that fails too, the one-dimensional update
    /// `min(Q_x, Q_y) + F h`. The result is never below an upwind neighbour.
    #[inline]
    fn candidate(&self, k: usize, s: u8) -> f64 {
        let fh = -self.value[k];
        let fho = FhOver::new(fh);
        let up = s & (UP_S | UP_N | UP_W | UP_E);
        if up.is_power_of_two() {
            // One accepted neighbour (the usual first update of a cell): the
            // two-axis code below would reduce to this one-axis update.
            let w = self.width;
            let (first, behind) = match up {
                UP_S => (k - w, k - 2 * w),
                UP_N => (k + w, k + 2 * w),
                UP_W => (k - 1, k - 2),
                _ => (k + 1, k + 2),
            };
            let q1 = self.value[first];
            let term = match self.order {
                Order::Second => AxisTerm::second(q1, accepted_or_inf(self.value[behind])),
                Order::First => AxisTerm::first(q1),
            };
            return (term.v + fho.over(term.a)).max(q1);
        }
        let north = self.axis_upwind(k, self.width, s & UP_S != 0, s & UP_N != 0);
        let east = self.axis_upwind(k, 1, s & UP_W != 0, s & UP_E != 0);
        two_axis_update(self.order, north, east, fh, fho)
    }

    /// The values of the grid cells, row-major: Q where accepted, `+∞`
    /// elsewhere. The padded `value` array is compacted in place (every
    /// cell moves to a lower index, read before anything is written over it)
    /// and reused, so no second grid is allocated.
    fn into_values(self) -> Vec<f64> {
        let (rows, cols) = (self.slowness.rows(), self.slowness.cols());
        let mut value = self.value;
        if self.reached < self.passable {
            // Cells cut off by obstacles still hold −F h.
            for (v, &s) in value.iter_mut().zip(&self.state) {
                if s & STATE_MASK < ACCEPTED {
                    *v = f64::INFINITY;
                }
            }
        }
        for i in 0..rows {
            let src = (i + PAD) * self.width + PAD;
            value.copy_within(src..src + cols, i * cols);
        }
        value.truncate(rows * cols);
        value
    }
}

/// Solves `|∇Q| = F` on the grid by fast marching from the center of cell
/// `source` (clamped into the grid), where `F = slowness` is the cost per
/// meter. Returns Q in cost units (meters × slowness), `+∞` on obstacle cells
/// (infinite, negative or NaN slowness) and cells they cut off.
///
/// Source initialization: the cells whose centers lie within 5 cells of
/// the source center are accepted at the exact `F_source · distance`, but
/// only those whose slowness — and that of every cell in the row/column box
/// between them and the source — equals the source's, so the straight
/// segment is known to cost exactly that. This keeps the point-source
/// singularity out of the second-order stencil (what is left of it shrinks
/// like `1/radius`: 0.30 h of maximum error with radius 2, 0.11 h with 5);
/// the rest is marched.
///
/// The result is deterministic, bit for bit: cells are accepted in the
/// order of (Q, row-major index). A cell size that is negative, NaN or
/// infinite gives `Q = 0` at the source and `+∞` everywhere else.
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
    march(slowness, source, order).0
}

/// [`fast_marching`], and whether the march accepted its cells in
/// increasing (Q, index) order (see [`Marcher::monotone`]); `false` for the
/// degenerate grids that are not marched.
fn march(slowness: &Grid<f64>, source: (usize, usize), order: Order) -> (Grid<f64>, bool) {
    let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
    if slowness.is_empty() {
        return (Grid::new(rows, cols, h, f64::INFINITY), false);
    }
    let source = (source.0.min(rows - 1), source.1.min(cols - 1));
    if !(h.is_finite() && h >= 0.0) {
        let mut q = Grid::new(rows, cols, h, f64::INFINITY);
        q.set(source.0, source.1, 0.0);
        return (q, false);
    }
    let mut marcher = Marcher::new(slowness, order);
    marcher.init_source(source);
    marcher.run();
    let monotone = marcher.monotone;
    let q = Grid::from_vec(rows, cols, h, marcher.into_values())
        .unwrap_or_else(|| Grid::new(rows, cols, h, f64::INFINITY));
    (q, monotone)
}

/// Why [`LevelSet::update`] fell back to a full recompute (the values of
/// [`UpdateStats::full_recompute`]).
pub mod fallback {
    /// The level set was not made by [`super::LevelSet::compute`] (or by an
    /// update of one), so the march it came from is unknown.
    pub const NOT_MARCHED: &str = "the level set was not computed by LevelSet::compute";
    /// The grids differ in rows, columns or cell size.
    pub const SHAPE: &str = "the slowness grids differ in size or cell size from the level set";
    /// `old_slowness` is not the map the level set was computed on (checked
    /// against the level set's `f32` copy of it).
    pub const OLD_MAP: &str = "old_slowness is not the map the level set was computed on";
    /// The previous march did not accept its cells in increasing (Q, index)
    /// order (a tentative value fell below the last accepted one, which
    /// ties at slowness 0 can cause), so acceptance times are not known from
    /// Q alone.
    pub const OLD_ORDER: &str =
        "the previous march did not accept cells in increasing (Q, index) order";
    /// A change near the source alters the disc of cells the source
    /// initialization sets to their exact distance.
    pub const SOURCE_DISC: &str = "a change alters the source initialization disc";
    /// The new march would not accept its cells in increasing (Q, index)
    /// order.
    pub const NEW_ORDER: &str =
        "the new march would not accept cells in increasing (Q, index) order";
    /// A recomputed value came out NaN (never seen; a guard).
    pub const NAN: &str = "a recomputed value is NaN";
    /// The repair region grew past half of a large grid (65,536 cells or
    /// more), where a full recompute costs less than the rest of the
    /// repair.
    pub const LARGE: &str = "the repair region grew past half of the grid";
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
    pub full_recompute: Option<&'static str>,
}

/// Repair flag: the cell is in the repair region R.
const IN_R: u8 = 1;
/// Repair flag: the cell (of R) has been accepted by the repair.
const DONE: u8 = 2;
/// Repair flag: an event entry has been pushed for the cell.
const EVENT: u8 = 4;
/// Repair flag: the cell is set by the source initialization.
const DISC: u8 = 8;
/// Repair flag: the cell is an obstacle in the new map (never accepted).
const WALL: u8 = 16;
/// Kind of a repair band entry (in the push bits of its key): the
/// tentative value of a cell of R. At equal (Q, index), a cell's own entry
/// pops before its sentinel.
const CELL_ENTRY: u8 = 0;
/// Kind of a repair band entry: a cell outside R is accepted (at its old
/// key), which relaxes its neighbours in R.
const EVENT_ENTRY: u8 = 1;
/// Kind of a repair band entry: the old key of a cell of R has come.
const SENTINEL_ENTRY: u8 = 2;
/// Acceptance time of the cells the source initialization sets.
const INIT: u128 = 0;
/// Just after the source initialization, before the first pop.
const AFTER_INIT: u128 = 1;
/// Acceptance time of a cell of R not accepted yet.
const NEVER: u128 = u128::MAX;

/// The acceptance time of the cell `idx` accepted at `q`: its band key
/// (kind bits zero). Every such time is above [`AFTER_INIT`].
#[inline]
fn time(q: f64, idx: usize) -> u128 {
    BandKey::new(q, idx, 0).0
}

/// The exact repair of a monotone march (see [`fast_marching_repair`]).
struct Repair<'a> {
    rows: usize,
    cols: usize,
    /// Cell size, as [`Marcher`] has it.
    h: f64,
    order: Order,
    /// The new slowness.
    slowness: &'a [f64],
    /// Old Q outside R and at cells of R not accepted yet; new Q at
    /// accepted cells of R.
    q: &'a mut [f64],
    /// Per cell: [`IN_R`], [`DONE`], [`EVENT`], [`DISC`], [`WALL`].
    flags: Vec<u8>,
    /// Per cell of R: the tentative value of its last relaxation (`+∞`
    /// before the first).
    tent: Vec<f64>,
    /// The cells of R, in the order they joined it.
    region: Vec<usize>,
    /// The cells whose Q has changed so far, with their old Q.
    changed_q: Vec<(usize, f64)>,
    /// The tentative values of the cells of R ([`CELL_ENTRY`]).
    band: Band,
    /// Event and sentinel entries, at old keys: a band of their own, as
    /// they follow the old front while `band` follows the new one.
    old_band: Band,
    /// The repair gives up when R grows larger than this.
    limit: usize,
}

/// True when the repair band entry `key` is still to be processed.
#[inline]
fn repair_live(flags: &[u8], tent: &[f64], key: BandKey) -> bool {
    let (k, f) = (key.idx(), flags[key.idx()]);
    match key.pushes() {
        CELL_ENTRY => f & (IN_R | DONE) == IN_R && tent[k].to_bits() == key.q().to_bits(),
        EVENT_ENTRY => f & IN_R == 0,
        _ => f & (IN_R | DONE) == IN_R,
    }
}

impl<'a> Repair<'a> {
    /// The cells at distance `d` along the axes of `k`: south, north, west,
    /// east (`None` outside the grid).
    #[inline]
    fn at(&self, k: usize, d: usize) -> [Option<usize>; 4] {
        let (i, j) = (k / self.cols, k % self.cols);
        [
            (i >= d).then(|| k - d * self.cols),
            (i + d < self.rows).then(|| k + d * self.cols),
            (j >= d).then(|| k - d),
            (j + d < self.cols).then(|| k + d),
        ]
    }

    /// When cell `z` is accepted in the new march, as far as known now:
    /// [`INIT`] for the source initialization, its new key for an accepted
    /// cell of R, [`NEVER`] for the other cells of R, its old key elsewhere
    /// (`+∞` keys for cells never reached, which no finite time reaches).
    #[inline]
    fn time_of(&self, z: usize) -> u128 {
        let f = self.flags[z];
        if f & (IN_R | DONE) == IN_R {
            NEVER
        } else if f & DISC != 0 {
            INIT
        } else {
            time(self.q[z], z)
        }
    }

    /// Upwind data along one axis (as [`Marcher::axis_upwind`]) of cell `k`
    /// at coordinate `pos` of `len` with flat step `stride`, counting as
    /// accepted the cells accepted at time `r` or before.
    #[inline]
    fn axis(&self, k: usize, pos: usize, len: usize, stride: usize, r: u128) -> (f64, f64) {
        let acc = |z: usize| self.time_of(z) <= r;
        let minus = pos >= 1 && acc(k - stride);
        let plus = pos + 1 < len && acc(k + stride);
        let q_minus = if minus {
            self.q[k - stride]
        } else {
            f64::INFINITY
        };
        let q_plus = if plus {
            self.q[k + stride]
        } else {
            f64::INFINITY
        };
        if q_minus <= q_plus {
            let behind = minus && pos >= 2 && acc(k - 2 * stride);
            (
                q_minus,
                if behind {
                    self.q[k - 2 * stride]
                } else {
                    f64::INFINITY
                },
            )
        } else {
            let behind = plus && pos + 2 < len && acc(k + 2 * stride);
            (
                q_plus,
                if behind {
                    self.q[k + 2 * stride]
                } else {
                    f64::INFINITY
                },
            )
        }
    }

    /// [`Marcher::candidate`] of cell `k` (which has an accepted
    /// 4-neighbour) relaxed at time `r`: its stencil reads the cells
    /// accepted at `r` or before. The same arithmetic in the same order
    /// (the one-neighbour shortcut there gives what the two-axis code gives
    /// here), so the same bits.
    fn candidate(&self, k: usize, r: u128) -> f64 {
        let (i, j) = (k / self.cols, k % self.cols);
        let north = self.axis(k, i, self.rows, self.cols, r);
        let east = self.axis(k, j, self.cols, 1, r);
        let fh = self.slowness[k] * self.h + 0.0;
        two_axis_update(self.order, north, east, fh, FhOver::new(fh))
    }

    /// Relaxes the passable cell `k` of R at time `r` (its tentative value
    /// becomes its candidate at `r`) and pushes it, at the current time
    /// `now`. An error when the new march would be non-monotone there.
    fn relax(&mut self, k: usize, r: u128, now: u128) -> Result<(), &'static str> {
        let c = self.candidate(k, r);
        self.tent[k] = c;
        if c < f64::INFINITY {
            let key = BandKey::new(c, k, CELL_ENTRY);
            if key.0 <= now {
                return Err(fallback::NEW_ORDER);
            }
            self.band.push(key, c);
        } else if c.is_nan() {
            return Err(fallback::NAN);
        }
        // A value of +∞ is never accepted at a finite time: the cell ends at
        // +∞ as in the full march, and its older entries are stale.
        Ok(())
    }

    /// The cell `x`, accepted at time `t`, relaxes its 4-neighbours in R.
    fn relax_around(&mut self, x: usize, t: u128) -> Result<(), &'static str> {
        for w in self.at(x, 1).into_iter().flatten() {
            if self.flags[w] & (IN_R | DONE | WALL) == IN_R {
                self.relax(w, t, t)?;
            }
        }
        Ok(())
    }

    /// Adds `d` to R.
    fn enter(&mut self, d: usize) {
        self.flags[d] |= IN_R;
        self.tent[d] = f64::INFINITY;
        self.region.push(d);
    }

    /// Sets up the cell `d` that joined R at time `t` (before anything
    /// happens at `t`): its tentative value as the full march has it just
    /// before `t` (its candidate at the latest time one of its 4-neighbours
    /// was accepted), the sentinel at its old key, and event entries for
    /// its 4-neighbours outside R not accepted yet.
    /// (`relaxed_now`: the cell is relaxed at `t` right after, which
    /// replaces that tentative value, so it is not computed.)
    fn seed(&mut self, d: usize, t: u128, relaxed_now: bool) -> Result<(), &'static str> {
        if self.region.len() > self.limit {
            return Err(fallback::LARGE);
        }
        if self.flags[d] & WALL == 0 {
            let nbrs = self.at(d, 1);
            if !relaxed_now {
                let last = nbrs
                    .iter()
                    .flatten()
                    .map(|&x| self.time_of(x))
                    .filter(|&tx| tx < t)
                    .max();
                if let Some(r) = last {
                    self.relax(d, r, t)?;
                }
            }
            // An event for a neighbour x accepted after `d` in the old march
            // is never needed: by then `d` is either accepted, or known to
            // have changed (accepted early, or not at its old key), and that
            // brings x into R.
            let t_d = time(self.q[d], d);
            for x in nbrs.into_iter().flatten() {
                let qx = self.q[x];
                if self.flags[x] & (IN_R | DISC | EVENT) == 0
                    && qx < f64::INFINITY
                    && time(qx, x) > t
                    && time(qx, x) < t_d
                {
                    self.flags[x] |= EVENT;
                    self.old_band.push(BandKey::new(qx, x, EVENT_ENTRY), qx);
                }
            }
        }
        let q_old = self.q[d];
        if q_old < f64::INFINITY {
            self.old_band
                .push(BandKey::new(q_old, d, SENTINEL_ENTRY), q_old);
        }
        Ok(())
    }

    /// The key of `z` has changed and that is known at time `t`: every cell
    /// whose stencil reads `z` (4 at distance 1 and 4 at distance 2 along
    /// the axes) and which was accepted after `t` in the old march joins R.
    /// (`accepted`: `z` was accepted at `t` and relaxes its 4-neighbours
    /// next.)
    fn grow(&mut self, z: usize, t: u128, accepted: bool) -> Result<(), &'static str> {
        let mut joined = [(0usize, false); 8];
        let mut n = 0;
        for d in [1, 2] {
            for y in self.at(z, d).into_iter().flatten() {
                if self.flags[y] & (IN_R | DISC | WALL) == 0 && time(self.q[y], y) > t {
                    self.enter(y);
                    joined[n] = (y, accepted && d == 1);
                    n += 1;
                }
            }
        }
        for &(y, relaxed_now) in &joined[..n] {
            self.seed(y, t, relaxed_now)?;
        }
        Ok(())
    }

    /// Pops the repair bands, smallest entry first, until they are empty.
    fn run(&mut self) -> Result<(), &'static str> {
        loop {
            let (flags, tent) = (&self.flags, &self.tent);
            let live = |k| repair_live(flags, tent, k);
            let next = match (self.band.peek(live), self.old_band.peek(live)) {
                (None, None) => return Ok(()),
                (Some(a), Some(b)) if b < a => self.old_band.pop(live),
                (Some(_), _) => self.band.pop(live),
                (None, Some(_)) => self.old_band.pop(live),
            };
            let Some(key) = next.filter(|&k| live(k)) else {
                continue;
            };
            let (k, t) = (key.idx(), key.0 & !((1 << PUSH_BITS) - 1));
            match key.pushes() {
                CELL_ENTRY => {
                    let q_old = self.q[k];
                    let t_old = time(q_old, k);
                    if q_old.to_bits() != key.q().to_bits() {
                        self.changed_q.push((k, q_old));
                    }
                    self.q[k] = key.q();
                    self.flags[k] |= DONE;
                    if t < t_old {
                        self.grow(k, t, true)?;
                    }
                    self.relax_around(k, t)?;
                }
                EVENT_ENTRY => self.relax_around(k, t)?,
                _ => self.grow(k, t, false)?,
            }
        }
    }
}

/// The cells [`Marcher::init_source`] sets for `source` (in the grid):
/// the source, and the disc cells whose box to the source has the source's
/// slowness, in row-major order.
fn source_disc(slowness: &Grid<f64>, (si, sj): (usize, usize)) -> Vec<usize> {
    let (rows, cols) = (slowness.rows(), slowness.cols());
    let r = SOURCE_INIT_RADIUS as usize;
    let fs = *slowness.get(si, sj);
    let mut disc = Vec::new();
    for i in si.saturating_sub(r)..(si + r + 1).min(rows) {
        for j in sj.saturating_sub(r)..(sj + r + 1).min(cols) {
            let (di, dj) = (i as f64 - si as f64, j as f64 - sj as f64);
            let dist = (di * di + dj * dj).sqrt();
            let uniform = (i.min(si)..=i.max(si))
                .all(|a| (j.min(sj)..=j.max(sj)).all(|b| *slowness.get(a, b) == fs));
            if (i, j) == (si, sj)
                || (passable(fs) && dist > 0.0 && dist <= SOURCE_INIT_RADIUS && uniform)
            {
                disc.push(i * cols + j);
            }
        }
    }
    disc
}

/// Repairs `q = fast_marching(old_slowness, source, order)` (row-major)
/// in place for a new slowness that differs from the old one at the cells
/// `changed` (sorted or not, no duplicates; `flags` has [`WALL`] on the
/// obstacles of the new map and nothing else): `q` becomes
/// `fast_marching(new_slowness, source, order)`, bit for bit. Returns the
/// size of the repair region R (the cells whose Q was recomputed) and the
/// cells whose Q changed; on an error `q` is left as it was.
///
/// Preconditions: the grids have the same shape, a valid cell size and at
/// least one cell, and the old march was monotone ([`Marcher::monotone`]),
/// so a cell was accepted before another exactly when its (Q, index) key is
/// smaller (the source initialization's cells before all).
///
/// The repair replays the new march restricted to R with every other cell
/// frozen at its old value and old acceptance time, in the spirit of the
/// dynamic repairs of D*/E* (Philippsen & Siegwart, "An interpolated
/// dynamic navigation function", ICRA 2005) and the local level-set
/// recomputation of Xu, Stilwell & Kurdila ("Efficient computation of
/// level sets for path planning", IROS 2009), but replicating this FMM's
/// arithmetic and acceptance order exactly. Times are (Q, index) keys; the
/// source initialization's cells come at time 0, before all.
///
/// A cell's value is the candidate of its last relaxation, which reads its
/// 4-neighbours and second neighbours accepted by then. So a cell outside R
/// keeps its old value and key as long as every cell of its stencil (the 8
/// cells at distance 1 and 2 along the axes) is accepted at the same key in
/// both marches, or after it in both. R starts as the changed cells and
/// grows, at the moment that is first known to fail:
/// - a cell of R accepted at a new key below its old one: every dependent
///   with an old key above the new one joins R;
/// - a cell of R not accepted when its old key comes (its sentinel pops):
///   every dependent with an old key above it joins R.
///
/// A cell joining R at time t gets the tentative value the full march has
/// for it just before t: its candidate at the latest time one of its
/// 4-neighbours was accepted, reading the cells accepted by then. Events
/// (cells outside R, accepted at their old keys) relax their neighbours in
/// R, as the march would. Errors (the caller recomputes in full): a change
/// that alters the source initialization disc, a push at or below the
/// current time (the new march would not be monotone), or R passing half
/// of a large grid.
fn fast_marching_repair(
    q: &mut [f64],
    old_slowness: &Grid<f64>,
    new_slowness: &Grid<f64>,
    source: (usize, usize),
    order: Order,
    changed: &[usize],
    flags: Vec<u8>,
) -> Result<(usize, Vec<usize>), &'static str> {
    let (rows, cols) = (new_slowness.rows(), new_slowness.cols());
    let source = (source.0.min(rows - 1), source.1.min(cols - 1));
    let r = SOURCE_INIT_RADIUS as usize;
    let in_box = |k: usize| {
        let (i, j) = (k / cols, k % cols);
        i.abs_diff(source.0) <= r && j.abs_diff(source.1) <= r
    };
    // The cells `Marcher::init_source` sets: the same in both marches unless
    // a change in the box alters the disc.
    // (Their values are `F_source · distance`: the same when the source's
    // slowness is.)
    let disc = source_disc(new_slowness, source);
    let same_source = {
        let k = source.0 * cols + source.1;
        old_slowness.data()[k].to_bits() == new_slowness.data()[k].to_bits()
    };
    if changed.iter().any(|&k| in_box(k))
        && (disc != source_disc(old_slowness, source) || (disc.len() > 1 && !same_source))
    {
        return Err(fallback::SOURCE_DISC);
    }
    let n = rows * cols;
    let mut rep = Repair {
        rows,
        cols,
        h: new_slowness.cell() + 0.0,
        order,
        slowness: new_slowness.data(),
        q,
        flags,
        tent: vec![0.0; n],
        region: Vec::with_capacity(changed.len() * 4),
        changed_q: Vec::new(),
        band: Band::default(),
        old_band: Band::default(),
        limit: if n >= 1 << 16 { n / 2 } else { usize::MAX },
    };
    for &k in &disc {
        rep.flags[k] |= DISC;
    }
    // A changed cell of the box outside the disc is marched as any other;
    // the source itself (when its change leaves the disc as it was) is set
    // at 0 in both marches.
    let changed: Vec<usize> = changed
        .iter()
        .copied()
        .filter(|&k| rep.flags[k] & DISC == 0)
        .collect();
    for &k in &changed {
        rep.enter(k);
    }
    let mut done = changed
        .iter()
        .try_for_each(|&k| rep.seed(k, AFTER_INIT, false));
    if done.is_ok() {
        done = rep.run();
    }
    if let Err(why) = done {
        for &(k, v) in &rep.changed_q {
            rep.q[k] = v;
        }
        return Err(why);
    }
    for &k in &rep.region {
        if rep.flags[k] & DONE == 0 {
            let v = std::mem::replace(&mut rep.q[k], f64::INFINITY);
            if v.to_bits() != f64::INFINITY.to_bits() {
                rep.changed_q.push((k, v));
            }
        }
    }
    Ok((
        rep.region.len(),
        rep.changed_q.iter().map(|&(k, _)| k).collect(),
    ))
}

/// The cell containing `p`, clamped into a non-empty grid.
fn clamped_cell<T>(grid: &Grid<T>, p: Pos) -> (usize, usize) {
    let h = grid.cell();
    let r = (p.x / h).floor().clamp(0.0, (grid.rows() - 1) as f64);
    let c = (p.y / h).floor().clamp(0.0, (grid.cols() - 1) as f64);
    // `as` saturates and maps NaN to 0, so this never panics.
    (r as usize, c as usize)
}

/// The bilinear interpolation patch around `p`: the flat indices of its
/// four corner cells `[(i0, j0), (i0, j1), (i1, j0), (i1, j1)]` (row = north)
/// and `p`'s fractions in it. Positions outside the span of cell centers are
/// clamped to it (`inside_*` false on that axis), matching
/// [`Grid::bilinear`]. The grid must not be empty.
#[derive(Clone, Copy, Debug)]
struct Patch {
    corners: [usize; 4],
    /// Fraction along north (rows), in [0, 1].
    fs: f64,
    /// Fraction along east (columns), in [0, 1].
    fe: f64,
    /// `p` lies within the span of cell centers along north.
    inside_s: bool,
    /// `p` lies within the span of cell centers along east.
    inside_e: bool,
}

fn patch<T>(grid: &Grid<T>, p: Pos) -> Patch {
    let (rows, cols, h) = (grid.rows(), grid.cols(), grid.cell());
    let (ys, xs) = (p.x / h - 0.5, p.y / h - 0.5);
    let (ymax, xmax) = ((rows - 1) as f64, (cols - 1) as f64);
    let y = ys.clamp(0.0, ymax);
    let x = xs.clamp(0.0, xmax);
    let (i0, j0) = (
        (y.floor() as usize).min(rows - 1),
        (x.floor() as usize).min(cols - 1),
    );
    let (i1, j1) = ((i0 + 1).min(rows - 1), (j0 + 1).min(cols - 1));
    Patch {
        corners: [
            grid.idx(i0, j0),
            grid.idx(i0, j1),
            grid.idx(i1, j0),
            grid.idx(i1, j1),
        ],
        fs: y - i0 as f64,
        fe: x - j0 as f64,
        inside_s: (0.0..ymax).contains(&ys),
        inside_e: (0.0..xmax).contains(&xs),
    }
}

/// The four flat indices and bilinear weights around `p` between cell
/// centers (positions outside the grid are clamped to its border), matching
/// [`Grid::bilinear`]. The grid must not be empty.
fn bilinear_corners<T>(grid: &Grid<T>, p: Pos) -> [(usize, f64); 4] {
    let Patch {
        corners: [k00, k01, k10, k11],
        fs: fr,
        fe: fc,
        ..
    } = patch(grid, p);
    [
        (k00, (1.0 - fr) * (1.0 - fc)),
        (k01, (1.0 - fr) * fc),
        (k10, fr * (1.0 - fc)),
        (k11, fr * fc),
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

/// The cells where the slowness `old` and `new` differ bit for bit, the
/// repair's initial flags ([`WALL`] on the obstacles of `new`), and
/// whether `old` matches `copy` (its `f32` copy). Compared by blocks, which
/// vectorizes; only the blocks that differ are searched cell by cell.
fn scan_maps(old: &[f64], new: &[f64], copy: &[f32]) -> (Vec<usize>, Vec<u8>, bool) {
    const BLOCK: usize = 256;
    let mut changed = Vec::new();
    let mut flags = Vec::with_capacity(new.len());
    let mut same_old = old.len() == copy.len() && old.len() == new.len();
    let blocks = old
        .chunks(BLOCK)
        .zip(new.chunks(BLOCK))
        .zip(copy.chunks(BLOCK));
    for (b, ((o, n), c)) in blocks.enumerate() {
        let same_copy = o.iter().zip(c).fold(true, |acc, (&x, &y)| {
            acc & ((x as f32).to_bits() == y.to_bits())
        });
        same_old &= same_copy;
        flags.extend(n.iter().map(|&f| if passable(f) { 0 } else { WALL }));
        let differ = o
            .iter()
            .zip(n)
            .fold(false, |acc, (x, y)| acc | (x.to_bits() != y.to_bits()));
        if differ {
            let cells = o.iter().zip(n).enumerate();
            changed.extend(
                cells
                    .filter(|(_, (x, y))| x.to_bits() != y.to_bits())
                    .map(|(k, _)| b * BLOCK + k),
            );
        }
    }
    (changed, flags, same_old)
}

/// The repair's initial flags for the new slowness `new` (see
/// [`scan_maps`]).
#[cfg(test)]
fn wall_flags(new: &[f64]) -> Vec<u8> {
    new.iter()
        .map(|&f| if passable(f) { 0 } else { WALL })
        .collect()
}

/// Number of cells where `a` and `b` differ bit for bit (all of them when
/// their sizes differ).
fn changed_q_cells(a: &Grid<f64>, b: &Grid<f64>) -> usize {
    if a.len() != b.len() {
        return b.len();
    }
    let same = |(x, y): (&f64, &f64)| x.to_bits() == y.to_bits();
    a.data().iter().zip(b.data()).filter(|&p| !same(p)).count()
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
        let (q, monotone) = march(slowness, (i, j), Order::Second);
        let mut ls = Self::from_parts(q, slowness.center(i, j));
        ls.slowness = Some(slowness.data().iter().map(|&f| f as f32).collect());
        ls.march = Some(MarchInfo {
            goal,
            cell: (i, j),
            monotone,
        });
        ls
    }

    /// The level set of `new_slowness` for the same goal, from this one
    /// (computed on `old_slowness`): equal to
    /// `LevelSet::compute(new_slowness, goal)` bit for bit — Q, gradient
    /// grids and everything sampled from them — but only the cells whose
    /// value can change are recomputed, and the gradients only around the
    /// cells whose Q changed.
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
    /// [`UpdateStats::full_recompute`] (see [`fallback`]), when the level
    /// set did not come from [`LevelSet::compute`], the grids do not match,
    /// a change lies within 5 cells (the exactly initialized disc's box) of
    /// the source, or the old or new march does not accept its cells in
    /// increasing (Q, index) order (ties at slowness 0 can do that).
    /// `old_slowness` must be the map this level set was computed on; that
    /// is checked against its `f32` copy of the map.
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
        let full = |ls: &mut LevelSet, reason: &'static str, changed: usize| {
            let goal = ls.march.map_or(ls.source, |m| m.goal);
            let new = LevelSet::compute(new_slowness, goal);
            let stats = UpdateStats {
                changed_cells: changed,
                recomputed_cells: new_slowness.len(),
                changed_q_cells: changed_q_cells(&ls.q, &new.q),
                full_recompute: Some(reason),
            };
            *ls = new;
            stats
        };
        let same_shape = |g: &Grid<f64>| {
            g.rows() == self.q.rows()
                && g.cols() == self.q.cols()
                && g.cell().to_bits() == self.q.cell().to_bits()
        };
        let n = new_slowness.len();
        if !(same_shape(old_slowness) && same_shape(new_slowness)) {
            return full(self, fallback::SHAPE, n);
        }
        let (Some(info), Some(copy)) = (self.march, &self.slowness) else {
            return full(self, fallback::NOT_MARCHED, n);
        };
        let h = self.q.cell();
        if self.q.is_empty() || !(h.is_finite() && h >= 0.0) {
            return full(self, fallback::NOT_MARCHED, n);
        }
        let (changed, flags, same_old) = scan_maps(old_slowness.data(), new_slowness.data(), copy);
        if !same_old {
            return full(self, fallback::OLD_MAP, changed.len());
        }
        if changed.is_empty() {
            return UpdateStats::default();
        }
        if !info.monotone {
            return full(self, fallback::OLD_ORDER, changed.len());
        }
        let repaired = fast_marching_repair(
            self.q.data_mut(),
            old_slowness,
            new_slowness,
            info.cell,
            Order::Second,
            &changed,
            flags,
        );
        let (region, changed_q) = match repaired {
            Ok(r) => r,
            Err(reason) => return full(self, reason, changed.len()),
        };
        let (rows, cols) = (self.q.rows(), self.q.cols());
        let q = self.q.data();
        let (gs, ge) = (self.grad_s.data_mut(), self.grad_e.data_mut());
        // Upwind gradients read one neighbour each way: recompute them over
        // each row's span of changed cells and their 4-neighbours, in order.
        let mut spans = vec![(usize::MAX, 0usize); rows];
        for &k in &changed_q {
            let (i, j) = (k / cols, k % cols);
            let widen = |s: &mut (usize, usize), lo: usize, hi: usize| {
                *s = (s.0.min(lo), s.1.max(hi));
            };
            widen(&mut spans[i], j.saturating_sub(1), (j + 1).min(cols - 1));
            if i >= 1 {
                widen(&mut spans[i - 1], j, j);
            }
            if i + 1 < rows {
                widen(&mut spans[i + 1], j, j);
            }
        }
        for (i, &(lo, hi)) in spans.iter().enumerate() {
            for j in lo..=hi.min(cols - 1) {
                let c = i * cols + j;
                gs[c] = upwind_derivative(q, c, i, rows, cols, h);
                ge[c] = upwind_derivative(q, c, j, cols, 1, h);
            }
        }
        if let Some(copy) = &mut self.slowness {
            for &k in &changed {
                copy[k] = new_slowness.data()[k] as f32;
            }
        }
        // The repair checked that the new march is monotone.
        self.march = Some(MarchInfo {
            monotone: true,
            ..info
        });
        UpdateStats {
            changed_cells: changed.len(),
            recomputed_cells: region,
            changed_q_cells: changed_q.len(),
            full_recompute: None,
        }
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
            march: None,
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

    /// The terminal cost W(p) the optimizer minimizes: Q interpolated
    /// bilinearly between cell centers (clamped at the border) **within one
    /// risk class**. Corners of the interpolation patch whose slowness
    /// differs from that of the cell containing `p` are replaced by the
    /// linear extrapolation of that cell's Q along its upwind gradient
    /// (clamped at 0), so that W does not smear the steep Q of a
    /// neighbouring high-risk cell into a low-risk one. (Plain bilinear
    /// interpolation would: between the center of a free-water cell and that
    /// of a near-land cell Q jumps by about the near-land slowness times the
    /// cell size, and the free half of that interval would carry a cliff
    /// that q, which is 0 there, knows nothing of.) A level set made by
    /// [`LevelSet::from_q`] knows no slowness and interpolates plainly.
    ///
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
        let Some((pt, v)) = self.w_patch(p) else {
            return f64::INFINITY;
        };
        let (fs, fe) = (pt.fs, pt.fe);
        let weights = [
            (1.0 - fs) * (1.0 - fe),
            (1.0 - fs) * fe,
            fs * (1.0 - fe),
            fs * fe,
        ];
        let mut acc = 0.0;
        for (w, q) in weights.into_iter().zip(v) {
            if w != 0.0 {
                if q.is_infinite() {
                    return f64::INFINITY;
                }
                acc += w * q;
            }
        }
        acc
    }

    /// The interpolation patch around `p` and the four corner values W
    /// interpolates there (see [`LevelSet::value`]); `None` on an empty grid.
    fn w_patch(&self, p: Pos) -> Option<(Patch, [f64; 4])> {
        if self.q.is_empty() {
            return None;
        }
        let pt = patch(&self.q, p);
        let d = self.q.data();
        let mut v = pt.corners.map(|k| d[k]);
        if let Some(f) = &self.slowness {
            let (r, c) = clamped_cell(&self.q, p);
            let own = self.q.idx(r, c);
            if pt.corners.iter().any(|&k| f[k] != f[own]) {
                let h = self.q.cell();
                let (gs, ge) = (self.grad_s.data()[own], self.grad_e.data()[own]);
                let cols = self.q.cols();
                for (val, &k) in v.iter_mut().zip(&pt.corners) {
                    if f[k] != f[own] {
                        let ds = (k / cols) as f64 - r as f64;
                        let de = (k % cols) as f64 - c as f64;
                        *val = (d[own] + (gs * ds + ge * de) * h).max(0.0);
                    }
                }
            }
        }
        Some((pt, v))
    }

    /// `∇W(p)`: the exact gradient `(∂W/∂s, ∂W/∂e)` of the terminal cost
    /// W = [`LevelSet::value`] that the optimizer minimizes. Inside each
    /// interpolation patch (four neighbouring centers), within one cell, W is
    /// bilinear in the four corner values it uses, so
    ///
    /// ```text
    /// ∂W/∂s = ((1−f_e)(Q₁₀ − Q₀₀) + f_e(Q₁₁ − Q₀₁)) / h
    /// ∂W/∂e = ((1−f_s)(Q₀₁ − Q₀₀) + f_s(Q₁₁ − Q₁₀)) / h
    /// ```
    ///
    /// with `(f_s, f_e)` the position's fractions in the patch. On a patch
    /// edge it is the derivative of the patch `value` uses, the one to the
    /// north and east. (W's gradient jumps across patch edges; where a patch
    /// holds cells of two slownesses, W itself may jump across the cell edge
    /// between them.) Beyond the grid
    /// border, where `value` is clamped, the component across the border is
    /// 0. Zero where W is infinite (an unreachable corner); never NaN for a
    /// finite `p`.
    ///
    /// `d/dt W(x_a(t)) = ∇W·ẋ_a` exactly, which is what makes (6) the
    /// paper's Ẇ + q ≤ 0.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// // Q = 2·north + 3·east + north·east on a 1 m grid (centers at k + ½).
    /// let v = (0..16).map(|k| {
    ///     let (s, e) = ((k / 4) as f64 + 0.5, (k % 4) as f64 + 0.5);
    ///     2.0 * s + 3.0 * e + s * e
    /// });
    /// let q = Grid::from_vec(4, 4, 1.0, v.collect()).unwrap();
    /// let ls = LevelSet::from_q(q);
    /// // Bilinear functions are reproduced exactly: ∇ = (2 + e, 3 + s).
    /// let g = ls.gradient(Pos::new(1.7, 2.2));
    /// assert!((g.x - 4.2).abs() < 1e-12 && (g.y - 4.7).abs() < 1e-12);
    /// ```
    pub fn gradient(&self, p: Pos) -> Vector2<f64> {
        let Some((pt, [q00, q01, q10, q11])) = self.w_patch(p) else {
            return Vector2::zeros();
        };
        let h = self.q.cell();
        let (fs, fe) = (pt.fs, pt.fe);
        let ds = if pt.inside_s {
            ((1.0 - fe) * (q10 - q00) + fe * (q11 - q01)) / h
        } else {
            0.0
        };
        let de = if pt.inside_e {
            ((1.0 - fs) * (q01 - q00) + fs * (q11 - q10)) / h
        } else {
            0.0
        };
        let g = Vector2::new(ds, de);
        if g.x.is_finite() && g.y.is_finite() {
            g
        } else {
            Vector2::zeros()
        }
    }

    /// The *descent direction* field at `p`: the bilinear interpolation of
    /// the per-cell upwind gradients `(∂Q/∂s, ∂Q/∂e)`, blending only the
    /// corners of `p`'s own cell's slowness. It is what the global path
    /// ([`LevelSet::descent_path`]) follows and what the arrow field shows;
    /// it is **not** the derivative of [`LevelSet::value`] (that is
    /// [`LevelSet::gradient`], which the matching condition uses). Zero on unreachable cells; never NaN for a
    /// finite `p`.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(30, 30, 1.0, 2.0), Pos::new(15.5, 15.5));
    /// // Due south of the goal, Q grows southward at 2 per meter.
    /// let g = ls.upwind_gradient(Pos::new(5.5, 15.5));
    /// assert!((g.x + 2.0).abs() < 1e-9 && g.y.abs() < 1e-9);
    /// ```
    pub fn upwind_gradient(&self, p: Pos) -> Vector2<f64> {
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
        let g = self.upwind_gradient(p);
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
        let mut band = Band::default();
        for (q, idx) in [(3.0, 1), (1.0, 7), (1.0, 2), (2.0, 0)] {
            band.push(BandKey::new(q, idx, 1), q);
        }
        let order: Vec<usize> =
            std::iter::from_fn(|| band.pop(|_| true).map(BandKey::idx)).collect();
        assert_eq!(order, vec![2, 7, 0, 1]);
    }

    /// A small deterministic generator (64-bit LCG, high bits) for the
    /// randomized tests.
    struct Lcg(u64);

    impl Lcg {
        /// The next 31 random bits.
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }

        /// Uniform in `[0, 1)`.
        fn unit(&mut self) -> f64 {
            self.next() as f64 / (1u64 << 31) as f64
        }

        /// Uniform in `0..n`.
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    #[test]
    fn band_pops_in_exact_order_with_stale_entries() {
        // Values spread over many magnitudes (so pushes land in `below`,
        // the buckets, `overflow` and `far`), many exact ties, infinities,
        // values below the last one popped, pushes interleaved with pops;
        // every third entry is stale.
        let mut rng = Lcg(7);
        let mut band = Band::default();
        let mut live = std::collections::BTreeSet::new();
        let mut stale = std::collections::BTreeSet::new();
        let mut popped = 0;
        // The last finite value popped.
        let mut floor = 0.0;
        let mut idx = 0usize;
        for round in 0..60 {
            // Every 20th round a burst below the last pop (so that the band
            // refines its window over them), the others mixed.
            let burst = round % 20 == 10;
            for _ in 0..if burst { 2000 } else { rng.below(400) } {
                let q = match if burst { 8 } else { rng.below(11) } {
                    0..=1 => floor + rng.below(4) as f64,
                    2..=4 => floor + rng.unit(),
                    5..=6 => floor + 1e6 * rng.unit(),
                    7 => f64::INFINITY,
                    8 if burst => floor - 1e-3 * rng.unit(),
                    8 => floor - 10.0 * rng.unit(),
                    _ => floor + 1e-9 * rng.below(3) as f64,
                };
                let key = BandKey::new(q, idx, (idx % 4) as u8);
                idx += 1;
                if idx.is_multiple_of(3) {
                    stale.insert(key);
                } else {
                    live.insert(key);
                }
                band.push(key, q);
            }
            for _ in 0..rng.below(300) + usize::from(round == 59) * 100_000 {
                let Some(key) = band.pop(|k| !stale.contains(&k)) else {
                    break;
                };
                if stale.contains(&key) {
                    continue;
                }
                // Exactly the smallest live entry, every time.
                assert_eq!(Some(&key), live.first(), "round {round}");
                live.remove(&key);
                if key.q().is_finite() {
                    floor = key.q();
                }
                popped += 1;
            }
        }
        assert!(live.is_empty(), "{} left", live.len());
        assert!(popped > 5_000, "{popped}");
    }

    /// The textbook marcher (a binary heap with lazy deletion over the
    /// row-major grid, explicit bounds and state tests): the specification
    /// the optimized [`fast_marching`] must match bit for bit.
    fn reference_marching(slowness: &Grid<f64>, source: (usize, usize), order: Order) -> Grid<f64> {
        #[derive(PartialEq)]
        struct Entry(f64, usize);
        impl Eq for Entry {}
        impl PartialOrd for Entry {
            fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
                Some(self.cmp(other))
            }
        }
        impl Ord for Entry {
            fn cmp(&self, other: &Self) -> std::cmp::Ordering {
                other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
            }
        }
        let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
        let (si, sj) = (source.0.min(rows - 1), source.1.min(cols - 1));
        let f = slowness.data();
        let (mut q, mut acc) = (vec![f64::INFINITY; rows * cols], vec![false; rows * cols]);
        let mut heap = BinaryHeap::new();
        let get = |acc: &[bool], i: isize, j: isize| {
            let inside = i >= 0 && j >= 0 && (i as usize) < rows && (j as usize) < cols;
            inside && acc[i as usize * cols + j as usize]
        };
        let candidate = |q: &[f64], acc: &[bool], i: isize, j: isize| {
            let fh = f[i as usize * cols + j as usize] * h;
            // Per axis: (q1, Some(q2) if accepted), the minus side on ties.
            let axis = |di: isize, dj: isize| {
                let at = |s: isize| {
                    let (r, c) = (i + s * di, j + s * dj);
                    get(acc, r, c).then(|| q[r as usize * cols + c as usize])
                };
                match (at(-1), at(1)) {
                    (Some(m), Some(p)) if p < m => Some((p, at(2))),
                    (Some(m), _) => Some((m, at(-2))),
                    (None, Some(p)) => Some((p, at(2))),
                    (None, None) => None,
                }
            };
            let (n, e) = (axis(1, 0), axis(0, 1));
            let solve = |x: Option<(f64, f64)>, y: Option<(f64, f64)>| match (x, y) {
                (None, None) => None,
                (Some((a, v)), None) | (None, Some((a, v))) => Some(v + fh / a),
                (Some(tx), Some(ty)) => {
                    let (lo, hi) = if tx.1 <= ty.1 { (tx, ty) } else { (ty, tx) };
                    let single = lo.1 + fh / lo.0;
                    if single <= hi.1 {
                        return Some(single);
                    }
                    let (a2, b2, d) = (lo.0 * lo.0, hi.0 * hi.0, hi.1 - lo.1);
                    let disc = (a2 + b2) * fh * fh - a2 * b2 * d * d;
                    (disc >= 0.0).then(|| lo.1 + (b2 * d + disc.sqrt()) / (a2 + b2))
                }
            };
            let first = |a: Option<(f64, Option<f64>)>| a.map(|(q1, _)| (1.0, q1));
            let second = |a: Option<(f64, Option<f64>)>| {
                a.map(|(q1, q2)| match q2 {
                    Some(q2) if q2 <= q1 => (1.5, (4.0 * q1 - q2) / 3.0),
                    _ => (1.0, q1),
                })
            };
            let q1s = [n, e].map(|a| a.map(|(q1, _)| q1));
            let lo = q1s.iter().flatten().fold(f64::INFINITY, |m, &v| m.min(v));
            let hi = q1s
                .iter()
                .flatten()
                .fold(f64::NEG_INFINITY, |m, &v| m.max(v));
            let value = (order == Order::Second)
                .then(|| solve(second(n), second(e)))
                .flatten()
                .or_else(|| solve(first(n), first(e)))
                .unwrap_or(lo + fh);
            value.max(hi)
        };
        let relax_around =
            |q: &mut Vec<f64>, acc: &[bool], heap: &mut BinaryHeap<Entry>, k: usize| {
                let (i, j) = ((k / cols) as isize, (k % cols) as isize);
                for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                    let (r, c) = (i + di, j + dj);
                    let inside = r >= 0 && c >= 0 && (r as usize) < rows && (c as usize) < cols;
                    if !inside || get(acc, r, c) || !passable(f[r as usize * cols + c as usize]) {
                        continue;
                    }
                    let nk = r as usize * cols + c as usize;
                    let v = candidate(q, acc, r, c);
                    if v != q[nk] {
                        q[nk] = v;
                        heap.push(Entry(v, nk));
                    }
                }
            };
        let (src, fs) = (si * cols + sj, f[si * cols + sj]);
        q[src] = 0.0;
        acc[src] = true;
        let r = SOURCE_INIT_RADIUS as usize;
        let disc: Vec<usize> = (si.saturating_sub(r)..(si + r + 1).min(rows))
            .flat_map(|i| (sj.saturating_sub(r)..(sj + r + 1).min(cols)).map(move |j| (i, j)))
            .filter_map(|(i, j)| {
                let d = ((i as f64 - si as f64).powi(2) + (j as f64 - sj as f64).powi(2)).sqrt();
                let uniform = (i.min(si)..=i.max(si))
                    .all(|a| (j.min(sj)..=j.max(sj)).all(|b| f[a * cols + b] == fs));
                let exact = passable(fs) && d > 0.0 && d <= SOURCE_INIT_RADIUS && uniform;
                exact.then(|| {
                    q[i * cols + j] = fs * d * h;
                    i * cols + j
                })
            })
            .collect();
        for &k in &disc {
            acc[k] = true;
        }
        for i in si.saturating_sub(r)..(si + r + 1).min(rows) {
            for j in sj.saturating_sub(r)..(sj + r + 1).min(cols) {
                if acc[i * cols + j] {
                    relax_around(&mut q, &acc, &mut heap, i * cols + j);
                }
            }
        }
        while let Some(Entry(v, k)) = heap.pop() {
            if acc[k] || v != q[k] {
                continue;
            }
            acc[k] = true;
            relax_around(&mut q, &acc, &mut heap, k);
        }
        Grid::from_vec(rows, cols, h, q).unwrap()
    }

    #[test]
    fn matches_the_textbook_marcher_bit_for_bit() {
        // Random maps: uniform, obstacles (inf, NaN, negative), a few
        // slowness levels (water 1, near-shore 1001, land 1e6 + 1), smooth
        // random slowness, zero slowness; sources anywhere (also on
        // obstacles and outside, clamped); grids down to 1×1.
        let mut rng = Lcg(12345);
        let levels = [1.0, 2.0, 1e3 + 1.0, 1e6 + 1.0];
        for case in 0..400 {
            let rows = 1 + rng.below(if case % 10 == 0 { 3 } else { 48 });
            let cols = 1 + rng.below(if case % 7 == 0 { 3 } else { 48 });
            let h = [1.0, 0.5, 2.0, 0.1, 0.0][rng.below(5)];
            let kind = rng.below(6);
            let data = (0..rows * cols)
                .map(|_| {
                    let u = rng.unit();
                    match kind {
                        0 => 1.0,
                        1 if u < 0.2 => f64::INFINITY,
                        2 => levels[rng.below(4)],
                        3 => 0.5 + 3.0 * u,
                        4 if u < 0.1 => [f64::NAN, -1.0, f64::INFINITY][rng.below(3)],
                        4 if u < 0.15 => 0.0,
                        5 if u < 0.3 => 1e6 + 1.0,
                        _ => 1.0,
                    }
                })
                .collect();
            let g = Grid::from_vec(rows, cols, h, data).unwrap();
            let src = (rng.below(rows + 2), rng.below(cols + 2));
            for order in [Order::First, Order::Second] {
                let fast = fast_marching(&g, src, order);
                let slow = reference_marching(&g, src, order);
                let same = fast
                    .data()
                    .iter()
                    .zip(slow.data())
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(
                    same,
                    "case {case}: {rows}×{cols}, h {h}, kind {kind}, {src:?}, {order:?}"
                );
            }
        }
    }

    #[test]
    fn invalid_cell_sizes_give_infinity_but_at_the_source() {
        for h in [f64::NAN, f64::INFINITY, -1.0] {
            let q = fast_marching(&Grid::new(5, 6, h, 1.0), (2, 3), Order::Second);
            assert_eq!(*q.get(2, 3), 0.0);
            assert_eq!(q.data().iter().filter(|v| **v == f64::INFINITY).count(), 29);
        }
    }

    #[test]
    fn second_order_on_512_squared_beats_scikit_fmm() {
        // benches/compare_fmm.py: scikit-fmm 2025.06.23, `travel_time(phi,
        // speed=1, dx=1, order=2)` from the circle of radius r0 = 2 h around
        // the center of cell (256, 256) of a 512² grid, r0 added back, has
        // max 0.1484 h and mean 0.0826 h of error against the exact
        // distance (cells outside the circle). rhplan, from the center of
        // that cell: measured max 0.1073 h, mean 0.0633 h (all cells).
        let (max, mean) = point_source_errors(512, 1.0, (256, 256), Order::Second);
        println!("512²: max {max:.4} mean {mean:.4}");
        assert!(max < 0.1484 && mean < 0.0826, "{max} {mean}");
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
            // measured max 1.13 h / 1.28 h, mean 0.61 h / 0.58 h.
            assert!(max1 < 2.0 && mean1 < 1.0, "1st: {max1} {mean1}");
            // Second order with the exact radius-5 disc: measured max
            // 0.105 h / 0.106 h, mean 0.061 h / 0.054 h. What is left is the
            // point-source singularity: the stencil's truncation error
            // ~h²·κ², κ = 1/r the front curvature, integrated outward from
            // r₀ gives ~h²/r₀ — a constant underestimate picked up within ~10
            // cells of the source (max 0.30 h with r₀ = 2 h, 0.19 h with 3 h,
            // 0.15 h with 4 h, 0.11 h with 5 h, 0.07 h with 8 h). Bound 0.15 h.
            assert!(max2 < 0.15 && mean2 < 0.08, "2nd: {max2} {mean2}");
            // Second order is clearly better: measured ratios 10–12.
            assert!(
                max2 * 8.0 < max1 && mean2 * 8.0 < mean1,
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
            // the singularity term ~h²/r₀ with r₀ = 5h is ∝ h): measured
            // ratios 0.61–0.63 (first) and 0.51–0.52 (second).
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
        assert_eq!(ls.upwind_gradient(Pos::new(0.5, 0.5)), Vector2::zeros());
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
            // Measured +0.11 h. Cell-center sampling puts the corner's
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
    fn upwind_gradient_next_to_land_ignores_the_land_cells() {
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
        let g = ls.upwind_gradient(Pos::new(19.9, 30.0));
        assert!((g.norm() - 1.0).abs() < 0.05, "{g:?}");
        assert!(g.y < -0.9, "{g:?}");
    }

    /// A random map for the tests: `rows × cols` cells of one of a
    /// few kinds (uniform, obstacles, slowness levels, smooth, zeros).
    fn random_map(rng: &mut Lcg, rows: usize, cols: usize, h: f64) -> Grid<f64> {
        let kind = rng.below(6);
        let levels = [1.0, 2.0, 1e3 + 1.0, 1e6 + 1.0];
        let (fi, fj) = (0.05 + 0.3 * rng.unit(), 0.05 + 0.3 * rng.unit());
        let mut g = Grid::new(rows, cols, h, 1.0);
        for i in 0..rows {
            for j in 0..cols {
                let u = rng.unit();
                let v = match kind {
                    0 => 1.0,
                    1 if u < 0.2 => f64::INFINITY,
                    2 => levels[rng.below(4)],
                    3 => 1.5 + (fi * i as f64).sin() * (fj * j as f64).cos(),
                    4 if u < 0.1 => [f64::NAN, -1.0, f64::INFINITY][rng.below(3)],
                    4 if u < 0.13 => 0.0,
                    5 if u < 0.3 => 1e6 + 1.0,
                    _ => 1.0,
                };
                g.set(i, j, v);
            }
        }
        g
    }

    /// A random local edit of `g`: a disc or rectangle of new values (an
    /// obstacle, water, land, scaled slowness, one ulp more, zero), placed
    /// anywhere (near the source and on the border included), or the whole
    /// grid scaled.
    fn random_edit(rng: &mut Lcg, g: &Grid<f64>, src: (usize, usize)) -> Grid<f64> {
        let (rows, cols) = (g.rows(), g.cols());
        let mut out = g.clone();
        let (ci, cj) = match rng.below(4) {
            0 => (src.0.min(rows - 1), src.1.min(cols - 1)),
            1 => ([0, rows - 1][rng.below(2)], rng.below(cols)),
            _ => (rng.below(rows), rng.below(cols)),
        };
        let rad = [0.0, 1.0, 2.5, 4.0, 8.0, 1e9][rng.below(6)];
        let what = rng.below(8);
        let level = [1.0, 2.0, 1e6 + 1.0, 0.5][rng.below(4)];
        for i in 0..rows {
            for j in 0..cols {
                let (di, dj) = (i as f64 - ci as f64, j as f64 - cj as f64);
                if di * di + dj * dj > rad * rad {
                    continue;
                }
                let f = *g.get(i, j);
                let v = match what {
                    0 => f64::INFINITY,
                    1 => 1.0,
                    2 => level,
                    3 => f * 2.0,
                    4 => f * 0.5,
                    5 => f64::from_bits(f.to_bits() + 1),
                    6 if rng.below(4) == 0 => 0.0,
                    _ => level * (0.5 + rng.unit()),
                };
                out.set(i, j, v);
            }
        }
        out
    }

    fn same_bits(a: &Grid<f64>, b: &Grid<f64>) -> bool {
        a.data()
            .iter()
            .zip(b.data())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn repair_matches_the_full_march_bit_for_bit() {
        // Both orders, random maps and edits, chains of up to three edits;
        // the repair must give the full march's Q exactly, and it must
        // actually repair (not fall back) most of the time.
        let mut rng = Lcg(2024);
        let (mut repaired, mut fell_back, mut smaller) = (0, 0, 0);
        let mut reasons = std::collections::BTreeMap::new();
        for case in 0..600 {
            let rows = 1 + rng.below(if case % 10 == 0 { 4 } else { 40 });
            let cols = 1 + rng.below(if case % 7 == 0 { 4 } else { 40 });
            let h = [1.0, 0.5, 2.0, 0.1][rng.below(4)];
            let mut g = random_map(&mut rng, rows, cols, h);
            let src = (rng.below(rows), rng.below(cols));
            let order = [Order::First, Order::Second][case % 2];
            let (mut q, mut monotone) = march(&g, src, order);
            for step in 0..1 + rng.below(3) {
                let new = random_edit(&mut rng, &g, src);
                let changed: Vec<usize> = (0..g.len())
                    .filter(|&k| g.data()[k].to_bits() != new.data()[k].to_bits())
                    .collect();
                let (full, full_monotone) = march(&new, src, order);
                if monotone && !changed.is_empty() {
                    let mut rq = q.clone();
                    match fast_marching_repair(
                        rq.data_mut(),
                        &g,
                        &new,
                        src,
                        order,
                        &changed,
                        wall_flags(new.data()),
                    ) {
                        Ok((region, changed_q)) => {
                            assert!(
                                same_bits(&rq, &full),
                                "case {case} step {step}: {rows}×{cols} {src:?} {order:?}"
                            );
                            assert!(full_monotone, "case {case} step {step}");
                            let differ = (0..g.len())
                                .filter(|&k| q.data()[k].to_bits() != full.data()[k].to_bits());
                            assert!(
                                differ.eq(changed_q.iter().copied()) || {
                                    let mut c = changed_q.clone();
                                    c.sort_unstable();
                                    c.iter().copied().eq((0..g.len()).filter(|&k| {
                                        q.data()[k].to_bits() != full.data()[k].to_bits()
                                    }))
                                }
                            );
                            repaired += 1;
                            smaller += usize::from(region < g.len());
                        }
                        Err(why) => {
                            assert!(same_bits(&rq, &q), "case {case}: not restored");
                            fell_back += 1;
                            *reasons.entry(why).or_insert(0) += 1;
                        }
                    }
                }
                (g, q, monotone) = (new, full, full_monotone);
            }
        }
        println!("repaired {repaired}, fell back {fell_back} {reasons:?}, region smaller than the grid {smaller}");
        // Measured: 534 repaired, 391 fallbacks for the source disc (edits
        // at the source or of the whole grid), 42 for the order (zeros).
        assert!(repaired >= 450, "{repaired} {fell_back}");
        assert!(smaller > repaired / 2, "{smaller} of {repaired}");
    }

    #[test]
    fn negative_zero_slowness_marches_as_zero() {
        // A slowness of −0 once stored a Far cell as +0, which the stencil
        // read as accepted at Q = 0; and a −0 source disc read as not
        // accepted. Now both march exactly as +0.
        let mut rng = Lcg(99);
        for case in 0..50 {
            let (rows, cols) = (1 + rng.below(30), 1 + rng.below(30));
            let mut plus = random_map(&mut rng, rows, cols, 1.0);
            let mut minus = plus.clone();
            for k in 0..plus.len() {
                if rng.below(3) == 0 || case % 5 == 0 {
                    plus.data_mut()[k] = 0.0;
                    minus.data_mut()[k] = -0.0;
                }
            }
            let src = (rng.below(rows), rng.below(cols));
            for order in [Order::First, Order::Second] {
                let (a, b) = (
                    fast_marching(&plus, src, order),
                    fast_marching(&minus, src, order),
                );
                assert!(same_bits(&a, &b), "case {case} {order:?}");
            }
        }
    }

    /// `ls.update(old, new)` against `LevelSet::compute(new, goal)`: Q and
    /// gradient grids bit for bit; returns the stats.
    fn check_update(ls: &LevelSet, old: &Grid<f64>, new: &Grid<f64>, goal: Pos) -> UpdateStats {
        let (up, stats) = ls.update(old, new);
        let full = LevelSet::compute(new, goal);
        assert!(same_bits(up.q(), full.q()), "{stats:?}");
        assert!(same_bits(&up.grad_s, &full.grad_s), "{stats:?}");
        assert!(same_bits(&up.grad_e, &full.grad_e), "{stats:?}");
        assert_eq!(up.slowness, full.slowness);
        assert_eq!(up.source, full.source);
        stats
    }

    #[test]
    fn update_falls_back_and_says_why() {
        let goal = Pos::new(20.5, 20.5);
        let water = uniform(40, 50, 1.0, 1.0);
        let ls = LevelSet::compute(&water, goal);
        let mut island = water.clone();
        island.set(30, 40, f64::INFINITY);
        // A local edit is repaired.
        let stats = check_update(&ls, &water, &island, goal);
        assert_eq!(stats.full_recompute, None);
        assert_eq!(stats.changed_cells, 1);
        assert!(stats.recomputed_cells < water.len() / 2, "{stats:?}");
        assert!(stats.changed_q_cells <= stats.recomputed_cells);
        // Nothing changed: nothing recomputed.
        assert_eq!(
            check_update(&ls, &water, &water, goal),
            UpdateStats::default()
        );
        let reason = |ls: &LevelSet, old: &Grid<f64>, new: &Grid<f64>| {
            check_update(ls, old, new, goal).full_recompute
        };
        // A level set from `from_q` does not know its march.
        let bare = LevelSet::from_q(ls.q().clone());
        assert_eq!(reason(&bare, &water, &island), Some(fallback::NOT_MARCHED));
        // Grids of another size or cell size.
        let small = uniform(40, 49, 1.0, 1.0);
        assert_eq!(reason(&ls, &small, &small), Some(fallback::SHAPE));
        let coarse = uniform(40, 50, 2.0, 1.0);
        assert_eq!(reason(&ls, &water, &coarse), Some(fallback::SHAPE));
        // `old` is not the map `ls` was computed on.
        assert_eq!(reason(&ls, &island, &water), Some(fallback::OLD_MAP));
        // An obstacle 4 cells from the source cuts the exact disc.
        let mut near = water.clone();
        near.set(24, 20, f64::INFINITY);
        assert_eq!(reason(&ls, &water, &near), Some(fallback::SOURCE_DISC));
        // A change in the source's box that leaves the disc as it is (the
        // box corner, 7.07 cells away) is repaired.
        let mut corner = water.clone();
        corner.set(25, 25, 3.0);
        assert_eq!(reason(&ls, &water, &corner), None);
        // Zeros tie Q, so cells are accepted by index, below the previous
        // one: the new march is not monotone...
        let mut zeros = water.clone();
        for i in 30..36 {
            for j in 30..36 {
                zeros.set(i, j, 0.0);
            }
        }
        assert_eq!(reason(&ls, &water, &zeros), Some(fallback::NEW_ORDER));
        // ... and then the old one is not, when that map is changed again.
        let ls_zeros = LevelSet::compute(&zeros, goal);
        assert!(!ls_zeros.march.unwrap().monotone);
        assert_eq!(reason(&ls_zeros, &zeros, &water), Some(fallback::OLD_ORDER));
        // On a large grid, a change of Q on most of it gives up at half.
        let goal = Pos::new(128.5, 128.5);
        let open = uniform(256, 256, 1.0, 1.0);
        let ls = LevelSet::compute(&open, goal);
        let mut slower = open.clone();
        for i in 0..256usize {
            for j in 0..256usize {
                if i.abs_diff(128) > 8 || j.abs_diff(128) > 8 {
                    slower.set(i, j, 2.0);
                }
            }
        }
        let stats = check_update(&ls, &open, &slower, goal);
        assert_eq!(stats.full_recompute, Some(fallback::LARGE));
        assert_eq!(stats.recomputed_cells, 256 * 256);
    }

    #[test]
    fn updates_chain() {
        // Each update's result can be updated again: islands appear one by
        // one, then go; every step is repaired and exact.
        let goal = Pos::new(5.5, 60.5);
        let mut map = uniform(70, 80, 0.5, 1.0);
        let mut ls = LevelSet::compute(&map, goal);
        let spots = [(40, 20), (20, 50), (60, 70), (35, 35)];
        let mut steps: Vec<(usize, usize, f64)> = spots.iter().map(|&(i, j)| (i, j, 1e6)).collect();
        steps.extend(spots.iter().map(|&(i, j)| (i, j, 1.0)));
        for (i0, j0, v) in steps {
            let mut next = map.clone();
            for i in i0..i0 + 4 {
                for j in j0..j0 + 3 {
                    next.set(i, j, v);
                }
            }
            let stats = check_update(&ls, &map, &next, goal);
            assert_eq!(stats.full_recompute, None, "{i0},{j0}");
            ls = ls.update(&map, &next).0;
            map = next;
        }
        // Back to open water: the level set is the original, bit for bit.
        let first = LevelSet::compute(&uniform(70, 80, 0.5, 1.0), goal);
        assert!(same_bits(ls.q(), first.q()));
    }
}
