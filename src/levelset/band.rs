//! The narrow band of the fast march: an exact bucketed priority queue.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Bits of a band key that hold the push count of its entry.
pub(super) const PUSH_BITS: u32 = 2;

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
pub(super) struct Band {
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
    pub(super) fn push(&mut self, key: BandKey, q: f64) {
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
    pub(super) fn pop(&mut self, live: impl Fn(BandKey) -> bool) -> Option<BandKey> {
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
    pub(super) fn peek(&mut self, live: impl Fn(BandKey) -> bool) -> Option<BandKey> {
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
