//! Sharing out a march (or a repair) over parts that run in parallel.

/// A view of one per-cell array that the parts of a split march or repair
/// share, each part's marcher or repair holding a copy ([`Disjoint::share`]).
///
/// The callers' parts are unions of the components of the cells not
/// accepted at the split ([`share_out`]): a part writes only cells of its
/// own, and reads only cells of its own and cells accepted before the
/// split, which no one writes any more (the march's and the repair's
/// `split` say why), so no cell is written by one thread while another
/// reads or writes it. Indices are checked against the array's length.
pub(super) struct Disjoint<'m, T> {
    ptr: *mut T,
    len: usize,
    _array: std::marker::PhantomData<&'m mut [T]>,
}

// SAFETY: see `Disjoint`: the parts touch disjoint cells (and read only
// cells that nobody writes), so moving a view to another thread creates
// no data race; the array outlives every view (`'m`).
unsafe impl<T: Send> Send for Disjoint<'_, T> {}

impl<'m, T: Copy> Disjoint<'m, T> {
    /// The view of `array`, borrowed for as long as any copy lives.
    pub(super) fn new(array: &'m mut [T]) -> Self {
        Disjoint {
            ptr: array.as_mut_ptr(),
            len: array.len(),
            _array: std::marker::PhantomData,
        }
    }

    /// Another view of the same array, for another part.
    pub(super) fn share(&self) -> Disjoint<'m, T> {
        Disjoint { ..*self }
    }

    /// The value of cell `k`.
    #[inline(always)]
    pub(super) fn get(&self, k: usize) -> T {
        assert!(k < self.len);
        // SAFETY: in bounds; no other thread writes `k` (see `Disjoint`).
        unsafe { *self.ptr.add(k) }
    }

    /// Sets cell `k`, a cell of this view's part.
    #[inline(always)]
    pub(super) fn set(&mut self, k: usize, v: T) {
        assert!(k < self.len);
        // SAFETY: in bounds; `k` is a cell of this part (see `Disjoint`).
        unsafe { *self.ptr.add(k) = v }
    }

    /// The start of the array (for prefetch hints).
    #[inline(always)]
    pub(super) fn as_ptr(&self) -> *const T {
        self.ptr.cast_const()
    }

    /// The whole array as a slice, read from several threads while no
    /// view writes: before a split's parts start.
    pub(super) fn frozen(&self) -> &[T] {
        // SAFETY: the array holds `len` initialized values and outlives
        // `'m`; while the slice lives (`&self` is borrowed) this view
        // cannot write, and the callers make the parts' views, the only
        // others, after their scan is done.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

/// A run of open cells in one row: columns `start..=end`, `open` of them
/// open (two open cells of a run are at most two columns apart).
#[derive(Clone, Copy, Debug)]
struct Run {
    start: u32,
    end: u32,
    open: u32,
}

/// The runs of the open cells of row `i` of `cols` columns.
fn runs_of_row(
    i: usize,
    cols: usize,
    open: &(impl Fn(usize, usize) -> bool + Sync),
    out: &mut Vec<Run>,
) {
    let mut current: Option<Run> = None;
    for j in 0..cols {
        if !open(i, j) {
            continue;
        }
        let j = j as u32;
        current = match current {
            // Two cells apart along a row: within the stencil's reach.
            Some(mut run) if j <= run.end + 2 => {
                run.end = j;
                run.open += 1;
                Some(run)
            }
            other => {
                out.extend(other);
                Some(Run {
                    start: j,
                    end: j,
                    open: 1,
                })
            }
        };
    }
    out.extend(current);
}

/// Union–find over the runs, by index.
fn root(parent: &mut [usize], mut a: usize) -> usize {
    while parent[a] != a {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    a
}

/// Parts of the `open` cells of a `rows × cols` grid (`open(i, j)`) that
/// can be marched apart: unions of the components of the open cells when
/// two cells one or two apart along an axis (the stencil's reach) count as
/// joined. Only the components holding one of `seeds` (open cells, as
/// `(row, column)`) are kept; they are shared out over at most `threads`
/// parts, largest first, each to the part with the fewest open cells so
/// far. Returns the part of each seed and how many parts there are, or
/// `None` when that is one part, or when the largest part would hold 7/8
/// of the cells or more (nothing gained).
///
/// One pass over the grid finds each row's runs of open cells (cells at
/// most two columns apart), then runs of rows one and two apart whose
/// column ranges overlap are joined. That joins a little more than the
/// stencil does (two runs overlapping only where one has a gap), which
/// only makes larger parts: every part is still a union of components.
pub(super) fn share_out(
    seeds: &[(usize, usize)],
    rows: usize,
    cols: usize,
    threads: usize,
    open: impl Fn(usize, usize) -> bool + Sync,
) -> Option<(Vec<usize>, usize)> {
    if threads < 2 || seeds.is_empty() || u32::try_from(cols).is_err() {
        return None;
    }
    // The rows are scanned in parallel: the pass over the grid is most
    // of the work.
    use rayon::prelude::*;
    let per_row: Vec<Vec<Run>> = (0..rows)
        .into_par_iter()
        .with_min_len(16)
        .map(|i| {
            let mut row = Vec::new();
            runs_of_row(i, cols, &open, &mut row);
            row
        })
        .collect();
    let mut runs: Vec<Run> = Vec::with_capacity(per_row.iter().map(Vec::len).sum());
    let mut first = Vec::with_capacity(rows + 1);
    for row in per_row {
        first.push(runs.len());
        runs.extend(row);
    }
    first.push(runs.len());
    let mut parent: Vec<usize> = (0..runs.len()).collect();
    for i in 0..rows {
        for d in [1, 2] {
            if i + d >= rows {
                continue;
            }
            // Two pointers over the two rows' runs, both sorted.
            let (mut a, mut b) = (first[i], first[i + d]);
            while a < first[i + 1] && b < first[i + d + 1] {
                let (ra, rb) = (runs[a], runs[b]);
                if ra.start <= rb.end && rb.start <= ra.end {
                    let (x, y) = (root(&mut parent, a), root(&mut parent, b));
                    parent[x.max(y)] = x.min(y);
                }
                if ra.end < rb.end {
                    a += 1;
                } else {
                    b += 1;
                }
            }
        }
    }
    let mut size = vec![0usize; runs.len()];
    for (r, run) in runs.iter().enumerate() {
        let top = root(&mut parent, r);
        size[top] += run.open as usize;
    }
    // The component (its root run) of each seed.
    let comp: Vec<usize> = seeds
        .iter()
        .map(|&(i, j)| {
            let row = &runs[first[i]..first[i + 1]];
            let at = row.partition_point(|r| (r.end as usize) < j);
            debug_assert!(at < row.len() && row[at].start as usize <= j);
            root(&mut parent, first[i] + at.min(row.len().saturating_sub(1)))
        })
        .collect();
    let mut comps: Vec<usize> = comp.clone();
    comps.sort_unstable();
    comps.dedup();
    let total: usize = comps.iter().map(|&c| size[c]).sum();
    let mut order = comps.clone();
    order.sort_by_key(|&c| (std::cmp::Reverse(size[c]), c));
    let mut load = vec![0usize; threads.min(comps.len())];
    let mut part_of_comp = std::collections::HashMap::with_capacity(comps.len());
    for c in order {
        let p = (0..load.len()).min_by_key(|&p| (load[p], p)).unwrap_or(0);
        part_of_comp.insert(c, p);
        load[p] += size[c];
    }
    let largest = load.iter().copied().max().unwrap_or(0);
    if load.len() < 2 || largest * 8 >= total * 7 {
        return None;
    }
    let part_of = comp.iter().map(|c| part_of_comp[c]).collect();
    Some((part_of, load.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{below, seeded};

    #[test]
    fn walls_two_thick_make_parts_and_thinner_ones_do_not() {
        // 10 × 30: open everywhere but a wall of columns 14..14+w.
        let (rows, cols) = (10, 30);
        for (w, split) in [(1, false), (2, true), (3, true)] {
            let open = |_: usize, j: usize| !(14..14 + w).contains(&j);
            let seeds = [(0, 0), (0, 29), (5, 2)];
            let got = share_out(&seeds, rows, cols, 2, open);
            if split {
                let (part_of, parts) = got.expect("two parts");
                assert_eq!(parts, 2);
                assert_eq!(part_of[0], part_of[2], "same side, same part");
                assert_ne!(part_of[0], part_of[1], "wall {w}");
            } else {
                // One cell of wall: the stencil reads across it.
                assert!(got.is_none(), "wall {w}");
            }
        }
        // The same across rows: a wall of one row joins, of two parts.
        for (w, split) in [(1, false), (2, true)] {
            let open = |i: usize, _: usize| !(4..4 + w).contains(&i);
            let got = share_out(&[(0, 3), (9, 3)], rows, cols, 2, open);
            assert_eq!(got.is_some(), split, "row wall {w}");
        }
        // One thread, or a lopsided split (a 1-column side): one part.
        let open = |_: usize, j: usize| j != 27 && j != 28;
        let seeds = [(0, 0), (0, 29)];
        assert!(share_out(&seeds, rows, cols, 1, |_, _| true).is_none());
        assert!(share_out(&seeds, rows, cols, 2, open).is_none());
    }

    #[test]
    fn parts_are_unions_of_the_stencils_components() {
        // Random grids: cells joined by the stencil (one or two apart
        // along an axis, both open) are never in different parts, checked
        // against a flood fill.
        let rng = &mut seeded(77);
        let mut split = 0;
        for case in 0..300 {
            let (rows, cols) = (1 + below(rng, 30), 1 + below(rng, 30));
            let closed = 1 + below(rng, 3);
            let grid: Vec<bool> = (0..rows * cols).map(|_| below(rng, 4) >= closed).collect();
            let open = |i: usize, j: usize| grid[i * cols + j];
            let seeds: Vec<(usize, usize)> = (0..rows * cols)
                .filter(|&k| grid[k] && below(rng, 3) == 0)
                .map(|k| (k / cols, k % cols))
                .collect();
            let Some((part_of, parts)) = share_out(&seeds, rows, cols, 3, open) else {
                continue;
            };
            split += 1;
            assert!((2..=3).contains(&parts));
            // Flood fill from each seed: every seed it reaches has its part.
            for (s, &(si, sj)) in seeds.iter().enumerate() {
                let mut seen = vec![false; rows * cols];
                let mut stack = vec![si * cols + sj];
                seen[si * cols + sj] = true;
                while let Some(k) = stack.pop() {
                    let (i, j) = (k / cols, k % cols);
                    for (di, dj) in [
                        (-1, 0),
                        (1, 0),
                        (0, -1),
                        (0, 1),
                        (-2, 0),
                        (2, 0),
                        (0, -2),
                        (0, 2),
                    ] {
                        let (a, b) = (i as i64 + di, j as i64 + dj);
                        if a < 0 || b < 0 || a >= rows as i64 || b >= cols as i64 {
                            continue;
                        }
                        let z = a as usize * cols + b as usize;
                        if grid[z] && !seen[z] {
                            seen[z] = true;
                            stack.push(z);
                        }
                    }
                }
                for (t, &(ti, tj)) in seeds.iter().enumerate() {
                    if seen[ti * cols + tj] {
                        assert_eq!(part_of[s], part_of[t], "case {case}");
                    }
                }
            }
        }
        assert!(split > 20, "{split} splits");
    }
}
