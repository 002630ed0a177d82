//! Properties over random inputs (proptest): the level set, the terminal
//! cost's gradient, the risk map's guarantee for (6), the Dempster–Shafer
//! fusion and the dynamics' exact linear part.

use nalgebra::{Matrix4, Vector4};
use proptest::prelude::*;
use rhplan::grid::{Grid, Pos};
use rhplan::levelset::LevelSet;
use rhplan::map::belief::{combine, Mass};
use rhplan::map::{CostParams, Layers};
use rhplan::vehicle::{linear_exact, propagate_controls, propagate_segment, State, VehicleParams};

/// A random slowness map: smooth variation in [1, 3] plus obstacle blobs
/// (slowness 1e6, as the planner's land) and a goal cell on free water.
fn slowness_map() -> impl Strategy<Value = (Grid<f64>, Pos)> {
    (
        20usize..70,
        20usize..70,
        prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 1.0f64..6.0), 0..6),
        (0.02f64..0.3, 0.02f64..0.3, 0.0f64..2.0),
        (0.0f64..1.0, 0.0f64..1.0),
    )
        .prop_map(|(rows, cols, blobs, (a, b, amp), (gr, gc))| {
            let mut g = Grid::new(rows, cols, 1.0, 1.0);
            let goal = Pos::new(gr * rows as f64, gc * cols as f64);
            for r in 0..rows {
                for c in 0..cols {
                    let p = g.center(r, c);
                    let mut f = 1.0 + amp * (0.5 + 0.5 * (a * p.x).sin() * (b * p.y).cos());
                    for &(br, bc, rad) in &blobs {
                        let centre = Pos::new(br * rows as f64, bc * cols as f64);
                        if (p - centre).norm() < rad && (goal - centre).norm() > rad + 3.0 {
                            f = 1e6;
                        }
                    }
                    g.set(r, c, f);
                }
            }
            (g, goal)
        })
}

/// A random land map: `rows × cols` 1 m cells of water with round
/// islands and a land bank along the south edge, and a goal on water at
/// least 15 m from every island center's disc.
fn land_map() -> impl Strategy<Value = (Grid<bool>, Pos)> {
    (
        40usize..90,
        40usize..90,
        prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 2.0f64..9.0), 1..7),
        0usize..6,
        (0.2f64..0.8, 0.2f64..0.8),
    )
        .prop_map(|(rows, cols, islands, bank, (gr, gc))| {
            let goal = Pos::new(gr * rows as f64, gc * cols as f64);
            let mut land = Grid::new(rows, cols, 1.0, false);
            for r in 0..rows {
                for c in 0..cols {
                    let p = land.center(r, c);
                    let island = islands.iter().any(|&(ir, ic, rad)| {
                        let centre = Pos::new(ir * rows as f64, ic * cols as f64);
                        (p - centre).norm() < rad && (goal - centre).norm() > rad + 15.0
                    });
                    land.set(r, c, island || (r < bank && goal.x > 15.0 + bank as f64));
                }
            }
            (land, goal)
        })
}

/// Lower bound on the margin of (6) along the descent direction −∇W/|∇W|
/// at speed ν, on every water cell off the ridges: ν/2. The continuum value
/// is ν·F − q = ν + (κ − 1)·q ≥ ν (F = 1 + κq/ν, see `rhplan::map`). The
/// discrete W is less steep than F in the cells at the edge of the
/// near-land band: measured |∇W| ≥ 0.478·F there (64 maps), which is why
/// κ = 3 (κ ≥ 2.1 would do). With κ = 3 the smallest margin measured is
/// 1.02 (on free water), with κ = 2 it is −43 (band-edge cells).
const DESCENT_MARGIN_BOUND: f64 = 0.75;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The gradient (6) uses is the derivative of the terminal cost W the
    /// optimizer minimizes: along random trajectories, d/dt W(x(t)) by a
    /// forward difference over h = 1e-5 s of the model's own motion equals
    /// the mean of ∇W·ẋ_a at its two ends at every sub-step, within 1e-4
    /// relative. Sub-steps whose
    /// difference interval crosses an interpolation patch edge (where W's
    /// gradient jumps) or a cell edge (where W itself may jump when the
    /// patch holds two slownesses, as `LevelSet::gradient` documents: on
    /// these smooth random slownesses every patch does) are skipped; they
    /// are asserted to be rare (at most one per trajectory, or 1%).
    #[test]
    fn the_gradient_in_6_is_the_derivative_of_the_terminal_cost(
        (slow, goal) in slowness_map(),
        (fr, fc, psi) in (0.1f64..0.9, 0.1f64..0.9, -3.0f64..3.0),
        controls in prop::collection::vec(-0.5f64..0.5, 6),
    ) {
        let ls = LevelSet::compute(&slow, goal);
        let p = VehicleParams::default();
        let x0 = State::at(Pos::new(fr * slow.rows() as f64, fc * slow.cols() as f64), psi);
        let mut states = Vec::new();
        propagate_controls(&p, &x0, &controls, 6.0, 6, &mut states);
        let h = 1e-5;
        let (mut checked, mut skipped) = (0, 0);
        let patch = |q: Pos| ((q.x - 0.5).floor(), (q.y - 0.5).floor());
        let cell = |q: Pos| (q.x.floor(), q.y.floor());
        for (k, x) in states.iter().enumerate() {
            let pos = x.position();
            let ext = slow.extent();
            if !(0.5..ext.x - 0.5).contains(&pos.x) || !(0.5..ext.y - 0.5).contains(&pos.y) {
                continue; // beyond the span of cell centers W is clamped
            }
            let u = controls[k / 6];
            let mut out = Vec::new();
            let x_next = propagate_segment(&p, x, u, h, 1, &mut out);
            let next = x_next.position();
            if patch(next) != patch(pos) || cell(next) != cell(pos) {
                skipped += 1;
                continue;
            }
            let fd = (ls.value(next) - ls.value(pos)) / h;
            let g = ls.gradient(pos);
            // The difference quotient is the mean of dW/dt over [t, t + h]:
            // compare it with the mean of ∇W·ẋ_a at the two ends, which
            // leaves no h/2 · d²W/dt² term. (Against the start alone, a
            // random case beside a 10⁶ blob, where W's bilinear cross term
            // is large, measured 39908 against 39895.)
            let analytic =
                0.5 * (g.dot(&x.velocity(&p)) + ls.gradient(next).dot(&x_next.velocity(&p)));
            let scale = 1.0 + g.norm() * p.speed;
            prop_assert!((fd - analytic).abs() <= 1e-4 * scale,
                "sub-step {k} at {pos}: finite difference {fd} vs ∇W·ẋ {analytic}");
            checked += 1;
        }
        // A crossing within 1.5e-5 m of a patch or cell edge: about 6e-5
        // per sub-step.
        prop_assert!(skipped <= 1 + checked / 100, "{skipped} skipped of {checked}");
    }

    /// One risk map for Q and q: on random land maps, at every water cell
    /// (at a point inside it, off the patch edges), travelling along the
    /// descent direction −∇W at speed ν satisfies (6) with a margin of at
    /// least [`DESCENT_MARGIN_BOUND`] — near land too, where q = 10³.
    /// Ridges are left out: where two routes to the goal meet (behind an
    /// island, say) Q is not differentiable, the upwind descent directions
    /// at the patch's corners differ, and the gradient of any interpolant
    /// shrinks. A cell counts as a ridge when two of those directions are
    /// more than 45° apart; at most a quarter of the water cells may be.
    #[test]
    fn the_matching_margin_along_the_descent_direction_is_positive_on_all_water(
        (land, goal) in land_map(),
    ) {
        let nu = VehicleParams::default().speed;
        let layers = Layers::new(&land, CostParams::default(), nu).with_goal(goal);
        let ls = LevelSet::compute(&layers.slowness(), goal);
        let (gs, ge) = ls.gradient_grids();
        let mut worst = f64::INFINITY;
        let (mut water, mut ridges) = (0, 0);
        for r in 1..land.rows() - 1 {
            for c in 1..land.cols() - 1 {
                let p = land.center(r, c) + Pos::new(0.25, 0.25);
                if *land.get(r, c) || (p - ls.source()).norm() < 3.0 {
                    continue;
                }
                water += 1;
                let dirs = [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
                    .map(|(i, j)| Pos::new(*gs.get(i, j), *ge.get(i, j)));
                let apart = |a: &Pos, b: &Pos| {
                    a.dot(b) < a.norm() * b.norm() * std::f64::consts::FRAC_1_SQRT_2
                };
                if dirs.iter().any(|a| a.norm() == 0.0 || dirs.iter().any(|b| apart(a, b))) {
                    ridges += 1;
                    continue;
                }
                let q = layers.q.at(r, c);
                let g = ls.gradient(p);
                let margin = nu * g.norm() - q;
                worst = worst.min(margin);
                prop_assert!(margin >= DESCENT_MARGIN_BOUND,
                    "cell ({r}, {c}): q = {q}, |∇W| = {}, margin {margin}", g.norm());
            }
        }
        prop_assert!(worst.is_finite());
        prop_assert!(4 * ridges <= water, "{ridges} of {water} water cells on ridges");
    }

    /// Q ≥ 0 everywhere, Q = 0 at the goal, and Q never rises along the
    /// descent path (the global path).
    #[test]
    fn q_is_non_negative_zero_at_the_goal_and_falls_along_the_descent_path(
        (slow, goal) in slowness_map(),
        (fr, fc) in (0.0f64..1.0, 0.0f64..1.0),
    ) {
        let ls = LevelSet::compute(&slow, goal);
        prop_assert!(ls.q().data().iter().all(|&q| q >= 0.0));
        prop_assert_eq!(ls.value(ls.source()), 0.0);
        let from = Pos::new(fr * slow.rows() as f64, fc * slow.cols() as f64);
        let path = ls.descent_path(from, 0.5, 500.0);
        for w in path.windows(2) {
            prop_assert!(ls.value(w[1]) <= ls.value(w[0]) + 1e-9,
                "Q rose from {} to {} along the path", ls.value(w[0]), ls.value(w[1]));
        }
    }

    /// On smooth slowness without obstacles the Eikonal residual
    /// | |∇Q| − F | / F, by central differences away from the source, is
    /// small: a median under 1% and a 90th percentile under 5% (kinks where
    /// characteristics meet are the rest).
    #[test]
    fn eikonal_residual_is_small_on_smooth_slowness(
        n in 60usize..120,
        (a, b, amp) in (0.02f64..0.08, 0.02f64..0.08, 0.0f64..1.0),
        (gr, gc) in (0.2f64..0.8, 0.2f64..0.8),
    ) {
        let f = |p: Pos| 1.0 + amp * (0.5 + 0.5 * (a * p.x).sin() * (b * p.y).cos());
        let mut slow = Grid::new(n, n, 1.0, 1.0);
        for r in 0..n {
            for c in 0..n {
                let p = slow.center(r, c);
                slow.set(r, c, f(p));
            }
        }
        let goal = Pos::new(gr * n as f64, gc * n as f64);
        let ls = LevelSet::compute(&slow, goal);
        let q = ls.q();
        let mut res = Vec::new();
        for r in 1..n - 1 {
            for c in 1..n - 1 {
                let p = q.center(r, c);
                if (p - ls.source()).norm() < 8.0 {
                    continue;
                }
                let gs = (q.get(r + 1, c) - q.get(r - 1, c)) / 2.0;
                let ge = (q.get(r, c + 1) - q.get(r, c - 1)) / 2.0;
                res.push(((gs * gs + ge * ge).sqrt() - f(p)).abs() / f(p));
            }
        }
        res.sort_by(f64::total_cmp);
        let at = |x: f64| res[((res.len() - 1) as f64 * x) as usize];
        prop_assert!(at(0.5) < 0.01, "median residual {}", at(0.5));
        prop_assert!(at(0.9) < 0.05, "90th percentile residual {}", at(0.9));
    }

    /// Dempster's rule keeps masses in [0, 1] summing to 1 after any
    /// sequence of combinations (total conflict is refused, not divided by 0).
    #[test]
    fn dempster_shafer_masses_stay_a_distribution(
        prior in (0.0f32..1.0, 0.0f32..1.0),
        evidence in prop::collection::vec((0.0f32..1.0, 0.0f32..1.0), 1..40),
    ) {
        let mass = |(l, w): (f32, f32)| Mass::new(l, w * (1.0 - l)).unwrap();
        let mut m = mass(prior);
        for e in evidence {
            if let Some(next) = combine(m, mass(e)) {
                m = next;
            }
            for v in [m.land, m.water, m.unknown] {
                prop_assert!((0.0..=1.0).contains(&v), "{m:?}");
            }
            prop_assert!((m.land + m.water + m.unknown - 1.0).abs() < 1e-5, "{m:?}");
        }
    }

    /// The exact solution of the linear part (β, ψ, r) equals the matrix
    /// exponential of the augmented system [[A, b], [0, 0]].
    #[test]
    fn the_linear_part_is_the_matrix_exponential(
        (beta, psi, r) in (-0.5f64..0.5, -3.0f64..3.0, -0.8f64..0.8),
        u in -0.5f64..0.5,
        t in 0.0f64..30.0,
    ) {
        let p = VehicleParams::default();
        let x = State { beta, psi, r, ..State::default() };
        let (b1, p1, r1) = linear_exact(&p, &x, u, t);
        let (a, bv) = (p.a_matrix(), p.b_vector());
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&bv);
        let y = (m * t).exp() * Vector4::new(beta, psi, r, u);
        for (got, want) in [(b1, y[0]), (p1, y[1]), (r1, y[2])] {
            prop_assert!((got - want).abs() <= 1e-9 * (1.0 + want.abs()), "{got} vs {want}");
        }
    }
}
