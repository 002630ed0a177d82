//! Box-constrained Hooke–Jeeves pattern search (Hooke & Jeeves 1961, the
//! paper's ref. \[5\]): the derivative-free optimizer over the segment controls.
//!
//! One iteration, with base point `b` and step `h`:
//! 1. *Exploratory move* around `b`: for each coordinate in turn try `+h`, and
//!    if that does not strictly improve, `−h`; keep the first strict improvement.
//!    Trial points are clamped into the box; a trial that clamping leaves where
//!    it was is skipped (not evaluated).
//! 2. If the exploration found `x` with `f(x) < f(b)`: *pattern move* to
//!    `p = x + (x − b)` (clamped), explore around `p`; if the result beats `f(x)`
//!    it becomes the new `x` and the pattern repeats from it, otherwise the
//!    search restarts at step 1 around `x`.
//! 3. If the exploration failed, shrink `h`.
//!
//! The search stops when `h < min_step` or when `max_evals` evaluations have
//! been spent, and returns the best point evaluated. All comparisons are strict,
//! so the result depends only on `f`, `x0` and the box: it is deterministic.
//!
//! An exploratory trial is only ever compared with the value of the point it
//! perturbs, and is dropped unless it is strictly lower. So
//! [`HookeJeeves::minimize_bounded`] passes that value to the objective as a
//! bound, and an [`Objective`] that can tell early that `f ≥ bound` may stop
//! there: same decisions, same result, fewer operations.

/// Settings of the Hooke–Jeeves search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HookeJeeves {
    /// Step of the first exploratory moves (same for every coordinate).
    pub initial_step: f64,
    /// Factor applied to the step after a failed exploration, in `(0, 1)`.
    pub shrink: f64,
    /// The search stops once the step falls below this (> 0).
    pub min_step: f64,
    /// Hard limit on the number of evaluations of `f`; never exceeded.
    pub max_evals: usize,
}

impl Default for HookeJeeves {
    /// Step 0.25 halved down to 4e-3 (controls live in [−0.5, 0.5]). On the
    /// riverine run this needs ~35% fewer evaluations per replan than 1e-3
    /// (median 2642 vs 4083) and, there, gave a shorter path (1821 m vs
    /// 1908 m) with an earlier matching failure at the new shore.
    fn default() -> Self {
        Self {
            initial_step: 0.25,
            shrink: 0.5,
            min_step: 4e-3,
            max_evals: 4000,
        }
    }
}

/// Outcome of [`HookeJeeves::minimize`].
#[derive(Clone, Debug, PartialEq)]
pub struct HjResult {
    /// The best point evaluated (inside the box).
    pub x: Vec<f64>,
    /// `f(x)`, with NaN reported as `+∞`; `+∞` if `f` was never evaluated
    /// (`max_evals == 0`).
    pub f: f64,
    /// Number of evaluations of `f` (≤ `max_evals`).
    pub evals: usize,
    /// Number of times the base point moved (successful exploratory moves
    /// plus accepted pattern moves).
    pub iterations: usize,
}

/// An objective that may stop evaluating once it knows the value cannot
/// beat a bound (for [`HookeJeeves::minimize_bounded`]).
pub trait Objective {
    /// `f(x)` exactly when `f(x) < bound`; otherwise any value `≥ bound`
    /// (for instance a partial sum of non-negative terms that already reached
    /// it) or NaN. `bound = +∞` asks for `f(x)` itself.
    fn eval(&mut self, x: &[f64], bound: f64) -> f64;
}

impl<T: Objective + ?Sized> Objective for &mut T {
    fn eval(&mut self, x: &[f64], bound: f64) -> f64 {
        (**self).eval(x, bound)
    }
}

/// A plain function as an [`Objective`] that ignores the bound.
struct Exact<F>(F);

impl<F: FnMut(&[f64]) -> f64> Objective for Exact<F> {
    fn eval(&mut self, x: &[f64], _bound: f64) -> f64 {
        (self.0)(x)
    }
}

/// A setting of [`HookeJeeves`] that would not let the search terminate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InvalidSearch {
    /// `initial_step` is not finite and > 0.
    InitialStep,
    /// `shrink` is not in (0, 1).
    Shrink,
    /// `min_step` is not finite and > 0.
    MinStep,
}

impl std::fmt::Display for InvalidSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            InvalidSearch::InitialStep => "Hooke-Jeeves initial_step must be finite and > 0",
            InvalidSearch::Shrink => "Hooke-Jeeves shrink must lie in (0, 1)",
            InvalidSearch::MinStep => "Hooke-Jeeves min_step must be finite and > 0",
        })
    }
}

impl HookeJeeves {
    /// Checks the settings: `initial_step` finite and > 0, `0 < shrink < 1`,
    /// `min_step` finite and > 0. These guarantee termination.
    ///
    /// ```
    /// use rhplan::planner::hooke_jeeves::HookeJeeves;
    /// assert!(HookeJeeves::default().validate().is_ok());
    /// use rhplan::planner::hooke_jeeves::InvalidSearch;
    /// let bad = HookeJeeves { shrink: 1.0, ..HookeJeeves::default() };
    /// assert_eq!(bad.validate(), Err(InvalidSearch::Shrink));
    /// ```
    pub fn validate(&self) -> Result<(), InvalidSearch> {
        if !(self.initial_step.is_finite() && self.initial_step > 0.0) {
            return Err(InvalidSearch::InitialStep);
        }
        if !(self.shrink > 0.0 && self.shrink < 1.0) {
            return Err(InvalidSearch::Shrink);
        }
        if !(self.min_step.is_finite() && self.min_step > 0.0) {
            return Err(InvalidSearch::MinStep);
        }
        Ok(())
    }

    /// Minimizes `f` over the box `[lower, upper]` starting from `x0`
    /// (clamped into the box first; a NaN coordinate becomes its lower bound).
    /// NaN costs count as `+∞`.
    ///
    /// # Panics
    /// If the settings fail [`HookeJeeves::validate`], if `x0`, `lower` and
    /// `upper` differ in length, or if some `lower[i] > upper[i]` or a bound is NaN.
    ///
    /// ```
    /// use rhplan::planner::hooke_jeeves::HookeJeeves;
    /// let hj = HookeJeeves::default();
    /// let f = |x: &[f64]| (x[0] - 0.3).powi(2) + (x[1] + 2.0).powi(2);
    /// let res = hj.minimize(f, &[0.0, 0.0], &[-1.0, -1.0], &[1.0, 1.0]);
    /// assert!((res.x[0] - 0.3).abs() <= hj.min_step);
    /// assert_eq!(res.x[1], -1.0); // the unconstrained minimum is outside the box
    /// assert!(res.evals <= hj.max_evals);
    /// ```
    pub fn minimize(
        &self,
        f: impl FnMut(&[f64]) -> f64,
        x0: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> HjResult {
        self.minimize_bounded(Exact(f), x0, lower, upper)
    }

    /// [`HookeJeeves::minimize`] for an objective that may stop early: each
    /// exploratory trial is evaluated with the value it must beat as its
    /// bound (the first evaluation and pattern points with `+∞`, since their
    /// values become the reference for the trials after them). The result,
    /// including `evals` and `iterations`, is the one `minimize` gives for
    /// the exact `f`, to the bit.
    ///
    /// ```
    /// use rhplan::planner::hooke_jeeves::{HookeJeeves, Objective};
    /// // Σ (x_i − c_i)²: the partial sums never decrease, so stop once one
    /// // reaches the bound.
    /// struct Sum(usize);
    /// impl Objective for Sum {
    ///     fn eval(&mut self, x: &[f64], bound: f64) -> f64 {
    ///         let mut acc = 0.0;
    ///         for (i, xi) in x.iter().enumerate() {
    ///             acc += (xi - 0.1 * i as f64).powi(2);
    ///             self.0 += 1;
    ///             if acc >= bound {
    ///                 break;
    ///             }
    ///         }
    ///         acc
    ///     }
    /// }
    /// let hj = HookeJeeves::default();
    /// let (lo, hi) = ([-1.0; 6], [1.0; 6]);
    /// let mut terms = Sum(0);
    /// let bounded = hj.minimize_bounded(&mut terms, &[0.0; 6], &lo, &hi);
    /// let exact = hj.minimize(|x: &[f64]| Sum(0).eval(x, f64::INFINITY), &[0.0; 6], &lo, &hi);
    /// assert_eq!(bounded, exact);
    /// assert!(terms.0 < 6 * exact.evals);
    /// ```
    pub fn minimize_bounded(
        &self,
        f: impl Objective,
        x0: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> HjResult {
        if let Err(e) = self.validate() {
            panic!("{e}");
        }
        assert!(
            x0.len() == lower.len() && x0.len() == upper.len(),
            "Hooke-Jeeves: x0, lower and upper must have the same length"
        );
        assert!(
            lower.iter().zip(upper).all(|(l, u)| l <= u),
            "Hooke-Jeeves: need lower[i] <= upper[i] (and no NaN bounds)"
        );
        let base: Vec<f64> = x0
            .iter()
            .zip(lower.iter().zip(upper))
            .map(|(&x, (&l, &u))| clamp(x, l, u))
            .collect();
        let mut search = Search {
            bounds: Bounds { lower, upper },
            budget: Budget {
                f,
                evals: 0,
                max_evals: self.max_evals,
                best_x: base.clone(),
                best_f: f64::INFINITY,
            },
            iterations: 0,
        };
        // `None` only says the budget ran out; the best point is kept anyway.
        let _ = search.run(self, base);
        HjResult {
            x: search.budget.best_x,
            f: search.budget.best_f,
            evals: search.budget.evals,
            iterations: search.iterations,
        }
    }
}

/// `x` clamped into `[lo, hi]` (requires `lo <= hi`; NaN `x` gives `lo`).
#[inline]
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

/// The box.
struct Bounds<'a> {
    lower: &'a [f64],
    upper: &'a [f64],
}

/// The objective with an evaluation budget, remembering the best point seen.
struct Budget<F> {
    f: F,
    evals: usize,
    max_evals: usize,
    best_x: Vec<f64>,
    best_f: f64,
}

impl<F: Objective> Budget<F> {
    /// `f(x)` (NaN → +∞) when it is below `bound`, else some value
    /// `≥ bound`; `None` once the budget is spent. A value `≥ bound` never
    /// becomes the best: `bound` is always the value of a point already
    /// evaluated (or +∞), so `best_f ≤ bound`.
    fn eval(&mut self, x: &[f64], bound: f64) -> Option<f64> {
        if self.evals >= self.max_evals {
            return None;
        }
        self.evals += 1;
        let v = self.f.eval(x, bound);
        let v = if v.is_nan() { f64::INFINITY } else { v };
        if v < self.best_f {
            self.best_f = v;
            self.best_x.copy_from_slice(x);
        }
        Some(v)
    }
}

/// The running search: box, budget and counters.
struct Search<'a, F> {
    bounds: Bounds<'a>,
    budget: Budget<F>,
    iterations: usize,
}

impl<F: Objective> Search<'_, F> {
    /// The Hooke–Jeeves iteration from the (clamped) `base`; `None` when the
    /// evaluation budget ran out.
    fn run(&mut self, hj: &HookeJeeves, mut base: Vec<f64>) -> Option<()> {
        let mut f_base = self.budget.eval(&base, f64::INFINITY)?;
        let mut x = base.clone();
        let mut pattern = base.clone();
        let mut step = hj.initial_step;
        while step >= hj.min_step {
            x.copy_from_slice(&base);
            let mut f_x = self.explore(&mut x, f_base, step)?;
            if f_x >= f_base {
                step *= hj.shrink;
                continue;
            }
            // Pattern moves while they keep improving.
            loop {
                self.iterations += 1;
                for i in 0..x.len() {
                    let p = x[i] + (x[i] - base[i]);
                    pattern[i] = clamp(p, self.bounds.lower[i], self.bounds.upper[i]);
                }
                std::mem::swap(&mut base, &mut x);
                f_base = f_x;
                if pattern == base {
                    // Clamping cancelled the pattern move: exploring here is
                    // exactly what the outer loop does next.
                    break;
                }
                // Exact: the exploration around the pattern point compares
                // its trials with f_p.
                let f_p = self.budget.eval(&pattern, f64::INFINITY)?;
                let f_e = self.explore(&mut pattern, f_p, step)?;
                if f_e < f_base {
                    std::mem::swap(&mut x, &mut pattern);
                    f_x = f_e;
                } else {
                    break;
                }
            }
        }
        Some(())
    }

    /// Exploratory move around `x` (value `f_x`) with `step`, in place;
    /// returns the value at the new `x`.
    fn explore(&mut self, x: &mut [f64], mut f_x: f64, step: f64) -> Option<f64> {
        for i in 0..x.len() {
            let xi = x[i];
            let (lo, hi) = (self.bounds.lower[i], self.bounds.upper[i]);
            let mut improved = false;
            for trial in [clamp(xi + step, lo, hi), clamp(xi - step, lo, hi)] {
                if trial == xi {
                    continue;
                }
                x[i] = trial;
                // Only "is f_t < f_x?" matters: f_x is the bound.
                let f_t = self.budget.eval(x, f_x)?;
                if f_t < f_x {
                    f_x = f_t;
                    improved = true;
                    break;
                }
            }
            if !improved {
                x[i] = xi;
            }
        }
        Some(f_x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn rosenbrock(x: &[f64]) -> f64 {
        100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2)
    }

    #[test]
    fn separable_quadratic_10d_within_min_step() {
        // The search stops after a failed exploration at step h ≥ min_step,
        // and the next step h·shrink < min_step, so h < min_step/shrink = 2·min_step.
        // For a separable quadratic a failed exploration at x means, for every i,
        // (x_i ± h − c_i)² ≥ (x_i − c_i)², i.e. |x_i − c_i| ≤ h/2 < min_step.
        let hj = HookeJeeves {
            max_evals: 100_000,
            ..HookeJeeves::default()
        };
        let c: Vec<f64> = (0..10).map(|i| 0.3137 * i as f64 - 1.1).collect();
        let w: Vec<f64> = (0..10).map(|i| 1.0 + i as f64).collect();
        let f = |x: &[f64]| {
            x.iter()
                .zip(&c)
                .zip(&w)
                .map(|((x, c), w)| w * (x - c).powi(2))
                .sum::<f64>()
        };
        let res = hj.minimize(f, &[0.0; 10], &[-5.0; 10], &[5.0; 10]);
        assert!(
            res.evals < hj.max_evals,
            "stopped by the step, not the budget"
        );
        for (x, c) in res.x.iter().zip(&c) {
            assert!((x - c).abs() <= hj.min_step, "{x} vs {c}");
        }
    }

    #[test]
    fn coupled_quadratic_6d_within_gradient_bound() {
        // f = ½(x−c)ᵀH(x−c). A failed exploration at step h means
        // f(x ± h eᵢ) − f(x) = ±h gᵢ + ½h² Hᵢᵢ ≥ 0, so |gᵢ| ≤ ½ h Hᵢᵢ with
        // h < 2·min_step; then |x − c| = |H⁻¹g| ≤ ‖H⁻¹‖₂·‖g‖.
        let n = 6;
        let hmat = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                4.0 + i as f64
            } else {
                1.0 / (1.0 + (i as f64 - j as f64).abs())
            }
        });
        let c = DVector::from_fn(n, |i, _| 0.7 - 0.29 * i as f64);
        let f = |x: &[f64]| {
            let d = DVector::from_column_slice(x) - &c;
            0.5 * d.dot(&(&hmat * &d))
        };
        let hj = HookeJeeves {
            min_step: 1e-4,
            max_evals: 200_000,
            ..HookeJeeves::default()
        };
        let res = hj.minimize(f, &[0.0; 6], &[-3.0; 6], &[3.0; 6]);
        assert!(res.evals < hj.max_evals);
        let h = 2.0 * hj.min_step;
        let g_bound = (0..n)
            .map(|i| (0.5 * h * hmat[(i, i)]).powi(2))
            .sum::<f64>()
            .sqrt();
        let eig = hmat.clone().symmetric_eigen().eigenvalues;
        let inv_norm = 1.0 / eig.min();
        assert!(eig.min() > 0.0);
        let err = (DVector::from_column_slice(&res.x) - &c).norm();
        assert!(err <= inv_norm * g_bound, "{err} > {}", inv_norm * g_bound);
    }

    #[test]
    fn rosenbrock_reaches_the_valley_minimum() {
        // The defaults stop at a step below 4e-3, within 1e-2 of (1, 1); a
        // finer min_step reaches (1, 1) to ~1e-7 in about 430 evals.
        let coarse =
            HookeJeeves::default().minimize(rosenbrock, &[-1.2, 1.0], &[-5.0; 2], &[5.0; 2]);
        assert!((coarse.x[0] - 1.0).abs() < 1e-2 && (coarse.x[1] - 1.0).abs() < 1e-2);
        let hj = HookeJeeves {
            initial_step: 0.5,
            min_step: 1e-7,
            max_evals: 200_000,
            ..HookeJeeves::default()
        };
        let res = hj.minimize(rosenbrock, &[-1.2, 1.0], &[-5.0; 2], &[5.0; 2]);
        assert!((res.x[0] - 1.0).abs() < 1e-2, "{:?}", res);
        assert!((res.x[1] - 1.0).abs() < 1e-2, "{:?}", res);
        assert!(res.f < 1e-4);
        assert!(res.evals <= hj.max_evals);
    }

    #[test]
    fn minimum_outside_the_box_lands_exactly_on_the_bound() {
        // Unconstrained minimum at (3, −0.4, −2): coordinates 0 and 2 must end
        // exactly on their bounds (clamping, not rounding), coordinate 1 inside.
        // x0 = 0.1 is off the step lattice, so only clamping can hit ±1 exactly.
        let f = |x: &[f64]| (x[0] - 3.0).powi(2) + (x[1] + 0.4).powi(2) + (x[2] + 2.0).powi(2);
        let hj = HookeJeeves::default();
        let res = hj.minimize(f, &[0.1, 0.1, 0.1], &[-1.0; 3], &[1.0; 3]);
        assert_eq!(res.x[0], 1.0);
        assert_eq!(res.x[2], -1.0);
        assert!((res.x[1] + 0.4).abs() <= hj.min_step);
        // Out-of-box x0 is clamped before the first evaluation.
        let mut first = None;
        let g = |x: &[f64]| {
            first.get_or_insert_with(|| x.to_vec());
            f(x)
        };
        let _ = hj.minimize(g, &[7.0, f64::NAN, -9.0], &[-1.0; 3], &[1.0; 3]);
        assert_eq!(first, Some(vec![1.0, -1.0, -1.0]));
    }

    #[test]
    fn max_evals_is_never_exceeded() {
        for max_evals in [0, 1, 2, 7, 37, 500] {
            let hj = HookeJeeves {
                min_step: 1e-12,
                max_evals,
                ..HookeJeeves::default()
            };
            let mut calls = 0;
            let f = |x: &[f64]| {
                calls += 1;
                rosenbrock(x)
            };
            let res = hj.minimize(f, &[-1.2, 1.0], &[-5.0; 2], &[5.0; 2]);
            // min_step is tiny, so the budget is what stops the search: exactly spent.
            assert_eq!(res.evals, max_evals);
            assert_eq!(calls, max_evals);
            if max_evals == 0 {
                assert_eq!(res.f, f64::INFINITY);
                assert_eq!(res.x, vec![-1.2, 1.0]);
            } else {
                assert_eq!(res.f, rosenbrock(&res.x));
                assert!(res.f <= rosenbrock(&[-1.2, 1.0]));
            }
        }
    }

    #[test]
    fn nan_costs_are_avoided_and_runs_are_deterministic() {
        // NaN on the half plane x0 + x1 > 1 (the unconstrained minimum (1, 1)
        // lies there): the result must be finite and on the feasible side.
        let f = |x: &[f64]| {
            if x[0] + x[1] > 1.0 {
                f64::NAN
            } else {
                rosenbrock(x)
            }
        };
        let hj = HookeJeeves {
            max_evals: 20_000,
            ..HookeJeeves::default()
        };
        let a = hj.minimize(f, &[-1.2, 1.0], &[-2.0; 2], &[2.0; 2]);
        let b = hj.minimize(f, &[-1.2, 1.0], &[-2.0; 2], &[2.0; 2]);
        assert_eq!(a, b);
        assert!(a.f.is_finite() && a.x[0] + a.x[1] <= 1.0);
        assert!(a.f < rosenbrock(&[-1.2, 1.0]));
    }

    #[test]
    fn degenerate_box_and_empty_problem_terminate() {
        let hj = HookeJeeves::default();
        let res = hj.minimize(|x: &[f64]| x[0], &[0.3], &[0.5], &[0.5]);
        assert_eq!((res.x, res.f, res.evals), (vec![0.5], 0.5, 1));
        let res = hj.minimize(|_: &[f64]| 2.0, &[], &[], &[]);
        assert_eq!((res.f, res.evals, res.iterations), (2.0, 1, 0));
    }

    /// Honours the [`Objective`] contract as loosely as allowed: below the
    /// bound the exact value, otherwise the bound itself, a value above it,
    /// +∞ or NaN, chosen by a counter.
    struct Adversary<F> {
        f: F,
        calls: usize,
        pruned: usize,
    }

    impl<F: FnMut(&[f64]) -> f64> Objective for Adversary<F> {
        fn eval(&mut self, x: &[f64], bound: f64) -> f64 {
            let v = (self.f)(x);
            self.calls += 1;
            if v < bound || bound == f64::INFINITY {
                return v;
            }
            self.pruned += 1;
            match self.calls % 4 {
                0 => bound,
                1 => bound + 1.0,
                2 => f64::INFINITY,
                _ => f64::NAN,
            }
        }
    }

    #[test]
    fn bounded_search_makes_the_same_decisions_as_the_exact_one() {
        // Rosenbrock-like and NaN-holed objectives from many starts: the
        // bounded search must return exactly what the exact one does.
        let mut seed = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        let f = |x: &[f64]| {
            let mut acc = 0.0;
            for w in x.windows(2) {
                acc += 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2);
            }
            if x[0] > 1.5 {
                f64::NAN
            } else {
                acc
            }
        };
        let hj = HookeJeeves {
            max_evals: 3000,
            ..HookeJeeves::default()
        };
        let mut pruned = 0;
        for _ in 0..40 {
            let x0: Vec<f64> = (0..5).map(|_| next()).collect();
            let (lo, hi) = ([-2.0; 5], [2.0; 5]);
            let exact = hj.minimize(f, &x0, &lo, &hi);
            let mut adv = Adversary {
                f,
                calls: 0,
                pruned: 0,
            };
            let bounded = hj.minimize_bounded(&mut adv, &x0, &lo, &hi);
            assert_eq!(exact, bounded);
            assert_eq!(adv.calls, exact.evals);
            pruned += adv.pruned;
        }
        assert!(pruned > 1000, "the adversary pruned only {pruned} trials");
    }

    #[test]
    #[should_panic(expected = "same length")]
    fn mismatched_lengths_panic() {
        let _ = HookeJeeves::default().minimize(|_: &[f64]| 0.0, &[0.0], &[], &[]);
    }
}
