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

#[cfg(test)]
mod tests {
    use super::*;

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
}
