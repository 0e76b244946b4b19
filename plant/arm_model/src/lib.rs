//! Two-link planar arm physics shared by both FMUs: parameters, forward and inverse dynamics in two
//! angle conventions, analytic Jacobians, energy, kinematics, exact whole-body clearance to circles,
//! equivalent-angle helpers and accurate integrators.
//!
//! State `x = [theta1, omega1, theta2, omega2]`, input `u = [u1, u2]`. Point masses at the link ends
//! (paper eqs 1-7). Equations are derived from the Lagrangian; see DESIGN.md section 2.
#![forbid(unsafe_code)]

// API CONTRACT (filled in by the arm_model implementation; signatures are fixed, other crates code
// against them). Bodies marked todo!() are to be implemented.

use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};

/// State `[theta1, omega1, theta2, omega2]` [rad, rad/s].
pub type State = Vector4<f64>;
/// Input `[u1, u2]` [N m].
pub type Input = Vector2<f64>;

/// Which angle convention `theta2` and `u` use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Convention {
    /// Paper: theta2 is the absolute angle of link 2; u are generalised forces of (theta1, theta2).
    #[default]
    Absolute,
    /// Joint: theta2 is the elbow angle relative to link 1; u are joint motor torques.
    Relative,
}

impl Convention {
    /// 0 = absolute, 1 = relative (the FMU integer encoding).
    pub fn from_index(i: i32) -> Option<Convention> {
        todo!()
    }
    pub fn index(self) -> i32 {
        todo!()
    }
}

/// Physical parameters. `Default` is the paper's setup (L = 1 m, M = 1 kg, g = 9.81, no damping).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmParams {
    /// link lengths [m]
    pub l1: f64,
    pub l2: f64,
    /// point masses at the link ends [kg]
    pub m1: f64,
    pub m2: f64,
    /// gravitational acceleration [m/s^2]
    pub g: f64,
    /// viscous joint damping [N m s/rad], applied as `-damping_i * omega_i` on generalised coordinate i
    pub damping1: f64,
    pub damping2: f64,
    pub convention: Convention,
}

/// A parameter that failed validation: which field, which value, why.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    pub field: &'static str,
    pub value: f64,
    pub reason: &'static str,
}
impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}, was {}", self.field, self.reason, self.value)
    }
}
impl std::error::Error for ParamError {}

impl Default for ArmParams {
    fn default() -> Self {
        todo!()
    }
}

impl ArmParams {
    /// Lengths and masses finite and > 0, g and damping finite and >= 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        todo!()
    }
    /// Mass matrix M(q) of the chosen convention (symmetric positive definite).
    pub fn mass_matrix(&self, x: &State) -> Matrix2<f64> {
        todo!()
    }
    /// Joint accelerations [theta1'', theta2''] from M qdd = u - h(q, qd) - D qd.
    pub fn accelerations(&self, x: &State, u: &Input) -> Vector2<f64> {
        todo!()
    }
    /// Continuous dynamics `xdot = f(x, u)`.
    pub fn dynamics(&self, x: &State, u: &Input) -> State {
        todo!()
    }
    /// `(f, df/dx, df/du)`, analytic.
    pub fn dynamics_jacobian(&self, x: &State, u: &Input) -> (State, Matrix4<f64>, Matrix4x2<f64>) {
        todo!()
    }
    /// Inverse dynamics: the input that gives accelerations `qdd` at state `x`.
    pub fn inverse_dynamics(&self, x: &State, qdd: &Vector2<f64>) -> Input {
        todo!()
    }
    /// Input that holds the arm still at angles `(x[0], x[2])` (gravity compensation).
    pub fn holding_input(&self, x: &State) -> Input {
        todo!()
    }
    /// Kinetic + potential energy [J] (potential zero at y = 0).
    pub fn energy(&self, x: &State) -> f64 {
        todo!()
    }
    /// Absolute directions (phi1, phi2) of link 1 and link 2 [rad].
    pub fn link_angles(&self, x: &State) -> (f64, f64) {
        todo!()
    }
    /// Elbow position [m].
    pub fn elbow(&self, x: &State) -> Vector2<f64> {
        todo!()
    }
    /// Tip (end effector) position [m].
    pub fn tip(&self, x: &State) -> Vector2<f64> {
        todo!()
    }
    /// Map a state of this convention to the other convention (angles and rates).
    pub fn to_absolute(&self, x: &State) -> State {
        todo!()
    }
    /// Map generalised forces of the relative convention to the absolute one: (u1 - u2, u2).
    pub fn relative_input_to_absolute(u: &Input) -> Input {
        todo!()
    }
}

/// A circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// centre [m]
    pub center: Vector2<f64>,
    /// radius [m], > 0
    pub r: f64,
}

/// Which link a clearance value belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    Link1,
    Link2,
}

/// One smooth clearance constraint `c(x) = d^2 - r^2 >= 0` between one link and one circle, with its
/// gradient in the state (entries 1 and 3, the rates, are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearanceConstraint {
    pub link: Link,
    pub circle: usize,
    /// `d^2 - r^2` [m^2]
    pub value: f64,
    /// d value / d x
    pub gradient: Vector4<f64>,
    /// `d - r` [m]
    pub clearance: f64,
}

/// Exact distance from the segment `P + s e, s in [0, len]` (unit `e`) to the circle's centre, minus r.
pub fn segment_clearance(p: &Vector2<f64>, e: &Vector2<f64>, len: f64, circle: &Circle) -> f64 {
    todo!()
}

/// Minimum clearance `d - r` [m] of the whole arm (both links) to all circles; +inf with no circles.
pub fn clearance(params: &ArmParams, x: &State, circles: &[Circle]) -> f64 {
    todo!()
}

/// Every (link, circle) constraint with its gradient, link 1 first, circle order kept; appended to `out`
/// (cleared first) so the caller can reuse the allocation.
pub fn clearance_constraints(
    params: &ArmParams,
    x: &State,
    circles: &[Circle],
    out: &mut Vec<ClearanceConstraint>,
) {
    todo!()
}

/// Wrap an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    todo!()
}

/// The representative `target + 2 pi k` nearest to `current`.
pub fn nearest_equivalent(target: f64, current: f64) -> f64 {
    todo!()
}

/// One classical RK4 step of `f` with `u` held.
pub fn rk4_step(params: &ArmParams, x: &State, u: &Input, h: f64) -> State {
    todo!()
}

/// One forward Euler step (the paper's discretisation).
pub fn euler_step(params: &ArmParams, x: &State, u: &Input, h: f64) -> State {
    todo!()
}

/// Accurate integration over `[0, h]` with `u` held (zero-order hold), as used by the plant.
/// Returns the final state and the minimum clearance over the interval, found densely in time
/// (internal substeps of at most `max_substep` seconds plus local refinement), both ends included.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalResult {
    pub x: State,
    pub min_clearance: f64,
}

/// Plant integrator: fixed RK4 substeps (count = ceil(h / max_substep)), clearance checked densely.
pub fn integrate_interval(
    params: &ArmParams,
    x: &State,
    u: &Input,
    h: f64,
    circles: &[Circle],
    max_substep: f64,
) -> IntervalResult {
    todo!()
}
