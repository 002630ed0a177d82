//! A dense, row-major 2-D grid laid over the world.
//!
//! Conventions used everywhere in rhplan:
//! - a world position is `Vector2<f64>` = `(s, e)` = (north, east) in meters;
//! - row `i` covers north `[i·h, (i+1)·h)`, column `j` covers east `[j·h, (j+1)·h)`,
//!   so the center of cell `(i, j)` is `((i + ½)·h, (j + ½)·h)`;
//! - row 0 is the *southern* edge (images are flipped when they are drawn north-up).

use nalgebra::Vector2;

/// A world position `(north, east)` in meters.
pub type Pos = Vector2<f64>;

/// A row-major grid of `T` with square cells of side `cell` meters.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid<T> {
    rows: usize,
    cols: usize,
    cell: f64,
    data: Vec<T>,
}

impl<T: Clone> Grid<T> {
    /// A grid filled with `fill`.
    pub fn new(rows: usize, cols: usize, cell: f64, fill: T) -> Self {
        Self {
            rows,
            cols,
            cell,
            data: vec![fill; rows * cols],
        }
    }

    /// Applies `f` to every cell, keeping the geometry.
    pub fn map<U>(&self, f: impl Fn(&T) -> U) -> Grid<U> {
        Grid {
            rows: self.rows,
            cols: self.cols,
            cell: self.cell,
            data: self.data.iter().map(f).collect(),
        }
    }
}

impl<T> Grid<T> {
    /// Wraps row-major `data`; `None` if its length is not `rows · cols`.
    pub fn from_vec(rows: usize, cols: usize, cell: f64, data: Vec<T>) -> Option<Self> {
        (data.len() == rows * cols).then_some(Self {
            rows,
            cols,
            cell,
            data,
        })
    }

    /// Number of rows (north direction).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns (east direction).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Cell side in meters.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The row-major cell values.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The row-major cell values, mutable.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Extent in meters: `(north, east)`.
    pub fn extent(&self) -> Pos {
        Pos::new(self.rows as f64 * self.cell, self.cols as f64 * self.cell)
    }

    /// Linear index of `(row, col)`.
    #[inline]
    pub fn idx(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }

    /// `(row, col)` of a linear index.
    #[inline]
    pub fn rc(&self, idx: usize) -> (usize, usize) {
        (idx / self.cols, idx % self.cols)
    }

    /// The value at `(row, col)`.
    #[inline]
    pub fn get(&self, row: usize, col: usize) -> &T {
        &self.data[row * self.cols + col]
    }

    /// Sets the value at `(row, col)`.
    #[inline]
    pub fn set(&mut self, row: usize, col: usize, v: T) {
        let i = self.idx(row, col);
        self.data[i] = v;
    }

    /// True when signed `(row, col)` lies inside the grid.
    #[inline]
    pub fn contains(&self, row: isize, col: isize) -> bool {
        row >= 0 && col >= 0 && (row as usize) < self.rows && (col as usize) < self.cols
    }

    /// The cell containing world position `p`, if inside the grid.
    #[inline]
    pub fn cell_of(&self, p: Pos) -> Option<(usize, usize)> {
        let r = (p.x / self.cell).floor();
        let c = (p.y / self.cell).floor();
        if r >= 0.0 && c >= 0.0 && (r as usize) < self.rows && (c as usize) < self.cols {
            Some((r as usize, c as usize))
        } else {
            None
        }
    }

    /// The world position of the center of `(row, col)`.
    #[inline]
    pub fn center(&self, row: usize, col: usize) -> Pos {
        Pos::new(
            (row as f64 + 0.5) * self.cell,
            (col as f64 + 0.5) * self.cell,
        )
    }

    /// The 4-neighbours of `(row, col)` that are inside the grid.
    pub fn neighbours4(&self, row: usize, col: usize) -> impl Iterator<Item = (usize, usize)> {
        let (rows, cols) = (self.rows as isize, self.cols as isize);
        [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)]
            .into_iter()
            .map(move |(dr, dc)| (row as isize + dr, col as isize + dc))
            .filter(move |&(r, c)| r >= 0 && c >= 0 && r < rows && c < cols)
            .map(|(r, c)| (r as usize, c as usize))
    }
}

impl Grid<f64> {
    /// Bilinear interpolation between cell centers; positions outside the
    /// grid are clamped to its border.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// let g = Grid::from_vec(2, 2, 1.0, vec![0.0, 1.0, 2.0, 3.0]).unwrap();
    /// // Halfway between the four centers: the mean of the corners.
    /// assert!((g.bilinear(Pos::new(1.0, 1.0)) - 1.5).abs() < 1e-12);
    /// ```
    pub fn bilinear(&self, p: Pos) -> f64 {
        let (i0, j0, fr, fc) = self.bilinear_weights(p);
        let (i1, j1) = ((i0 + 1).min(self.rows - 1), (j0 + 1).min(self.cols - 1));
        let a = self.data[self.idx(i0, j0)];
        let b = self.data[self.idx(i0, j1)];
        let c = self.data[self.idx(i1, j0)];
        let d = self.data[self.idx(i1, j1)];
        (a * (1.0 - fc) + b * fc) * (1.0 - fr) + (c * (1.0 - fc) + d * fc) * fr
    }

    /// Lower-left cell and fractional offsets for bilinear sampling at `p`.
    fn bilinear_weights(&self, p: Pos) -> (usize, usize, f64, f64) {
        let y = (p.x / self.cell - 0.5).clamp(0.0, (self.rows - 1) as f64);
        let x = (p.y / self.cell - 0.5).clamp(0.0, (self.cols - 1) as f64);
        let (i0, j0) = (y.floor() as usize, x.floor() as usize);
        (i0, j0, y - i0 as f64, x - j0 as f64)
    }
}

/// Distinct values a [`ClassGrid`] holds.
pub const PALETTE: usize = 256;

/// A grid of at most [`PALETTE`] distinct f64 values, kept as a palette and
/// one byte a cell: `get(k) = values[codes[k]]`, bit for bit.
///
/// A planner's per-cell layers take a handful of values: the running cost q
/// (water, the near-land band, land) and the slowness marched on (those and
/// the inflation ring). So this is the same map as a `Grid<f64>` at an
/// eighth of the memory; [`LevelSet::compute_classes`] and
/// [`LevelSet::update_classes`] march on it directly and give the same bits
/// as [`LevelSet::compute`] on [`ClassGrid::to_grid`].
///
/// [`LevelSet::compute_classes`]: crate::levelset::LevelSet::compute_classes
/// [`LevelSet::update_classes`]: crate::levelset::LevelSet::update_classes
/// [`LevelSet::compute`]: crate::levelset::LevelSet::compute
///
/// ```
/// use rhplan::grid::Grid;
/// use rhplan::grid::ClassGrid;
/// let mut f = Grid::new(2, 3, 0.5, 1.0);
/// f.set(1, 2, f64::INFINITY);
/// let c = ClassGrid::of(&f).unwrap();
/// assert_eq!(c.classes(), 2);
/// assert_eq!(c.get(5), f64::INFINITY);
/// assert_eq!(c.to_grid(), f);
/// ```
#[derive(Clone)]
pub struct ClassGrid {
    /// Per cell, its value's index in `values`.
    codes: Grid<u8>,
    /// The distinct values (bit for bit), then NaN up to [`PALETTE`], so that
    /// any byte indexes it.
    values: Box<[f64; PALETTE]>,
    /// How many of `values` are the map's.
    len: usize,
}

impl std::fmt::Debug for ClassGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClassGrid")
            .field("rows", &self.codes.rows())
            .field("cols", &self.codes.cols())
            .field("cell", &self.codes.cell())
            .field("values", &&self.values[..self.len])
            .finish()
    }
}

impl PartialEq for ClassGrid {
    /// The same map: the same shape and every cell's value equal bit for
    /// bit (a palette's order and unused entries do not matter).
    fn eq(&self, other: &Self) -> bool {
        let (a, b) = (&self.codes, &other.codes);
        a.rows() == b.rows()
            && a.cols() == b.cols()
            && a.cell().to_bits() == b.cell().to_bits()
            && a.data()
                .iter()
                .zip(b.data())
                .all(|(&x, &y)| self.value(x).to_bits() == other.value(y).to_bits())
    }
}

impl ClassGrid {
    /// The map of `rows` × `cols` cells of side `cell` whose cell `k` (row
    /// major) has slowness `value(k)`; `None` when it takes more than
    /// [`PALETTE`] distinct values (bit for bit).
    ///
    /// ```
    /// use rhplan::grid::ClassGrid;
    /// let c = ClassGrid::from_fn(3, 4, 1.0, |k| if k % 4 == 0 { 2.0 } else { 1.0 }).unwrap();
    /// assert_eq!((c.classes(), c.get(4), c.get(5)), (2, 2.0, 1.0));
    /// assert!(ClassGrid::from_fn(1, 300, 1.0, |k| k as f64).is_none());
    /// ```
    pub fn from_fn(
        rows: usize,
        cols: usize,
        cell: f64,
        value: impl Fn(usize) -> f64 + Sync,
    ) -> Option<ClassGrid> {
        use rayon::prelude::*;
        /// Cells a parallel task codes, with a palette of its own.
        const CHUNK: usize = 1 << 18;
        let n = rows * cols;
        let mut codes = vec![0u8; n];
        // Each chunk's palette lists its values in the order they first
        // come in it; merged in chunk order they come in the order they
        // first come in the grid, as one pass would list them.
        let palettes: Vec<Option<ClassGrid>> = codes
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, out)| {
                let mut palette = ClassGrid::new(0, 0, cell, f64::NAN);
                palette.len = 0;
                let mut last: Option<u8> = None;
                for (i, code) in out.iter_mut().enumerate() {
                    let f = value(c * CHUNK + i);
                    // Runs of one value are the common case: check the
                    // last first.
                    *code = match last {
                        Some(l) if palette.value(l).to_bits() == f.to_bits() => l,
                        _ => palette.code_of(f)?,
                    };
                    last = Some(*code);
                }
                Some(palette)
            })
            .collect();
        let mut grid = ClassGrid::new(0, 0, cell, f64::NAN);
        grid.len = 0;
        let mut maps: Vec<Option<[u8; PALETTE]>> = Vec::with_capacity(palettes.len());
        for palette in palettes {
            let palette = palette?;
            let mut map = [0u8; PALETTE];
            for (c, &v) in palette.values().iter().enumerate() {
                map[c] = grid.code_of(v)?;
            }
            let same = (0..palette.len).all(|c| usize::from(map[c]) == c);
            maps.push((!same).then_some(map));
        }
        codes
            .par_chunks_mut(CHUNK)
            .zip(&maps)
            .for_each(|(out, map)| {
                if let Some(map) = map {
                    for code in out {
                        *code = map[usize::from(*code)];
                    }
                }
            });
        grid.codes = Grid::from_vec(rows, cols, cell, codes)?;
        Some(grid)
    }

    /// `slowness` as a palette, when it has at most [`PALETTE`] distinct
    /// values.
    pub fn of(slowness: &Grid<f64>) -> Option<ClassGrid> {
        let d = slowness.data();
        Self::from_fn(slowness.rows(), slowness.cols(), slowness.cell(), |k| d[k])
    }

    /// The map as an f64 grid (8 bytes a cell).
    pub fn to_grid(&self) -> Grid<f64> {
        let data = self.codes.data().iter().map(|&c| self.value(c)).collect();
        Grid::from_vec(self.rows(), self.cols(), self.cell(), data)
            .expect("the codes have the grid's shape")
    }

    /// Rows.
    pub fn rows(&self) -> usize {
        self.codes.rows()
    }

    /// Columns.
    pub fn cols(&self) -> usize {
        self.codes.cols()
    }

    /// Cell side, meters.
    pub fn cell(&self) -> f64 {
        self.codes.cell()
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    /// True when the map has no cells.
    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// Number of distinct values.
    pub fn classes(&self) -> usize {
        self.len
    }

    /// The slowness of cell `k` (row major).
    #[inline]
    pub fn get(&self, k: usize) -> f64 {
        self.value(self.codes.data()[k])
    }

    /// The value of palette entry `code`.
    #[inline(always)]
    pub(crate) fn value(&self, code: u8) -> f64 {
        self.values[code as usize]
    }

    /// The per-cell codes.
    pub(crate) fn codes(&self) -> &[u8] {
        self.codes.data()
    }

    /// The palette's values.
    pub(crate) fn values(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// A grid of `rows` × `cols` cells of side `cell`, every one `fill`.
    pub fn new(rows: usize, cols: usize, cell: f64, fill: f64) -> ClassGrid {
        let mut values = Box::new([f64::NAN; PALETTE]);
        values[0] = fill;
        ClassGrid {
            codes: Grid::new(rows, cols, cell, 0),
            values,
            len: 1,
        }
    }

    /// The value of cell `(row, col)`.
    #[inline]
    pub fn at(&self, row: usize, col: usize) -> f64 {
        self.value(*self.codes.get(row, col))
    }

    /// Sets cell `(row, col)` to `v`; false (and nothing set) when `v` would
    /// be a value past the palette's [`PALETTE`].
    ///
    /// ```
    /// use rhplan::grid::ClassGrid;
    /// let mut g = ClassGrid::new(1, 300, 1.0, 0.0);
    /// assert!((1..256).all(|k| g.set(0, k, k as f64)));
    /// assert!(!g.set(0, 256, 256.0));
    /// assert!(g.set(0, 256, 7.0));
    /// assert_eq!((g.at(0, 256), g.at(0, 299), g.classes()), (7.0, 0.0, 256));
    /// ```
    pub fn set(&mut self, row: usize, col: usize, v: f64) -> bool {
        match self.code_of(v) {
            Some(code) => {
                let k = self.codes.idx(row, col);
                self.codes.data_mut()[k] = code;
                true
            }
            None => false,
        }
    }

    /// The grid's geometry (rows, columns, cell size, cell centers), its
    /// cells holding the palette codes.
    pub fn geometry(&self) -> &Grid<u8> {
        &self.codes
    }

    /// The per-cell codes, to write (each below [`ClassGrid::classes`]).
    pub(crate) fn codes_mut(&mut self) -> &mut [u8] {
        self.codes.data_mut()
    }

    /// The code of `f` (bit for bit), adding it to the palette when there
    /// is room.
    pub(crate) fn code_of(&mut self, f: f64) -> Option<u8> {
        match self
            .values()
            .iter()
            .position(|v| v.to_bits() == f.to_bits())
        {
            Some(i) => Some(i as u8),
            None if self.len < PALETTE => {
                self.values[self.len] = f;
                self.len += 1;
                Some((self.len - 1) as u8)
            }
            None => None,
        }
    }
}

/// A row-major `rows × cols` mask packed one bit a cell (a `Grid<bool>`
/// holds a byte a cell: on a 50 M-cell map 50 MB, this 6 MB).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BitGrid {
    rows: usize,
    cols: usize,
    words: Vec<u64>,
}

impl BitGrid {
    /// All cells false.
    pub fn new(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            words: vec![0; (rows * cols).div_ceil(64)],
        }
    }

    /// Cell `(r, c)` is `f(r, c)`.
    ///
    /// ```
    /// use rhplan::grid::BitGrid;
    /// let b = BitGrid::from_fn(3, 50, |r, c| (r + c) % 7 == 0);
    /// assert!(b.get(0, 0) && b.get(2, 5) && !b.get(1, 1));
    /// ```
    pub fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> bool) -> Self {
        let mut b = Self::new(rows, cols);
        for r in 0..rows {
            for c in 0..cols {
                if f(r, c) {
                    b.set(r, c, true);
                }
            }
        }
        b
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Cell `(r, c)`.
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> bool {
        debug_assert!(r < self.rows && c < self.cols);
        let k = r * self.cols + c;
        self.words[k / 64] >> (k % 64) & 1 == 1
    }

    /// Sets cell `(r, c)` to `v`.
    #[inline]
    pub fn set(&mut self, r: usize, c: usize, v: bool) {
        debug_assert!(r < self.rows && c < self.cols);
        let k = r * self.cols + c;
        let bit = 1u64 << (k % 64);
        if v {
            self.words[k / 64] |= bit;
        } else {
            self.words[k / 64] &= !bit;
        }
    }
}

/// A land mask on a grid of cells, whatever holds its bits: a
/// `Grid<bool>` (a byte a cell) or a [`LandMask`] (a bit a cell). Both
/// answer the geometry questions with [`Grid`]'s own methods.
pub trait Land {
    /// Number of rows.
    fn rows(&self) -> usize;
    /// Number of columns.
    fn cols(&self) -> usize;
    /// Cell side, m.
    fn cell(&self) -> f64;
    /// True when cell `(r, c)` is land.
    fn is_land(&self, r: usize, c: usize) -> bool;
    /// The cell containing `p`, if inside the grid ([`Grid::cell_of`]).
    fn cell_of(&self, p: Pos) -> Option<(usize, usize)>;
    /// True when signed `(row, col)` lies inside the grid ([`Grid::contains`]).
    fn contains(&self, row: isize, col: isize) -> bool;
    /// Cells `(r, c0 .. c0 + out.len())` into `out`.
    fn row_into(&self, r: usize, c0: usize, out: &mut [bool]) {
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.is_land(r, c0 + k);
        }
    }
}

impl Land for Grid<bool> {
    fn rows(&self) -> usize {
        Grid::rows(self)
    }
    fn cols(&self) -> usize {
        Grid::cols(self)
    }
    fn cell(&self) -> f64 {
        Grid::cell(self)
    }
    #[inline]
    fn is_land(&self, r: usize, c: usize) -> bool {
        *self.get(r, c)
    }
    #[inline]
    fn cell_of(&self, p: Pos) -> Option<(usize, usize)> {
        Grid::cell_of(self, p)
    }
    #[inline]
    fn contains(&self, row: isize, col: isize) -> bool {
        Grid::contains(self, row, col)
    }
    fn row_into(&self, r: usize, c0: usize, out: &mut [bool]) {
        let start = self.idx(r, c0);
        out.copy_from_slice(&self.data()[start..start + out.len()]);
    }
}

/// A land mask packed a bit a cell, with its grid's geometry: the truth a
/// run keeps (a `Grid<bool>` is a byte a cell, 50 MB on a 50 M-cell map;
/// this is 6 MB).
#[derive(Clone, Debug, PartialEq)]
pub struct LandMask {
    /// The geometry (a grid of `()` holds no data).
    shape: Grid<()>,
    bits: BitGrid,
}

impl LandMask {
    /// `land` packed.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Land, LandMask};
    /// let mut g = Grid::new(3, 70, 0.5, false);
    /// g.set(2, 65, true);
    /// let m = LandMask::from_grid(&g);
    /// assert!(m.is_land(2, 65) && !m.is_land(2, 64));
    /// assert_eq!(m.to_grid(), g);
    /// ```
    pub fn from_grid(land: &Grid<bool>) -> Self {
        let (rows, cols) = (land.rows(), land.cols());
        Self {
            shape: Grid::new(rows, cols, land.cell(), ()),
            bits: BitGrid::from_fn(rows, cols, |r, c| *land.get(r, c)),
        }
    }

    /// The mask as a `Grid<bool>` (newly allocated, a byte a cell).
    pub fn to_grid(&self) -> Grid<bool> {
        let (rows, cols) = (self.shape.rows(), self.shape.cols());
        let data = (0..rows * cols)
            .map(|k| self.bits.get(k / cols, k % cols))
            .collect();
        Grid::from_vec(rows, cols, self.shape.cell(), data).expect("one bit a cell")
    }

    /// The geometry: rows, columns, cell size, extent, cell ↔ world.
    pub fn shape(&self) -> &Grid<()> {
        &self.shape
    }

    /// Sets cell `(r, c)` to `land`.
    #[inline]
    pub fn set(&mut self, r: usize, c: usize, land: bool) {
        self.bits.set(r, c, land);
    }
}

impl Land for LandMask {
    fn rows(&self) -> usize {
        self.shape.rows()
    }
    fn cols(&self) -> usize {
        self.shape.cols()
    }
    fn cell(&self) -> f64 {
        self.shape.cell()
    }
    #[inline]
    fn is_land(&self, r: usize, c: usize) -> bool {
        self.bits.get(r, c)
    }
    #[inline]
    fn cell_of(&self, p: Pos) -> Option<(usize, usize)> {
        self.shape.cell_of(p)
    }
    #[inline]
    fn contains(&self, row: isize, col: isize) -> bool {
        self.shape.contains(row, col)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_palette_built_in_parallel_lists_values_as_one_pass_would() {
        // 1.5 M cells (6 chunks): values that first come in later chunks,
        // in an order that differs from chunk to chunk, and a NaN and a −0
        // (bit for bit). The palette lists each value where it first comes
        // in the grid; every cell reads back its value.
        let (rows, cols) = (1000, 1500);
        let value = |k: usize| match (k / 300_000, k % 7) {
            (0, _) => 1.0,
            (1, 3) => -0.0,
            (2, r) => 2.0 + r as f64,
            (3, 0) => f64::NAN,
            (c, r) => (r * c) as f64,
        };
        let g = ClassGrid::from_fn(rows, cols, 0.5, value).unwrap();
        let mut first: Vec<f64> = Vec::new();
        for k in 0..rows * cols {
            let f = value(k);
            assert_eq!(g.get(k).to_bits(), f.to_bits(), "cell {k}");
            if !first.iter().any(|v| v.to_bits() == f.to_bits()) {
                first.push(f);
            }
        }
        let listed: Vec<u64> = g.values().iter().map(|v| v.to_bits()).collect();
        let want: Vec<u64> = first.iter().map(|v| v.to_bits()).collect();
        assert_eq!(listed, want);
        // 257 values, the last in the last chunk: no palette.
        let over = |k: usize| {
            if k + 1 == rows * cols {
                256.0
            } else {
                (k % 256) as f64
            }
        };
        assert!(ClassGrid::from_fn(rows, cols, 0.5, over).is_none());
    }

    #[test]
    fn cell_center_round_trip() {
        let g = Grid::new(3, 5, 2.0, 0u8);
        for i in 0..3 {
            for j in 0..5 {
                assert_eq!(g.cell_of(g.center(i, j)), Some((i, j)));
            }
        }
        assert_eq!(g.cell_of(Pos::new(-0.1, 1.0)), None);
        assert_eq!(g.cell_of(Pos::new(1.0, 10.0)), None);
    }

    #[test]
    fn bilinear_reproduces_linear_fields() {
        let mut g = Grid::new(10, 12, 0.5, 0.0);
        for i in 0..10 {
            for j in 0..12 {
                let p = g.center(i, j);
                g.set(i, j, 3.0 * p.x - 2.0 * p.y + 1.0);
            }
        }
        for &(s, e) in &[(0.3, 0.3), (1.7, 2.2), (4.6, 5.7), (2.5, 3.25)] {
            let v = g.bilinear(Pos::new(s, e));
            assert!((v - (3.0 * s - 2.0 * e + 1.0)).abs() < 1e-9, "{s},{e}: {v}");
        }
    }

    /// The packed truth answers every question the `Grid<bool>` it came
    /// from does, with the same bits (cells, geometry, outside points).
    #[test]
    fn a_land_mask_answers_as_its_grid() {
        let (rows, cols, h) = (37usize, 131usize, 0.3);
        let g = Grid::from_vec(
            rows,
            cols,
            h,
            (0..rows * cols).map(|k| (k * 7919) % 13 < 4).collect(),
        )
        .unwrap();
        let m = LandMask::from_grid(&g);
        assert_eq!(m.to_grid(), g);
        assert_eq!(
            (Land::rows(&m), Land::cols(&m), Land::cell(&m)),
            (rows, cols, h)
        );
        for r in 0..rows {
            for c in 0..cols {
                assert_eq!(m.is_land(r, c), *g.get(r, c));
            }
        }
        for k in -50..400 {
            let p = Pos::new(k as f64 * 0.0371 - 0.2, k as f64 * 0.113 - 1.0);
            assert_eq!(Land::cell_of(&m, p), g.cell_of(p));
            let (r, c) = (k / 9 - 3, k - 60);
            assert_eq!(Land::contains(&m, r, c), g.contains(r, c));
        }
    }
}
