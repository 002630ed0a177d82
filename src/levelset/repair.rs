//! The incremental repair of a level set for a changed map.

use crate::grid::Grid;

use super::band::{Band, BandKey, PUSH_BITS};
use super::classes::{passable_range, Classes, Field};
use super::march::{prefetch_line, SOURCE_INIT_RADIUS, SPLIT_MIN_CELLS};
use super::parts::{share_out, Disjoint};
use super::stencil::{two_axis_update, FhOver};
use super::{passable, Fallback, Order};
use crate::grid::ClassGrid;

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
/// tentative value of a cell of R, live while the cell's relaxation count
/// (its top three flag bits, [`COUNT_SHIFT`]) is the one the entry
/// carries: tentative values live only in the band, as in the full march.
/// At equal (Q, index), a cell's own entry pops before its sentinel.
const CELL_ENTRY: u8 = 0;
/// Kind of a repair band entry: a cell outside R is accepted (at its old
/// key), which relaxes its neighbours in R.
const EVENT_ENTRY: u8 = 1;
/// Kind of a repair band entry: the old key of a cell of R has come.
const SENTINEL_ENTRY: u8 = 2;
/// How many pops ahead [`Repair::run`] prefetches the cells of each band.
const PREFETCH_AHEAD: usize = 4;
/// Acceptance time of the cells the source initialization sets.
const INIT: u128 = 0;
/// Just after the source initialization, before the first pop.
const AFTER_INIT: u128 = 1;
/// Acceptance time of a cell of R not accepted yet.
const NEVER: u128 = u128::MAX;

/// Shift of a cell's relaxation count (mod 8) in its flags.
const COUNT_SHIFT: u32 = 5;
/// A relaxation count's bits (mod 8), unshifted.
const COUNT_MASK: u8 = (1 << COUNT_WIDTH) - 1;
/// The count bits of a cell's flags.
const COUNT_BITS: u8 = COUNT_MASK << COUNT_SHIFT;
/// The count a sentinel carries: above every count a cell entry can have
/// (a cell of R is relaxed at most 5 times: when it is seeded, and once by
/// each 4-neighbour accepted or given an event), so that at equal (Q,
/// index) a cell's own entry pops before its sentinel.
const SENTINEL_COUNT: usize = 7;
/// Bits of the count in a repair band entry: the low bits of the index
/// field [`BandKey::new`] is given, below the cell index.
const COUNT_WIDTH: u32 = 3;
/// The low bits of a repair band entry's key below the cell index: the
/// count and the kind ([`PUSH_BITS`]). A time is a key with them zero.
const ENTRY_BITS: u32 = PUSH_BITS + COUNT_WIDTH;

/// The acceptance time of the cell `idx` accepted at `q`: its band key
/// with count and kind bits zero. Every such time is above [`AFTER_INIT`].
#[inline]
fn time(q: f64, idx: usize) -> u128 {
    entry(q, idx, 0, 0).0
}

/// The repair band entry of kind `kind` for cell `idx` at `q`, carrying the
/// relaxation count `count` (a cell entry: the cell's count when it was
/// pushed; it is live while the count has not moved on).
#[inline]
fn entry(q: f64, idx: usize, count: usize, kind: u8) -> BandKey {
    BandKey::new(q, (idx << COUNT_WIDTH) | count, kind)
}

/// The cell of a repair band entry.
#[inline]
fn cell_of(key: BandKey) -> usize {
    key.idx() >> COUNT_WIDTH
}

/// The relaxation count a repair band entry carries.
#[inline]
fn count_of(key: BandKey) -> usize {
    key.idx() & usize::from(COUNT_MASK)
}

/// The time of a repair band entry: its key with count and kind bits zero.
#[inline]
fn time_of_entry(key: BandKey) -> u128 {
    key.0 & !((1 << ENTRY_BITS) - 1)
}

/// A repair that failed: why, and how many cells' Q it had changed by
/// then. It leaves the cells it accepted at their new Q (the full march's,
/// bit for bit: each was accepted in the full march's order, from the same
/// values), the other cells at their old Q; the caller recomputes in full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Failed {
    /// Why the repair gave up.
    pub(super) why: Fallback,
    /// How many of the cells it accepted got a Q other than their old one.
    pub(super) changed_q: usize,
}

impl From<Fallback> for Failed {
    /// A failure before any cell was accepted.
    fn from(why: Fallback) -> Self {
        Failed { why, changed_q: 0 }
    }
}

/// Row and column of a cell index `k` of a grid of `cols` columns, by a
/// multiplication instead of a division (Lemire, Kaser & Kurz, "Faster
/// remainder by direct computation", 2019: exact for `k` and `cols` below
/// 2³²), or by division on larger grids.
#[derive(Clone, Copy, Debug)]
struct RowCol {
    cols: usize,
    /// `⌊(2⁶⁴ − 1) / cols⌋ + 1`, or 0 for the division.
    m: u64,
}

impl RowCol {
    fn new(cols: usize, cells: usize) -> Self {
        let fits = |x: usize| u32::try_from(x).is_ok();
        let m = if cols >= 2 && fits(cols) && fits(cells) {
            u64::MAX / cols as u64 + 1
        } else {
            0
        };
        RowCol { cols, m }
    }

    /// `(k / cols, k % cols)` for a cell `k` of the grid.
    #[inline(always)]
    fn rc(self, k: usize) -> (usize, usize) {
        if self.m != 0 {
            let i = ((u128::from(self.m) * k as u128) >> 64) as usize;
            (i, k - i * self.cols)
        } else {
            (k / self.cols, k % self.cols)
        }
    }
}

/// The repair's two per-cell arrays (Q and the flags), as a repair reads
/// and writes them: the whole grid's for the one repair, the same arrays
/// for each of the parts that [`Repair::split`] runs in parallel, which
/// touch them as [`Disjoint`] asks (see [`Repair::split`]).
struct Arrays<'m> {
    q: Disjoint<'m, f64>,
    flags: Disjoint<'m, u8>,
}

impl<'m> Arrays<'m> {
    /// The views of two arrays of the same length.
    fn new(q: &'m mut [f64], flags: &'m mut [u8]) -> Self {
        assert!(q.len() == flags.len());
        Arrays {
            q: Disjoint::new(q),
            flags: Disjoint::new(flags),
        }
    }

    /// Other views of the same arrays, for the repair of one part.
    fn share(&self) -> Arrays<'m> {
        Arrays {
            q: self.q.share(),
            flags: self.flags.share(),
        }
    }

    /// Adds the flag bits `f` to cell `k`.
    #[inline(always)]
    fn add_flags(&mut self, k: usize, f: u8) {
        let old = self.flags.get(k);
        self.flags.set(k, old | f);
    }
}

/// The exact repair of a monotone march (see [`fast_marching_repair`]),
/// or of one part of it (see [`Repair::split`]).
struct Repair<'a, S: Field> {
    rows: usize,
    cols: usize,
    /// Row and column of a cell index.
    div: RowCol,
    /// Cell size, as [`Marcher`](super::march::Marcher) has it.
    h: f64,
    order: Order,
    /// The new slowness.
    slowness: &'a S,
    /// Per cell, Q: old Q outside R and at cells of R not accepted yet;
    /// new Q at accepted cells of R. The flags: [`IN_R`], [`DONE`],
    /// [`EVENT`], [`DISC`], [`WALL`], and a cell of R's relaxation count
    /// (mod 8) above them.
    cells: Arrays<'a>,
    /// How many cells R holds (its cells are the [`IN_R`] flags: a pass
    /// over the flags at the end finds them, where a list would take 4
    /// bytes a cell of R); for a part, the cells it added.
    region: usize,
    /// How many cells' Q has changed so far.
    changed_q: usize,
    /// Every entry to process, in the order of their keys: the tentative
    /// values of the cells of R ([`CELL_ENTRY`]), and the events and
    /// sentinels at old keys ([`EVENT_ENTRY`], [`SENTINEL_ENTRY`]).
    band: Band,
    /// The repair gives up when R grows larger than this (for a part:
    /// when the cells it adds do).
    limit: usize,
    /// `F h` of the costliest passable cells when the grid has cells of
    /// more than one step cost and is large enough, NaN otherwise: the
    /// first entry of such a cell (on a river, the front leaving the water
    /// for the land) is where the repair tries to split into parts
    /// ([`Repair::split`]).
    split_at: f64,
    /// The time of the entry whose processing failed ([`NEVER`] until
    /// then): of the parts' errors, the earliest is reported.
    failed_at: u128,
}

/// True when the repair band entry `key` is still to be processed.
#[inline]
fn repair_live(cells: &Arrays<'_>, key: BandKey) -> bool {
    let f = cells.flags.get(cell_of(key));
    match key.pushes() {
        CELL_ENTRY => f & (IN_R | DONE) == IN_R && usize::from(f >> COUNT_SHIFT) == count_of(key),
        EVENT_ENTRY => f & IN_R == 0,
        _ => f & (IN_R | DONE) == IN_R,
    }
}

impl<'a, S: Field + Sync> Repair<'a, S> {
    /// The cells at distance `d` along the axes of `k`: south, north, west,
    /// east (`None` outside the grid).
    #[inline]
    fn at(&self, k: usize, d: usize) -> [Option<usize>; 4] {
        let (i, j) = self.div.rc(k);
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
        let f = self.cells.flags.get(z);
        if f & (IN_R | DONE) == IN_R {
            NEVER
        } else if f & DISC != 0 {
            INIT
        } else {
            time(self.cells.q.get(z), z)
        }
    }

    /// Upwind data along one axis (as [`Marcher::axis_upwind`](super::march::Marcher::axis_upwind)) of cell `k`
    /// at coordinate `pos` of `len` with flat step `stride`, counting as
    /// accepted the cells accepted at time `r` or before.
    #[inline]
    fn axis(&self, k: usize, pos: usize, len: usize, stride: usize, r: u128) -> (f64, f64) {
        let acc = |z: usize| self.time_of(z) <= r;
        let minus = pos >= 1 && acc(k - stride);
        let plus = pos + 1 < len && acc(k + stride);
        let q_minus = if minus {
            self.cells.q.get(k - stride)
        } else {
            f64::INFINITY
        };
        let q_plus = if plus {
            self.cells.q.get(k + stride)
        } else {
            f64::INFINITY
        };
        if q_minus <= q_plus {
            let behind = minus && pos >= 2 && acc(k - 2 * stride);
            (
                q_minus,
                if behind {
                    self.cells.q.get(k - 2 * stride)
                } else {
                    f64::INFINITY
                },
            )
        } else {
            let behind = plus && pos + 2 < len && acc(k + 2 * stride);
            (
                q_plus,
                if behind {
                    self.cells.q.get(k + 2 * stride)
                } else {
                    f64::INFINITY
                },
            )
        }
    }

    /// [`Marcher::candidate`](super::march::Marcher::candidate) of cell `k` (which has an accepted
    /// 4-neighbour) relaxed at time `r`: its stencil reads the cells
    /// accepted at `r` or before. The same arithmetic in the same order
    /// (the one-neighbour shortcut there gives what the two-axis code gives
    /// here), so the same bits.
    fn candidate(&self, k: usize, r: u128) -> f64 {
        let (i, j) = self.div.rc(k);
        let north = self.axis(k, i, self.rows, self.cols, r);
        let east = self.axis(k, j, self.cols, 1, r);
        let fh = self.slowness.at(k) * self.h + 0.0;
        two_axis_update(self.order, north, east, fh, FhOver::new(fh))
    }

    /// Relaxes the passable cell `k` of R at time `r` (its tentative value
    /// becomes its candidate at `r`) and pushes it, at the current time
    /// `now`. An error when the new march would be non-monotone there.
    fn relax(&mut self, k: usize, r: u128, now: u128) -> Result<(), Fallback> {
        let c = self.candidate(k, r);
        // The count moves on at every relaxation, pushed or not (a value
        // of +∞ is not): the cell's older entries are stale.
        let f = self.cells.flags.get(k);
        let count = ((f >> COUNT_SHIFT) + 1) & COUNT_MASK;
        debug_assert!(usize::from(count) < SENTINEL_COUNT);
        self.cells
            .flags
            .set(k, (f & !COUNT_BITS) | (count << COUNT_SHIFT));
        if c < f64::INFINITY {
            let key = entry(c, k, usize::from(count), CELL_ENTRY);
            if time_of_entry(key) <= now {
                return Err(Fallback::NewOrder);
            }
            self.band.push(key, c);
        } else if c.is_nan() {
            return Err(Fallback::Nan);
        }
        // A value of +∞ is never accepted at a finite time: the cell ends at
        // +∞ as in the full march, and its older entries are stale.
        Ok(())
    }

    /// The cell `x`, accepted at time `t`, relaxes its 4-neighbours in R.
    fn relax_around(&mut self, x: usize, t: u128) -> Result<(), Fallback> {
        for w in self.at(x, 1).into_iter().flatten() {
            if self.cells.flags.get(w) & (IN_R | DONE | WALL) == IN_R {
                self.relax(w, t, t)?;
            }
        }
        Ok(())
    }

    /// Adds `d` to R.
    fn enter(&mut self, d: usize) {
        self.cells.add_flags(d, IN_R);
        self.region += 1;
    }

    /// Sets up the cell `d` that joined R at time `t` (before anything
    /// happens at `t`): its tentative value as the full march has it just
    /// before `t` (its candidate at the latest time one of its 4-neighbours
    /// was accepted), the sentinel at its old key, and event entries for
    /// its 4-neighbours outside R not accepted yet.
    /// (`relaxed_now`: the cell is relaxed at `t` right after, which
    /// replaces that tentative value, so it is not computed.)
    fn seed(&mut self, d: usize, t: u128, relaxed_now: bool) -> Result<(), Fallback> {
        if self.region > self.limit {
            return Err(Fallback::Large);
        }
        if self.cells.flags.get(d) & WALL == 0 {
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
            let t_d = time(self.cells.q.get(d), d);
            for x in nbrs.into_iter().flatten() {
                let qx = self.cells.q.get(x);
                if self.cells.flags.get(x) & (IN_R | DISC | EVENT) == 0
                    && qx < f64::INFINITY
                    && time(qx, x) > t
                    && time(qx, x) < t_d
                {
                    self.cells.add_flags(x, EVENT);
                    self.band.push(entry(qx, x, 0, EVENT_ENTRY), qx);
                }
            }
        }
        let q_old = self.cells.q.get(d);
        if q_old < f64::INFINITY {
            self.band
                .push(entry(q_old, d, SENTINEL_COUNT, SENTINEL_ENTRY), q_old);
        }
        Ok(())
    }

    /// The key of `z` has changed and that is known at time `t`: every cell
    /// whose stencil reads `z` (4 at distance 1 and 4 at distance 2 along
    /// the axes) and which was accepted after `t` in the old march joins R.
    /// (`accepted`: `z` was accepted at `t` and relaxes its 4-neighbours
    /// next.)
    fn grow(&mut self, z: usize, t: u128, accepted: bool) -> Result<(), Fallback> {
        let mut joined = [(0usize, false); 8];
        let mut n = 0;
        for d in [1, 2] {
            for y in self.at(z, d).into_iter().flatten() {
                if self.cells.flags.get(y) & (IN_R | DISC | WALL) == 0
                    && time(self.cells.q.get(y), y) > t
                {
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

    /// Asks the processor to bring in the cache lines that processing an
    /// entry of cell `k` touches: its row and the rows one and two away in
    /// `q`, and the rows one away in the flags and the slowness (as
    /// [`Marcher::prefetch`](super::march::Marcher::prefetch)).
    #[inline(always)]
    fn prefetch(&self, k: usize) {
        let c = self.cols;
        let (q, flags) = (self.cells.q.as_ptr(), self.cells.flags.as_ptr());
        for d in [k.wrapping_sub(2 * c), k + 2 * c] {
            prefetch_line(q.wrapping_add(d));
        }
        for d in [k.wrapping_sub(c), k, k + c] {
            prefetch_line(q.wrapping_add(d));
            prefetch_line(flags.wrapping_add(d));
            prefetch_line(self.slowness.addr(d));
        }
    }

    /// Pops the repair band, smallest entry first, until it is empty;
    /// split into parts repaired in parallel where that pays
    /// ([`Repair::split`]).
    fn run(&mut self) -> Result<(), Fallback> {
        loop {
            let cells = &self.cells;
            let live = |k| repair_live(cells, k);
            let Some(key) = self.band.pop(live) else {
                return Ok(());
            };
            #[cfg(test)]
            DEEPEST.fetch_max(self.band.depth(), std::sync::atomic::Ordering::Relaxed);
            // (`pop` returns the entries of `near` untested.)
            if !live(key) {
                continue;
            }
            if let Some(ahead) = self.band.ahead(PREFETCH_AHEAD) {
                self.prefetch(cell_of(ahead));
            }
            let (k, t) = (cell_of(key), time_of_entry(key));
            // A sentinel's time is the old one: a cell that has become
            // costly (new shore) has one among the cheap cells'.
            if !self.split_at.is_nan()
                && key.pushes() != SENTINEL_ENTRY
                && self.slowness.at(k) * self.h + 0.0 == self.split_at
            {
                // Tried once: the entry goes back, and the parts (or this
                // repair, when there is one part) pop it next.
                self.split_at = f64::NAN;
                self.band.push(key, key.q());
                if self.split(t)? {
                    return Ok(());
                }
                continue;
            }
            if let Err(why) = self.process(key, k, t) {
                self.failed_at = t;
                return Err(why);
            }
        }
    }

    /// Processes the entry `key` of cell `k` at time `t`.
    fn process(&mut self, key: BandKey, k: usize, t: u128) -> Result<(), Fallback> {
        match key.pushes() {
            CELL_ENTRY => {
                let q_old = self.cells.q.get(k);
                let t_old = time(q_old, k);
                self.changed_q += usize::from(q_old.to_bits() != key.q().to_bits());
                self.cells.q.set(k, key.q());
                self.cells.add_flags(k, DONE);
                if t < t_old {
                    self.grow(k, t, true)?;
                }
                self.relax_around(k, t)
            }
            EVENT_ENTRY => self.relax_around(k, t),
            _ => self.grow(k, t, false),
        }
    }

    /// Before the entry at time `t` (the first entry of a cell of the
    /// costliest step cost; it is in the band): if the cells not accepted
    /// by then make more than one component (cells two apart along an axis
    /// joined, the stencil's reach) and the largest is below 7/8 of them,
    /// repairs the components as parts, in parallel on the rayon pool, to
    /// the end and returns true (or the earliest of the parts' errors);
    /// else leaves the band as it was (its live entries) and returns
    /// false. Each component is a part of its own, not grouped by the
    /// number of threads, so the parts, and what each part's limit stops,
    /// are the same on any number of threads (on one they run in turn).
    ///
    /// The result is the serial repair's, bit for bit, as for the march
    /// ([`Marcher::split`](super::march::Marcher::split)). The cells
    /// accepted by `t` (the source disc, the accepted cells of R, and the
    /// cells outside R whose old key is below `t`) never change again: a
    /// cell joins R, or gets an event, only when its old key is above the
    /// current time. Every other cell, save the obstacles of both maps,
    /// which nothing ever touches, is in a part. Processing an entry of a
    /// cell reads and writes cells of its stencil (accepting it, relaxing
    /// its 4-neighbours in R, adding the dependents that are not accepted
    /// to R, seeding them, giving events to their neighbours), which are
    /// accepted cells or cells of the same part; and it pushes entries of
    /// cells of that part only. So each part's entries pop in the same
    /// order alone as interleaved with the others', and do the same.
    ///
    /// A part's error is one the serial repair meets at the same time
    /// unless it fails earlier, so the repair fails whenever the serial
    /// one fails for any other reason than the limit; of several errors,
    /// the earliest of the parts' is reported. The limit is per part: each
    /// stops once the cells it adds pass what is left of it. When the parts
    /// all finish and their regions pass the limit only together, the
    /// serial repair would have stopped at the limit and recomputed in
    /// full; here the work is done and exact, so it is kept (the same Q,
    /// bit for bit: on long-river two updates of 27 and 29 M cells of 40 M
    /// were each followed by a full march of 3.5 s).
    fn split(&mut self, t: u128) -> Result<bool, Fallback> {
        let cells = &self.cells;
        let live = |key: &BandKey| repair_live(cells, *key);
        let band: Vec<BandKey> = std::mem::take(&mut self.band)
            .into_keys()
            .into_iter()
            .filter(live)
            .collect();
        let seeds: Vec<(usize, usize)> = band.iter().map(|&k| self.div.rc(cell_of(k))).collect();
        // Not accepted by `t` (as `time_of(z) >= t`; the accepted cells
        // of R were accepted before `t`), the obstacles of both maps left
        // out.
        let cols = self.cols;
        let (q, flags) = (self.cells.q.frozen(), self.cells.flags.frozen());
        let open = |i: usize, j: usize| {
            let z = i * cols + j;
            let f = flags[z];
            if f & IN_R != 0 {
                f & DONE == 0
            } else {
                f & (WALL | DISC) == 0 && time(q[z], z) >= t
            }
        };
        // As many parts as components.
        let shared = share_out(&seeds, self.rows, self.cols, usize::MAX, open);
        #[cfg(test)]
        REPAIR_SPLITS.fetch_add(
            usize::from(shared.is_some()),
            std::sync::atomic::Ordering::Relaxed,
        );
        let Some((part_of, parts)) = shared else {
            for key in band {
                self.band.push(key, key.q());
            }
            return Ok(false);
        };
        let mut bands: Vec<Band> = (0..parts).map(|_| Band::default()).collect();
        for (key, &p) in band.iter().zip(&part_of) {
            bands[p].push(*key, key.q());
        }
        let limit = self.limit.saturating_sub(self.region);
        let repairs: Vec<Repair<'a, S>> = bands
            .into_iter()
            .map(|band| Repair {
                rows: self.rows,
                cols: self.cols,
                div: self.div,
                h: self.h,
                order: self.order,
                slowness: self.slowness,
                cells: self.cells.share(),
                region: 0,
                changed_q: 0,
                band,
                limit,
                split_at: f64::NAN,
                failed_at: NEVER,
            })
            .collect();
        use rayon::prelude::*;
        let done: Vec<(usize, usize, u128, Result<(), Fallback>)> = repairs
            .into_par_iter()
            .with_max_len(1)
            .map(|mut part| {
                let result = part.run();
                (part.region, part.changed_q, part.failed_at, result)
            })
            .collect();
        let mut first: Option<(u128, Fallback)> = None;
        for (region, changed_q, at, result) in done {
            self.region += region;
            self.changed_q += changed_q;
            if let Err(why) = result {
                if first.is_none_or(|(t0, _)| at < t0) {
                    first = Some((at, why));
                }
            }
        }
        if let Some((at, why)) = first {
            self.failed_at = at;
            return Err(why);
        }
        Ok(true)
    }
}

/// The most rungs the band of a repair has had in use (for the tests,
/// which check that its ladder stays shallow); only the largest value
/// matters, so tests running at the same time may share it.
#[cfg(test)]
pub(super) static DEEPEST: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many repairs [`Repair::split`] has split into parallel parts (for
/// the tests, which check that they exercise it).
#[cfg(test)]
pub(super) static REPAIR_SPLITS: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(0);

/// `F h` of the costliest passable cells of a map of `cells` cells of
/// size `h` whose passable slowness spans `(lo, hi)` when it has cells of
/// more than one step cost and at least `split_min` cells, NaN otherwise
/// ([`Repair::split_at`]).
fn split_point(cells: usize, (lo, hi): (f64, f64), h: f64, split_min: usize) -> f64 {
    if cells < split_min {
        return f64::NAN;
    }
    if lo < hi {
        hi * h + 0.0
    } else {
        f64::NAN
    }
}

/// The cells [`Marcher::init_source`](super::march::Marcher::init_source) sets for `source` (in the grid):
/// the source, and the disc cells whose box to the source has the source's
/// slowness, in row-major order.
fn source_disc(slowness: &impl Field, (si, sj): (usize, usize)) -> Vec<usize> {
    let (rows, cols) = (slowness.rows(), slowness.cols());
    let r = SOURCE_INIT_RADIUS as usize;
    let fs = slowness.at(si * cols + sj);
    let mut disc = Vec::new();
    for i in si.saturating_sub(r)..(si + r + 1).min(rows) {
        for j in sj.saturating_sub(r)..(sj + r + 1).min(cols) {
            let (di, dj) = (i as f64 - si as f64, j as f64 - sj as f64);
            let dist = (di * di + dj * dj).sqrt();
            let uniform = (i.min(si)..=i.max(si))
                .all(|a| (j.min(sj)..=j.max(sj)).all(|b| slowness.at(a * cols + b) == fs));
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
/// `changed` (sorted or not, no duplicates; `new_map` from the scan of the
/// maps, [`scan_maps`] or [`scan_classes`]): `q` becomes
/// `fast_marching(new_slowness, source, order)`, bit for bit. Returns the
/// size of the repair region R (the cells whose Q was recomputed) and the
/// number of cells whose Q changed. On an error ([`Failed`]) the cells it
/// accepted hold their new Q and the others their old one: the caller
/// recomputes in full (restoring the old values would take a copy of
/// them, 8 bytes a cell of R read and written at each acceptance).
///
/// Preconditions: the grids have the same shape, a valid cell size and at
/// least one cell, and the old march was monotone ([`Marcher::monotone`](super::march::Marcher::monotone)),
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
/// of a large grid (for a repair split into parts, one part passing what
/// was left of that at the split: [`Repair::split`]).
pub(super) fn fast_marching_repair<S: Field + Sync>(
    q: &mut [f64],
    old_slowness: &impl Field,
    new_slowness: &S,
    source: (usize, usize),
    order: Order,
    changed: &[usize],
    new_map: NewMap,
) -> Result<(usize, usize), Failed> {
    repair_split(
        q,
        old_slowness,
        new_slowness,
        (source, order),
        changed,
        new_map,
        SPLIT_MIN_CELLS,
    )
}

/// [`fast_marching_repair`], split into parts repaired in parallel (when
/// it can be) on grids of `split_min` cells or more: the same result
/// whatever `split_min` (the tests split small grids to show it), save
/// which error is reported when there are several ([`Repair::split`]).
pub(super) fn repair_split<S: Field + Sync>(
    q: &mut [f64],
    old_slowness: &impl Field,
    new_slowness: &S,
    (source, order): ((usize, usize), Order),
    changed: &[usize],
    new_map: NewMap,
    split_min: usize,
) -> Result<(usize, usize), Failed> {
    let mut flags = new_map.flags;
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
        old_slowness.at(k).to_bits() == new_slowness.at(k).to_bits()
    };
    if changed.iter().any(|&k| in_box(k))
        && (disc != source_disc(old_slowness, source) || (disc.len() > 1 && !same_source))
    {
        return Err(Fallback::SourceDisc.into());
    }
    let n = rows * cols;
    for &k in &disc {
        flags[k] |= DISC;
    }
    let h = new_slowness.cell() + 0.0;
    let mut rep = Repair {
        rows,
        cols,
        div: RowCol::new(cols, n),
        h,
        order,
        slowness: new_slowness,
        cells: Arrays::new(q, &mut flags),
        region: 0,
        changed_q: 0,
        band: Band::default(),
        limit: if n >= 1 << 16 { n / 2 } else { usize::MAX },
        split_at: split_point(n, new_map.passable, h, split_min),
        failed_at: NEVER,
    };
    // A changed cell of the box outside the disc is marched as any other;
    // the source itself (when its change leaves the disc as it was) is set
    // at 0 in both marches.
    let changed: Vec<usize> = changed
        .iter()
        .copied()
        .filter(|&k| rep.cells.flags.get(k) & DISC == 0)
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
    let (region, mut changed_q) = (rep.region, rep.changed_q);
    drop(rep);
    if let Err(why) = done {
        return Err(Failed { why, changed_q });
    }
    // The cells of R never accepted are cut off (+∞, as in the full
    // march); found from the flags (a block of 64 with none is skipped at
    // once).
    for (b, block) in flags.chunks(64).enumerate() {
        if block.iter().fold(0, |acc, &f| acc | f) & IN_R == 0 {
            continue;
        }
        for (i, &f) in block.iter().enumerate() {
            let k = b * 64 + i;
            if f & (IN_R | DONE) == IN_R {
                let v = std::mem::replace(&mut q[k], f64::INFINITY);
                changed_q += usize::from(v.to_bits() != f64::INFINITY.to_bits());
            }
        }
    }
    Ok((region, changed_q))
}

/// What the repair needs to know of the new map besides its values, found
/// by the scan that compares it with the old one ([`scan_maps`],
/// [`scan_classes`]).
pub(super) struct NewMap {
    /// The repair's initial flags: [`WALL`] on the obstacles, nothing else.
    pub(super) flags: Vec<u8>,
    /// The smallest and the largest passable slowness
    /// ([`Field::passable_range`]), for the split point.
    pub(super) passable: (f64, f64),
}

/// The scan of an update's two maps: the cells whose slowness differs, in
/// increasing order, and what the repair needs of the new map.
pub(super) struct Scan {
    /// The cells whose slowness differs, bit for bit.
    pub(super) changed: Vec<usize>,
    /// The new map's flags and passable range.
    pub(super) new_map: NewMap,
}

/// The cells where the slowness `old` and `new` differ bit for bit, and
/// the new map's flags and passable range, in one pass over the maps that
/// also checks `old` against the level set's `record` of its map (false
/// when it is not that map, [`Classes::matches_from`]). Compared by blocks,
/// which vectorizes; only the blocks that differ are searched cell by
/// cell.
pub(super) fn scan_maps(old: &[f64], new: &[f64], record: &Classes) -> (Scan, bool) {
    const BLOCK: usize = 256;
    let mut changed = Vec::new();
    let mut flags = Vec::with_capacity(new.len());
    let mut range = (f64::INFINITY, f64::NEG_INFINITY);
    let mut same = record.len() == old.len() && old.len() == new.len();
    let blocks = old.chunks(BLOCK).zip(new.chunks(BLOCK));
    for (b, (o, n)) in blocks.enumerate() {
        flags.extend(n.iter().map(|&f| if passable(f) { 0 } else { WALL }));
        let (lo, hi) = passable_range(n);
        range = (range.0.min(lo), range.1.max(hi));
        same = same && record.matches_from(b * BLOCK, o);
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
    let new_map = NewMap {
        flags,
        passable: range,
    };
    (Scan { changed, new_map }, same)
}

/// [`scan_maps`] for two palette maps of the same shape: the cells whose
/// values differ bit for bit, and the repair's initial flags for `new`.
/// Where both palettes list their values in the same order (a map rebuilt
/// from the same classes), it compares the code bytes alone.
pub(super) fn scan_classes(old: &ClassGrid, new: &ClassGrid) -> Scan {
    const NONE: u16 = u16::MAX;
    // The old code of each new code's value (palette values are distinct).
    let mut to_old = [NONE; crate::grid::PALETTE];
    for (c, v) in new.values().iter().enumerate() {
        if let Some(o) = old.values().iter().position(|w| w.to_bits() == v.to_bits()) {
            to_old[c] = o as u16;
        }
    }
    let mut wall = [0u8; crate::grid::PALETTE];
    for (c, &v) in new.values().iter().enumerate() {
        wall[c] = if passable(v) { 0 } else { WALL };
    }
    let same_order = (0..new.values().len()).all(|c| to_old[c] == c as u16);
    let (o, n) = (old.codes(), new.codes());
    let flags: Vec<u8> = n.iter().map(|&c| wall[c as usize]).collect();
    let mut changed = Vec::new();
    const BLOCK: usize = 256;
    for (b, (ob, nb)) in o.chunks(BLOCK).zip(n.chunks(BLOCK)).enumerate() {
        let differ = |(x, y): (&u8, &u8)| {
            if same_order {
                x != y
            } else {
                to_old[*y as usize] != u16::from(*x)
            }
        };
        if ob.iter().zip(nb).any(differ) {
            let cells = ob.iter().zip(nb).enumerate();
            changed.extend(
                cells
                    .filter(|&(_, p)| differ(p))
                    .map(|(k, _)| b * BLOCK + k),
            );
        }
    }
    let new_map = NewMap {
        flags,
        passable: new.passable_range(),
    };
    Scan { changed, new_map }
}

/// What the repair needs of the new slowness `new` (see [`scan_maps`]).
#[cfg(test)]
pub(super) fn new_map_of(new: &Grid<f64>) -> NewMap {
    let flags = new
        .data()
        .iter()
        .map(|&f| if passable(f) { 0 } else { WALL })
        .collect();
    NewMap {
        flags,
        passable: new.passable_range(),
    }
}

/// Number of cells where `a` and `b` differ bit for bit (all of them when
/// their sizes differ).
pub(super) fn changed_q_cells(a: &Grid<f64>, b: &Grid<f64>) -> usize {
    if a.len() != b.len() {
        return b.len();
    }
    let same = |(x, y): (&f64, &f64)| x.to_bits() == y.to_bits();
    a.data().iter().zip(b.data()).filter(|&p| !same(p)).count()
}

#[cfg(test)]
mod row_col_tests {
    use super::RowCol;

    #[test]
    fn row_col_is_the_division() {
        let top = u32::MAX as usize;
        for cols in [2, 3, 7, 600, 1023, 1024, 4097, 11_900, 65_537, top / 3, top] {
            let rc = RowCol::new(cols, top);
            assert_ne!(rc.m, 0);
            let ks = (0..2000).chain((top - 2000)..=top).chain(
                [cols - 1, cols, cols + 1, 2 * cols - 1, 2 * cols]
                    .into_iter()
                    .filter(|&k| k <= top),
            );
            for k in ks {
                assert_eq!(rc.rc(k), (k / cols, k % cols), "k {k}, cols {cols}");
            }
        }
        // One column, or too many cells: the division itself.
        assert_eq!(RowCol::new(1, 10).rc(7), (7, 0));
        assert_eq!(
            RowCol::new(3, top + 1).rc(top + 1),
            ((top + 1) / 3, (top + 1) % 3)
        );
    }
}
