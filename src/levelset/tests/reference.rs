//! The textbook fast marcher the optimized one is tested against.

use std::collections::BinaryHeap;

use crate::grid::Grid;

use crate::levelset::march::SOURCE_INIT_RADIUS;
use crate::levelset::{passable, Order};

/// The textbook marcher (a binary heap with lazy deletion over the
/// row-major grid, explicit bounds and state tests): the specification
/// the optimized [`fast_marching`] must match bit for bit.
pub(super) fn reference_marching(
    slowness: &Grid<f64>,
    source: (usize, usize),
    order: Order,
) -> Grid<f64> {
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
    let relax_around = |q: &mut Vec<f64>, acc: &[bool], heap: &mut BinaryHeap<Entry>, k: usize| {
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
