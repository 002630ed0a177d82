//! The incremental repair of a level set for a changed map.

use crate::grid::Grid;

use super::band::{Band, BandKey, PUSH_BITS};
use super::classes::Field;
use super::march::{prefetch_line, SOURCE_INIT_RADIUS};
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
/// tentative value of a cell of R. At equal (Q, index), a cell's own entry
/// pops before its sentinel.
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

/// The acceptance time of the cell `idx` accepted at `q`: its band key
/// (kind bits zero). Every such time is above [`AFTER_INIT`].
#[inline]
fn time(q: f64, idx: usize) -> u128 {
    BandKey::new(q, idx, 0).0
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

/// The exact repair of a monotone march (see [`fast_marching_repair`]).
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
    /// Old Q outside R and at cells of R not accepted yet; new Q at
    /// accepted cells of R.
    q: &'a mut [f64],
    /// Per cell: [`IN_R`], [`DONE`], [`EVENT`], [`DISC`], [`WALL`].
    flags: Vec<u8>,
    /// Per cell of R: the tentative value of its last relaxation (`+∞`
    /// before the first) until it is accepted ([`DONE`]), then its old Q
    /// (to put back if the repair fails): an accepted cell's tentative
    /// value is never read again.
    tent: Vec<f64>,
    /// How many cells R holds (its cells are the [`IN_R`] flags: a pass
    /// over the flags at the end finds them, where a list would take 4
    /// bytes a cell of R).
    region: usize,
    /// How many cells' Q has changed so far.
    changed_q: usize,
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

impl<'a, S: Field> Repair<'a, S> {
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
        let f = self.flags[z];
        if f & (IN_R | DONE) == IN_R {
            NEVER
        } else if f & DISC != 0 {
            INIT
        } else {
            time(self.q[z], z)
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
        self.tent[k] = c;
        if c < f64::INFINITY {
            let key = BandKey::new(c, k, CELL_ENTRY);
            if key.0 <= now {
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
    fn grow(&mut self, z: usize, t: u128, accepted: bool) -> Result<(), Fallback> {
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

    /// Asks the processor to bring in the cache lines that processing an
    /// entry of cell `k` touches: its row and the rows one and two away in
    /// `q`, and the rows one away in the flags, slowness and tentative
    /// values (as [`Marcher::prefetch`](super::march::Marcher::prefetch)).
    #[inline(always)]
    fn prefetch(&self, k: usize) {
        let c = self.cols;
        let q = self.q.as_ptr();
        for d in [k.wrapping_sub(2 * c), k + 2 * c] {
            prefetch_line(q.wrapping_add(d));
        }
        for d in [k.wrapping_sub(c), k, k + c] {
            prefetch_line(q.wrapping_add(d));
            prefetch_line(self.flags.as_ptr().wrapping_add(d));
            prefetch_line(self.slowness.addr(d));
            prefetch_line(self.tent.as_ptr().wrapping_add(d));
        }
    }

    /// Pops the repair bands, smallest entry first, until they are empty.
    fn run(&mut self) -> Result<(), Fallback> {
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
            for band in [&self.band, &self.old_band] {
                if let Some(ahead) = band.ahead(PREFETCH_AHEAD) {
                    self.prefetch(ahead.idx());
                }
            }
            let (k, t) = (key.idx(), key.0 & !((1 << PUSH_BITS) - 1));
            match key.pushes() {
                CELL_ENTRY => {
                    let q_old = self.q[k];
                    let t_old = time(q_old, k);
                    self.changed_q += usize::from(q_old.to_bits() != key.q().to_bits());
                    self.tent[k] = q_old;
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
/// `changed` (sorted or not, no duplicates; `flags` has [`WALL`] on the
/// obstacles of the new map and nothing else): `q` becomes
/// `fast_marching(new_slowness, source, order)`, bit for bit. Returns the
/// size of the repair region R (the cells whose Q was recomputed) and the
/// number of cells whose Q changed; on an error `q` is left as it was.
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
/// of a large grid.
pub(super) fn fast_marching_repair<S: Field>(
    q: &mut [f64],
    old_slowness: &impl Field,
    new_slowness: &S,
    source: (usize, usize),
    order: Order,
    changed: &[usize],
    flags: Vec<u8>,
) -> Result<(usize, usize), Fallback> {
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
        return Err(Fallback::SourceDisc);
    }
    let n = rows * cols;
    let mut rep = Repair {
        rows,
        cols,
        div: RowCol::new(cols, n),
        h: new_slowness.cell() + 0.0,
        order,
        slowness: new_slowness,
        q,
        flags,
        tent: vec![0.0; n],
        region: 0,
        changed_q: 0,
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
    // The cells of R, from the flags (a block of 64 with none is skipped at
    // once): on a failure the accepted ones get their old Q back; else the
    // ones never accepted are cut off (+∞, as in the full march).
    let failed = done.is_err();
    for (b, block) in rep.flags.chunks(64).enumerate() {
        if block.iter().fold(0, |acc, &f| acc | f) & IN_R == 0 {
            continue;
        }
        for (i, &f) in block.iter().enumerate() {
            let k = b * 64 + i;
            if f & IN_R == 0 {
                continue;
            }
            if failed {
                if f & DONE != 0 {
                    rep.q[k] = rep.tent[k];
                }
            } else if f & DONE == 0 {
                let v = std::mem::replace(&mut rep.q[k], f64::INFINITY);
                rep.changed_q += usize::from(v.to_bits() != f64::INFINITY.to_bits());
            }
        }
    }
    done?;
    Ok((rep.region, rep.changed_q))
}

/// The cells where the slowness `old` and `new` differ bit for bit, and
/// the repair's initial flags ([`WALL`] on the obstacles of `new`).
/// Compared by blocks, which vectorizes; only the blocks that differ are
/// searched cell by cell.
pub(super) fn scan_maps(old: &[f64], new: &[f64]) -> (Vec<usize>, Vec<u8>) {
    const BLOCK: usize = 256;
    let mut changed = Vec::new();
    let mut flags = Vec::with_capacity(new.len());
    let blocks = old.chunks(BLOCK).zip(new.chunks(BLOCK));
    for (b, (o, n)) in blocks.enumerate() {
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
    (changed, flags)
}

/// [`scan_maps`] for two palette maps of the same shape: the cells whose
/// values differ bit for bit, and the repair's initial flags for `new`.
/// Where both palettes list their values in the same order (a map rebuilt
/// from the same classes), it compares the code bytes alone.
pub(super) fn scan_classes(old: &ClassGrid, new: &ClassGrid) -> (Vec<usize>, Vec<u8>) {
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
    (changed, flags)
}

/// The repair's initial flags for the new slowness `new` (see
/// [`scan_maps`]).
#[cfg(test)]
pub(super) fn wall_flags(new: &[f64]) -> Vec<u8> {
    new.iter()
        .map(|&f| if passable(f) { 0 } else { WALL })
        .collect()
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
