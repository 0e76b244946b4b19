//! Controller settings: the paper's defaults, validation with FMU variable names, and which settings
//! fix the problem structure (and so cannot change after construction).

use arm_model::{ArmParams, Circle};
use nalgebra::Vector2;

use crate::error::{NmpcError, Value};

/// Which of the paper's two formulations is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Approach {
    /// Long horizon, no terminal constraint (FMU `approach = 0`).
    #[default]
    A,
    /// Terminal region `|e_N|^2 <= epsilon`, as an exact second-order cone (FMU `approach = 1`).
    B,
}

impl Approach {
    /// FMU integer encoding: 0 = A, 1 = B.
    pub fn from_index(i: i32) -> Option<Approach> {
        match i {
            0 => Some(Approach::A),
            1 => Some(Approach::B),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            Approach::A => 0,
            Approach::B => 1,
        }
    }
}

/// Discretisation `x_{k+1} = F(x_k, u_k)` of the prediction model over one `dt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// Forward Euler, the paper's model (FMU `integrator = 0`).
    #[default]
    Euler,
    /// One classical RK4 step per `dt` (FMU `integrator = 1`).
    Rk4,
}

impl Integrator {
    /// FMU integer encoding: 0 = Euler, 1 = RK4.
    pub fn from_index(i: i32) -> Option<Integrator> {
        match i {
            0 => Some(Integrator::Euler),
            1 => Some(Integrator::Rk4),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            Integrator::Euler => 0,
            Integrator::Rk4 => 1,
        }
    }
}

/// How much optimisation each controller step does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Full SQP to the KKT tolerances (or a limit) every step.
    #[default]
    Sqp,
    /// Real-time iteration: one QP per step at the shifted linearisation, full step
    /// (acados-style), with the Gauss-Newton Hessian (the shifted multipliers warm-start the QP
    /// solver only).
    /// A cold start (first step, or after a lost plan) still runs the full SQP.
    Rti,
}

/// Hessian of the SQP's QP subproblems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hessian {
    /// The cost's Hessian (exact: the cost is quadratic); constraint curvature dropped.
    GaussNewton,
    /// The Lagrangian's Hessian (dynamics and obstacle curvature weighted by the last QP's
    /// multipliers, for the first QP of a controller step the previous step's, shifted one stage
    /// with the plan; by forward (dynamics) and central (obstacle rows) differences of the analytic
    /// Jacobians), each stage block projected onto the positive semi-definite cone. The first QP
    /// after a cold start has no multipliers and is Gauss-Newton, as is the real-time iteration's.
    Exact,
    /// The Lagrangian's Hessian as in `Exact`, made convex without changing the QP on the
    /// dynamics (Riccati convexification, Verschueren et al. 2017): the cost-to-go of each stage
    /// is moved into the stage before it, so that every stage block is positive semi-definite
    /// whenever the reduced Hessian is positive definite (the Riccati recursion's input blocks
    /// `R + B' P B` are). Where it is not, curvature along the last QP's active rows is added,
    /// then the input blocks still indefinite are mirrored; only beyond that, or with a slack
    /// positive at the last QP, that QP uses the Gauss-Newton Hessian (`crate::ocp::Curvature`).
    /// Newton steps near a solution, Gauss-Newton's robustness away from one: on A, N = 30 the
    /// SQP takes 5 iterations per step at the median instead of 41 (its linear rate with
    /// Gauss-Newton is 0.75 there; with `Exact`'s block projection 0.43). The default.
    #[default]
    ExactRiccati,
}

/// Which QP backend solves the SQP's subproblems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpBackend {
    /// The Riccati interior-point solver when the QP is stage-wise (both approaches; B's terminal
    /// cone on the last stage), Clarabel for the QPs it fails on or (with the cone) takes more than 50
    /// interior-point iterations for, and Clarabel alone otherwise. The default.
    #[default]
    Auto,
    /// Clarabel (general sparse conic interior point), the reference.
    Clarabel,
    /// The Riccati interior-point solver ([`crate::qp::RiccatiQp`]) alone.
    Riccati,
}

impl QpBackend {
    /// Index of the FMU/CLI parameter (0 Auto, 1 Clarabel, 2 Riccati).
    pub fn index(self) -> i32 {
        match self {
            QpBackend::Auto => 0,
            QpBackend::Clarabel => 1,
            QpBackend::Riccati => 2,
        }
    }

    pub fn from_index(i: i32) -> Option<QpBackend> {
        match i {
            0 => Some(QpBackend::Auto),
            1 => Some(QpBackend::Clarabel),
            2 => Some(QpBackend::Riccati),
            _ => None,
        }
    }

    /// "auto", "clarabel" or "riccati".
    pub fn parse(name: &str) -> Option<QpBackend> {
        match name {
            "auto" => Some(QpBackend::Auto),
            "clarabel" => Some(QpBackend::Clarabel),
            "riccati" => Some(QpBackend::Riccati),
            _ => None,
        }
    }
}

/// Numerical options of the SQP. Not FMU variables; the defaults are what the tests and the FMU use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverOptions {
    /// SQP iteration (QP) limit per solve.
    pub max_iterations: usize,
    /// Wall-time limit per solve [s]; generous so that it never triggers in normal runs.
    pub time_limit: f64,
    /// Stationarity and complementarity tolerance, relative to `max(1, |grad J|_inf, |z|_inf)`.
    pub kkt_tol: f64,
    /// Tolerance on the hard equalities (x_0 = measurement, dynamics), absolute, state units.
    pub feasibility_tol: f64,
    /// Reaching `kkt_tol * reduced_factor` (but not `kkt_tol`) counts as solved to reduced accuracy.
    pub reduced_factor: f64,
    /// l1 penalty on each slack of the obstacle and speed constraints (per m of d - r, per
    /// rad/s). Must stay far above `terminal_penalty`: safety first.
    pub slack_penalty: f64,
    /// l1 penalty on the slack of approach B's terminal cone (per unit of |e_N|).
    pub terminal_penalty: f64,
    /// A slack above this at the solution makes the status `Infeasible` (m for obstacles, rad/s for
    /// speed, state-norm units for the terminal cone).
    pub slack_threshold: f64,
    /// Diagonal added to the Hessian of the step (does not move the solution).
    pub regularization: f64,
    /// Which Hessian the QPs use.
    pub hessian: Hessian,
    /// Try one second-order correction (one more QP) when the full step is rejected. Off by
    /// default: on the paper's closed loops it did not reduce the iteration counts.
    pub second_order_correction: bool,
    /// Also accept a trial step that the filter of the SQP run accepts (Fletcher-Leyffer, with
    /// the switching and Armijo rules of Waechter and Biegler's IPOPT), not only one that
    /// decreases the l1 merit function enough. On by default: the merit test alone cut the
    /// steps of curved constraints to 1/16 (Maratos effect; A N=30 Q15 cold start: 60 instead
    /// of 19 SQP iterations, `tests/nmpc_solver.rs`). Never in elastic mode (a slack positive at
    /// the last QP), where the merit test alone decides.
    pub filter_line_search: bool,
    /// QP backend.
    pub qp_solver: QpBackend,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            max_iterations: 100,
            time_limit: 1.0,
            kkt_tol: 1e-6,
            feasibility_tol: 1e-8,
            reduced_factor: 1e3,
            slack_penalty: 1e6,
            terminal_penalty: 1e5,
            slack_threshold: 1e-4,
            regularization: 1e-6,
            hessian: Hessian::ExactRiccati,
            second_order_correction: false,
            filter_line_search: true,
            qp_solver: QpBackend::Auto,
        }
    }
}

/// Everything the controller needs. `Default` is the paper's setup (approach A, N = 20).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Formulation (structural).
    pub approach: Approach,
    /// SQP to convergence or one real-time iteration per step.
    pub mode: Mode,
    /// Prediction horizon N >= 1 (structural).
    pub horizon: usize,
    /// Sampling time of the model and the controller [s].
    pub dt: f64,
    /// Terminal region size for approach B: `|e_N|^2 <= epsilon` [state units squared].
    pub epsilon: f64,
    /// State weights diag(q1..q4), >= 0.
    pub q: [f64; 4],
    /// Input weights diag(r1, r2), > 0.
    pub r: [f64; 2],
    /// Input limits |u_i| <= u_max_i [N m].
    pub u_max: [f64; 2],
    /// Speed limits |omega_i| <= omega_max_i [rad/s].
    pub omega_max: [f64; 2],
    /// Prediction model discretisation (structural).
    pub integrator: Integrator,
    /// Target angles (theta1, theta2) [rad], any representative mod 2 pi.
    pub target: [f64; 2],
    /// Circular obstacles (their count is structural).
    pub obstacles: Vec<Circle>,
    /// Velocity [m/s] of each obstacle, predicted constant over the horizon (none past the end of
    /// this list: at rest): the plan keeps clear of obstacle i at `center + velocity t`, t after
    /// the measurement.
    pub obstacle_velocities: Vec<Vector2<f64>>,
    /// Arm model (its convention is structural).
    pub arm: ArmParams,
    /// Obstacle and speed constraints on; false is the paper's failure case 1 (structural).
    pub state_constraints: bool,
    /// Plan from the state predicted one `dt` ahead with the command in flight (Jacobi masters).
    pub delay_compensation: bool,
    /// Check each measurement against the controller's own one-step prediction and plan from the
    /// prediction when no arm within the limits could have reached the measured state
    /// ([`crate::controller::measurement_bound`]).
    pub measurement_check: bool,
    /// Safety margin [m] of the obstacle constraint: `d - r >= clearance_margin` at the nodes.
    /// The constraint holds at the nodes only while the plant sweeps between them; 0 is the
    /// paper's exact node constraint, the default keeps the measured closed loops' dense-in-time
    /// clearance >= 0 (see [`DEFAULT_CLEARANCE_MARGIN`]).
    pub clearance_margin: f64,
    /// The obstacle constraint also holds along the predicted path between the nodes
    /// ([`crate::swept`]): `min_tau d - r >= 0` on every interval (structural). False is the
    /// paper's node-only constraint.
    pub swept_clearance: bool,
    /// Numerical options.
    pub solver: SolverOptions,
}

/// Default [`Settings::clearance_margin`] [m].
pub const DEFAULT_CLEARANCE_MARGIN: f64 = 0.01;

/// The paper's arm (arm_model's default): L1 = L2 = 1 m, M1 = M2 = 1 kg, g = 9.81 m/s^2, no
/// damping, absolute angles.
pub fn paper_arm() -> ArmParams {
    ArmParams::default()
}

/// The paper's obstacle: centre (0.75, 0) m, radius 0.4 m.
pub fn paper_obstacle() -> Circle {
    Circle {
        center: Vector2::new(0.75, 0.0),
        r: 0.4,
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            approach: Approach::A,
            mode: Mode::Sqp,
            horizon: 20,
            dt: 0.1,
            epsilon: 0.1,
            q: [1.0, 0.0, 1.0, 0.0],
            r: [2.0, 1.0],
            u_max: [10.0, 10.0],
            omega_max: [5.0, 5.0],
            integrator: Integrator::Euler,
            target: [-std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2],
            obstacles: vec![paper_obstacle()],
            obstacle_velocities: Vec::new(),
            arm: paper_arm(),
            state_constraints: true,
            delay_compensation: false,
            measurement_check: true,
            clearance_margin: DEFAULT_CLEARANCE_MARGIN,
            swept_clearance: true,
            solver: SolverOptions::default(),
        }
    }
}

fn bad(field: impl Into<String>, requirement: impl Into<String>, value: f64) -> NmpcError {
    NmpcError::Setting {
        field: field.into(),
        requirement: requirement.into(),
        value,
    }
}

fn finite_positive(field: &str, v: f64) -> Result<(), NmpcError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, "finite and > 0", v))
    }
}

fn finite_nonnegative(field: &str, v: f64) -> Result<(), NmpcError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(field, "finite and >= 0", v))
    }
}

fn finite(field: &str, v: f64) -> Result<(), NmpcError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(field, "finite", v))
    }
}

/// `v` in `range` (checked after the sign checks above, which keep their own messages).
fn within(field: &str, v: f64, (min, max): (f64, f64)) -> Result<(), NmpcError> {
    if (min..=max).contains(&v) {
        return Ok(());
    }
    let requirement = if min == -max {
        format!("in [{}, {}]", Value(min), Value(max))
    } else if v < min {
        format!(">= {}", Value(min))
    } else {
        format!("<= {}", Value(max))
    };
    Err(bad(field, requirement, v))
}

/// The accepted ranges `(min, max)` of the settings that the FMU declares as `min`/`max` (one
/// source for the declaration and the refusal): far beyond any physical arm, small enough that
/// nothing overflows and no loop count explodes (the delay prediction takes `dt / 1 ms` substeps).
pub mod limits {
    use arm_model::limits as arm;

    /// horizon N
    pub const HORIZON: (usize, usize) = (1, 1000);
    /// dt [s]
    pub const DT: (f64, f64) = (1e-3, 10.0);
    /// L1, L2 [m]
    pub const LENGTH: (f64, f64) = arm::LENGTH;
    /// clearance_margin [m] (an obstacle radius's range; obstacles: `arm_model::obstacle`)
    pub const RADIUS: (f64, f64) = arm::RADIUS;
    /// M1, M2 [kg]
    pub const MASS: (f64, f64) = arm::MASS;
    /// damping [N m s/rad]
    pub const DAMPING: (f64, f64) = arm::DAMPING;
    /// u1_max, u2_max [N m]
    pub const TORQUE: (f64, f64) = (1e-3, 1e6);
    /// g [m/s^2]
    pub const G: (f64, f64) = arm::GRAVITY;
    /// omega1_max, omega2_max [rad/s]
    pub const SPEED: (f64, f64) = (1e-3, 1e4);
    /// target angles [rad]
    pub const ANGLE: (f64, f64) = (-1e4, 1e4);
    /// q1..q4, epsilon
    pub const WEIGHT: (f64, f64) = (0.0, 1e8);
    /// r1, r2 (> 0: the QP's input block must stay positive definite)
    pub const INPUT_WEIGHT: (f64, f64) = (1e-8, 1e8);
    /// time_limit [s]
    pub const TIME_LIMIT: (f64, f64) = (1e-6, 1e6);
    /// max_iterations
    pub const ITERATIONS: (usize, usize) = (1, 1_000_000);
}

impl Settings {
    /// Check every field; the error names the FMU variable ("horizon must be >= 1, was 0").
    pub fn validate(&self) -> Result<(), NmpcError> {
        use limits::*;
        let n = self.horizon;
        if n < HORIZON.0 {
            return Err(bad("horizon", format!(">= {}", HORIZON.0), n as f64));
        }
        if n > HORIZON.1 {
            return Err(bad("horizon", format!("<= {}", HORIZON.1), n as f64));
        }
        finite_positive("dt", self.dt)?;
        within("dt", self.dt, DT)?;
        finite_nonnegative("epsilon", self.epsilon)?;
        within("epsilon", self.epsilon, WEIGHT)?;
        for (i, &q) in self.q.iter().enumerate() {
            let name = ["q1", "q2", "q3", "q4"][i];
            finite_nonnegative(name, q)?;
            within(name, q, WEIGHT)?;
        }
        for (i, &r) in self.r.iter().enumerate() {
            let name = ["r1", "r2"][i];
            finite_positive(name, r)?;
            within(name, r, INPUT_WEIGHT)?;
        }
        for (name, v) in [("u1_max", self.u_max[0]), ("u2_max", self.u_max[1])] {
            finite_positive(name, v)?;
            within(name, v, TORQUE)?;
        }
        for (name, v) in [
            ("omega1_max", self.omega_max[0]),
            ("omega2_max", self.omega_max[1]),
        ] {
            finite_positive(name, v)?;
            within(name, v, SPEED)?;
        }
        for (name, v) in [
            ("target_theta1", self.target[0]),
            ("target_theta2", self.target[1]),
        ] {
            finite(name, v)?;
            within(name, v, ANGLE)?;
        }
        arm_model::obstacle::validate_all(&self.obstacles)?;
        if self.obstacle_velocities.len() > self.obstacles.len() {
            let count = self.obstacle_velocities.len() as f64;
            return Err(bad(
                "obstacle_velocities",
                "no longer than obstacles",
                count,
            ));
        }
        for (i, v) in self.obstacle_velocities.iter().enumerate() {
            arm_model::obstacle::validate_velocity(i, v)?;
        }
        for (name, v) in [("L1", self.arm.l1), ("L2", self.arm.l2)] {
            finite_positive(name, v)?;
            within(name, v, LENGTH)?;
        }
        for (name, v) in [("M1", self.arm.m1), ("M2", self.arm.m2)] {
            finite_positive(name, v)?;
            within(name, v, MASS)?;
        }
        finite_nonnegative("g", self.arm.g)?;
        within("g", self.arm.g, G)?;
        for (name, v) in [
            ("damping1", self.arm.damping1),
            ("damping2", self.arm.damping2),
        ] {
            finite_nonnegative(name, v)?;
            within(name, v, DAMPING)?;
        }
        finite_nonnegative("clearance_margin", self.clearance_margin)?;
        within("clearance_margin", self.clearance_margin, RADIUS)?;
        let s = &self.solver;
        let iterations = s.max_iterations;
        if iterations < ITERATIONS.0 {
            let requirement = format!(">= {}", ITERATIONS.0);
            return Err(bad("max_iterations", requirement, iterations as f64));
        }
        if iterations > ITERATIONS.1 {
            let requirement = format!("<= {}", ITERATIONS.1);
            return Err(bad("max_iterations", requirement, iterations as f64));
        }
        finite_positive("time_limit", s.time_limit)?;
        within("time_limit", s.time_limit, TIME_LIMIT)?;
        finite_positive("kkt_tol", s.kkt_tol)?;
        finite_positive("feasibility_tol", s.feasibility_tol)?;
        if !(s.reduced_factor.is_finite() && s.reduced_factor >= 1.0) {
            return Err(bad("reduced_factor", "finite and >= 1", s.reduced_factor));
        }
        finite_positive("slack_penalty", s.slack_penalty)?;
        finite_positive("terminal_penalty", s.terminal_penalty)?;
        finite_positive("slack_threshold", s.slack_threshold)?;
        finite_nonnegative("regularization", s.regularization)?;
        Ok(())
    }

    /// Validate and return `self` (the validating constructor).
    pub fn validated(self) -> Result<Settings, NmpcError> {
        self.validate()?;
        Ok(self)
    }

    /// Refuse `new` if it changes a setting that fixes the problem structure: horizon, approach,
    /// integrator, convention, obstacle count, state_constraints.
    pub fn check_same_structure(&self, new: &Settings) -> Result<(), NmpcError> {
        fn refuse(field: &'static str, a: impl ToString, b: impl ToString) -> NmpcError {
            NmpcError::Structural {
                field,
                current: a.to_string(),
                requested: b.to_string(),
            }
        }
        if self.horizon != new.horizon {
            return Err(refuse("horizon", self.horizon, new.horizon));
        }
        if self.approach != new.approach {
            return Err(refuse(
                "approach",
                self.approach.index(),
                new.approach.index(),
            ));
        }
        if self.integrator != new.integrator {
            return Err(refuse(
                "integrator",
                self.integrator.index(),
                new.integrator.index(),
            ));
        }
        if self.arm.convention != new.arm.convention {
            return Err(refuse(
                "convention",
                self.arm.convention.index(),
                new.arm.convention.index(),
            ));
        }
        if self.obstacles.len() != new.obstacles.len() {
            return Err(refuse(
                "obstacle_count",
                self.obstacles.len(),
                new.obstacles.len(),
            ));
        }
        if self.state_constraints != new.state_constraints {
            return Err(refuse(
                "state_constraints",
                self.state_constraints,
                new.state_constraints,
            ));
        }
        if self.swept_clearance != new.swept_clearance {
            return Err(refuse(
                "swept_clearance",
                self.swept_clearance,
                new.swept_clearance,
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let s = Settings::default();
        s.validate().unwrap();
        assert_eq!(s.horizon, 20);
        assert_eq!(s.approach, Approach::A);
        assert_eq!(s.q, [1.0, 0.0, 1.0, 0.0]);
        assert_eq!(s.r, [2.0, 1.0]);
        assert_eq!(s.obstacles.len(), 1);
        assert_eq!(s.arm.convention, arm_model::Convention::Absolute);
        assert!(s.state_constraints && !s.delay_compensation);
    }

    #[test]
    fn bad_values_name_the_fmu_variable() {
        type Mutation = Box<dyn Fn(&mut Settings)>;
        let cases: Vec<(Mutation, &str)> = vec![
            (Box::new(|s| s.horizon = 0), "horizon must be >= 1, was 0"),
            (Box::new(|s| s.dt = 0.0), "dt must be finite and > 0, was 0"),
            (
                Box::new(|s| s.epsilon = -1.0),
                "epsilon must be finite and >= 0, was -1",
            ),
            (
                Box::new(|s| s.q[2] = f64::NAN),
                "q3 must be finite and >= 0, was NaN",
            ),
            (
                Box::new(|s| s.r[1] = 0.0),
                "r2 must be finite and > 0, was 0",
            ),
            (
                Box::new(|s| s.u_max[0] = f64::INFINITY),
                "u1_max must be finite and > 0, was inf",
            ),
            (
                Box::new(|s| s.omega_max[1] = -5.0),
                "omega2_max must be finite and > 0, was -5",
            ),
            (
                Box::new(|s| s.target[0] = f64::NAN),
                "target_theta1 must be finite, was NaN",
            ),
            (
                Box::new(|s| s.obstacles[0].r = 0.0),
                "obstacle_r must be finite and > 0, was 0",
            ),
            (
                Box::new(|s| {
                    s.obstacles.push(paper_obstacle());
                    s.obstacles[1].center[1] = f64::NAN;
                }),
                "obstacle2_y must be finite, was NaN",
            ),
            (
                Box::new(|s| s.arm.l2 = 0.0),
                "L2 must be finite and > 0, was 0",
            ),
            (
                Box::new(|s| s.arm.m1 = -1.0),
                "M1 must be finite and > 0, was -1",
            ),
            (
                Box::new(|s| s.arm.g = f64::NAN),
                "g must be finite and >= 0, was NaN",
            ),
            (
                Box::new(|s| s.horizon = 100_000),
                "horizon must be <= 1000, was 100000",
            ),
            (Box::new(|s| s.dt = 1e300), "dt must be <= 10, was 1e300"),
            (
                Box::new(|s| s.arm.l1 = 1e300),
                "L1 must be <= 1000, was 1e300",
            ),
            (
                Box::new(|s| s.obstacles[0].center[0] = -5e3),
                "obstacle_x must be in [-1000, 1000], was -5000",
            ),
        ];
        for (mutate, message) in cases {
            let mut s = Settings::default();
            mutate(&mut s);
            let e = s.validated().unwrap_err();
            assert_eq!(e.to_string(), message);
        }
    }

    #[test]
    fn structural_changes_are_refused_by_name() {
        let s = Settings::default();
        let mut t = s.clone();
        t.q = [15.0, 0.0, 15.0, 0.0];
        t.obstacles[0].r = 0.3;
        t.epsilon = 0.01;
        s.check_same_structure(&t).unwrap();
        t.horizon = 30;
        let e = s.check_same_structure(&t).unwrap_err();
        assert_eq!(
            e.to_string(),
            "horizon is fixed at construction (20) and cannot change to 30"
        );
        let mut t = s.clone();
        t.obstacles.clear();
        assert!(e.to_string().contains("horizon"));
        let e = s.check_same_structure(&t).unwrap_err();
        assert!(e.to_string().starts_with("obstacle_count"));
    }
}
