//! Dempster–Shafer occupancy over the frame of discernment {land, water}.
//!
//! Every cell carries a basic belief assignment [`Mass`]: `m({land})`,
//! `m({water})` and `m({land, water})` (ignorance, called `unknown`). The prior
//! map from imagery seeds the masses, laser evidence is combined with
//! Dempster's rule ([`combine`]) and a cell is classified as land when its
//! pignistic probability of land ([`Mass::p_land`]) exceeds ½.

use crate::grid::{Grid, Land, LandMask};

/// A basic belief assignment on {land, water}; the three masses sum to 1.
///
/// The fields are public for reading; build values with [`Mass::new`] (or
/// [`Mass::VACUOUS`]) so the invariant holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mass {
    /// `m({land})`.
    pub land: f32,
    /// `m({water})`.
    pub water: f32,
    /// `m({land, water})`: mass committed to neither hypothesis.
    pub unknown: f32,
}

/// Slack allowed on `land + water ≤ 1` in [`Mass::new`], so that masses read
/// back from an f32 computation (whose sum may be 1 + a few ulp) validate.
const SUM_SLACK: f32 = 1e-6;

impl Mass {
    /// Total ignorance: all mass on `{land, water}`. The identity of [`combine`].
    pub const VACUOUS: Mass = Mass {
        land: 0.0,
        water: 0.0,
        unknown: 1.0,
    };

    /// A mass with `m({land}) = land`, `m({water}) = water` and the rest on
    /// ignorance; `None` unless both are finite, in `[0, 1]` and sum to at most 1
    /// (up to 1e-6 of f32 slack, which is removed by rescaling).
    ///
    /// ```
    /// use rhplan::map::belief::Mass;
    /// let m = Mass::new(0.6, 0.1).unwrap();
    /// assert!((m.unknown - 0.3).abs() < 1e-6);
    /// assert!(Mass::new(0.7, 0.4).is_none());
    /// assert!(Mass::new(-0.1, 0.4).is_none());
    /// ```
    pub fn new(land: f32, water: f32) -> Option<Mass> {
        let unit = |x: f32| x.is_finite() && (0.0..=1.0).contains(&x);
        if !unit(land) || !unit(water) || land + water > 1.0 + SUM_SLACK {
            return None;
        }
        let sum = land + water;
        if sum > 1.0 {
            return Some(Mass {
                land: land / sum,
                water: water / sum,
                unknown: 0.0,
            });
        }
        Some(Mass {
            land,
            water,
            unknown: 1.0 - sum,
        })
    }

    /// Pignistic probability of land: `m({land}) + m({land, water}) / 2`.
    ///
    /// ```
    /// use rhplan::map::belief::Mass;
    /// assert_eq!(Mass::VACUOUS.p_land(), 0.5);
    /// assert!((Mass::new(0.6, 0.0).unwrap().p_land() - 0.8).abs() < 1e-6);
    /// ```
    pub fn p_land(&self) -> f32 {
        self.land + 0.5 * self.unknown
    }
}

/// The conflict `K = m_a(land)·m_b(water) + m_a(water)·m_b(land)` between two
/// masses: the product mass that falls on the empty set.
///
/// ```
/// use rhplan::map::belief::{conflict, Mass};
/// let k = conflict(Mass::new(0.9, 0.0).unwrap(), Mass::new(0.0, 0.9).unwrap());
/// assert!((k - 0.81).abs() < 1e-6);
/// ```
pub fn conflict(a: Mass, b: Mass) -> f64 {
    a.land as f64 * b.water as f64 + a.water as f64 * b.land as f64
}

/// Dempster's rule of combination with conflict normalization.
///
/// The conjunctive products are computed in f64 and divided by the non-conflicting
/// mass (their sum, which is `1 − K` for valid inputs), then rounded to f32, so
/// the result sums to 1 within f32 rounding however many times it is reapplied.
/// `None` when the two masses are in total conflict (`K = 1`, e.g. certain land
/// against certain water), where the rule is undefined.
///
/// ```
/// use rhplan::map::belief::{combine, Mass};
/// // {land .6, unknown .4} ⊕ {land .5, unknown .5}: land = .3 + .3 + .2 = .8, unknown = .2.
/// let m = combine(Mass::new(0.6, 0.0).unwrap(), Mass::new(0.5, 0.0).unwrap()).unwrap();
/// assert!((m.land - 0.8).abs() < 1e-6 && (m.unknown - 0.2).abs() < 1e-6);
/// assert!(combine(Mass::new(1.0, 0.0).unwrap(), Mass::new(0.0, 1.0).unwrap()).is_none());
/// ```
pub fn combine(a: Mass, b: Mass) -> Option<Mass> {
    let (al, aw, au) = (a.land as f64, a.water as f64, a.unknown as f64);
    let (bl, bw, bu) = (b.land as f64, b.water as f64, b.unknown as f64);
    let land = al * bl + al * bu + au * bl;
    let water = aw * bw + aw * bu + au * bw;
    let unknown = au * bu;
    let kept = land + water + unknown;
    // `kept` is 1 − K up to rounding; it is exactly 0 only under total conflict.
    if !(kept > 0.0 && kept.is_finite()) {
        return None;
    }
    Some(Mass {
        land: (land / kept) as f32,
        water: (water / kept) as f32,
        unknown: (unknown / kept) as f32,
    })
}

/// The masses used to seed and update the belief map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusionParams {
    /// Prior mass of a cell the prior map calls land.
    pub prior_land: Mass,
    /// Prior mass of a cell the prior map calls water.
    pub prior_water: Mass,
    /// Evidence from a laser beam ending in the cell (a return).
    pub hit: Mass,
    /// Evidence from a laser beam crossing the cell without a return.
    pub free: Mass,
}

impl Default for FusionParams {
    /// `prior_land {land .6, unknown .4}`, `prior_water {water .6, unknown .4}`,
    /// `hit {land .8, unknown .2}`, `free {water .7, unknown .3}`.
    ///
    /// Why: the prior comes from imagery that is known to be wrong in places
    /// (the paper's shoreline and obstacles missing from the prior map), so it
    /// is held with moderate belief (.6) and leaves .4 uncommitted. The laser
    /// looks at the true map, so one observation must overturn the prior within
    /// a single scan — otherwise a newly seen shoreline would not reach the cost
    /// map before the vehicle is upon it:
    /// - prior water ⊕ hit: K = .6·.8 = .48, land = .4·.8/.52 ≈ .615,
    ///   water = .6·.2/.52 ≈ .231, unknown = .08/.52 ≈ .154 → p_land ≈ .69 (land);
    /// - prior land ⊕ free: K = .6·.7 = .42, land = .6·.3/.58 ≈ .310,
    ///   water = .4·.7/.58 ≈ .483, unknown = .12/.58 ≈ .207 → p_land ≈ .41 (water).
    ///
    /// A return is stronger evidence than a pass (.8 vs .7): a beam that ends in
    /// a cell certainly met something there, whereas a pass is only as good as
    /// the beam's footprint, and a missed thin obstacle is the costlier error.
    /// Both keep some ignorance so that accumulated evidence can still be
    /// overturned by repeated contrary observations (no mass ever reaches 1).
    fn default() -> Self {
        let m = |land, water| Mass::new(land, water).unwrap_or(Mass::VACUOUS);
        FusionParams {
            prior_land: m(0.6, 0.0),
            prior_water: m(0.0, 0.6),
            hit: m(0.8, 0.0),
            free: m(0.0, 0.7),
        }
    }
}

/// Side of the square tiles the belief stores its fused masses in, cells.
const TILE: usize = 64;

/// The fused occupancy map: a [`Mass`] per cell and its land/water class.
///
/// Every cell starts at the prior's mass for its class, one of two values,
/// and only the cells the sensor has seen differ from it. So the masses are
/// stored per [`TILE`] × [`TILE`] tile, allocated when evidence first falls
/// in it; an untouched cell's mass is read from the prior class. On a large
/// map, where the sensor sweeps a narrow band along the track, that is a
/// small part of the 12 bytes a cell a full grid of masses would take
/// (issue 15); the masses, and so every class, are the same bits.
#[derive(Clone, Debug)]
pub struct Belief {
    params: FusionParams,
    /// The prior class of every cell (`true` = land), one bit a cell in
    /// row-major order.
    prior: Vec<u64>,
    /// Tiles in row-major order (`tile_cols` a row): `None` until evidence
    /// falls in the tile, then every mass of the tile, row-major, `TILE`
    /// cells a row (cells past the grid's edge unused).
    tiles: Vec<Option<Box<[Mass]>>>,
    /// Tiles a row.
    tile_cols: usize,
    /// The classes, packed a bit a cell.
    land: LandMask,
}

impl PartialEq for Belief {
    /// Equal when the parameters and every cell's mass and class are.
    fn eq(&self, other: &Self) -> bool {
        let (rows, cols) = (self.land.rows(), self.land.cols());
        self.params == other.params
            && self.land == other.land
            && (rows, cols) == (other.land.rows(), other.land.cols())
            && (0..rows).all(|r| (0..cols).all(|c| self.mass(r, c) == other.mass(r, c)))
    }
}

/// `bits` one bit each, in order (bit `k % 64` of word `k / 64`).
fn pack_bits(bits: &[bool]) -> Vec<u64> {
    bits.chunks(64)
        .map(|w| w.iter().rev().fold(0u64, |acc, &b| acc << 1 | u64::from(b)))
        .collect()
}

/// The class of a mass: land when its pignistic land probability exceeds ½.
fn classify(m: &Mass) -> bool {
    m.p_land() > 0.5
}

impl Belief {
    /// Seeds every cell with `params.prior_land` or `params.prior_water`
    /// according to the prior map (`true` = land).
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::belief::{Belief, FusionParams};
    /// let mut prior = Grid::new(2, 3, 1.0, false);
    /// prior.set(1, 2, true);
    /// let b = Belief::from_prior(&prior, FusionParams::default());
    /// assert!(b.is_land(1, 2) && !b.is_land(0, 0));
    /// assert_eq!(b.land().to_grid(), prior);
    /// ```
    pub fn from_prior(prior_land: &Grid<bool>, params: FusionParams) -> Belief {
        let (lw, ww) = (classify(&params.prior_land), classify(&params.prior_water));
        let land = LandMask::from_grid(&prior_land.map(|&l| if l { lw } else { ww }));
        let tile_cols = prior_land.cols().div_ceil(TILE);
        let tile_rows = prior_land.rows().div_ceil(TILE);
        Belief {
            params,
            prior: pack_bits(prior_land.data()),
            tiles: vec![None; tile_rows * tile_cols],
            tile_cols,
            land,
        }
    }

    /// The tile of cell `(r, c)` and the cell's index in it.
    #[inline]
    fn tile_of(&self, r: usize, c: usize) -> (usize, usize) {
        (
            (r / TILE) * self.tile_cols + c / TILE,
            (r % TILE) * TILE + c % TILE,
        )
    }

    /// True when the prior map had `(r, c)` as land (one bit a cell: the
    /// simulation keeps no other copy of the prior).
    #[inline]
    pub fn prior_land(&self, r: usize, c: usize) -> bool {
        self.prior_bit(r * self.land.cols() + c)
    }

    /// The prior's bit of cell `k` (row major).
    #[inline]
    fn prior_bit(&self, k: usize) -> bool {
        self.prior[k / 64] >> (k % 64) & 1 == 1
    }

    /// The prior map, rebuilt from its bits (one byte a cell, newly
    /// allocated).
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::belief::{Belief, FusionParams};
    /// let mut prior = Grid::new(3, 70, 1.0, false);
    /// prior.set(2, 69, true);
    /// let b = Belief::from_prior(&prior, FusionParams::default());
    /// assert!(b.prior_land(2, 69) && !b.prior_land(2, 68));
    /// assert_eq!(b.prior_map(), prior);
    /// ```
    pub fn prior_map(&self) -> Grid<bool> {
        let (rows, cols) = (self.land.rows(), self.land.cols());
        let data = (0..rows * cols).map(|k| self.prior_bit(k)).collect();
        Grid::from_vec(rows, cols, self.land.cell(), data).expect("one bit a cell")
    }

    /// The prior's mass of cell `(r, c)`.
    #[inline]
    fn prior_mass(&self, r: usize, c: usize) -> Mass {
        if self.prior_land(r, c) {
            self.params.prior_land
        } else {
            self.params.prior_water
        }
    }

    /// The mass of cell `(r, c)`, which must be in the grid.
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::belief::{Belief, FusionParams};
    /// let mut b = Belief::from_prior(&Grid::new(2, 2, 1.0, false), FusionParams::default());
    /// assert_eq!(b.mass(1, 1), b.params().prior_water);
    /// let hit = b.params().hit;
    /// b.fuse(&[(1, 1, hit)]);
    /// assert!(b.mass(1, 1).land > 0.5);
    /// ```
    #[inline]
    pub fn mass(&self, r: usize, c: usize) -> Mass {
        let (t, k) = self.tile_of(r, c);
        match &self.tiles[t] {
            Some(tile) => tile[k],
            None => self.prior_mass(r, c),
        }
    }

    /// True when evidence has fallen in a tile within `m` cells of `(r, c)`
    /// (a cell whose class differs from the prior's lies in such a tile:
    /// elsewhere nothing changed).
    #[inline]
    pub fn sensed_near(&self, r: usize, c: usize, m: usize) -> bool {
        let (rows, cols) = (self.land.rows(), self.land.cols());
        let (r0, r1) = (r.saturating_sub(m) / TILE, (r + m).min(rows - 1) / TILE);
        let (c0, c1) = (c.saturating_sub(m) / TILE, (c + m).min(cols - 1) / TILE);
        (r0..=r1).any(|tr| (c0..=c1).any(|tc| self.tiles[tr * self.tile_cols + tc].is_some()))
    }

    /// Tiles of fused masses allocated so far, and the tiles of the grid.
    pub fn tiles_allocated(&self) -> (usize, usize) {
        (
            self.tiles.iter().filter(|t| t.is_some()).count(),
            self.tiles.len(),
        )
    }

    /// The masses this map was built with.
    pub fn params(&self) -> &FusionParams {
        &self.params
    }

    /// The per-cell class (`true` = land, i.e. `p_land > ½`).
    pub fn land(&self) -> &LandMask {
        &self.land
    }

    /// The class of cell `(r, c)` (`true` = land).
    pub fn is_land(&self, r: usize, c: usize) -> bool {
        self.land.is_land(r, c)
    }

    /// Combines one piece of evidence per listed cell (in order, so a cell
    /// listed twice receives both) and returns the cells whose land/water class
    /// differs from what it was before the call, in order of first appearance,
    /// without duplicates. A cell that flips and flips back is not returned.
    ///
    /// Under total conflict (Dempster's rule undefined: e.g. a certain land mass
    /// met by certain water evidence) the cell takes the new evidence's mass:
    /// the sensor observes the world now, the stored mass is history.
    /// Entries outside the grid are ignored.
    ///
    /// ```
    /// use rhplan::grid::Grid;
    /// use rhplan::map::belief::{Belief, FusionParams};
    /// let mut b = Belief::from_prior(&Grid::new(2, 2, 1.0, false), FusionParams::default());
    /// let hit = b.params().hit;
    /// let free = b.params().free;
    /// // One return on prior water flips it; a pass on water changes nothing.
    /// assert_eq!(b.fuse(&[(0, 1, hit), (1, 1, free), (0, 1, hit)]), vec![(0, 1)]);
    /// assert!(b.is_land(0, 1));
    /// ```
    pub fn fuse(&mut self, evidence: &[(usize, usize, Mass)]) -> Vec<(usize, usize)> {
        let (rows, cols) = (self.land.rows(), self.land.cols());
        // Cells in strictly increasing (row, column) order, as a scan's
        // evidence comes, are each listed once: no set is needed to find
        // their first appearance (hashing ~10⁵ cells a scan was most of
        // the fusion's time on a fine map), and a cell's one entry flips it
        // or not, so the flips are listed as they happen.
        let distinct = evidence
            .windows(2)
            .all(|w| (w[0].0, w[0].1) < (w[1].0, w[1].1));
        let mut flipped = Vec::new();
        // Otherwise: (linear index, class before this call), in order of
        // first appearance.
        let mut touched: Vec<(usize, bool)> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        for &(r, c, m) in evidence {
            if r >= rows || c >= cols {
                continue;
            }
            let i = r * cols + c;
            let before = self.land.is_land(r, c);
            if !distinct && seen.insert(i) {
                touched.push((i, before));
            }
            let (t, k) = self.tile_of(r, c);
            if self.tiles[t].is_none() {
                self.tiles[t] = Some(self.new_tile(t));
            }
            let Some(tile) = self.tiles[t].as_mut() else {
                unreachable!("allocated above")
            };
            let cell = &mut tile[k];
            *cell = combine(*cell, m).unwrap_or(m);
            let class = classify(cell);
            self.land.set(r, c, class);
            if distinct && class != before {
                flipped.push((r, c));
            }
        }
        if distinct {
            return flipped;
        }
        touched
            .into_iter()
            .filter(|&(i, before)| self.land.is_land(i / cols, i % cols) != before)
            .map(|(i, _)| (i / cols, i % cols))
            .collect()
    }

    /// Tile `t` filled with the prior's masses (cells past the grid's edge
    /// hold the water mass, never read).
    fn new_tile(&self, t: usize) -> Box<[Mass]> {
        let (r0, c0) = ((t / self.tile_cols) * TILE, (t % self.tile_cols) * TILE);
        let (rows, cols) = (self.land.rows(), self.land.cols());
        (0..TILE * TILE)
            .map(|k| {
                let (r, c) = (r0 + k / TILE, c0 + k % TILE);
                if r < rows && c < cols {
                    self.prior_mass(r, c)
                } else {
                    self.params.prior_water
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// f32 rounding of a result whose f64 value is exact to ~1e-16: half an f32
    /// ulp near 1 is 6e-8, so 1e-6 leaves a wide margin while still catching any
    /// arithmetic slip (which would be ≥ 1e-3 for the hand-computed values).
    const TOL: f32 = 1e-6;

    fn total(a: Mass) -> f64 {
        a.land as f64 + a.water as f64 + a.unknown as f64
    }

    fn m(land: f32, water: f32) -> Mass {
        Mass::new(land, water).unwrap()
    }

    fn close(a: Mass, land: f64, water: f64, unknown: f64) {
        let ok = (a.land as f64 - land).abs() < TOL as f64
            && (a.water as f64 - water).abs() < TOL as f64
            && (a.unknown as f64 - unknown).abs() < TOL as f64;
        assert!(ok, "{a:?} vs ({land}, {water}, {unknown})");
    }

    use crate::rng::{seeded, Rng, RngCore};

    /// Uniform in `[0, 1)` as `f32`: the top 24 bits of the next `u64`.
    fn unit_f32(rng: &mut Rng) -> f32 {
        (rng.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    #[test]
    fn new_validates() {
        assert!(Mass::new(f32::NAN, 0.0).is_none());
        assert!(Mass::new(0.0, 1.5).is_none());
        assert!(Mass::new(0.5, 0.500_01).is_none());
        close(m(0.25, 0.5), 0.25, 0.5, 0.25);
        // Within the f32 slack: rescaled to sum exactly to 1 with no ignorance.
        let s = Mass::new(0.5, 0.500_000_5).unwrap();
        assert_eq!(s.unknown, 0.0);
        assert!((s.land + s.water - 1.0).abs() <= f32::EPSILON);
    }

    #[test]
    fn combine_hand_computed() {
        // a = {l .5, w .2, u .3}, b = {l .3, w .4, u .3}
        // K = .5·.4 + .2·.3 = .26, 1 − K = .74
        // land    = .5·.3 + .5·.3 + .3·.3 = .15 + .15 + .09 = .39 → .39/.74
        // water   = .2·.4 + .2·.3 + .3·.4 = .08 + .06 + .12 = .26 → .26/.74
        // unknown = .3·.3 = .09 → .09/.74
        let (a, b) = (m(0.5, 0.2), m(0.3, 0.4));
        assert!((conflict(a, b) - 0.26).abs() < 1e-6);
        close(
            combine(a, b).unwrap(),
            0.39 / 0.74,
            0.26 / 0.74,
            0.09 / 0.74,
        );
    }

    #[test]
    fn combine_high_conflict() {
        // a = {l .9, u .1}, b = {w .9, u .1}: K = .9·.9 = .81, 1 − K = .19
        // land = .9·.1 = .09 → .09/.19 ≈ .4737; water the same; unknown = .01/.19 ≈ .0526.
        let (a, b) = (m(0.9, 0.0), m(0.0, 0.9));
        assert!((conflict(a, b) - 0.81).abs() < 1e-6);
        close(
            combine(a, b).unwrap(),
            0.09 / 0.19,
            0.09 / 0.19,
            0.01 / 0.19,
        );
        // Total conflict is undefined.
        assert!(combine(m(1.0, 0.0), m(0.0, 1.0)).is_none());
        // A certain mass against partial contrary evidence stays certain.
        close(combine(m(1.0, 0.0), m(0.2, 0.7)).unwrap(), 1.0, 0.0, 0.0);
    }

    #[test]
    fn vacuous_is_identity_and_combine_commutes() {
        let rng = &mut seeded(0x9e37_79b9_7f4a_7c15);
        for _ in 0..1000 {
            let l = unit_f32(rng);
            let a = m(l, (1.0 - l) * unit_f32(rng));
            let l = unit_f32(rng);
            let b = m(l, (1.0 - l) * unit_f32(rng));
            let id = combine(a, Mass::VACUOUS).unwrap();
            // Identity up to the renormalization by a's f32 sum (≤ 2 ulp off 1).
            close(id, a.land as f64, a.water as f64, a.unknown as f64);
            // Dempster's rule is symmetric in its f64 products, so bit-exact.
            assert_eq!(combine(a, b), combine(b, a));
        }
    }

    #[test]
    fn long_random_sequence_stays_normalized() {
        let rng = &mut seeded(12345);
        let mut cell = FusionParams::default().prior_water;
        for step in 0..100_000 {
            let l = unit_f32(rng);
            let e = m(l, (1.0 - l) * unit_f32(rng));
            cell = combine(cell, e).unwrap_or(e);
            let parts = [cell.land, cell.water, cell.unknown];
            assert!(
                parts.iter().all(|x| (0.0..=1.0).contains(x)),
                "{step}: {cell:?}"
            );
            // Each step renormalizes in f64 and rounds three values to f32: the
            // sum is within 3 half-ulps (≈ 1.8e-7) of 1 and errors never accumulate.
            assert!((total(cell) - 1.0).abs() < 1e-6, "{step}: {cell:?}");
        }
    }

    #[test]
    fn default_params_flip_after_one_observation() {
        let p = FusionParams::default();
        // Hand values in FusionParams::default's doc.
        let w_hit = combine(p.prior_water, p.hit).unwrap();
        close(w_hit, 0.32 / 0.52, 0.12 / 0.52, 0.08 / 0.52);
        assert!(w_hit.p_land() > 0.5);
        let l_free = combine(p.prior_land, p.free).unwrap();
        close(l_free, 0.18 / 0.58, 0.28 / 0.58, 0.12 / 0.58);
        assert!(l_free.p_land() < 0.5);

        let mut prior = Grid::new(3, 3, 1.0, false);
        prior.set(2, 2, true);
        let mut b = Belief::from_prior(&prior, p);
        let flipped = b.fuse(&[(0, 0, p.hit), (2, 2, p.free), (1, 1, p.free)]);
        assert_eq!(flipped, vec![(0, 0), (2, 2)]);
        assert!(b.is_land(0, 0) && !b.is_land(2, 2) && !b.is_land(1, 1));
        // Consistent evidence on an unchanged class does not flip anything.
        assert!(b.fuse(&[(0, 0, p.hit), (2, 2, p.free)]).is_empty());
    }

    #[test]
    fn fuse_reports_net_flips_once_and_handles_total_conflict() {
        let p = FusionParams::default();
        let mut b = Belief::from_prior(&Grid::new(1, 3, 1.0, false), p);
        // Cell 0 flips to land then back to water: net no flip, not reported.
        // Cell 1 gets two hits: reported once. (5, 5) is outside: ignored.
        let ev = [
            (0, 0, p.hit),
            (0, 1, p.hit),
            (0, 0, m(0.0, 0.95)),
            (0, 1, p.hit),
            (5, 5, p.hit),
        ];
        assert_eq!(b.fuse(&ev), vec![(0, 1)]);
        assert!(!b.is_land(0, 0));
        // Total conflict keeps the new evidence.
        let mut c = Belief::from_prior(&Grid::new(1, 1, 1.0, true), p);
        c.fuse(&[(0, 0, m(1.0, 0.0))]);
        assert_eq!(c.fuse(&[(0, 0, m(0.0, 1.0))]), vec![(0, 0)]);
        assert_eq!(c.mass(0, 0), m(0.0, 1.0));
    }

    /// Sorted distinct evidence (a scan's) takes the path without the set;
    /// the same evidence behind one out-of-grid entry that breaks the order
    /// takes the set: the same flips, masses and classes.
    #[test]
    fn sorted_distinct_evidence_fuses_as_the_general_path() {
        let p = FusionParams::default();
        let (rows, cols) = (90, 70);
        let prior = Grid::from_vec(
            rows,
            cols,
            1.0,
            (0..rows * cols).map(|k| k % 11 < 3).collect(),
        )
        .unwrap();
        let (mut fast, mut general) =
            (Belief::from_prior(&prior, p), Belief::from_prior(&prior, p));
        for round in 0..5usize {
            let mut ev: Vec<(usize, usize, Mass)> = (0..3000)
                .map(|k: usize| {
                    let (r, c) = ((k * 31 + round * 7) % rows, (k * 17 + round) % cols);
                    (
                        r,
                        c,
                        if (k + round).is_multiple_of(4) {
                            p.hit
                        } else {
                            p.free
                        },
                    )
                })
                .collect();
            ev.sort_by_key(|&(r, c, _)| (r, c));
            ev.dedup_by_key(|e| (e.0, e.1));
            let mut behind = vec![(rows + 1, 0, p.hit)];
            behind.extend_from_slice(&ev);
            let flipped = fast.fuse(&ev);
            assert!(!flipped.is_empty(), "round {round}");
            assert_eq!(flipped, general.fuse(&behind), "round {round}");
            assert!(fast == general, "round {round}");
        }
    }

    /// The tiled masses against a dense grid of masses updated by the same
    /// rule: the same bits in every cell (the grid is not a multiple of the
    /// tile, so edge tiles are partial), and tiles only where evidence fell.
    #[test]
    fn tiled_masses_equal_a_dense_grid_and_are_allocated_only_where_evidence_fell() {
        let p = FusionParams::default();
        let (rows, cols) = (150, 130);
        let prior = Grid::from_vec(
            rows,
            cols,
            1.0,
            (0..rows * cols).map(|k| k.is_multiple_of(7)).collect(),
        )
        .unwrap();
        let mut b = Belief::from_prior(&prior, p);
        let mut dense = prior.map(|&l| if l { p.prior_land } else { p.prior_water });
        assert_eq!(b.tiles_allocated(), (0, 3 * 3));
        // Evidence along a band in the two southern tile rows, east edge
        // included, some cells several times.
        let ev: Vec<(usize, usize, Mass)> = (0..4000)
            .map(|k: usize| {
                let (r, c) = ((k * 37) % 100, (k * 53) % cols);
                (r, c, if k.is_multiple_of(3) { p.hit } else { p.free })
            })
            .collect();
        b.fuse(&ev);
        for &(r, c, m) in &ev {
            let cell = &mut dense.data_mut()[r * cols + c];
            *cell = combine(*cell, m).unwrap_or(m);
        }
        for r in 0..rows {
            for c in 0..cols {
                let (got, want) = (b.mass(r, c), *dense.get(r, c));
                assert_eq!(
                    [got.land, got.water, got.unknown].map(f32::to_bits),
                    [want.land, want.water, want.unknown].map(f32::to_bits),
                    "({r}, {c})"
                );
                assert_eq!(b.is_land(r, c), classify(&want), "({r}, {c})");
            }
        }
        assert_eq!(b.tiles_allocated(), (2 * 3, 3 * 3));
    }
}
