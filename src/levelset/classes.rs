//! The slowness a march reads ([`Field`]: an f64 grid or a one-byte
//! [`ClassGrid`]), and the level set's record of the slowness it was marched
//! on.

use crate::grid::{ClassGrid, Grid};

/// A slowness map the marches read: a `Grid<f64>` or a [`ClassGrid`].
pub(super) trait Field {
    fn rows(&self) -> usize;
    fn cols(&self) -> usize;
    fn cell(&self) -> f64;
    /// The slowness of cell `k` (row major).
    fn at(&self, k: usize) -> f64;
    /// The address of cell `k`'s storage, for a prefetch hint.
    fn addr(&self, k: usize) -> *const u8;
    /// The slowness of the cells of row `i`.
    fn row(&self, i: usize) -> impl Iterator<Item = f64> + '_;
    /// The smallest and the largest passable slowness (`(+∞, −∞)` when no
    /// cell is passable).
    fn passable_range(&self) -> (f64, f64);
}

/// The smallest and the largest of the passable `values` (`(+∞, −∞)`
/// when none is), in lanes that vectorize: a comparison, not
/// [`f64::min`] (no operand is NaN), and no filter. In the update's scan
/// of the maps, a filter and a fold over one accumulator made the island
/// benchmark's update 7–11 % slower (criterion medians, alternated runs).
pub(super) fn passable_range(values: &[f64]) -> (f64, f64) {
    const LANES: usize = 8;
    let (mut los, mut his) = ([f64::INFINITY; LANES], [f64::NEG_INFINITY; LANES]);
    let mut lane = |l: usize, f: f64| {
        let (a, z) = if super::passable(f) {
            (f, f)
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        };
        los[l] = if a < los[l] { a } else { los[l] };
        his[l] = if z > his[l] { z } else { his[l] };
    };
    let chunks = values.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for (l, &f) in c.iter().enumerate() {
            lane(l, f);
        }
    }
    for (l, &f) in rest.iter().enumerate() {
        lane(l, f);
    }
    let lo = los
        .iter()
        .fold(f64::INFINITY, |a, &b| if b < a { b } else { a });
    let hi = his
        .iter()
        .fold(f64::NEG_INFINITY, |a, &b| if b > a { b } else { a });
    (lo, hi)
}

impl Field for Grid<f64> {
    #[inline(always)]
    fn rows(&self) -> usize {
        Grid::rows(self)
    }
    #[inline(always)]
    fn cols(&self) -> usize {
        Grid::cols(self)
    }
    #[inline(always)]
    fn cell(&self) -> f64 {
        Grid::cell(self)
    }
    #[inline(always)]
    fn at(&self, k: usize) -> f64 {
        self.data()[k]
    }
    #[inline(always)]
    fn addr(&self, k: usize) -> *const u8 {
        self.data().as_ptr().wrapping_add(k).cast()
    }
    #[inline(always)]
    fn row(&self, i: usize) -> impl Iterator<Item = f64> + '_ {
        let c = Grid::cols(self);
        self.data()[i * c..(i + 1) * c].iter().copied()
    }
    fn passable_range(&self) -> (f64, f64) {
        passable_range(self.data())
    }
}

impl Field for ClassGrid {
    #[inline(always)]
    fn rows(&self) -> usize {
        ClassGrid::rows(self)
    }
    #[inline(always)]
    fn cols(&self) -> usize {
        ClassGrid::cols(self)
    }
    #[inline(always)]
    fn cell(&self) -> f64 {
        ClassGrid::cell(self)
    }
    #[inline(always)]
    fn at(&self, k: usize) -> f64 {
        self.get(k)
    }
    #[inline(always)]
    fn addr(&self, k: usize) -> *const u8 {
        self.codes().as_ptr().wrapping_add(k)
    }
    #[inline(always)]
    fn row(&self, i: usize) -> impl Iterator<Item = f64> + '_ {
        let c = ClassGrid::cols(self);
        self.codes()[i * c..(i + 1) * c]
            .iter()
            .map(|&code| self.value(code))
    }
    fn passable_range(&self) -> (f64, f64) {
        // The palette lists the map's values (and nothing else).
        passable_range(self.values())
    }
}

/// The slowness a [`LevelSet`](super::LevelSet) was computed on, kept to
/// check an update's `old_slowness` ([`Fallback::OldMap`](super::Fallback)),
/// to find the cells an update changed, and to tell the risk classes apart
/// when sampling (a corner of another slowness than the sampled cell's is
/// extrapolated, not blended).
///
/// A palette ([`ClassGrid`]) keeps the map exactly, one byte a cell. Only a
/// slowness of more than 256 distinct values (one read from a `.npy`)
/// falls back to an f32 copy, four bytes a cell, compared as f32.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Classes {
    /// The map, exactly.
    Palette(ClassGrid),
    /// Each cell's value rounded to f32.
    F32(Vec<f32>),
}

impl Classes {
    /// The record of `slowness`.
    pub(super) fn of(slowness: &Grid<f64>) -> Classes {
        match ClassGrid::of(slowness) {
            Some(c) => Classes::Palette(c),
            None => Classes::F32(slowness.data().iter().map(|&f| f as f32).collect()),
        }
    }

    /// A key of cell `k`'s class: equal for two cells exactly when their
    /// recorded values are (bit for bit, or as f32).
    #[inline]
    pub(super) fn key(&self, k: usize) -> u32 {
        match self {
            // A palette's values are distinct.
            Classes::Palette(c) => u32::from(c.codes()[k]),
            Classes::F32(v) => v[k].to_bits(),
        }
    }

    /// True when `slowness` is the recorded map (exactly; as f32 for the
    /// fallback).
    #[cfg(test)]
    pub(super) fn matches(&self, slowness: &[f64]) -> bool {
        self.len() == slowness.len() && self.matches_from(0, slowness)
    }

    /// How many cells the record holds.
    pub(super) fn len(&self) -> usize {
        match self {
            Classes::Palette(c) => c.len(),
            Classes::F32(v) => v.len(),
        }
    }

    /// True when `slowness` is the recorded map's cells from `start` on
    /// (exactly; as f32 for the fallback; false when the record ends before
    /// them).
    pub(super) fn matches_from(&self, start: usize, slowness: &[f64]) -> bool {
        let end = start + slowness.len();
        match self {
            // Folded, not `all`: no branch a cell, which vectorizes.
            Classes::Palette(c) => c.codes().get(start..end).is_some_and(|codes| {
                codes.iter().zip(slowness).fold(true, |same, (&code, f)| {
                    same & (c.value(code).to_bits() == f.to_bits())
                })
            }),
            Classes::F32(v) => v.get(start..end).is_some_and(|v| {
                v.iter().zip(slowness).fold(true, |same, (a, &f)| {
                    same & (a.to_bits() == (f as f32).to_bits())
                })
            }),
        }
    }

    /// Records the values of `new` at the cells `changed` (the rest of the
    /// map unchanged). Returns false, with the record partly updated, when
    /// it cannot: an f32 copy, or a palette that would outgrow 256 values;
    /// the caller then makes the record afresh ([`Classes::of`]), so that
    /// an updated record always reads as the fresh one would (a palette
    /// exactly when the map has at most 256 values).
    pub(super) fn set_all(&mut self, changed: &[usize], new: &[f64]) -> bool {
        let Classes::Palette(c) = self else {
            return false;
        };
        for &k in changed {
            let Some(code) = c.code_of(new[k]) else {
                return false;
            };
            c.codes_mut()[k] = code;
        }
        true
    }

    /// The recorded map as a grid, when it is exact (a palette).
    pub(super) fn grid(&self) -> Option<Grid<f64>> {
        match self {
            Classes::Palette(c) => Some(c.to_grid()),
            Classes::F32(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: &[f64]) -> Grid<f64> {
        Grid::from_vec(1, v.len(), 1.0, v.to_vec()).unwrap()
    }

    #[test]
    fn a_palette_is_exact_and_falls_back_to_f32_past_256_values() {
        let few = [1.0, 1.0 + 1e-12, 2001.0, 1.0, f64::INFINITY, 1.0 + 1e-12];
        let c = Classes::of(&row(&few));
        assert!(matches!(c, Classes::Palette { .. }));
        assert!(c.matches(&few));
        // 1 and 1 + 1e-12 are the same f32 but different classes here.
        assert_ne!(c.key(0), c.key(1));
        assert_eq!(c.key(1), c.key(5));
        let mut other = few;
        other[1] = 1.0;
        assert!(!c.matches(&other));
        assert_eq!(c.grid().unwrap().data(), &few);
        let mut d = c.clone();
        let mut want = few;
        want[2] = 7.5;
        assert!(d.set_all(&[2], &want));
        assert!(d.matches(&want) && !d.matches(&few));
        // Equal to the record made afresh, whatever the palette's order.
        assert_eq!(d, Classes::of(&row(&want)));
        assert_ne!(d, c);

        let many: Vec<f64> = (0..300).map(|k| 1.0 + k as f64).collect();
        let m = Classes::of(&row(&many));
        assert!(matches!(m, Classes::F32(_)));
        assert!(m.matches(&many));
        assert!(m.grid().is_none());
        // A full palette given a new value cannot take it (the caller makes
        // the record afresh); an f32 copy never updates in place.
        let full: Vec<f64> = (0..256).map(|k| k as f64).collect();
        let mut p = Classes::of(&row(&full));
        assert!(matches!(p, Classes::Palette { .. }));
        let mut want = full.clone();
        want[0] = 1000.5;
        assert!(!p.set_all(&[0], &want));
        assert!(Classes::of(&row(&want)).matches(&want));
        assert!(!Classes::of(&row(&many)).set_all(&[0], &many));
    }

    #[test]
    fn a_class_grid_reads_back_its_map_bit_for_bit() {
        // −0 and +0, NaN and the infinities are distinct values.
        let v = [0.0, -0.0, f64::NAN, f64::INFINITY, 1.5, -0.0, 1.5, 3.0];
        let g = Grid::from_vec(2, 4, 0.25, v.to_vec()).unwrap();
        let c = ClassGrid::of(&g).unwrap();
        assert_eq!(c.classes(), 6);
        for (k, f) in v.iter().enumerate() {
            assert_eq!(c.get(k).to_bits(), f.to_bits(), "cell {k}");
            assert_eq!(Field::at(&c, k).to_bits(), f.to_bits());
        }
        assert_eq!((c.rows(), c.cols(), c.cell()), (2, 4, 0.25));
        let back = c.to_grid();
        assert!(back
            .data()
            .iter()
            .zip(&v)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        // Equal whatever the palette's order; unequal on one cell's bits.
        let rev = ClassGrid::from_fn(2, 4, 0.25, |k| v[7 - k]).unwrap();
        let same = ClassGrid::from_fn(2, 4, 0.25, |k| v[k]).unwrap();
        assert_eq!(c, same);
        assert_ne!(c, rev);
        let mut w = v;
        w[0] = -0.0;
        assert_ne!(
            c,
            ClassGrid::of(&Grid::from_vec(2, 4, 0.25, w.to_vec()).unwrap()).unwrap()
        );
    }
}
