//! The USV model of the paper, eqs. (7)–(8), and its integration.
//!
//! State `x = [s, e, β, ψ, r]`: north and east position (m), side-slip angle
//! β, yaw angle ψ and yaw rate r (rad, rad/s). The control `u` is a scalar
//! rudder-like input. The heading dynamics are linear (eq. 7),
//!
//! ```text
//! β̇ = −β/τβ − (Kβ/τβ)·u,   ψ̇ = r,   ṙ = −r/τr + (Kr/τr)·u,
//! ```
//!
//! The input column is the paper's `[−Kβ/τβ, 0, Kr/τr]ᵀ`, minus sign on the
//! side-slip entry as printed: a control that turns the vessel to starboard
//! (u > 0, yaw rate Kr·u > 0) builds up side-slip to port (β → −Kβ·u), so the
//! velocity points outside the turn, as on a real hull, and the course ψ + β
//! first swings *away* from the turn (β̇(0⁺) = −Kβu/τβ while ψ̇(0⁺) = r(0) = 0).
//!
//! and the position follows the course angle ψ + β at constant speed ν (eq. 8),
//!
//! ```text
//! ṡ = ν·cos(ψ + β),   ė = ν·sin(ψ + β).
//! ```
//!
//! Angles follow the north-east-down convention: ψ = 0 points north, ψ = π/2
//! points east, and a positive yaw rate turns the vessel clockwise when the map
//! is drawn north up / east right.
//!
//! For a piecewise-constant control the linear part has a closed form
//! ([`linear_exact`]), so [`propagate_segment`] (the planner's inner loop) only
//! integrates the two position quadratures numerically (composite Simpson).

use crate::grid::Pos;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use std::ops::ControlFlow;

/// Gains, time constants and speed of the USV model (eqs. 7–8).
///
/// The default is the paper's 1.5 m/s operating point: Kβ = 0.96, Kr = 1.44,
/// τβ = 2.13 s, τr = 2.22 s, ν = 1.5 m/s. The control bound `u_max` = 0.5 is
/// **our assumption**: the paper gives no actuator bound. With it the tightest
/// steady turn has yaw rate Kr·u_max = 0.72 rad/s and radius ν/(Kr·u_max) ≈ 2.08 m.
///
/// It is also the `[vehicle]` section of a scenario file.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Side-slip gain Kβ (rad of steady side-slip per unit control).
    pub k_beta: f64,
    /// Yaw-rate gain Kr (rad/s of steady yaw rate per unit control).
    pub k_r: f64,
    /// Side-slip time constant τβ (s).
    pub tau_beta: f64,
    /// Yaw-rate time constant τr (s).
    pub tau_r: f64,
    /// Forward speed ν (m/s), constant.
    pub speed: f64,
    /// Control bound: admissible controls are `|u| ≤ u_max` (assumption, see
    /// the type's documentation). The dynamics functions do not clamp; use
    /// [`VehicleParams::clamp_control`].
    pub u_max: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            k_beta: 0.96,
            k_r: 1.44,
            tau_beta: 2.13,
            tau_r: 2.22,
            speed: 1.5,
            u_max: 0.5,
        }
    }
}

impl VehicleParams {
    /// The matrix `A` of eq. (7) over `[β, ψ, r]`.
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// let a = VehicleParams::default().a_matrix();
    /// assert_eq!(a[(1, 2)], 1.0); // ψ̇ = r
    /// assert!((a[(0, 0)] + 1.0 / 2.13).abs() < 1e-15);
    /// ```
    pub fn a_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            -1.0 / self.tau_beta,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            -1.0 / self.tau_r,
        )
    }

    /// The input vector `B` of eq. (7) over `[β, ψ, r]`: `(−Kβ/τβ, 0, Kr/τr)`.
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// let p = VehicleParams::default();
    /// assert!((p.b_vector()[0] + 0.96 / 2.13).abs() < 1e-15); // the paper's minus
    /// assert!((p.b_vector()[2] - 1.44 / 2.22).abs() < 1e-15);
    /// ```
    pub fn b_vector(&self) -> Vector3<f64> {
        Vector3::new(-self.k_beta / self.tau_beta, 0.0, self.k_r / self.tau_r)
    }

    /// Steady-state yaw rate for a constant control: `Kr·u` (rad/s).
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// assert!((VehicleParams::default().steady_yaw_rate(0.5) - 0.72).abs() < 1e-15);
    /// ```
    pub fn steady_yaw_rate(&self, u: f64) -> f64 {
        self.k_r * u
    }

    /// Steady-state side-slip for a constant control: `−Kβ·u` (rad), of
    /// the opposite sign to the steady yaw rate `Kr·u` (eq. 7's minus sign).
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// assert!((VehicleParams::default().steady_side_slip(0.5) + 0.48).abs() < 1e-15);
    /// ```
    pub fn steady_side_slip(&self, u: f64) -> f64 {
        -self.k_beta * u
    }

    /// Radius of the steady turn for a constant control, `ν/|Kr·u|` (m);
    /// `+∞` for `u = 0`.
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// let p = VehicleParams::default();
    /// assert!((p.steady_turn_radius(0.5) - 1.5 / 0.72).abs() < 1e-12);
    /// assert!(p.steady_turn_radius(0.0).is_infinite());
    /// ```
    pub fn steady_turn_radius(&self, u: f64) -> f64 {
        self.speed / self.steady_yaw_rate(u).abs()
    }

    /// `u` clamped into `[−u_max, u_max]` (a NaN control becomes 0).
    ///
    /// ```
    /// use rhplan::vehicle::VehicleParams;
    /// let p = VehicleParams::default();
    /// assert_eq!(p.clamp_control(2.0), 0.5);
    /// assert_eq!(p.clamp_control(-0.2), -0.2);
    /// ```
    pub fn clamp_control(&self, u: f64) -> f64 {
        if u.is_nan() {
            0.0
        } else {
            u.max(-self.u_max).min(self.u_max)
        }
    }
}

/// The matrix `L` of eq. (2): `x_a = L·x` picks the position `(s, e)` out of
/// the state vector `[s, e, β, ψ, r]`.
///
/// ```
/// use rhplan::vehicle::{l_matrix, State};
/// let x = State { s: 3.0, e: 4.0, beta: 0.1, psi: 0.2, r: 0.3 };
/// assert_eq!(l_matrix() * x.to_vector(), x.position());
/// ```
pub fn l_matrix() -> SMatrix<f64, 2, 5> {
    let mut l = SMatrix::<f64, 2, 5>::zeros();
    l[(0, 0)] = 1.0;
    l[(1, 1)] = 1.0;
    l
}

/// The vehicle state `[s, e, β, ψ, r]` (m, m, rad, rad, rad/s). Also used for
/// its time derivative (see [`derivative`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    /// North position s (m).
    pub s: f64,
    /// East position e (m).
    pub e: f64,
    /// Side-slip angle β (rad).
    pub beta: f64,
    /// Yaw angle ψ (rad), 0 = north, π/2 = east.
    pub psi: f64,
    /// Yaw rate r (rad/s).
    pub r: f64,
}

impl State {
    /// A vessel at `position` heading `psi`, with no side-slip and no yaw rate.
    ///
    /// ```
    /// use rhplan::{grid::Pos, vehicle::State};
    /// let x = State::at(Pos::new(1.0, 2.0), 0.5);
    /// assert_eq!((x.s, x.e, x.beta, x.psi, x.r), (1.0, 2.0, 0.0, 0.5, 0.0));
    /// ```
    pub fn at(position: Pos, psi: f64) -> Self {
        Self {
            s: position.x,
            e: position.y,
            beta: 0.0,
            psi,
            r: 0.0,
        }
    }

    /// The position `x_a = L·x = (s, e)`.
    pub fn position(&self) -> Pos {
        Pos::new(self.s, self.e)
    }

    /// The state as the column vector `[s, e, β, ψ, r]`.
    ///
    /// ```
    /// use rhplan::vehicle::State;
    /// let x = State { s: 1.0, e: 2.0, beta: 3.0, psi: 4.0, r: 5.0 };
    /// assert_eq!(State::from_vector(&x.to_vector()), x);
    /// ```
    pub fn to_vector(&self) -> SVector<f64, 5> {
        SVector::<f64, 5>::new(self.s, self.e, self.beta, self.psi, self.r)
    }

    /// The state from the column vector `[s, e, β, ψ, r]`.
    pub fn from_vector(v: &SVector<f64, 5>) -> Self {
        Self {
            s: v[0],
            e: v[1],
            beta: v[2],
            psi: v[3],
            r: v[4],
        }
    }

    /// The course angle ψ + β: the direction of travel over ground.
    pub fn course(&self) -> f64 {
        self.psi + self.beta
    }

    /// The velocity over ground `ẋ_a = ν·(cos(ψ+β), sin(ψ+β))` (m/s).
    ///
    /// ```
    /// use rhplan::vehicle::{State, VehicleParams};
    /// let x = State { psi: 1.0, beta: 0.5707963267948966, ..State::default() };
    /// let v = x.velocity(&VehicleParams::default()); // course π/2: due east
    /// assert!(v.x.abs() < 1e-15 && (v.y - 1.5).abs() < 1e-15);
    /// ```
    pub fn velocity(&self, p: &VehicleParams) -> Pos {
        let (sin, cos) = self.course().sin_cos();
        Pos::new(p.speed * cos, p.speed * sin)
    }
}

/// The full vector field `ẋ = f(x, u)` of eqs. (7)–(8), returned as a
/// [`State`] whose fields are the time derivatives of the state's fields.
///
/// ```
/// use rhplan::vehicle::{derivative, State, VehicleParams};
/// let p = VehicleParams::default();
/// let d = derivative(&p, &State::default(), 0.5);
/// assert!((d.s - 1.5).abs() < 1e-15 && d.e == 0.0); // heading north
/// assert!((d.r - 1.44 * 0.5 / 2.22).abs() < 1e-15);
/// ```
pub fn derivative(p: &VehicleParams, x: &State, u: f64) -> State {
    let v = x.velocity(p);
    State {
        s: v.x,
        e: v.y,
        beta: (-p.k_beta * u - x.beta) / p.tau_beta,
        psi: x.r,
        r: (p.k_r * u - x.r) / p.tau_r,
    }
}

/// One classical fourth-order Runge–Kutta step of the full system over `dt`
/// with constant `u`. A reference integrator: [`propagate_segment`] is exact in
/// the heading states and is what the planner uses.
///
/// ```
/// use rhplan::vehicle::{rk4_step, State, VehicleParams};
/// let p = VehicleParams::default();
/// let x = rk4_step(&p, &State::default(), 0.0, 2.0);
/// assert!((x.s - 3.0).abs() < 1e-12 && x.e == 0.0); // straight north at 1.5 m/s
/// ```
pub fn rk4_step(p: &VehicleParams, x: &State, u: f64, dt: f64) -> State {
    let f = |v: &SVector<f64, 5>| derivative(p, &State::from_vector(v), u).to_vector();
    let x0 = x.to_vector();
    let k1 = f(&x0);
    let k2 = f(&(x0 + k1 * (dt / 2.0)));
    let k3 = f(&(x0 + k2 * (dt / 2.0)));
    let k4 = f(&(x0 + k3 * dt));
    State::from_vector(&(x0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)))
}

/// The control-independent part of the linear flow (eq. 7) over a fixed
/// time `t`: its two exponentials, computed once and shared by every control.
#[derive(Clone, Copy, Debug)]
struct Decay {
    t: f64,
    decay_beta: f64,
    decay_r: f64,
    psi_gain: f64,
}

impl Decay {
    /// The decays over time `t` (two `exp` calls).
    fn new(p: &VehicleParams, t: f64) -> Self {
        let decay_r = (-t / p.tau_r).exp();
        Self {
            t,
            decay_beta: (-t / p.tau_beta).exp(),
            decay_r,
            psi_gain: p.tau_r * (1.0 - decay_r),
        }
    }

    /// The flow over this time for control `u` (no `exp`).
    #[inline]
    fn with_control(&self, p: &VehicleParams, u: f64) -> LinearFlow {
        let r_ss = p.steady_yaw_rate(u);
        LinearFlow {
            beta_ss: p.steady_side_slip(u),
            r_ss,
            decay_beta: self.decay_beta,
            decay_r: self.decay_r,
            psi_drift: r_ss * self.t,
            psi_gain: self.psi_gain,
        }
    }
}

/// The exact flow of the linear part (eq. 7) for a constant control over a
/// fixed time, with its exponentials precomputed so that it can be applied to
/// many states.
#[derive(Clone, Copy, Debug)]
struct LinearFlow {
    beta_ss: f64,
    r_ss: f64,
    decay_beta: f64,
    decay_r: f64,
    psi_drift: f64,
    psi_gain: f64,
}

impl LinearFlow {
    /// `(β, ψ, r)` after the flow time, starting from `(beta, psi, r)`.
    #[inline]
    fn apply(&self, beta: f64, psi: f64, r: f64) -> (f64, f64, f64) {
        let dr = r - self.r_ss;
        (
            self.beta_ss + (beta - self.beta_ss) * self.decay_beta,
            psi + self.psi_drift + dr * self.psi_gain,
            self.r_ss + dr * self.decay_r,
        )
    }
}

/// Exact solution of the linear part (β, ψ, r) of eq. (7) from `x` for a
/// constant control `u` over time `t`; returns `(β(t), ψ(t), r(t))`:
///
/// ```text
/// β(t) = −Kβu + (β0 + Kβu)·e^{−t/τβ}
/// r(t) = Kr u + (r0 − Kr u)·e^{−t/τr}
/// ψ(t) = ψ0 + Kr u·t + (r0 − Kr u)·τr·(1 − e^{−t/τr})
/// ```
///
/// ```
/// use rhplan::vehicle::{linear_exact, State, VehicleParams};
/// let p = VehicleParams::default();
/// let (beta, _psi, r) = linear_exact(&p, &State::default(), 0.5, 200.0);
/// assert!((beta + 0.48).abs() < 1e-12 && (r - 0.72).abs() < 1e-12);
/// ```
pub fn linear_exact(p: &VehicleParams, x: &State, u: f64, t: f64) -> (f64, f64, f64) {
    Decay::new(p, t)
        .with_control(p, u)
        .apply(x.beta, x.psi, x.r)
}

/// Propagates one piecewise-constant control segment: control `u` held for
/// `duration` seconds, split into `substeps` equal sub-steps (0 is treated as
/// 1). The state at the end of every sub-step is pushed into `out` (the initial
/// state is not); the final state is returned.
///
/// β, ψ, r are exact ([`linear_exact`]). The position is integrated over each
/// sub-step by Simpson's rule on `ν·(cos, sin)(ψ(t) + β(t))` with the midpoint
/// also taken from the exact solution, so the only error is Simpson's
/// `O(h⁵)` per sub-step of length `h` (`O(h⁴)` globally). Measured end-position
/// error against a fine RK4 reference over 60 s with a control change every
/// 6 s and |u| ≤ 0.5: 2.7e-8 m at h = 0.05 s, 2.7e-4 m at h = 0.5 s, 4.2e-3 m
/// at h = 1 s, 5.2e-2 m at h = 2 s, 1.2 m at h = 6 s (`simpson_error_table`). β, ψ, r are
/// exact for any h.
///
/// Cost per sub-step: two `sin_cos` (midpoint and end; the start reuses the
/// previous end), no `exp` (four per call), no allocation beyond `out`'s growth.
/// The planner runs the same arithmetic through a [`SegmentStepper`] built
/// once per solve.
///
/// ```
/// use rhplan::vehicle::{propagate_segment, State, VehicleParams};
/// let p = VehicleParams::default();
/// let mut out = Vec::new();
/// let end = propagate_segment(&p, &State::default(), 0.0, 6.0, 6, &mut out);
/// assert_eq!(out.len(), 6);
/// assert_eq!(out[5], end);
/// assert!((end.s - 9.0).abs() < 1e-12); // 6 s due north at 1.5 m/s
/// ```
pub fn propagate_segment(
    p: &VehicleParams,
    x0: &State,
    u: f64,
    duration: f64,
    substeps: usize,
    out: &mut Vec<State>,
) -> State {
    let stepper = SegmentStepper::new(p, duration, substeps);
    out.reserve(stepper.substeps());
    let end = stepper.propagate(&CourseState::new(*x0), u, |x| {
        out.push(*x);
        ControlFlow::Continue(())
    });
    match end {
        ControlFlow::Continue(end) => end.x,
        ControlFlow::Break(()) => unreachable!("the visitor never stops"),
    }
}

/// A state with the sine and cosine of its course angle ψ + β: where a
/// Simpson sub-step starts (the previous sub-step's end already computed them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CourseState {
    /// The state.
    pub x: State,
    /// `sin(ψ + β)`.
    pub sin: f64,
    /// `cos(ψ + β)`.
    pub cos: f64,
}

impl CourseState {
    /// `x` with its course's sine and cosine (one `sin_cos`).
    pub fn new(x: State) -> Self {
        let (sin, cos) = x.course().sin_cos();
        Self { x, sin, cos }
    }
}

/// [`propagate_segment`] for one segment duration and sub-step count, with
/// the control-independent exponentials computed once: the planner's inner
/// loop builds one per solve and runs every segment of every rollout with it.
/// [`propagate_segment`] is this, so both give the same states to the bit.
///
/// ```
/// use std::ops::ControlFlow;
/// use rhplan::vehicle::{propagate_segment, CourseState, SegmentStepper, State, VehicleParams};
/// let p = VehicleParams::default();
/// let stepper = SegmentStepper::new(&p, 6.0, 6);
/// let x0 = State::default();
/// let mut seen = Vec::new();
/// let end = stepper.propagate(&CourseState::new(x0), 0.3, |x| {
///     seen.push(*x);
///     ControlFlow::Continue(())
/// });
/// let mut out = Vec::new();
/// let reference = propagate_segment(&p, &x0, 0.3, 6.0, 6, &mut out);
/// assert_eq!(seen, out);
/// assert_eq!(end, ControlFlow::Continue(CourseState::new(reference)));
/// ```
#[derive(Clone, Copy, Debug)]
pub struct SegmentStepper {
    p: VehicleParams,
    n: usize,
    half: Decay,
    full: Decay,
    /// `ν·h/6`, Simpson's weight.
    k: f64,
}

impl SegmentStepper {
    /// Segments of `duration` seconds split into `substeps` equal sub-steps
    /// (0 is treated as 1). Four `exp` calls.
    pub fn new(p: &VehicleParams, duration: f64, substeps: usize) -> Self {
        let n = substeps.max(1);
        let h = duration / n as f64;
        Self {
            p: *p,
            n,
            half: Decay::new(p, 0.5 * h),
            full: Decay::new(p, h),
            k: p.speed * h / 6.0,
        }
    }

    /// Sub-steps per segment (≥ 1).
    pub fn substeps(&self) -> usize {
        self.n
    }

    /// Holds control `u` for one segment from `start`, calling `visit` with
    /// the state at the end of every sub-step. Returns the end of the segment
    /// (with its course's sine and cosine, for the next segment), or `Break`
    /// as soon as `visit` does.
    ///
    /// Cost per sub-step: two `sin_cos` (midpoint and end), no `exp`.
    #[inline]
    pub fn propagate(
        &self,
        start: &CourseState,
        u: f64,
        mut visit: impl FnMut(&State) -> ControlFlow<()>,
    ) -> ControlFlow<(), CourseState> {
        let half = self.half.with_control(&self.p, u);
        let full = self.full.with_control(&self.p, u);
        let k = self.k;
        let mut x = start.x;
        let (mut sin0, mut cos0) = (start.sin, start.cos);
        // In chunks of sub-steps: first the heading states and every
        // `sin_cos` (library calls, which spill all registers), then the
        // positions and `visit` in a loop without calls. Same operations on
        // the same values as one sub-step at a time.
        let mut left = self.n;
        while left > 0 {
            let m = left.min(CHUNK);
            left -= m;
            let mut heading = [(0.0, 0.0, 0.0); CHUNK];
            let mut mid = [(0.0, 0.0); CHUNK];
            let mut end = [(0.0, 0.0); CHUNK];
            let (mut beta, mut psi, mut r) = (x.beta, x.psi, x.r);
            for j in 0..m {
                let (beta_m, psi_m, _) = half.apply(beta, psi, r);
                (beta, psi, r) = full.apply(beta, psi, r);
                heading[j] = (beta, psi, r);
                mid[j] = (psi_m + beta_m).sin_cos();
                end[j] = (psi + beta).sin_cos();
            }
            for j in 0..m {
                let ((sin_m, cos_m), (sin1, cos1)) = (mid[j], end[j]);
                let (beta, psi, r) = heading[j];
                x = State {
                    s: x.s + k * (cos0 + 4.0 * cos_m + cos1),
                    e: x.e + k * (sin0 + 4.0 * sin_m + sin1),
                    beta,
                    psi,
                    r,
                };
                visit(&x)?;
                (sin0, cos0) = (sin1, cos1);
            }
        }
        ControlFlow::Continue(CourseState {
            x,
            sin: sin0,
            cos: cos0,
        })
    }
}

/// Sub-steps per chunk in [`SegmentStepper::propagate`].
const CHUNK: usize = 8;

/// Propagates a piecewise-constant control sequence: `controls[k]` is held
/// for `segment_duration` seconds, each segment split into `substeps`
/// sub-steps (see [`propagate_segment`]). Pushes the state at the end of every
/// sub-step into `out` and returns the final state (`x0` if `controls` is empty).
///
/// ```
/// use rhplan::vehicle::{propagate_controls, State, VehicleParams};
/// let p = VehicleParams::default();
/// let mut out = Vec::new();
/// let end = propagate_controls(&p, &State::default(), &[0.3, -0.3], 6.0, 12, &mut out);
/// assert_eq!(out.len(), 24);
/// assert!(end.r < 0.0); // the last segment turns the other way
/// ```
pub fn propagate_controls(
    p: &VehicleParams,
    x0: &State,
    controls: &[f64],
    segment_duration: f64,
    substeps: usize,
    out: &mut Vec<State>,
) -> State {
    controls.iter().fold(*x0, |x, &u| {
        propagate_segment(p, &x, u, segment_duration, substeps, out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix4, Vector4};
    use std::f64::consts::PI;

    const CONTROLS: [f64; 10] = [0.5, -0.5, 0.2, -0.1, 0.0, 0.35, -0.45, 0.1, 0.5, -0.3];

    fn start() -> State {
        State {
            s: 10.0,
            e: -5.0,
            beta: 0.1,
            psi: 0.7,
            r: -0.2,
        }
    }

    /// RK4 of the full nonlinear system, `steps` steps per 6 s segment.
    fn rk4_reference(p: &VehicleParams, x0: &State, steps: usize) -> State {
        let dt = 6.0 / steps as f64;
        CONTROLS.iter().fold(*x0, |x, &u| {
            (0..steps).fold(x, |x, _| rk4_step(p, &x, u, dt))
        })
    }

    fn max_position_error(a: &State, b: &State) -> f64 {
        (a.position() - b.position()).norm()
    }

    #[test]
    fn derivative_linear_part_is_a_x_plus_b_u() {
        let p = VehicleParams::default();
        let x = start();
        let u = 0.37;
        let d = derivative(&p, &x, u);
        let lin = p.a_matrix() * Vector3::new(x.beta, x.psi, x.r) + p.b_vector() * u;
        // Same arithmetic up to reassociation: a few ulps.
        assert!((Vector3::new(d.beta, d.psi, d.r) - lin).amax() < 1e-15);
        assert!((Pos::new(d.s, d.e) - x.velocity(&p)).amax() == 0.0);
        assert!((x.velocity(&p).norm() - p.speed).abs() < 1e-15);
    }

    #[test]
    fn steady_state_yaw_rate_and_side_slip() {
        // After 200 s the transients are e^{-200/2.22} ≈ 1e-39: only rounding
        // remains (measured ≤ 2.3e-16 for the exact propagation).
        let p = VehicleParams::default();
        for &u in &[0.5, -0.5, 0.13, 0.0] {
            let mut out = Vec::new();
            let x = propagate_segment(&p, &start(), u, 200.0, 400, &mut out);
            assert!(
                (x.r - p.steady_yaw_rate(u)).abs() < 1e-14,
                "u={u}: r={}",
                x.r
            );
            assert!(
                (x.beta - p.steady_side_slip(u)).abs() < 1e-14,
                "u={u}: β={}",
                x.beta
            );
            // RK4 of a stable linear system has the true equilibrium as its fixed
            // point, but in floating point it stagnates once the increment
            // dt·(r* − r)/τ drops below half an ulp of r*: |r − r*| ≲ ulp(0.72)/2·τr/dt
            // ≈ 1.2e-14 (measured 1.23e-14), and ≈ 5.9e-15 for β.
            let y = (0..20_000).fold(start(), |y, _| rk4_step(&p, &y, u, 0.01));
            assert!((y.r - p.steady_yaw_rate(u)).abs() < 3e-14);
            assert!((y.beta - p.steady_side_slip(u)).abs() < 3e-14);
        }
    }

    /// Regression: eq. (7)'s side-slip input entry is −Kβ/τβ as printed
    /// (rhplan once used +Kβ/τβ). From rest, a step u gives
    /// β(t) = −Kβ·u·(1 − e^(−t/τβ)) and the course ψ + β first swings
    /// away from the turn.
    #[test]
    fn side_slip_step_response_has_the_papers_sign() {
        let p = VehicleParams::default();
        for &u in &[0.5, -0.5, 0.2] {
            let x0 = State::default();
            for &t in &[0.01, 0.5, 2.13, 6.0, 30.0] {
                let mut out = Vec::new();
                let x = propagate_segment(&p, &x0, u, t, 1, &mut out);
                let exact = -p.k_beta * u * (1.0 - (-t / p.tau_beta).exp());
                assert!((x.beta - exact).abs() < 1e-14, "u={u} t={t}: β={}", x.beta);
                assert_eq!(x.beta.signum(), -u.signum(), "side-slip opposes the turn");
                assert!(x.r * u > 0.0, "yaw rate follows the control");
            }
            // Course rate at 0⁺: ψ̇ + β̇ = r(0) − Kβu/τβ = −Kβu/τβ.
            let d = derivative(&p, &x0, u);
            let course_rate = d.psi + d.beta;
            assert!((course_rate + p.k_beta * u / p.tau_beta).abs() < 1e-15);
            assert_eq!(course_rate.signum(), -u.signum());
            // …and over the first tenth of a second the course does move away.
            let mut out = Vec::new();
            let x = propagate_segment(&p, &x0, u, 0.1, 4, &mut out);
            assert!(x.course() * u < 0.0, "u={u}: course {}", x.course());
        }
    }

    #[test]
    fn steady_turn_is_a_circle_of_radius_speed_over_yaw_rate() {
        let p = VehicleParams::default();
        for &u in &[0.5, -0.5, 0.1] {
            let radius = p.steady_turn_radius(u);
            let period = 2.0 * PI / p.steady_yaw_rate(u).abs();
            let mut out = Vec::new();
            // 100 s settles the transient (e^{-45} ≈ 3e-20); then one full turn.
            let settled = propagate_segment(&p, &State::default(), u, 100.0, 2000, &mut out);
            out.clear();
            let end = propagate_segment(&p, &settled, u, period, 2000, &mut out);
            // Center of curvature: the velocity direction turns at rate r,
            // so the center is at ν/r·(−sin c, cos c) from the vessel.
            let center = |x: &State| {
                let (sin, cos) = x.course().sin_cos();
                x.position() + Pos::new(-sin, cos) * (p.speed / x.r)
            };
            let c0 = center(&settled);
            for x in &out {
                assert!(
                    (center(x) - c0).norm() < 1e-3 * radius,
                    "u={u}: center moved"
                );
                let d = (x.position() - c0).norm();
                assert!(
                    ((d - radius) / radius).abs() < 1e-3,
                    "u={u}: radius {d} vs {radius}"
                );
            }
            // One full period brings the vessel back to where it started.
            assert!((end.position() - settled.position()).norm() < 1e-3 * radius);
            assert!((end.psi - settled.psi - 2.0 * PI * u.signum()).abs() < 1e-9);
        }
    }

    #[test]
    fn zero_control_from_rest_is_an_exact_straight_line() {
        let p = VehicleParams::default();
        let psi0 = 2.3;
        let x0 = State::at(Pos::new(100.0, 50.0), psi0);
        let mut out = Vec::new();
        let x = propagate_segment(&p, &x0, 0.0, 60.0, 37, &mut out);
        let dir = Pos::new(psi0.cos(), psi0.sin());
        for (k, y) in out.iter().enumerate() {
            let t = 60.0 * (k + 1) as f64 / 37.0;
            let expected = x0.position() + dir * (p.speed * t);
            // Simpson of a constant integrand: exact up to accumulated rounding.
            assert!((y.position() - expected).norm() < 1e-12, "k={k}");
            assert_eq!((y.beta, y.psi, y.r), (0.0, psi0, 0.0));
        }
        assert!(((x.position() - x0.position()).norm() - 90.0).abs() < 1e-12);
    }

    #[test]
    fn propagate_segment_matches_rk4_of_the_full_system() {
        let p = VehicleParams::default();
        // RK4 with dt = 1e-3 s: global error O(dt⁴) ≈ 1e-12 m, a reference
        // far below the tolerances checked here.
        let reference = rk4_reference(&p, &start(), 6000);
        // Fine sub-steps (h = 0.05 s): Simpson error h⁴/2880·|f⁗|·T ≲ 1e-6 m
        // with |f⁗| ≲ ν·|ċ|⁴ ≈ 3 m/s⁵ (course rate ċ ≲ 1.2 rad/s); measured 2.7e-8 m.
        let mut out = Vec::new();
        let fine = propagate_controls(&p, &start(), &CONTROLS, 6.0, 120, &mut out);
        assert_eq!(out.len(), 1200);
        let err = max_position_error(&fine, &reference);
        assert!(err < 1e-6, "fine error {err}");
        assert!((fine.beta - reference.beta).abs() < 1e-10);
        assert!((fine.psi - reference.psi).abs() < 1e-10);
        assert!((fine.r - reference.r).abs() < 1e-10);
        // Coarse planner-like sub-steps (h = 1 s) still track to a few
        // millimeters (measured 4.2e-3 m: with eq. (7)'s sign the course
        // ψ + β turns faster right after each control change, since β and ψ
        // move in opposite directions, than with the +Kβ it once had, 9.1e-4 m).
        out.clear();
        let coarse = propagate_controls(&p, &start(), &CONTROLS, 6.0, 6, &mut out);
        let err = max_position_error(&coarse, &reference);
        assert!(err < 6e-3, "coarse error {err}");
    }

    /// Prints the end-position error against the RK4 reference for the
    /// sub-step lengths quoted in [`propagate_segment`]'s docs:
    /// `cargo test --release --lib simpson_error_table -- --ignored --nocapture`.
    #[test]
    #[ignore = "measurement helper"]
    fn simpson_error_table() {
        let p = VehicleParams::default();
        let reference = rk4_reference(&p, &start(), 6000);
        for n in [120, 12, 6, 3, 1] {
            let mut out = Vec::new();
            let x = propagate_controls(&p, &start(), &CONTROLS, 6.0, n, &mut out);
            let h = 6.0 / n as f64;
            println!("h = {h} s: {:.2e} m", max_position_error(&x, &reference));
        }
    }

    #[test]
    fn simpson_error_is_fourth_order() {
        // Halving h must divide the error by ≈ 2⁴ = 16 (accept 12..20).
        let p = VehicleParams::default();
        let reference = rk4_reference(&p, &start(), 6000);
        let err = |n: usize| {
            let mut out = Vec::new();
            let x = propagate_controls(&p, &start(), &CONTROLS, 6.0, n, &mut out);
            max_position_error(&x, &reference)
        };
        let (e6, e12, e24) = (err(6), err(12), err(24));
        for ratio in [e6 / e12, e12 / e24] {
            assert!((12.0..20.0).contains(&ratio), "{e6} {e12} {e24}");
        }
    }

    #[test]
    fn linear_exact_matches_matrix_exponential() {
        // z = [β, ψ, r, u], ż = [A B; 0 0]·z, so z(t) = exp(M·t)·z0.
        let p = VehicleParams::default();
        let (a, b) = (p.a_matrix(), p.b_vector());
        let mut m = Matrix4::<f64>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&b);
        let x = start();
        for &u in &[0.5, -0.23, 0.0] {
            for &t in &[0.01, 0.5, 3.0, 6.0, 20.0] {
                let z = (m * t).exp() * Vector4::new(x.beta, x.psi, x.r, u);
                let (beta, psi, r) = linear_exact(&p, &x, u, t);
                let err = (Vector3::new(beta, psi, r) - z.fixed_rows::<3>(0)).amax();
                assert!(err < 1e-10, "u={u} t={t}: {err}");
            }
        }
    }

    #[test]
    fn segment_outputs_are_sub_step_ends_and_composable() {
        let p = VehicleParams::default();
        let mut one = Vec::new();
        let end = propagate_segment(&p, &start(), 0.4, 6.0, 8, &mut one);
        assert_eq!(one.len(), 8);
        assert_eq!(*one.last().unwrap(), end);
        // Two half segments with half the sub-steps: same sub-step grid.
        let mut two = Vec::new();
        let mid = propagate_segment(&p, &start(), 0.4, 3.0, 4, &mut two);
        let end2 = propagate_segment(&p, &mid, 0.4, 3.0, 4, &mut two);
        for (a, b) in one.iter().zip(&two) {
            assert!((a.to_vector() - b.to_vector()).amax() < 1e-12);
        }
        assert!((end.to_vector() - end2.to_vector()).amax() < 1e-12);
        // substeps = 0 behaves as 1.
        let mut z = Vec::new();
        let e0 = propagate_segment(&p, &start(), 0.4, 1.0, 0, &mut z);
        let mut o = Vec::new();
        assert_eq!(e0, propagate_segment(&p, &start(), 0.4, 1.0, 1, &mut o));
        assert_eq!(z.len(), 1);
    }

    #[test]
    fn clamp_control_bounds() {
        let p = VehicleParams::default();
        assert_eq!(p.clamp_control(-7.0), -0.5);
        assert_eq!(p.clamp_control(0.5), 0.5);
        assert_eq!(p.clamp_control(f64::NAN), 0.0);
        assert_eq!(l_matrix().sum(), 2.0);
    }
}
