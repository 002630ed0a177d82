//! The narrow band of the fast march: an exact bucketed priority queue.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

/// Bits of a band key that hold the push count of its entry.
pub(super) const PUSH_BITS: u32 = 2;

/// Number of buckets in the band's window (see [`Band`]).
const BUCKETS: usize = 128;
/// Number of buckets in rung 0, at the same width as [`BUCKETS`] over the
/// sampled spread: rung 0 reaches this many spreads ahead, so that the
/// front's pushes mostly land in its buckets, not in `overflow`.
const R0_BUCKETS: usize = 4 * BUCKETS;
/// A bucket of more entries than this (of different values), or as many
/// entries pushed below the band's cursor, are spread over a finer window.
const SPLIT: usize = 128;
/// Entries sampled to size the band's window.
const SAMPLE: usize = 64;
/// Entries more than this many window widths above the window's origin wait
/// in the band's `far` lists.
const FAR_WINDOWS: f64 = 16.0;
/// The band's `far` entries are grouped by the top bits of
/// [`ordered_bits`]: sign, exponent and the top 3 mantissa bits, 8 groups a
/// binade.
const FAR_SHIFT: u32 = 49;

/// The `far` group of value `q` (the groups are ordered as the values).
#[inline]
fn far_group(q: f64) -> u64 {
    ordered_bits(q) >> FAR_SHIFT
}

/// The largest value of `far` group `g` (in [`f64::total_cmp`]'s order).
#[inline]
fn far_group_top(g: u64) -> f64 {
    from_ordered_bits(((g + 1) << FAR_SHIFT).wrapping_sub(1))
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
pub(super) struct BandKey(pub(super) u128);

impl BandKey {
    /// The key of the `pushes`-th entry (mod 4) of cell `idx` at value `q`.
    #[inline]
    pub(super) fn new(q: f64, idx: usize, pushes: u8) -> Self {
        let low = ((idx as u64) << PUSH_BITS) | u64::from(pushes);
        BandKey((u128::from(ordered_bits(q)) << 64) | u128::from(low))
    }

    /// The value Q.
    #[inline]
    pub(super) fn q(self) -> f64 {
        from_ordered_bits((self.0 >> 64) as u64)
    }

    /// The cell index.
    #[inline]
    pub(super) fn idx(self) -> usize {
        (self.0 as u64 >> PUSH_BITS) as usize
    }

    /// The push count the entry was made with.
    #[inline]
    pub(super) fn pushes(self) -> u8 {
        (self.0 as u64 & ((1 << PUSH_BITS) - 1)) as u8
    }
}

/// One level of the band's bucket ladder: [`BUCKETS`] unsorted buckets over
/// a range of values, value `q` in bucket `⌊(q − t0) · inv_delta⌋`.
#[derive(Debug)]
struct Rung {
    /// The buckets.
    buckets: Vec<Vec<BandKey>>,
    /// The next bucket to move on (into `near`, or into a finer rung).
    cursor: u32,
    /// Value at the lower edge of bucket 0.
    t0: f64,
    /// Buckets per unit of value.
    inv_delta: f64,
}

impl Rung {
    /// A rung of `n` buckets, all used up.
    fn used_up(n: usize) -> Self {
        Rung {
            buckets: vec![Vec::new(); n],
            cursor: n as u32,
            t0: f64::NEG_INFINITY,
            inv_delta: 1.0,
        }
    }

    /// Sets the rung over values from `min` on, `inv_delta` buckets a unit
    /// (for a spread of `spread`), cursor at bucket 0.
    fn reset(&mut self, min: f64, spread: f64) {
        self.t0 = min;
        self.cursor = 0;
        let inv = BUCKETS as f64 / spread;
        // Only ties at `min` (or infinite values, or a spread so small that
        // its inverse overflows): bucket 0 takes the ties.
        self.inv_delta = if spread > 0.0 && spread.is_finite() && inv.is_finite() {
            inv
        } else {
            f64::MAX
        };
    }
}

/// The narrow band: an exact min-priority queue of [`BandKey`]s with lazy
/// deletion (a cell whose value changes is pushed again; stale entries are
/// recognised by the `live` test the caller passes to [`Band::pop`]).
///
/// A binary heap over the whole band spends most of the solve sifting
/// entries, half of them stale. Here entries wait in unsorted vectors and
/// only the smallest few dozen are ever sorted (a ladder queue, as in Tang,
/// Goh & Thng, "Ladder queue", ACM TOMACS 2005):
/// - `near` and `below`: every entry below the finest rung's cursor — the
///   last bucket moved in, sorted, and the few entries pushed below the
///   cursor since, in a small heap;
/// - `rungs[depth − 1]`, …, `rungs[0]`: the ladder, each rung
///   [`BUCKETS`] unsorted buckets of equal width ([`R0_BUCKETS`] for rung
///   0, which holds nothing above `t_far`); rung `r + 1` spreads the one
///   bucket of
///   rung `r` just below its cursor (or, made from `near` and `below`,
///   everything below it) over buckets of its own, the last of which takes
///   every value of that range above the others;
/// - `overflow`: unsorted, every entry beyond rung 0 up to `t_far`;
/// - `far`: every entry above `t_far` (say, land cells while the front is
///   still on water), in unsorted groups by value range (a few per binade,
///   see [`FAR_SHIFT`]), each left alone until everything below it is
///   popped.
///
/// A value goes down the ladder from rung 0 while it falls below a rung's
/// cursor. The bucket numbers are compositions of correctly rounded
/// monotone operations, so they never decrease with `q`: every entry in
/// `near` and `below` is below every entry elsewhere, each rung's buckets
/// below its parent's from the cursor on, and so on down the list, which
/// makes popping the smaller of their fronts exact (ties in Q are ordered by
/// index, as equal values always share a place). When both are empty the
/// finest rung's next non-empty bucket moves in — or, if it holds more than
/// [`SPLIT`] entries of different values, becomes a finer rung over its own
/// range (as do `near` and `below` when that many entries are pushed below
/// the cursor); a used-up rung is dropped, and a rung whose last bucket
/// becomes a finer rung is replaced by it (it takes nothing any more:
/// kept, a chain of such spreads stacked a level each, and every push
/// below rung 0 went through them all). When rung 0 is used up it is
/// rebuilt over `overflow` (or, when that is empty too, over the lowest
/// group of `far`, `t_far` then that group's top): origin at the smallest
/// live entry, [`BUCKETS`] buckets up to about the 7/8 quantile of the
/// rest (so that rung 0 reaches [`R0_BUCKETS`]` / `[`BUCKETS`] times as
/// far), `t_far` [`FAR_WINDOWS`] widths above the origin. Every value above
/// `t_far` goes to `far`, wherever its bucket would be. No entry ever
/// goes back up the ladder. Rungs only affect speed, never the order of the
/// pops.
#[derive(Debug)]
pub(super) struct Band {
    /// The entries of the last bucket moved in, sorted, largest first.
    near: Vec<BandKey>,
    /// Entries pushed below the finest rung's cursor since (a heap: they are
    /// few, unless the rung is too coarse, which a finer rung then spreads).
    below: BinaryHeap<Reverse<BandKey>>,
    /// The ladder: `rungs[..depth]` are in use, the rest keep their storage.
    rungs: Vec<Rung>,
    /// Number of rungs in use (at least 1).
    depth: usize,
    /// Entries beyond rung 0, up to `t_far`.
    overflow: Vec<BandKey>,
    /// Entries above `t_far`, by [`far_group`].
    far: BTreeMap<u64, Vec<BandKey>>,
    /// Every entry above this value is in `far`, every other one below.
    t_far: f64,
    /// Spare storage reused by [`Band::window`].
    spare: Vec<BandKey>,
}

impl Default for Band {
    /// An empty band whose rung 0 is used up, so that every entry goes to
    /// `overflow` until the first pop builds it.
    fn default() -> Self {
        Band {
            near: Vec::new(),
            below: BinaryHeap::new(),
            rungs: vec![Rung::used_up(R0_BUCKETS)],
            depth: 1,
            overflow: Vec::new(),
            far: BTreeMap::new(),
            t_far: f64::INFINITY,
            spare: Vec::new(),
        }
    }
}

impl Band {
    /// Every entry of the band (stale ones included), in no order.
    pub(super) fn into_keys(self) -> Vec<BandKey> {
        let mut keys = self.near;
        keys.extend(self.below.into_iter().map(|r| r.0));
        for rung in self.rungs {
            keys.extend(rung.buckets.into_iter().flatten());
        }
        keys.extend(self.overflow);
        keys.extend(self.far.into_values().flatten());
        keys
    }

    /// How many rungs are in use (for the tests).
    #[cfg(test)]
    pub(super) fn depth(&self) -> usize {
        self.depth
    }

    /// Inserts `key`, of value `q`, where its value belongs.
    #[inline(always)]
    pub(super) fn push(&mut self, key: BandKey, q: f64) {
        let r0 = &mut self.rungs[0];
        let x = (q - r0.t0) * r0.inv_delta;
        if x >= f64::from(r0.cursor) {
            // Rung 0 may reach past t_far: what lies above goes to `far`.
            if x < R0_BUCKETS as f64 && q <= self.t_far {
                // 0 ≤ cursor ≤ x < R0_BUCKETS, where truncation is ⌊x⌋.
                r0.buckets[x as usize].push(key);
            } else if q > self.t_far {
                self.far_push(key, q);
            } else {
                self.overflow.push(key);
            }
        } else {
            self.push_lower(key, q);
        }
    }

    /// [`Band::push`] of a value below rung 0's cursor (or NaN): down the
    /// ladder, or into `below`.
    #[inline]
    fn push_lower(&mut self, key: BandKey, q: f64) {
        if q > self.t_far {
            // Rung 0 may reach past t_far, and a bucket spread over a finer
            // rung reaches to its end.
            self.far_push(key, q);
            return;
        }
        for rung in &mut self.rungs[1..self.depth] {
            let x = (q - rung.t0) * rung.inv_delta;
            // (A used-up rung, not dropped yet, takes nothing.)
            if x >= f64::from(rung.cursor) && (rung.cursor as usize) < BUCKETS {
                // The last bucket takes the rest of the rung's range.
                let b = if x < BUCKETS as f64 {
                    x as usize
                } else {
                    BUCKETS - 1
                };
                rung.buckets[b].push(key);
                return;
            }
        }
        // Below the finest rung's cursor (rare once the rung is fine enough:
        // the front seldom pushes below its own bucket), or NaN: q and t0
        // the same infinity (an extreme of the band); `near` orders them
        // exactly.
        let spread = self.below.peek().is_some_and(|m| {
            let lo = m.0.q();
            lo.is_finite() && lo < q
        });
        if self.below.len() >= SPLIT && spread {
            // The finest rung is too coarse for this part of the band.
            let mut items = std::mem::take(&mut self.near);
            items.extend(self.below.drain().map(|r| r.0));
            items.push(key);
            self.spawn(items);
        } else {
            self.below.push(Reverse(key));
        }
    }

    /// Removes and returns the smallest entry, dropping on the way stale
    /// entries that `live` rejects; `None` when nothing live is left.
    /// Entries in `near` are returned without the test, so the caller must
    /// test the result as well.
    #[inline]
    pub(super) fn pop(&mut self, live: impl Fn(BandKey) -> bool) -> Option<BandKey> {
        loop {
            match (self.near.last(), self.below.peek()) {
                (Some(&a), Some(&Reverse(b))) if b < a => return self.below.pop().map(|r| r.0),
                (Some(_), _) => return self.near.pop(),
                (None, Some(_)) => return self.below.pop().map(|r| r.0),
                (None, None) => {}
            }
            if !self.advance(&live) {
                return None;
            }
        }
    }

    /// The entry `d` places after the next one that [`Band::pop`] returns,
    /// as far as known now (it may be stale, and pushes may come before
    /// it): a hint for prefetching.
    #[inline(always)]
    pub(super) fn ahead(&self, d: usize) -> Option<BandKey> {
        let n = self.near.len();
        if n > d {
            Some(self.near[n - 1 - d])
        } else {
            None
        }
    }

    /// With `near` and `below` empty: moves the finest rung's next bucket
    /// into `near` or into a finer rung, drops a used-up rung, or rebuilds
    /// rung 0 when that is used up; false when no live entry is left.
    #[inline]
    fn advance(&mut self, live: &impl Fn(BandKey) -> bool) -> bool {
        let rung = &mut self.rungs[self.depth - 1];
        let n = rung.buckets.len();
        while (rung.cursor as usize) < n && rung.buckets[rung.cursor as usize].is_empty() {
            rung.cursor += 1;
        }
        if let Some(bucket) = rung.buckets.get_mut(rung.cursor as usize) {
            rung.cursor += 1;
            let last = rung.cursor as usize == n;
            bucket.retain(|&k| live(k));
            if bucket.len() > SPLIT && spans_values(bucket) {
                // Too coarse a rung: a finer one over this bucket. When it
                // is the rung's last bucket, the rung is used up (it takes
                // nothing any more) and the finer one takes its place
                // (rung 0 stays: it is rebuilt over `overflow`).
                let items = std::mem::take(bucket);
                if last && self.depth > 1 {
                    self.depth -= 1;
                }
                self.spawn(items);
            } else {
                self.near.append(bucket);
                self.near.sort_unstable_by(|a, b| b.cmp(a));
            }
            return true;
        }
        if self.depth > 1 {
            self.depth -= 1;
            return true;
        }
        self.overflow.retain(|&k| live(k));
        if self.overflow.is_empty() && !self.next_far_group(live) {
            return false;
        }
        let items = std::mem::replace(&mut self.overflow, std::mem::take(&mut self.spare));
        self.window(items);
        true
    }

    /// Inserts `key`, of value `q` above `t_far`, into its `far` group.
    #[cold]
    fn far_push(&mut self, key: BandKey, q: f64) {
        self.far.entry(far_group(q)).or_default().push(key);
    }

    /// With every entry of the band in `far`: moves the live entries of its
    /// lowest group that has any into `overflow` and raises `t_far` to that
    /// group's top; false when no live entry is left.
    #[cold]
    fn next_far_group(&mut self, live: &impl Fn(BandKey) -> bool) -> bool {
        while let Some((g, mut group)) = self.far.pop_first() {
            group.retain(|&k| live(k));
            if !group.is_empty() {
                let empty = std::mem::replace(&mut self.overflow, group);
                if empty.capacity() > self.spare.capacity() {
                    self.spare = empty;
                }
                self.t_far = if self.far.is_empty() {
                    f64::INFINITY
                } else {
                    far_group_top(g)
                };
                return true;
            }
        }
        false
    }

    /// Adds a finer rung below the finest one over `items` (non-empty, of
    /// at least two values, the smallest finite), every entry below that
    /// rung's cursor: from their smallest value to their largest finite
    /// one, the last bucket taking the rest.
    #[cold]
    fn spawn(&mut self, items: Vec<BandKey>) {
        let (lo, hi) = items
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), k| {
                let q = k.q();
                (lo.min(q), if q.is_finite() { hi.max(q) } else { hi })
            });
        if self.rungs.len() == self.depth {
            self.rungs.push(Rung::used_up(BUCKETS));
        }
        let rung = &mut self.rungs[self.depth];
        self.depth += 1;
        rung.reset(lo, hi - lo);
        let mut items = items;
        for key in items.drain(..) {
            // q ≥ t0, so 0 ≤ x (NaN only for q = t0 = ±∞, never here).
            let x = (key.q() - rung.t0) * rung.inv_delta;
            let b = if x < BUCKETS as f64 {
                x as usize
            } else {
                BUCKETS - 1
            };
            rung.buckets[b].push(key);
        }
        if items.capacity() > self.spare.capacity() {
            self.spare = items;
        }
    }

    /// Rebuilds rung 0 (the only one, used up) over `items`, entries below
    /// every other entry of the band (`near` and `below` are empty, and
    /// `overflow` too): origin at its smallest value, [`BUCKETS`] buckets up
    /// to about its 7/8 quantile (and as wide beyond, up to [`R0_BUCKETS`]),
    /// and lowers `t_far` to [`FAR_WINDOWS`] such widths above the origin.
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
        self.rungs[0].reset(min, spread);
        if spread > 0.0 && spread.is_finite() {
            self.t_far = self.t_far.min(min + FAR_WINDOWS * spread);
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
