//! The full fast march.

use crate::grid::Grid;

use super::band::{Band, BandKey};
use super::classes::Field;
use super::parts::{share_out, Disjoint};
use super::stencil::{two_axis_update, AxisTerm, FhOver};
use super::{passable, Order};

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

/// Padded index of a ghost cell, whose accepted value is always `+∞`: the
/// stencil reads it in place of a neighbour that is not accepted, so it
/// touches only cache lines the front has just written.
const ABSENT: usize = 0;

/// Width of the ring of ghost cells around the marcher's padded grids. The
/// second-order stencil reads up to two cells away along each axis, so with
/// two ghost rings every stencil read of a grid cell stays inside the padded
/// arrays, and the inner loop needs no coordinate tests.
const PAD: usize = 2;

/// How many pops ahead [`Marcher::run`] prefetches the cells it will accept.
const PREFETCH_AHEAD: usize = 6;

/// A hint to the processor to bring the cache line of `p` into the cache;
/// it reads nothing (a pointer outside any allocation is fine), so it can
/// never change a result.
#[inline(always)]
pub(super) fn prefetch_line<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint; it never faults and never reads
    // memory into the program (SSE is part of the x86-64 baseline).
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Radius (in cells, between centers) of the disc around the source that is
/// initialized with the exact distance `F_source · |z − source|`.
pub(super) const SOURCE_INIT_RADIUS: f64 = 5.0;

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

/// The marcher's two per-cell arrays as its inner loop reads and writes
/// them: owned by the one marcher ([`Owned`]), or shared by the marchers of
/// the parts of the grid that [`Marcher::split`] marches in parallel
/// ([`Shared`]).
pub(super) trait Cells {
    /// The value entry of padded cell `k`.
    fn v(&self, k: usize) -> f64;
    /// Sets the value entry of `k`.
    fn set_v(&mut self, k: usize, v: f64);
    /// The state byte of `k`.
    fn s(&self, k: usize) -> u8;
    /// Sets the state byte of `k`.
    fn set_s(&mut self, k: usize, s: u8);
    /// Sets the bit `up` in the state byte of `k`, a 4-neighbour of a cell
    /// just accepted. Only the bits of a cell not accepted are ever read,
    /// so [`Shared`] leaves accepted and blocked cells alone (another part
    /// may be next to them).
    fn mark(&mut self, k: usize, up: u8);
    /// The start of the value array (for prefetch hints).
    fn value_ptr(&self) -> *const f64;
    /// The start of the state array (for prefetch hints).
    fn state_ptr(&self) -> *const u8;
}

/// The arrays of the one marcher.
pub(super) struct Owned {
    value: Vec<f64>,
    state: Vec<u8>,
}

impl Cells for Owned {
    #[inline(always)]
    fn v(&self, k: usize) -> f64 {
        self.value[k]
    }
    #[inline(always)]
    fn set_v(&mut self, k: usize, v: f64) {
        self.value[k] = v;
    }
    #[inline(always)]
    fn s(&self, k: usize) -> u8 {
        self.state[k]
    }
    #[inline(always)]
    fn set_s(&mut self, k: usize, s: u8) {
        self.state[k] = s;
    }
    #[inline(always)]
    fn mark(&mut self, k: usize, up: u8) {
        self.state[k] |= up;
    }
    #[inline(always)]
    fn value_ptr(&self) -> *const f64 {
        self.value.as_ptr()
    }
    #[inline(always)]
    fn state_ptr(&self) -> *const u8 {
        self.state.as_ptr()
    }
}

/// Views of [`Owned`]'s arrays held by the marcher of one part of the
/// grid while [`Marcher::split`] marches the parts in parallel.
///
/// The parts are unions of the components that the cells not accepted at
/// the split make when cells two apart along an axis count as joined (the
/// stencil's reach). A part's marcher writes only cells of its part (it
/// accepts them, relaxes them, marks them; [`Cells::mark`] skips the
/// accepted and blocked neighbours, whose bytes are never read) and reads
/// only cells of its part and cells accepted before the split (which no
/// one writes any more), as [`Disjoint`] asks.
pub(super) struct Shared<'m> {
    value: Disjoint<'m, f64>,
    state: Disjoint<'m, u8>,
}

impl Cells for Shared<'_> {
    #[inline(always)]
    fn v(&self, k: usize) -> f64 {
        self.value.get(k)
    }
    #[inline(always)]
    fn set_v(&mut self, k: usize, v: f64) {
        self.value.set(k, v);
    }
    #[inline(always)]
    fn s(&self, k: usize) -> u8 {
        self.state.get(k)
    }
    #[inline(always)]
    fn set_s(&mut self, k: usize, s: u8) {
        self.state.set(k, s);
    }
    #[inline(always)]
    fn mark(&mut self, k: usize, up: u8) {
        let s = self.s(k);
        if s & STATE_MASK < ACCEPTED {
            self.set_s(k, s | up);
        }
    }
    #[inline(always)]
    fn value_ptr(&self) -> *const f64 {
        self.value.as_ptr()
    }
    #[inline(always)]
    fn state_ptr(&self) -> *const u8 {
        self.state.as_ptr()
    }
}

/// How many marches [`Marcher::split`] has split into parallel parts (for
/// the tests, which check that they exercise it).
#[cfg(test)]
pub(super) static SPLITS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

#[cfg(test)]
thread_local! {
    /// This thread's relaxations so far, and a checksum of their candidates
    /// in order (for the tests, which check that a replay does the march's
    /// work).
    pub(super) static RELAXED: std::cell::Cell<(u64, u64)> = const { std::cell::Cell::new((0, 0)) };
}

/// Grids smaller than this are always marched by one thread: the split's
/// flood fill and the threads cost more than they save there.
pub(super) const SPLIT_MIN_CELLS: usize = 1 << 20;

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
/// ([`PUSH_BITS`](super::band::PUSH_BITS)) tells them apart.
pub(super) struct Marcher<'a, S: Field, C: Cells = Owned> {
    /// The slowness (unpadded), for the source initialization.
    slowness: &'a S,
    /// Cell side in meters (a non-negative finite number, never −0).
    h: f64,
    /// Difference order.
    order: Order,
    /// Row stride of the padded grids.
    width: usize,
    /// Per padded cell, `value`: Q if Accepted, `−F h` if Far or Trial,
    /// `+∞` if Blocked; and `state`: the state (Far / Trial / Accepted /
    /// Blocked) in the [`STATE_MASK`] bits, the number of entries pushed
    /// (mod 4) above them, and in the top four bits which 4-neighbours are
    /// accepted ([`UP_S`], [`UP_N`], [`UP_W`], [`UP_E`]). Those bits are set
    /// before a neighbour's relaxation reads them, so the stencil of a
    /// non-accepted cell reads exactly the accepted neighbours and nothing
    /// else.
    cells: C,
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
    /// exactly when its key is smaller, which [`fast_marching_repair`](super::repair::fast_marching_repair)
    /// relies on.
    monotone: bool,
    /// `−F h` of the costliest passable cells when the grid has cells of
    /// more than one step cost and at least [`Marcher::split`]'s minimum
    /// size, NaN otherwise: the first of those cells to be accepted (on a
    /// river, the front leaving the water for the land) is where the march
    /// tries to split into parts.
    split_at: f64,
}

impl<'a, S: Field + Sync> Marcher<'a, S> {
    /// A marcher over `slowness` with every passable cell Far at `Q = +∞`
    /// and every other cell (obstacles and ghosts) Blocked, that may split
    /// into parts marched in parallel on grids of `split_min` cells or more.
    fn new(slowness: &'a S, order: Order, split_min: usize) -> Self {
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
        let (mut fh_min, mut fh_max) = (f64::INFINITY, f64::NEG_INFINITY);
        ghosts(&mut value, &mut state, PAD * width + PAD);
        for i in 0..rows {
            let start = value.len();
            ghosts(&mut value, &mut state, cols);
            let cells = value[start..].iter_mut().zip(&mut state[start..]);
            for ((v, s), f) in cells.zip(slowness.row(i)) {
                // An obstacle keeps +∞, which the stencil reads as "not
                // accepted" as well (it is never a first neighbour).
                if passable(f) {
                    // `+ 0.0` turns −0 (a slowness of −0) into +0, so that
                    // the cell reads as not accepted (−F h ≤ −0).
                    let fh = f * h + 0.0;
                    *v = -fh;
                    *s = FAR;
                    passable_cells += 1;
                    fh_min = fh_min.min(fh);
                    fh_max = fh_max.max(fh);
                }
            }
            ghosts(&mut value, &mut state, 2 * PAD);
        }
        let rest = n - value.len();
        ghosts(&mut value, &mut state, rest);
        let split = rows * cols >= split_min && fh_min < fh_max;
        Self {
            slowness,
            h,
            order,
            width,
            cells: Owned { value, state },
            passable: passable_cells,
            reached: 0,
            band: Band::default(),
            last: BandKey(0),
            monotone: true,
            split_at: if split { -fh_max } else { f64::NAN },
        }
    }
}

impl<S: Field, C: Cells> Marcher<'_, S, C> {
    /// Padded index of grid cell `(i, j)`.
    #[inline]
    fn pidx(&self, i: usize, j: usize) -> usize {
        (i + PAD) * self.width + j + PAD
    }

    /// Sets `k` Accepted at `q`.
    #[inline]
    fn accept(&mut self, k: usize, q: f64) {
        // Only the source can be accepted while Blocked.
        self.reached += usize::from(self.cells.s(k) != BLOCKED);
        self.cells.set_v(k, q);
        self.cells.set_s(k, ACCEPTED);
    }

    /// Records in the state bytes of the 4-neighbours of `k` that `k` is
    /// accepted.
    #[inline]
    fn mark_neighbours(&mut self, k: usize) {
        let w = self.width;
        self.cells.mark(k - w, UP_N);
        self.cells.mark(k + w, UP_S);
        self.cells.mark(k - 1, UP_E);
        self.cells.mark(k + 1, UP_W);
    }
}

impl<S: Field + Sync> Marcher<'_, S> {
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
        let fs = self.slowness.at(si * cols + sj);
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
                    if self.cells.s(k) & STATE_MASK == ACCEPTED {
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
        let cols = self.slowness.cols();
        (i0..=i1).all(|i| (j0..=j1).all(|j| self.slowness.at(i * cols + j) == f))
    }

    /// Pops the band until it is empty, accepting the smallest cell each
    /// time; split into parts marched in parallel where that pays
    /// ([`Marcher::split`]).
    fn run(&mut self) {
        if self.run_until(self.split_at) && !self.split() {
            self.run_until(f64::NAN);
        }
    }

    /// At the first acceptance of a cell of the costliest step cost (the
    /// band holds the cell again, unaccepted): if the cells not accepted
    /// make more than one part (cells two apart along an axis joined, the
    /// stencil's reach), and the largest part is below 7/8 of them, marches
    /// the parts in parallel to the end and returns true; else leaves the
    /// band as it was (its live entries) and returns false.
    ///
    /// The result is the serial march's, bit for bit. A cell's value is its
    /// candidate at its last relaxation, which reads only cells of its part
    /// and cells accepted before the split (the parts are closed under the
    /// stencil's reach), and the cells of a part are relaxed and accepted in
    /// the order of their keys in either march: the serial march pops the
    /// smallest entry of the band, which holds each part's entries, and an
    /// entry of a part is pushed only when a cell of the same part is
    /// accepted. So each part's sequence of pops is the same alone as
    /// interleaved with the others (and the march is monotone when every
    /// part's sequence is, from the last key popped before the split).
    fn split(&mut self) -> bool {
        let threads = rayon::current_num_threads();
        let band = std::mem::take(&mut self.band);
        let state = &self.cells.state;
        let live =
            |key: BandKey| state[key.idx()] & ENTRY_MASK == TRIAL | (key.pushes() << PUSH_SHIFT);
        let keys: Vec<BandKey> = band.into_keys().into_iter().filter(|&k| live(k)).collect();
        let (part_of, parts) = if threads >= 2 {
            self.parts(&keys, threads)
        } else {
            (Vec::new(), 0)
        };
        #[cfg(test)]
        SPLITS.fetch_add(
            usize::from(parts >= 2),
            std::sync::atomic::Ordering::Relaxed,
        );
        if parts < 2 {
            for key in keys {
                self.band.push(key, key.q());
            }
            return false;
        }
        let mut bands: Vec<Band> = (0..parts).map(|_| Band::default()).collect();
        for (key, &p) in keys.iter().zip(&part_of) {
            bands[p].push(*key, key.q());
        }
        let (value, state) = (
            Disjoint::new(&mut self.cells.value),
            Disjoint::new(&mut self.cells.state),
        );
        let marchers: Vec<Marcher<'_, S, Shared<'_>>> = bands
            .into_iter()
            .map(|band| Marcher {
                slowness: self.slowness,
                h: self.h,
                order: self.order,
                width: self.width,
                cells: Shared {
                    value: value.share(),
                    state: state.share(),
                },
                band,
                passable: 0,
                reached: 0,
                last: self.last,
                monotone: true,
                split_at: f64::NAN,
            })
            .collect();
        use rayon::prelude::*;
        let done: Vec<(usize, bool)> = marchers
            .into_par_iter()
            .with_max_len(1)
            .map(|mut m| {
                m.run_until(f64::NAN);
                (m.reached, m.monotone)
            })
            .collect();
        for (reached, monotone) in done {
            self.reached += reached;
            self.monotone &= monotone;
        }
        true
    }

    /// The part (of at most `threads`) of each of `keys` (the live band
    /// entries, one per Trial cell), and how many parts there are: the
    /// components of the cells not accepted (joined to the cells one and
    /// two away along each axis), shared out by [`share_out`]; one part
    /// when nothing is gained.
    fn parts(&self, keys: &[BandKey], threads: usize) -> (Vec<usize>, usize) {
        let state = &self.cells.state;
        let w = self.width;
        let seeds: Vec<(usize, usize)> = keys
            .iter()
            .map(|k| (k.idx() / w - PAD, k.idx() % w - PAD))
            .collect();
        let open = |i: usize, j: usize| state[(i + PAD) * w + j + PAD] & STATE_MASK < ACCEPTED;
        let (rows, cols) = (self.slowness.rows(), self.slowness.cols());
        share_out(&seeds, rows, cols, threads, open).unwrap_or((Vec::new(), 1))
    }
}

impl<S: Field, C: Cells> Marcher<'_, S, C> {
    /// Pops the band until it is empty, accepting the smallest cell each
    /// time, or until the cell of the next entry to accept holds `stop`
    /// (`−F h`: the first cell of that step cost; NaN: never), which is
    /// then left in the band; true when stopped there.
    fn run_until(&mut self, stop: f64) -> bool {
        self.run_tapped(stop, &mut ())
    }

    /// [`Marcher::run_until`], telling `tap` each entry accepted and asking
    /// it first which cell to prefetch.
    #[inline(always)]
    fn run_tapped(&mut self, stop: f64, tap: &mut impl Tap) -> bool {
        loop {
            // Lazy deletion: an entry is stale when its cell has been
            // accepted or pushed again since (the state byte has moved on).
            let cells = &self.cells;
            let live = |key: BandKey| {
                cells.s(key.idx()) & ENTRY_MASK == TRIAL | (key.pushes() << PUSH_SHIFT)
            };
            let Some(key) = self.band.pop(live) else {
                return false;
            };
            let k = key.idx();
            if !live(key) {
                continue;
            }
            if self.cells.v(k) == stop {
                self.band.push(key, key.q());
                return true;
            }
            if let Some(next) = tap
                .ahead(PREFETCH_AHEAD)
                .or_else(|| self.band.ahead(PREFETCH_AHEAD))
            {
                self.prefetch(next.idx());
            }
            self.monotone &= self.last < key;
            self.last = key;
            tap.accepted(key);
            self.accept(k, key.q());
            self.relax_neighbours(k);
        }
    }

    /// The floor of [`Marcher::run`]: accepts `keys` (a march's accepted
    /// entries, in its order) and relaxes their neighbours as the march
    /// does, prefetching [`PREFETCH_AHEAD`] keys ahead, but with no band:
    /// the candidates go nowhere. What is left of the march's time is its
    /// arithmetic and its memory traffic on the cells.
    fn replay(&mut self, keys: &[BandKey]) {
        for (i, key) in keys.iter().enumerate() {
            // As the band's hint: that many places after the next key.
            if let Some(next) = keys.get(i + 1 + PREFETCH_AHEAD) {
                self.prefetch(next.idx());
            }
            let k = key.idx();
            // The loads the march makes of a popped cell.
            std::hint::black_box((self.cells.s(k), self.cells.v(k)));
            self.accept(k, key.q());
            self.relax_neighbours_to::<false>(k);
        }
    }

    /// Asks the processor to bring in the cache lines that accepting `k`
    /// will touch: its state and value and those of its north and south
    /// neighbours (east and west share their lines, mostly). On a large
    /// front (a long shoreline) they are no longer in the cache when the
    /// front comes back to them, and the march waits on memory without it.
    #[inline(always)]
    fn prefetch(&self, k: usize) {
        let w = self.width;
        let (state, value) = (self.cells.state_ptr(), self.cells.value_ptr());
        prefetch_line(state.wrapping_add(k - w));
        prefetch_line(state.wrapping_add(k));
        prefetch_line(state.wrapping_add(k + w));
        prefetch_line(value.wrapping_add(k - w));
        prefetch_line(value.wrapping_add(k));
        prefetch_line(value.wrapping_add(k + w));
    }

    /// Marks the accepted `k` in its 4-neighbours and recomputes their
    /// tentative values (ghost cells included: they are Blocked and ignored).
    #[inline]
    fn relax_neighbours(&mut self, k: usize) {
        self.relax_neighbours_to::<true>(k);
    }

    /// [`Marcher::relax_neighbours`], pushing the candidates into the band
    /// when `PUSH`, else dropping them ([`Marcher::replay`]).
    #[inline]
    fn relax_neighbours_to<const PUSH: bool>(&mut self, k: usize) {
        let w = self.width;
        self.relax::<PUSH>(k - w, UP_N);
        self.relax::<PUSH>(k + w, UP_S);
        self.relax::<PUSH>(k - 1, UP_E);
        self.relax::<PUSH>(k + 1, UP_W);
    }

    /// Recomputes the tentative value of a Far or Trial cell from its
    /// accepted neighbours and pushes it into the band.
    ///
    /// The value is *replaced*, not only lowered: a second-order stencil that
    /// becomes available later may give a (more accurate) larger value than
    /// the first-order one computed before. A Far cell whose value stays
    /// `+∞` (or NaN) is left Far, as it can never be accepted.
    #[inline]
    fn relax<const PUSH: bool>(&mut self, k: usize, up: u8) {
        let s = self.cells.s(k) | up;
        let st = s & STATE_MASK;
        if st >= ACCEPTED {
            return;
        }
        self.cells.set_s(k, s);
        let c = self.candidate(k, s);
        #[cfg(test)]
        RELAXED.with(|r| {
            let (n, sum) = r.get();
            r.set((n + 1, sum.wrapping_add(c.to_bits().rotate_left(n as u32))));
        });
        if st == FAR && (c.is_nan() || c == f64::INFINITY) {
            return;
        }
        let pushes = ((s >> PUSH_SHIFT) + 1) & 0b11;
        self.cells
            .set_s(k, (s & !ENTRY_MASK) | TRIAL | (pushes << PUSH_SHIFT));
        if PUSH {
            self.band.push(BandKey::new(c, k, pushes), c);
        } else {
            std::hint::black_box(c);
        }
    }

    /// Upwind data of cell `k` along the axis of flat step `stride`: the
    /// smaller accepted first neighbour `q1` (the minus side on ties) and the
    /// cell behind it, `q2`; `+∞` for cells not accepted. `minus`/`plus`
    /// say which first neighbours are accepted; only the values of accepted
    /// cells are read (a ghost cell stands in for the others).
    #[inline(always)]
    fn axis_upwind(&self, k: usize, stride: usize, minus: bool, plus: bool) -> (f64, f64) {
        let at = |on: bool, i: usize| self.cells.v(if on { i } else { ABSENT });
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
        let fh = -self.cells.v(k);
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
            let q1 = self.cells.v(first);
            let term = match self.order {
                Order::Second => AxisTerm::second(q1, accepted_or_inf(self.cells.v(behind))),
                Order::First => AxisTerm::first(q1),
            };
            return (term.v + fho.over(term.a)).max(q1);
        }
        let north = self.axis_upwind(k, self.width, s & UP_S != 0, s & UP_N != 0);
        let east = self.axis_upwind(k, 1, s & UP_W != 0, s & UP_E != 0);
        two_axis_update(self.order, north, east, fh, fho)
    }
}

impl<S: Field + Sync> Marcher<'_, S> {
    /// Q on the grid: the values of the cells where accepted, `+∞`
    /// elsewhere. The padded `value` array is compacted in place (every
    /// cell moves to a lower index, read before anything is written over it)
    /// and reused, so no second grid is allocated.
    fn into_q(self) -> Grid<f64> {
        let (rows, cols, h) = (
            self.slowness.rows(),
            self.slowness.cols(),
            self.slowness.cell(),
        );
        let Owned { mut value, state } = self.cells;
        if self.reached < self.passable {
            // Cells cut off by obstacles still hold −F h.
            for (v, &s) in value.iter_mut().zip(&state) {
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
        Grid::from_vec(rows, cols, h, value)
            .unwrap_or_else(|| Grid::new(rows, cols, h, f64::INFINITY))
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
pub(super) fn march<S: Field + Sync>(
    slowness: &S,
    source: (usize, usize),
    order: Order,
) -> (Grid<f64>, bool) {
    march_split(slowness, source, order, SPLIT_MIN_CELLS)
}

/// [`march`], split into parts marched in parallel (when it can be) on
/// grids of `split_min` cells or more: the same bits whatever
/// `split_min` (the tests split small grids to show it).
pub(super) fn march_split<S: Field + Sync>(
    slowness: &S,
    source: (usize, usize),
    order: Order,
    split_min: usize,
) -> (Grid<f64>, bool) {
    let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
    if rows == 0 || cols == 0 {
        return (Grid::new(rows, cols, h, f64::INFINITY), false);
    }
    let source = (source.0.min(rows - 1), source.1.min(cols - 1));
    if !(h.is_finite() && h >= 0.0) {
        let mut q = Grid::new(rows, cols, h, f64::INFINITY);
        q.set(source.0, source.1, 0.0);
        return (q, false);
    }
    let mut marcher = Marcher::new(slowness, order, split_min);
    marcher.init_source(source);
    marcher.run();
    let monotone = marcher.monotone;
    (marcher.into_q(), monotone)
}

/// What [`Marcher::run_tapped`] tells and asks besides the march.
trait Tap {
    /// The entry `d` places after the next one to pop, to prefetch, when
    /// the tap knows it (else the band's guess is used).
    fn ahead(&self, d: usize) -> Option<BandKey>;
    /// The entry just popped, about to be accepted.
    fn accepted(&mut self, key: BandKey);
}

/// No tap: the march itself.
impl Tap for () {
    #[inline(always)]
    fn ahead(&self, _: usize) -> Option<BandKey> {
        None
    }
    #[inline(always)]
    fn accepted(&mut self, _: BandKey) {}
}

/// Records the accepted entries, in order.
struct Record(Vec<BandKey>);

impl Tap for Record {
    fn ahead(&self, _: usize) -> Option<BandKey> {
        None
    }
    fn accepted(&mut self, key: BandKey) {
        self.0.push(key);
    }
}

/// Perfect prefetch hints, from a [`Record`] of the same march.
struct Oracle<'k> {
    /// The march's accepted entries.
    keys: &'k [BandKey],
    /// How many of them are accepted so far.
    done: usize,
}

impl Tap for Oracle<'_> {
    #[inline(always)]
    fn ahead(&self, d: usize) -> Option<BandKey> {
        // The current entry is `keys[done]`; the next pop is one after it.
        self.keys.get(self.done + 1 + d).copied()
    }
    #[inline(always)]
    fn accepted(&mut self, _: BandKey) {
        self.done += 1;
    }
}

/// The parts of a full march's time, for the `march_anatomy` benchmark
/// (BENCHMARKS.md): not a stable API.
///
/// A second-order march on one thread (never split), recorded once. Then
/// [`MarchAnatomy::run`] times, after the same set-up, the march itself
/// ([`MarchPart::Full`]); the march with perfect prefetch hints, the
/// recorded entries in place of the band's guess
/// ([`MarchPart::OraclePrefetch`]); and the floor, the recorded
/// acceptances and their relaxations with no band at all
/// ([`MarchPart::Floor`]). All three give the march's bits.
///
/// It marches an [`Anatomised`] grid, a type of its own, so that its
/// extra callers of the march's code (the taps, the replay) leave the
/// inlining of the march on `Grid<f64>` as it is.
#[doc(hidden)]
pub struct MarchAnatomy<'a> {
    slowness: Anatomised<'a>,
    source: (usize, usize),
    keys: Vec<BandKey>,
}

/// One part of [`MarchAnatomy`].
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarchPart {
    /// The march.
    Full,
    /// The march, prefetching from the record.
    OraclePrefetch,
    /// The record's acceptances and relaxations, with no band.
    Floor,
}

impl<'a> MarchAnatomy<'a> {
    /// Records a march of `slowness` from `source` (clamped into the grid);
    /// `None` for the grids [`fast_marching`] does not march (empty, or a
    /// cell size that is not a finite non-negative number).
    pub fn new(slowness: &'a Grid<f64>, source: (usize, usize)) -> Option<Self> {
        let (rows, cols, h) = (slowness.rows(), slowness.cols(), slowness.cell());
        if rows == 0 || cols == 0 || !(h.is_finite() && h >= 0.0) {
            return None;
        }
        let source = (source.0.min(rows - 1), source.1.min(cols - 1));
        let slowness = Anatomised(slowness);
        let mut record = Record(Vec::new());
        let mut marcher = Marcher::new(&slowness, Order::Second, usize::MAX);
        marcher.init_source(source);
        marcher.run_tapped(f64::NAN, &mut record);
        Some(MarchAnatomy {
            slowness,
            source,
            keys: record.0,
        })
    }

    /// Number of cells the march accepted after the source's disc.
    pub fn accepted(&self) -> usize {
        self.keys.len()
    }

    /// Q from `part`, and the time of its loop (the marcher's set-up and
    /// the source's disc left out).
    pub fn run(&self, part: MarchPart) -> (Grid<f64>, std::time::Duration) {
        let s = &self.slowness;
        let mut marcher = Marcher::new(s, Order::Second, usize::MAX);
        marcher.init_source(self.source);
        let t0 = std::time::Instant::now();
        match part {
            MarchPart::Full => {
                marcher.run_until(f64::NAN);
            }
            MarchPart::OraclePrefetch => {
                let mut oracle = Oracle {
                    keys: &self.keys,
                    done: 0,
                };
                marcher.run_tapped(f64::NAN, &mut oracle);
            }
            MarchPart::Floor => marcher.replay(&self.keys),
        }
        let took = t0.elapsed();
        (marcher.into_q(), took)
    }
}

/// The grid [`MarchAnatomy`] marches: a `Grid<f64>` under a type of its own.
struct Anatomised<'a>(&'a Grid<f64>);

impl Field for Anatomised<'_> {
    #[inline(always)]
    fn rows(&self) -> usize {
        self.0.rows()
    }
    #[inline(always)]
    fn cols(&self) -> usize {
        self.0.cols()
    }
    #[inline(always)]
    fn cell(&self) -> f64 {
        self.0.cell()
    }
    #[inline(always)]
    fn at(&self, k: usize) -> f64 {
        self.0.at(k)
    }
    #[inline(always)]
    fn addr(&self, k: usize) -> *const u8 {
        self.0.addr(k)
    }
    #[inline(always)]
    fn row(&self, i: usize) -> impl Iterator<Item = f64> + '_ {
        self.0.row(i)
    }
    #[inline(always)]
    fn passable_range(&self) -> (f64, f64) {
        self.0.passable_range()
    }
}
