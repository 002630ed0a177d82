//! The level set's record of the slowness it was marched on, one byte a
//! cell.

use crate::grid::Grid;

/// Distinct slowness values a palette holds.
const PALETTE: usize = 256;

/// The slowness a [`LevelSet`](super::LevelSet) was computed on, kept to
/// check an update's `old_slowness` ([`Fallback::OldMap`](super::Fallback))
/// and to tell the risk classes apart when sampling (a corner of another
/// slowness than the sampled cell's is extrapolated, not blended).
///
/// A planner's slowness takes a handful of values (water, the near-land
/// band, land): they are kept exactly, as a palette and one byte a cell.
/// Only a slowness of more than 256 distinct values (one read from a
/// `.npy`) falls back to an f32 copy, four bytes a cell, compared as f32.
#[derive(Clone, Debug)]
pub(super) enum Classes {
    /// Every cell's value is `values[codes[k]]`, bit for bit.
    Palette { codes: Vec<u8>, values: Vec<f64> },
    /// Each cell's value rounded to f32.
    F32(Vec<f32>),
}

impl PartialEq for Classes {
    /// The same map recorded: every cell's value equal bit for bit (a
    /// palette's order and unused entries do not matter).
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (
                Classes::Palette {
                    codes: a,
                    values: va,
                },
                Classes::Palette {
                    codes: b,
                    values: vb,
                },
            ) => {
                a.len() == b.len()
                    && a.iter()
                        .zip(b)
                        .all(|(&x, &y)| va[x as usize].to_bits() == vb[y as usize].to_bits())
            }
            (Classes::F32(a), Classes::F32(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
            }
            _ => false,
        }
    }
}

impl Classes {
    /// The record of `slowness`.
    pub(super) fn of(slowness: &[f64]) -> Classes {
        let mut values: Vec<f64> = Vec::new();
        let mut codes = Vec::with_capacity(slowness.len());
        let mut last = 0usize;
        for &f in slowness {
            let code = if values.get(last).is_some_and(|v| v.to_bits() == f.to_bits()) {
                last
            } else if let Some(i) = values.iter().position(|v| v.to_bits() == f.to_bits()) {
                i
            } else if values.len() < PALETTE {
                values.push(f);
                values.len() - 1
            } else {
                return Classes::F32(slowness.iter().map(|&f| f as f32).collect());
            };
            last = code;
            codes.push(code as u8);
        }
        Classes::Palette { codes, values }
    }

    /// A key of cell `k`'s class: equal for two cells exactly when their
    /// recorded values are (bit for bit, or as f32).
    #[inline]
    pub(super) fn key(&self, k: usize) -> u32 {
        match self {
            Classes::Palette { codes, .. } => u32::from(codes[k]),
            Classes::F32(v) => v[k].to_bits(),
        }
    }

    /// True when `slowness` is the recorded map (exactly; as f32 for the
    /// fallback).
    pub(super) fn matches(&self, slowness: &[f64]) -> bool {
        match self {
            Classes::Palette { codes, values } => {
                codes.len() == slowness.len()
                    && codes
                        .iter()
                        .zip(slowness)
                        .all(|(&c, f)| values[c as usize].to_bits() == f.to_bits())
            }
            Classes::F32(v) => {
                v.len() == slowness.len()
                    && v.iter()
                        .zip(slowness)
                        .all(|(a, &f)| a.to_bits() == (f as f32).to_bits())
            }
        }
    }

    /// Records the values of `new` at the cells `changed` (the rest of the
    /// map unchanged). Returns false, with the record partly updated, when
    /// it cannot: an f32 copy, or a palette that would outgrow 256 values;
    /// the caller then makes the record afresh ([`Classes::of`]), so that
    /// an updated record always reads as the fresh one would (a palette
    /// exactly when the map has at most 256 values).
    pub(super) fn set_all(&mut self, changed: &[usize], new: &[f64]) -> bool {
        let Classes::Palette { codes, values } = self else {
            return false;
        };
        for &k in changed {
            let f = new[k];
            let code = match values.iter().position(|v| v.to_bits() == f.to_bits()) {
                Some(i) => i,
                None if values.len() < PALETTE => {
                    values.push(f);
                    values.len() - 1
                }
                None => return false,
            };
            codes[k] = code as u8;
        }
        true
    }

    /// The recorded map as a grid, when it is exact (a palette).
    pub(super) fn grid(&self, rows: usize, cols: usize, cell: f64) -> Option<Grid<f64>> {
        match self {
            Classes::Palette { codes, values } => {
                let data = codes.iter().map(|&c| values[c as usize]).collect();
                Grid::from_vec(rows, cols, cell, data)
            }
            Classes::F32(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_palette_is_exact_and_falls_back_to_f32_past_256_values() {
        let few = [1.0, 1.0 + 1e-12, 2001.0, 1.0, f64::INFINITY, 1.0 + 1e-12];
        let c = Classes::of(&few);
        assert!(matches!(c, Classes::Palette { .. }));
        assert!(c.matches(&few));
        // 1 and 1 + 1e-12 are the same f32 but different classes here.
        assert_ne!(c.key(0), c.key(1));
        assert_eq!(c.key(1), c.key(5));
        let mut other = few;
        other[1] = 1.0;
        assert!(!c.matches(&other));
        assert_eq!(c.grid(2, 3, 1.0).unwrap().data(), &few);
        let mut d = c.clone();
        let mut want = few;
        want[2] = 7.5;
        assert!(d.set_all(&[2], &want));
        assert!(d.matches(&want) && !d.matches(&few));
        // Equal to the record made afresh, whatever the palette's order.
        assert_eq!(d, Classes::of(&want));
        assert_ne!(d, c);

        let many: Vec<f64> = (0..300).map(|k| 1.0 + k as f64).collect();
        let m = Classes::of(&many);
        assert!(matches!(m, Classes::F32(_)));
        assert!(m.matches(&many));
        assert!(m.grid(1, 300, 1.0).is_none());
        // A full palette given a new value cannot take it (the caller makes
        // the record afresh); an f32 copy never updates in place.
        let full: Vec<f64> = (0..256).map(|k| k as f64).collect();
        let mut p = Classes::of(&full);
        assert!(matches!(p, Classes::Palette { .. }));
        let mut want = full.clone();
        want[0] = 1000.5;
        assert!(!p.set_all(&[0], &want));
        assert!(Classes::of(&want).matches(&want));
        assert!(!Classes::of(&many).set_all(&[0], &many));
    }
}
