//! Interpolation and sampling of a level set, and its descent path.

use nalgebra::Vector2;

use crate::grid::{Grid, Pos};

use super::LevelSet;

/// A gradient with a norm below this (cost per meter) is treated as zero.
const GRADIENT_EPS: f64 = 1e-12;

/// How many times [`LevelSet::descent_path`] halves a step that failed to
/// decrease Q before it gives up.
const MAX_STEP_HALVINGS: usize = 6;

/// Hard cap on the points of a descent path, so it always terminates.
const MAX_PATH_POINTS: usize = 1 << 20;

/// The cell containing `p`, clamped into a non-empty grid.
pub(super) fn clamped_cell<T>(grid: &Grid<T>, p: Pos) -> (usize, usize) {
    clamped_rc(grid.rows(), grid.cols(), grid.cell(), p)
}

/// [`clamped_cell`] of a (non-empty) grid of `rows` × `cols` cells of side
/// `h`.
pub(super) fn clamped_rc(rows: usize, cols: usize, h: f64, p: Pos) -> (usize, usize) {
    let r = (p.x / h).floor().clamp(0.0, (rows - 1) as f64);
    let c = (p.y / h).floor().clamp(0.0, (cols - 1) as f64);
    // `as` saturates and maps NaN to 0, so this never panics.
    (r as usize, c as usize)
}

/// The bilinear interpolation patch around `p`: the flat indices of its
/// four corner cells `[(i0, j0), (i0, j1), (i1, j0), (i1, j1)]` (row = north)
/// and `p`'s fractions in it. Positions outside the span of cell centers are
/// clamped to it (`inside_*` false on that axis), matching
/// [`Grid::bilinear`]. The grid must not be empty.
#[derive(Clone, Copy, Debug)]
struct Patch {
    corners: [usize; 4],
    /// Fraction along north (rows), in [0, 1].
    fs: f64,
    /// Fraction along east (columns), in [0, 1].
    fe: f64,
    /// `p` lies within the span of cell centers along north.
    inside_s: bool,
    /// `p` lies within the span of cell centers along east.
    inside_e: bool,
}

fn patch<T>(grid: &Grid<T>, p: Pos) -> Patch {
    let (rows, cols, h) = (grid.rows(), grid.cols(), grid.cell());
    let (ys, xs) = (p.x / h - 0.5, p.y / h - 0.5);
    let (ymax, xmax) = ((rows - 1) as f64, (cols - 1) as f64);
    let y = ys.clamp(0.0, ymax);
    let x = xs.clamp(0.0, xmax);
    let (i0, j0) = (
        (y.floor() as usize).min(rows - 1),
        (x.floor() as usize).min(cols - 1),
    );
    let (i1, j1) = ((i0 + 1).min(rows - 1), (j0 + 1).min(cols - 1));
    Patch {
        corners: [
            grid.idx(i0, j0),
            grid.idx(i0, j1),
            grid.idx(i1, j0),
            grid.idx(i1, j1),
        ],
        fs: y - i0 as f64,
        fe: x - j0 as f64,
        inside_s: (0.0..ymax).contains(&ys),
        inside_e: (0.0..xmax).contains(&xs),
    }
}

/// The four flat indices and bilinear weights around `p` between cell
/// centers (positions outside the grid are clamped to its border), matching
/// [`Grid::bilinear`]. The grid must not be empty.
fn bilinear_corners<T>(grid: &Grid<T>, p: Pos) -> [(usize, f64); 4] {
    let Patch {
        corners: [k00, k01, k10, k11],
        fs: fr,
        fe: fc,
        ..
    } = patch(grid, p);
    [
        (k00, (1.0 - fr) * (1.0 - fc)),
        (k01, (1.0 - fr) * fc),
        (k10, fr * (1.0 - fc)),
        (k11, fr * fc),
    ]
}

/// The upwind one-sided derivative of `q` at `idx` along one axis
/// (`pos`/`len` the coordinate and size along it, `stride` the flat step).
///
/// Takes the neighbour with the smaller Q; if it is below Q here the
/// derivative is `±(Q − Q_nb)/h`, signed so it points uphill, else 0.
/// Infinite or NaN values give 0, never NaN.
pub(super) fn upwind_derivative(
    q: &[f64],
    idx: usize,
    pos: usize,
    len: usize,
    stride: usize,
    h: f64,
) -> f64 {
    let qc = q[idx];
    if !qc.is_finite() || h.is_nan() || h <= 0.0 {
        return 0.0;
    }
    let minus = (pos >= 1).then(|| q[idx - stride]);
    let plus = (pos + 1 < len).then(|| q[idx + stride]);
    let (qn, sign) = match (minus, plus) {
        (Some(m), Some(p)) if p < m => (p, -1.0),
        (Some(m), _) => (m, 1.0),
        (None, Some(p)) => (p, -1.0),
        (None, None) => return 0.0,
    };
    if qn < qc {
        sign * (qc - qn) / h
    } else {
        0.0
    }
}

impl LevelSet {
    /// The terminal cost W(p) the optimizer minimizes: Q interpolated
    /// bilinearly between cell centers (clamped at the border) **within one
    /// risk class**. Corners of the interpolation patch whose slowness
    /// differs from that of the cell containing `p` are replaced by the
    /// linear extrapolation of that cell's Q along its upwind gradient
    /// (clamped at 0), so that W does not smear the steep Q of a
    /// neighbouring high-risk cell into a low-risk one. (Plain bilinear
    /// interpolation would: between the center of a free-water cell and that
    /// of a near-land cell Q jumps by about the near-land slowness times the
    /// cell size, and the free half of that interval would carry a cliff
    /// that q, which is 0 there, knows nothing of.) A level set made by
    /// [`LevelSet::from_q`] knows no slowness and interpolates plainly.
    ///
    /// `+∞` when a corner with non-zero weight is unreachable or the grid is
    /// empty.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(20, 20, 1.0, 1.0), Pos::new(10.5, 10.5));
    /// // Halfway between the centers 3 m and 4 m due east.
    /// assert!((ls.value(Pos::new(10.5, 14.0)) - 3.5).abs() < 1e-12);
    /// ```
    pub fn value(&self, p: Pos) -> f64 {
        let Some((pt, v)) = self.w_patch(p) else {
            return f64::INFINITY;
        };
        let (fs, fe) = (pt.fs, pt.fe);
        let weights = [
            (1.0 - fs) * (1.0 - fe),
            (1.0 - fs) * fe,
            fs * (1.0 - fe),
            fs * fe,
        ];
        let mut acc = 0.0;
        for (w, q) in weights.into_iter().zip(v) {
            if w != 0.0 {
                if q.is_infinite() {
                    return f64::INFINITY;
                }
                acc += w * q;
            }
        }
        acc
    }

    /// The interpolation patch around `p` and the four corner values W
    /// interpolates there (see [`LevelSet::value`]); `None` on an empty grid.
    fn w_patch(&self, p: Pos) -> Option<(Patch, [f64; 4])> {
        if self.q.is_empty() {
            return None;
        }
        let pt = patch(&self.q, p);
        let d = self.q.data();
        let mut v = pt.corners.map(|k| d[k]);
        if let Some(f) = &self.slowness {
            let (r, c) = clamped_cell(&self.q, p);
            let own = self.q.idx(r, c);
            if pt.corners.iter().any(|&k| f.key(k) != f.key(own)) {
                let h = self.q.cell();
                let (gs, ge) = self.gradient_at(own);
                let cols = self.q.cols();
                for (val, &k) in v.iter_mut().zip(&pt.corners) {
                    if f.key(k) != f.key(own) {
                        let ds = (k / cols) as f64 - r as f64;
                        let de = (k % cols) as f64 - c as f64;
                        *val = (d[own] + (gs * ds + ge * de) * h).max(0.0);
                    }
                }
            }
        }
        Some((pt, v))
    }

    /// `∇W(p)`: the exact gradient `(∂W/∂s, ∂W/∂e)` of the terminal cost
    /// W = [`LevelSet::value`] that the optimizer minimizes. Inside each
    /// interpolation patch (four neighbouring centers), within one cell, W is
    /// bilinear in the four corner values it uses, so
    ///
    /// ```text
    /// ∂W/∂s = ((1−f_e)(Q₁₀ − Q₀₀) + f_e(Q₁₁ − Q₀₁)) / h
    /// ∂W/∂e = ((1−f_s)(Q₀₁ − Q₀₀) + f_s(Q₁₁ − Q₁₀)) / h
    /// ```
    ///
    /// with `(f_s, f_e)` the position's fractions in the patch. On a patch
    /// edge it is the derivative of the patch `value` uses, the one to the
    /// north and east. (W's gradient jumps across patch edges; where a patch
    /// holds cells of two slownesses, W itself may jump across the cell edge
    /// between them.) Beyond the grid
    /// border, where `value` is clamped, the component across the border is
    /// 0. Zero where W is infinite (an unreachable corner); never NaN for a
    /// finite `p`.
    ///
    /// `d/dt W(x_a(t)) = ∇W·ẋ_a` exactly, which is what makes (6) the
    /// paper's Ẇ + q ≤ 0.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// // Q = 2·north + 3·east + north·east on a 1 m grid (centers at k + ½).
    /// let v = (0..16).map(|k| {
    ///     let (s, e) = ((k / 4) as f64 + 0.5, (k % 4) as f64 + 0.5);
    ///     2.0 * s + 3.0 * e + s * e
    /// });
    /// let q = Grid::from_vec(4, 4, 1.0, v.collect()).unwrap();
    /// let ls = LevelSet::from_q(q);
    /// // Bilinear functions are reproduced exactly: ∇ = (2 + e, 3 + s).
    /// let g = ls.gradient(Pos::new(1.7, 2.2));
    /// assert!((g.x - 4.2).abs() < 1e-12 && (g.y - 4.7).abs() < 1e-12);
    /// ```
    pub fn gradient(&self, p: Pos) -> Vector2<f64> {
        let Some((pt, [q00, q01, q10, q11])) = self.w_patch(p) else {
            return Vector2::zeros();
        };
        let h = self.q.cell();
        let (fs, fe) = (pt.fs, pt.fe);
        let ds = if pt.inside_s {
            ((1.0 - fe) * (q10 - q00) + fe * (q11 - q01)) / h
        } else {
            0.0
        };
        let de = if pt.inside_e {
            ((1.0 - fs) * (q01 - q00) + fs * (q11 - q10)) / h
        } else {
            0.0
        };
        let g = Vector2::new(ds, de);
        if g.x.is_finite() && g.y.is_finite() {
            g
        } else {
            Vector2::zeros()
        }
    }

    /// The *descent direction* field at `p`: the bilinear interpolation of
    /// the per-cell upwind gradients `(∂Q/∂s, ∂Q/∂e)`, blending only the
    /// corners of `p`'s own cell's slowness. It is what the global path
    /// ([`LevelSet::descent_path`]) follows and what the arrow field shows;
    /// it is **not** the derivative of [`LevelSet::value`] (that is
    /// [`LevelSet::gradient`], which the matching condition uses). Zero on unreachable cells; never NaN for a
    /// finite `p`.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(30, 30, 1.0, 2.0), Pos::new(15.5, 15.5));
    /// // Due south of the goal, Q grows southward at 2 per meter.
    /// let g = ls.upwind_gradient(Pos::new(5.5, 15.5));
    /// assert!((g.x + 2.0).abs() < 1e-9 && g.y.abs() < 1e-9);
    /// ```
    pub fn upwind_gradient(&self, p: Pos) -> Vector2<f64> {
        if self.q.is_empty() {
            return Vector2::zeros();
        }
        let corners = bilinear_corners(&self.q, p);
        let grads = corners.map(|(k, w)| {
            if w != 0.0 {
                self.gradient_at(k)
            } else {
                (0.0, 0.0)
            }
        });
        let blend = |keep: &dyn Fn(usize) -> bool| {
            let (mut g, mut wsum) = (Vector2::zeros(), 0.0);
            for (&(k, w), &(gs, ge)) in corners.iter().zip(&grads) {
                if w == 0.0 || !keep(k) {
                    continue;
                }
                g += Vector2::new(gs, ge) * w;
                wsum += w;
            }
            (g, wsum)
        };
        if let Some(f) = &self.slowness {
            let (r, c) = clamped_cell(&self.q, p);
            let own = f.key(self.q.idx(r, c));
            let (g, wsum) = blend(&|k| f.key(k) == own);
            if wsum > 0.0 {
                return g / wsum;
            }
        }
        blend(&|_| true).0
    }

    /// The global path: gradient descent on Q from `from`.
    ///
    /// Each step goes `step` meters along `−∇Q/|∇Q|` (clamped to the grid);
    /// a step that does not decrease Q is halved a few times. When no such
    /// step decreases Q — next to a shore, where the bilinear Q mixes in the
    /// land cells' huge values and has local minima at water cell centers —
    /// the path takes one discrete step instead: to the center of the cell
    /// it is in if that is lower, else to the center of that cell's lowest
    /// 4-neighbour (fast marching guarantees every reached cell but the
    /// source has a lower 4-neighbour). Both segments stay inside those two
    /// cells, so they never cut through a third (land) cell.
    ///
    /// The path stops when it comes within one cell of the source (the
    /// source center is then appended), when neither kind of step decreases
    /// Q, when `|∇Q| ≈ 0` away from any lower cell, or when its length
    /// reaches `max_len` (the last gradient step is shortened to fit). The
    /// returned polyline starts at `from`, and Q strictly decreases along its
    /// vertices.
    ///
    /// ```
    /// use rhplan::grid::{Grid, Pos};
    /// use rhplan::levelset::LevelSet;
    /// let ls = LevelSet::compute(&Grid::new(40, 40, 1.0, 1.0), Pos::new(5.5, 5.5));
    /// let path = ls.descent_path(Pos::new(30.5, 20.5), 0.5, 100.0);
    /// assert_eq!(path[0], Pos::new(30.5, 20.5));
    /// assert_eq!(*path.last().unwrap(), ls.source());
    /// ```
    pub fn descent_path(&self, from: Pos, step: f64, max_len: f64) -> Vec<Pos> {
        let mut path = vec![from];
        let valid_step = step.is_finite() && step > 0.0;
        if self.q.is_empty() || !valid_step || max_len.is_nan() || max_len <= 0.0 {
            return path;
        }
        let h = self.q.cell();
        let mut p = from;
        let mut qp = self.value(p);
        let mut len = 0.0;
        while path.len() < MAX_PATH_POINTS {
            if (p - self.source).norm() <= h {
                if p != self.source {
                    path.push(self.source);
                }
                break;
            }
            let remaining = max_len - len;
            if remaining.is_nan() || remaining <= 0.0 {
                break;
            }
            let next = self
                .gradient_step(p, qp, step.min(remaining))
                .or_else(|| self.cell_step(p, qp));
            let Some((next, qn)) = next else {
                break;
            };
            len += (next - p).norm();
            path.push(next);
            p = next;
            qp = qn;
        }
        path
    }

    /// One gradient step from `p` (where Q is `qp`): the first of
    /// `step, step/2, …` along `−∇Q/|∇Q|` whose end (clamped to the grid)
    /// has a smaller Q. `None` when none does or `|∇Q| ≈ 0`.
    fn gradient_step(&self, p: Pos, qp: f64, step: f64) -> Option<(Pos, f64)> {
        let g = self.upwind_gradient(p);
        let gn = g.norm();
        if gn.is_nan() || gn <= GRADIENT_EPS {
            return None;
        }
        let dir = -g / gn;
        let extent = self.q.extent();
        let mut s = step;
        for _ in 0..=MAX_STEP_HALVINGS {
            let raw = p + dir * s;
            let next = Pos::new(raw.x.clamp(0.0, extent.x), raw.y.clamp(0.0, extent.y));
            let qn = self.value(next);
            if qn < qp {
                return Some((next, qn));
            }
            s *= 0.5;
        }
        None
    }

    /// One discrete step from `p` (where Q is `qp`): to the center of the
    /// cell containing `p` if its Q is smaller, else to the center of that
    /// cell's lowest 4-neighbour if its Q is smaller. `None` otherwise.
    fn cell_step(&self, p: Pos, qp: f64) -> Option<(Pos, f64)> {
        let (i, j) = clamped_cell(&self.q, p);
        // Q is sampled with `value` (not read from the cell) so that the
        // vertices' Q, as a caller measures it, strictly decreases.
        let at = |r: usize, c: usize| {
            let center = self.q.center(r, c);
            (center, self.value(center))
        };
        let here = at(i, j);
        if here.1 < qp {
            return Some(here);
        }
        self.q
            .neighbours4(i, j)
            .map(|(r, c)| at(r, c))
            .filter(|&(_, v)| v < qp)
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}
