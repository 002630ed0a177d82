//! The matching condition (6) of the paper:
//!
//! q(t, x(t), u(t)) ≤ −∇Q_i(Lx(t)) · ẋ_a(t)   for all t ∈ [T − δ, T].
//!
//! With q = 0 on water it says the end of the trajectory moves downhill on
//! Q_i: the angle between −∇Q_i and the direction of travel is under 90°.
//! Within 10 m of land (q = 1e3) it cannot hold at 1.5 m/s on water where
//! |∇Q| = 1, so a trajectory that ends hugging newly found shore fails.

use crate::grid::Pos;
use crate::planner::{CostInputs, Plan};
use crate::vehicle::VehicleParams;

/// The outcome of one check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MatchingCheck {
    /// True when (6) holds at every sample of the window (or the trajectory
    /// reaches the goal, after which q = 0 and Q = 0).
    pub pass: bool,
    /// min over the window of −∇Q·ẋ_a − q (≥ 0 ⇔ pass); NaN when the goal
    /// is reached inside the horizon.
    pub margin: f64,
    /// Angle between −∇Q and ẋ_a at the end of the trajectory, degrees.
    pub angle_deg: f64,
    /// The largest such angle over the window, degrees.
    pub max_angle_deg: f64,
    /// The largest q over the window.
    pub q_max: f64,
    /// The trajectory reaches the goal within the horizon.
    pub goal_in_horizon: bool,
    /// Where the trajectory ends.
    pub end: Pos,
    /// −∇Q at the end (the direction of the global path there).
    pub descent_at_end: Pos,
}

/// One sample of the window [T − δ, T] where (6) is checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowSample {
    /// Time since the start of the horizon, s.
    pub t: f64,
    /// −∇W at the sample.
    pub descent: Pos,
    /// ẋ_a, the velocity over ground.
    pub velocity: Pos,
    /// The left side of (6): q at the sample.
    pub q: f64,
}

impl WindowSample {
    /// The right side of (6): −∇W · ẋ_a.
    pub fn rate(&self) -> f64 {
        self.descent.dot(&self.velocity)
    }
}

/// The samples of `plan` that (6) is checked at (t ∈ [T − δ, T]), with
/// both sides of the inequality; empty when the plan reaches the goal.
pub fn window<'a>(
    plan: &'a Plan,
    inputs: &'a CostInputs,
    vehicle: &'a VehicleParams,
) -> impl Iterator<Item = WindowSample> + 'a {
    let t_end = plan.segments.horizon();
    let t_start = t_end - plan.segments.delta - 1e-9;
    let live = !plan.cost.reaches_goal;
    plan.samples
        .iter()
        .filter(move |s| live && s.t >= t_start)
        .map(move |s| {
            let p = s.x.position();
            WindowSample {
                t: s.t,
                descent: -inputs.level_set.gradient(p),
                velocity: s.x.velocity(vehicle),
                q: inputs.q_at(p),
            }
        })
}

/// Evaluates (6) on the samples of `plan` with t ∈ [T − δ, T].
pub fn check(plan: &Plan, inputs: &CostInputs, vehicle: &VehicleParams) -> MatchingCheck {
    let last = plan.samples.last().expect("a plan has samples");
    let end = last.x.position();
    let descent_at_end = -inputs.level_set.gradient(end);
    if plan.cost.reaches_goal {
        return MatchingCheck {
            pass: true,
            margin: f64::NAN,
            angle_deg: 0.0,
            max_angle_deg: 0.0,
            q_max: 0.0,
            goal_in_horizon: true,
            end,
            descent_at_end,
        };
    }
    let mut margin = f64::INFINITY;
    let mut max_angle: f64 = 0.0;
    let mut q_max: f64 = 0.0;
    for s in window(plan, inputs, vehicle) {
        margin = margin.min(s.rate() - s.q);
        max_angle = max_angle.max(angle_deg(s.descent, s.velocity));
        q_max = q_max.max(s.q);
    }
    MatchingCheck {
        pass: margin >= 0.0,
        margin,
        angle_deg: angle_deg(descent_at_end, last.x.velocity(vehicle)),
        max_angle_deg: max_angle,
        q_max,
        goal_in_horizon: false,
        end,
        descent_at_end,
    }
}

/// The angle between two vectors in degrees; 0 if either is (near) zero.
pub fn angle_deg(a: Pos, b: Pos) -> f64 {
    let n = a.norm() * b.norm();
    if n < 1e-12 {
        return 0.0;
    }
    (a.dot(&b) / n).clamp(-1.0, 1.0).acos().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{CostTerms, Sample, Segments};
    use crate::testkit::CostField;
    use crate::vehicle::State;

    /// A 400 m × 400 m open-water map, goal at the far east, so −∇Q ≈ east.
    fn setup() -> CostField {
        CostField::open_water(400, 400, Pos::new(200.0, 395.0))
    }

    /// A straight 60 s trajectory at course `course` (rad from north) from (200, 100).
    fn straight_plan(course: f64) -> Plan {
        let seg = Segments {
            count: 10,
            delta: 6.0,
            substeps: 6,
        };
        let v = VehicleParams::default();
        let samples = (1..=60)
            .map(|k| {
                let t = k as f64;
                Sample {
                    t,
                    x: State {
                        s: 200.0 + v.speed * t * course.cos(),
                        e: 100.0 + v.speed * t * course.sin(),
                        beta: 0.0,
                        psi: course,
                        r: 0.0,
                    },
                    u: 0.0,
                }
            })
            .collect();
        Plan {
            controls: vec![0.0; 10],
            samples,
            cost: CostTerms::default(),
            segments: seg,
            evals: 0,
            substeps: 0,
            start_index: 0,
            candidates: Vec::new(),
        }
    }

    fn run(field: &CostField, course_deg: f64) -> MatchingCheck {
        check(
            &straight_plan(course_deg.to_radians()),
            &field.inputs(),
            &VehicleParams::default(),
        )
    }

    #[test]
    fn aligned_passes_with_margin_near_speed() {
        let field = setup();
        let c = run(&field, 90.0);
        assert!(c.pass);
        // |∇Q| = 1 on water, so the margin is ν·cos(angle) ≈ 1.5 m/s.
        assert!((c.margin - 1.5).abs() < 0.05, "{c:?}");
        assert!(c.angle_deg < 3.0);
    }

    #[test]
    fn perpendicular_is_the_boundary_and_reversed_fails() {
        let field = setup();
        // Heading north from (200, 100) to (290, 100) while the goal is at
        // (200, 395): at the end −∇Q points to the goal, acos(−90/308) ≈ 107°
        // from north, so the margin is 1.5·cos 107° ≈ −0.44 and (6) fails.
        let c = run(&field, 0.0);
        assert!(!c.pass, "{c:?}");
        assert!((c.angle_deg - 107.0).abs() < 3.0, "{c:?}");
        assert!((c.margin + 0.44).abs() < 0.1, "{c:?}");
        let c = run(&field, 270.0);
        assert!(!c.pass && c.angle_deg > 170.0, "{c:?}");
        assert!((c.margin + 1.5).abs() < 0.05, "{c:?}");
    }

    #[test]
    fn the_window_holds_both_sides_of_the_inequality_the_check_reads() {
        let mut field = setup();
        for r in 0..400 {
            for c in 180..192 {
                field.q.set(r, c, 1e3);
            }
        }
        for course in [0.0, 45.0, 90.0, 180.0] {
            let plan = straight_plan(f64::to_radians(course));
            let v = VehicleParams::default();
            let c = check(&plan, &field.inputs(), &v);
            let w: Vec<_> = window(&plan, &field.inputs(), &v).collect();
            // The last δ = 6 s of a 60 s plan sampled every second.
            assert_eq!(w.len(), 7, "{course}");
            assert!(w.iter().all(|s| s.t >= 54.0 - 1e-9));
            let m = w
                .iter()
                .map(|s| s.rate() - s.q)
                .fold(f64::INFINITY, f64::min);
            assert_eq!(m.to_bits(), c.margin.to_bits(), "{course}");
            let q = w.iter().map(|s| s.q).fold(0.0, f64::max);
            assert_eq!(q, c.q_max);
        }
    }

    #[test]
    fn near_land_fails_even_when_aligned() {
        let mut field = setup();
        // A band of q = 1e3 (within 10 m of land) across the end of the trajectory.
        for r in 0..400 {
            for c in 180..192 {
                field.q.set(r, c, 1e3);
            }
        }
        let c = run(&field, 90.0);
        assert!(!c.pass && c.q_max == 1e3, "{c:?}");
        assert!(c.angle_deg < 3.0);
        assert!(c.margin < -990.0);
    }
}
