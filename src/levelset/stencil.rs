//! The Eikonal upwind update shared by the full march and the repair.

use super::Order;

/// One axis of the discrete Eikonal equation: its one-sided derivative is
/// `a · (Q − v) / h`. First order: `a = 1, v = Q₁`. Second order:
/// `(3Q − 4Q₁ + Q₂) / 2h = 1.5 · (Q − (4Q₁ − Q₂)/3) / h`. An axis with no
/// accepted neighbour has `v = +∞`.
#[derive(Clone, Copy, Debug)]
pub(super) struct AxisTerm {
    /// Coefficient of the difference.
    pub(super) a: f64,
    /// Offset value.
    pub(super) v: f64,
}

impl AxisTerm {
    /// The first-order term for the accepted first neighbour `q1`.
    #[inline]
    pub(super) fn first(q1: f64) -> AxisTerm {
        AxisTerm { a: 1.0, v: q1 }
    }

    /// The second-order term when the second neighbour `q2` is accepted
    /// (finite) and not above the first (Sethian's condition), else the
    /// first-order term.
    #[inline]
    pub(super) fn second(q1: f64, q2: f64) -> AxisTerm {
        // `q2 ≤ min(q1, f64::MAX)` is "q2 accepted and q2 ≤ q1"; with q1 = +∞
        // (no axis) it gives v = +∞ again.
        if q2 <= q1.min(f64::MAX) {
            AxisTerm {
                a: 1.5,
                v: (4.0 * q1 - q2) / 3.0,
            }
        } else {
            Self::first(q1)
        }
    }
}

/// Solves `Σ aₖ² (Q − vₖ)² = (F h)²` over the two axes, an absent axis
/// having `v = +∞` (at least one must be present).
///
/// An axis takes part only if the solution lies above its `v` (upwind
/// condition): the one-axis solution of the smaller `v` is used when it does
/// not exceed the other `v`. `None` when the quadratic has a negative
/// discriminant.
#[inline]
fn solve_terms(x: AxisTerm, y: AxisTerm, fh: FhOver) -> Option<f64> {
    let (lo, hi) = if x.v <= y.v { (x, y) } else { (y, x) };
    let single = lo.v + fh.over(lo.a);
    if single <= hi.v {
        return Some(single);
    }
    // Shifted unknown t = Q − lo.v, gap d = hi.v − lo.v ≥ 0, which avoids
    // cancellation when Q is large:
    // (a² + b²) t² − 2 b² d t + b² d² − (F h)² = 0.
    let (a2, b2) = (lo.a * lo.a, hi.a * hi.a);
    let d = hi.v - lo.v;
    let fh = fh.fh;
    let disc = (a2 + b2) * fh * fh - a2 * b2 * d * d;
    (disc >= 0.0).then(|| {
        let num = b2 * d + disc.sqrt();
        // Halving is exact, so it may be a product.
        lo.v + if a2 + b2 == 2.0 {
            num * 0.5
        } else {
            num / (a2 + b2)
        }
    })
}

/// `F h` and `F h / 1.5`, computed once per update so that `F h / a` for
/// the two coefficients `a ∈ {1, 1.5}` is a selection, not a division on
/// the critical path.
#[derive(Clone, Copy, Debug)]
pub(super) struct FhOver {
    /// `F h`.
    fh: f64,
    /// `F h / 1.5`.
    fh_15: f64,
}

impl FhOver {
    /// Both quotients of `fh`.
    #[inline]
    pub(super) fn new(fh: f64) -> Self {
        FhOver {
            fh,
            fh_15: fh / 1.5,
        }
    }

    /// `F h / a` for `a ∈ {1, 1.5}` (bit-identical to the division).
    #[inline]
    pub(super) fn over(self, a: f64) -> f64 {
        if a == 1.0 {
            self.fh
        } else {
            self.fh_15
        }
    }
}

/// The Eikonal update of a cell from its upwind data along each axis
/// (`(q1, q2)`: the smaller accepted first neighbour and the cell behind
/// it, `+∞` where not accepted; at least one axis present), `fh = F h`.
///
/// Second order first (when asked); if that quadratic has no admissible
/// root, first order; if that fails too, the one-dimensional update
/// `min(Q_x, Q_y) + F h`. The result is never below an upwind neighbour.
/// The full march and the repair both use it, so they agree bit for bit.
#[inline(always)]
pub(super) fn two_axis_update(
    order: Order,
    (n1, n2): (f64, f64),
    (e1, e2): (f64, f64),
    fh: f64,
    fho: FhOver,
) -> f64 {
    let second = match order {
        Order::Second => solve_terms(AxisTerm::second(n1, n2), AxisTerm::second(e1, e2), fho),
        Order::First => None,
    };
    let lo = n1.min(e1);
    // The larger first neighbour among the axes present.
    let hi = if n1 == f64::INFINITY {
        e1
    } else if e1 == f64::INFINITY {
        n1
    } else {
        n1.max(e1)
    };
    let value = second
        .or_else(|| solve_terms(AxisTerm::first(n1), AxisTerm::first(e1), fho))
        .unwrap_or(lo + fh);
    value.max(hi)
}
