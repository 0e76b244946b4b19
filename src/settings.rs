//! Controller settings: the paper's defaults, the table of every scalar setting ([`FIELDS`]) from
//! which their validation with FMU variable names, their one codec and the FMU's parameters are
//! derived, and which settings fix the problem structure (and so cannot change after construction).

use arm_model::{ArmParams, Circle, Input, State};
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
    /// Minimum time (FMU `approach = 2`): each step solves B's OCP with the shortest horizon, up
    /// to `horizon`, that reaches the terminal region; inside it a regulator holds the target
    /// ([`crate::min_time`]).
    MinTime,
}

impl Approach {
    /// FMU integer encoding: 0 = A, 1 = B, 2 = minimum time.
    pub fn from_index(i: i32) -> Option<Approach> {
        match i {
            0 => Some(Approach::A),
            1 => Some(Approach::B),
            2 => Some(Approach::MinTime),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            Approach::A => 0,
            Approach::B => 1,
            Approach::MinTime => 2,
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

/// What the input cost `(u - u_ref)' R (u - u_ref)` measures `u` against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputCost {
    /// `u_ref = u_ss`, the input that holds the target at rest against gravity, so that every
    /// holdable target is an equilibrium of zero cost (FMU `input_cost = 0`).
    #[default]
    SteadyState,
    /// `u_ref = 0`, the paper's `u' R u` (FMU `input_cost = 1`); the same as the steady-state form
    /// for the hanging target, whose holding input is zero.
    Paper,
}

impl InputCost {
    /// FMU integer encoding: 0 = steady state, 1 = paper.
    pub fn from_index(i: i32) -> Option<InputCost> {
        match i {
            0 => Some(InputCost::SteadyState),
            1 => Some(InputCost::Paper),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            InputCost::SteadyState => 0,
            InputCost::Paper => 1,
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

impl Mode {
    /// FMU integer encoding: 0 = SQP, 1 = RTI.
    pub fn from_index(i: i32) -> Option<Mode> {
        match i {
            0 => Some(Mode::Sqp),
            1 => Some(Mode::Rti),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            Mode::Sqp => 0,
            Mode::Rti => 1,
        }
    }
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
    /// then (approach B) the terminal cone's, then the input blocks still indefinite are
    /// mirrored; only beyond that, or with a slack positive at the last QP and no cone curvature
    /// that helps, that QP uses the Gauss-Newton Hessian (`crate::ocp::Curvature`).
    /// The default: Newton steps near a solution, Gauss-Newton's robustness away from one.
    #[default]
    ExactRiccati,
}

impl Hessian {
    /// Encoding in the settings codec: 0 Gauss-Newton, 1 exact, 2 exact Riccati-convexified.
    pub fn from_index(i: i32) -> Option<Hessian> {
        match i {
            0 => Some(Hessian::GaussNewton),
            1 => Some(Hessian::Exact),
            2 => Some(Hessian::ExactRiccati),
            _ => None,
        }
    }
    pub fn index(self) -> i32 {
        match self {
            Hessian::GaussNewton => 0,
            Hessian::Exact => 1,
            Hessian::ExactRiccati => 2,
        }
    }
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
    /// Wall-time limit per solve [s], 0 = off (the default): a limit that triggers makes the
    /// result depend on the machine's load, so the default budget is the iteration limits alone.
    pub time_limit: f64,
    /// SQP iterations after which a run whose QPs all needed a positive slack so far stops
    /// ([`crate::sqp::StopReason::Hopeless`]): such a problem is infeasible as posed, and more
    /// iterations only spend the step's time (the controller reports it and replans). 0 = off
    /// (the paper's setup, [`Settings::default`]); the FMU's default is 10.
    pub elastic_iterations: usize,
    /// Interior-point iterations per controller step, summed over its SQP iterations' QPs, after
    /// which the SQP starts no further QP and returns its best iterate
    /// ([`crate::sqp::StopReason::WorkBudget`], status 1, or 2 with a slack): a deterministic
    /// bound on the worst step's work, hopeless ones included. 0 = off (the paper's setup,
    /// [`Settings::default`]); the FMU's default is [`FMU_QP_ITERATIONS`].
    pub max_qp_iterations: usize,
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
    /// decreases the l1 merit function enough. On by default, because the merit test alone cuts
    /// the steps along curved constraints short (the Maratos effect). Never in elastic mode (a
    /// slack positive at the last QP), where the merit test alone decides.
    pub filter_line_search: bool,
    /// QP backend.
    pub qp_solver: QpBackend,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            max_iterations: 100,
            time_limit: 0.0,
            elastic_iterations: 0,
            max_qp_iterations: 0,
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
    /// Reference of the input cost: the target's holding input or the paper's zero.
    pub input_cost: InputCost,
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
    /// paper's exact node constraint, and the default ([`DEFAULT_CLEARANCE_MARGIN`]) covers the
    /// sweep between nodes.
    pub clearance_margin: f64,
    /// The obstacle constraint also holds along the predicted path between the nodes
    /// ([`crate::swept`]): `min_tau d - r >= 0` on every interval (structural). False is the
    /// paper's node-only constraint.
    pub swept_clearance: bool,
    /// Numerical options.
    pub solver: SolverOptions,
}

/// The FMU's default [`SolverOptions::max_qp_iterations`]: chosen from the worst steps of the
/// task suite and the user's-task Monte Carlo so that a step stays within dt on the reference machine.
pub const FMU_QP_ITERATIONS: usize = 600;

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
            input_cost: InputCost::Paper,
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

impl Settings {
    /// The FMU's defaults: the paper's problem (arm, obstacle, target, limits, approach A), tuned
    /// for any holdable target: the input cost on the deviation from the holding input, Q = diag(15, 1, 15, 1) (with the paper's Q = diag(1, 0, 1, 0) the
    /// arm never leaves the top, the swing costing more over the horizon than staying; the speed
    /// weights damp the ring-down around the goal), R = diag(2, 1) on the deviation from the
    /// holding input, N = 30 (with N = 20 a target below the obstacle stays unreached) and RK4
    /// prediction (forward Euler mispredicts the swing and the hanging equilibrium), and at most
    /// 30 SQP iterations per step, of which at most 10 in a row on positive slacks (a hopeless
    /// step), a deterministic bound on the worst step. The paper's values are
    /// [`Settings::default`] and its scenarios'.
    pub fn fmu_default() -> Settings {
        let mut s = Settings {
            horizon: 30,
            q: [15.0, 1.0, 15.0, 1.0],
            integrator: Integrator::Rk4,
            ..Settings::default()
        };
        s.input_cost = InputCost::SteadyState;
        s.solver.max_iterations = 30;
        s.solver.elastic_iterations = 10;
        s.solver.max_qp_iterations = FMU_QP_ITERATIONS;
        s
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
    /// time_limit [s] (0 = off)
    pub const TIME_LIMIT: (f64, f64) = (0.0, 1e6);
    /// max_iterations
    pub const ITERATIONS: (usize, usize) = (1, 1_000_000);
}

/// How a setting is checked, and which FMI type the FMU gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A Real, finite and > 0.
    Positive,
    /// A Real, finite and >= 0.
    NonNegative,
    /// A Real, finite.
    Finite,
    /// A Real, finite and >= 1.
    AtLeastOne,
    /// A whole number (FMU Integer) within its range.
    Count,
    /// An enumeration (FMU Integer); the text lists its items ("0 (A) or 1 (B)").
    Choice(&'static str),
    /// A Boolean.
    Flag,
}

/// Reads and writes one setting in its encoding: Reals as they are, counts, enumeration indices and
/// Booleans (0 or 1) as whole numbers.
#[derive(Debug, Clone, Copy)]
pub struct Access {
    pub get: fn(&Settings) -> f64,
    /// Store an encoded value; false when it encodes no value of the setting.
    pub set: fn(&mut Settings, f64) -> bool,
}

/// What the FMU declares of a setting it exposes as a parameter.
#[derive(Debug, Clone, Copy)]
pub struct Declared {
    pub vr: u32,
    /// May change between steps (`variability="tunable"`), or only before initialisation ends.
    pub tunable: bool,
    pub unit: &'static str,
    pub description: &'static str,
    /// The declared enumeration type of a [`Kind::Choice`].
    pub enumeration: Option<fn() -> fmi2_cs::description::Enumeration>,
}

/// One scalar setting: everything the validator, the codec and the FMU know of it.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    /// The FMU variable name, also in error messages.
    pub name: &'static str,
    pub kind: Kind,
    /// Accepted `(min, max)`, declared as `min`/`max` by the FMU.
    pub range: Option<(f64, f64)>,
    pub access: Access,
    /// `None`: a numerical option of the Rust API only.
    pub fmu: Option<Declared>,
}

impl Field {
    /// The one check of this setting: its kind's sign rule, then its range.
    pub fn check(&self, v: f64) -> Result<(), NmpcError> {
        let name = self.name;
        match self.kind {
            Kind::Positive => finite_positive(name, v)?,
            Kind::NonNegative => finite_nonnegative(name, v)?,
            Kind::Finite => finite(name, v)?,
            Kind::AtLeastOne if !(v.is_finite() && v >= 1.0) => {
                return Err(bad(name, "finite and >= 1", v));
            }
            _ => {}
        }
        self.range.map_or(Ok(()), |r| within(name, v, r))
    }

    /// Store `v`, refused (by its check, or by what the encoding allows) when it encodes no value.
    fn store(&self, s: &mut Settings, v: f64) -> Result<(), NmpcError> {
        if (self.access.set)(s, v) {
            return Ok(());
        }
        self.check(v)?;
        Err(bad(
            self.name,
            match self.kind {
                Kind::Choice(items) => items,
                Kind::Flag => "0 or 1",
                _ => "a whole number",
            },
            v,
        ))
    }
}

/// A count from its encoding.
fn count(v: f64) -> Option<usize> {
    (v >= 0.0 && v.fract() == 0.0 && v < 9e15).then_some(v as usize)
}

macro_rules! real {
    ($($field:tt)+) => {
        Access {
            get: |s| s.$($field)+,
            set: |s, v| {
                s.$($field)+ = v;
                true
            },
        }
    };
}

macro_rules! whole {
    ($($field:tt)+) => {
        Access {
            get: |s| s.$($field)+ as f64,
            set: |s, v| count(v).map(|n| s.$($field)+ = n).is_some(),
        }
    };
}

macro_rules! flag {
    ($($field:tt)+) => {
        Access {
            get: |s| f64::from(u8::from(s.$($field)+)),
            set: |s, v| {
                s.$($field)+ = v == 1.0;
                v == 0.0 || v == 1.0
            },
        }
    };
}

macro_rules! choice {
    ($type:ty, $($field:tt)+) => {
        Access {
            get: |s| f64::from(s.$($field)+.index()),
            set: |s, v| {
                let item = (v.fract() == 0.0).then(|| <$type>::from_index(v as i32)).flatten();
                item.map(|c| s.$($field)+ = c).is_some()
            },
        }
    };
}

/// A row of [`FIELDS`]: a setting the FMU declares.
const fn param(
    name: &'static str,
    kind: Kind,
    range: Option<(f64, f64)>,
    access: Access,
    (vr, tunable, unit, description): (u32, bool, &'static str, &'static str),
) -> Field {
    Field {
        name,
        kind,
        range,
        access,
        fmu: Some(Declared {
            vr,
            tunable,
            unit,
            description,
            enumeration: None,
        }),
    }
}

/// [`param`] of an enumeration, declared with its type.
const fn enumerated(
    name: &'static str,
    items: &'static str,
    access: Access,
    (vr, tunable, description): (u32, bool, &'static str),
    enumeration: fn() -> fmi2_cs::description::Enumeration,
) -> Field {
    let mut f = param(
        name,
        Kind::Choice(items),
        None,
        access,
        (vr, tunable, "", description),
    );
    if let Some(d) = &mut f.fmu {
        d.enumeration = Some(enumeration);
    }
    f
}

/// A row of [`FIELDS`] that only the Rust API sets.
const fn option(
    name: &'static str,
    kind: Kind,
    range: Option<(f64, f64)>,
    access: Access,
) -> Field {
    Field {
        name,
        kind,
        range,
        access,
        fmu: None,
    }
}

const fn counts((min, max): (usize, usize)) -> Option<(f64, f64)> {
    Some((min as f64, max as f64))
}

/// Every scalar setting, in the order they are checked and encoded: the one table from which
/// [`Settings::validate`], the settings codec ([`Settings::fields`], [`Settings::with_fields`]) and
/// the FMU's parameters (get, set, FMU state, model description) are derived. The obstacles are the
/// one list outside it. A new setting is one row here plus its field in [`Settings`].
#[rustfmt::skip]
pub const FIELDS: &[Field] = {
    use crate::fmu::variables::*;
    use Kind::*;
    use limits::*;
    const T: bool = true;
    const F: bool = false;
    &[
        // name, kind, range, field; FMU: (value reference, tunable, unit, description)
        param("horizon", Count, counts(HORIZON), whole!(horizon), (VR_HORIZON, F, "", "prediction horizon N (minimum_time: its upper bound)")),
        param("dt", Positive, Some(DT), real!(dt), (VR_DT, F, "s", "sampling time of the OCP; fmi2DoStep must use this step")),
        param("epsilon", NonNegative, Some(WEIGHT), real!(epsilon), (VR_EPSILON, T, "1", "approach B terminal region: |x_N - x_target|^2 <= epsilon (state components as numbers: rad, rad/s)")),
        param("q1", NonNegative, Some(WEIGHT), real!(q[0]), (VR_Q1, T, "1/rad2", "state weight Q[1,1]")),
        param("q2", NonNegative, Some(WEIGHT), real!(q[1]), (VR_Q1 + 1, T, "s2/rad2", "state weight Q[2,2]")),
        param("q3", NonNegative, Some(WEIGHT), real!(q[2]), (VR_Q1 + 2, T, "1/rad2", "state weight Q[3,3]")),
        param("q4", NonNegative, Some(WEIGHT), real!(q[3]), (VR_Q1 + 3, T, "s2/rad2", "state weight Q[4,4]")),
        param("r1", Positive, Some(INPUT_WEIGHT), real!(r[0]), (VR_R1, T, "1/(N.m)2", "input weight R[1,1]")),
        param("r2", Positive, Some(INPUT_WEIGHT), real!(r[1]), (VR_R2, T, "1/(N.m)2", "input weight R[2,2]")),
        param("u1_max", Positive, Some(TORQUE), real!(u_max[0]), (VR_U1_MAX, T, "N.m", "limit |u1| <= u1_max")),
        param("u2_max", Positive, Some(TORQUE), real!(u_max[1]), (VR_U2_MAX, T, "N.m", "limit |u2| <= u2_max")),
        param("omega1_max", Positive, Some(SPEED), real!(omega_max[0]), (VR_OMEGA1_MAX, T, "rad/s", "limit |omega1| <= omega1_max at nodes 1..N")),
        param("omega2_max", Positive, Some(SPEED), real!(omega_max[1]), (VR_OMEGA2_MAX, T, "rad/s", "limit |omega2| <= omega2_max at nodes 1..N")),
        param("target_theta1", Finite, Some(ANGLE), real!(target[0]), (VR_TARGET_THETA1, T, "rad", "target theta1 (any representative: the controller picks the equivalent one)")),
        param("target_theta2", Finite, Some(ANGLE), real!(target[1]), (VR_TARGET_THETA2, T, "rad", "target theta2 (any representative)")),
        param("L1", Positive, Some(LENGTH), real!(arm.l1), (VR_L1, F, "m", "model: length of link 1")),
        param("L2", Positive, Some(LENGTH), real!(arm.l2), (VR_L2, F, "m", "model: length of link 2")),
        param("M1", Positive, Some(MASS), real!(arm.m1), (VR_M1, F, "kg", "model: point mass at the elbow")),
        param("M2", Positive, Some(MASS), real!(arm.m2), (VR_M2, F, "kg", "model: point mass at the tip")),
        param("g", NonNegative, Some(G), real!(arm.g), (VR_G, F, "m/s2", "model: gravitational acceleration")),
        option("damping1", NonNegative, Some(DAMPING), real!(arm.damping1)),
        option("damping2", NonNegative, Some(DAMPING), real!(arm.damping2)),
        param("clearance_margin", NonNegative, Some(RADIUS), real!(clearance_margin), (VR_CLEARANCE_MARGIN, T, "m", "safety margin of the obstacle constraint: d - r >= clearance_margin at the nodes (covers the motion between nodes; 0 is the paper's exact node constraint)")),
        param("max_iterations", Count, counts(ITERATIONS), whole!(solver.max_iterations), (VR_MAX_ITERATIONS, T, "", "SQP iteration limit per step (status 1 when hit)")),
        param("time_limit", NonNegative, Some(TIME_LIMIT), real!(solver.time_limit), (VR_TIME_LIMIT, T, "s", "wall-time limit of one solve (status 1 when hit); 0 = off (the default): the budget is then the iteration limits alone and the results do not depend on the machine's load, which a limit that triggers makes them do (opt in for real-time use)")),
        option("elastic_iterations", Count, counts((0, ITERATIONS.1)), whole!(solver.elastic_iterations)),
        param("max_qp_iterations", Count, counts((0, ITERATIONS.1)), whole!(solver.max_qp_iterations), (VR_MAX_QP_ITERATIONS, T, "", "interior-point iterations per step, summed over the SQP iterations' QPs, after which no further QP starts and the best iterate is applied (status 1, or 2 with a slack): a deterministic bound on the step's work, counted, never timed; 0 = off")),
        option("kkt_tol", Positive, None, real!(solver.kkt_tol)),
        option("feasibility_tol", Positive, None, real!(solver.feasibility_tol)),
        option("reduced_factor", AtLeastOne, None, real!(solver.reduced_factor)),
        option("slack_penalty", Positive, None, real!(solver.slack_penalty)),
        option("terminal_penalty", Positive, None, real!(solver.terminal_penalty)),
        option("slack_threshold", Positive, None, real!(solver.slack_threshold)),
        option("regularization", NonNegative, None, real!(solver.regularization)),
        enumerated("approach", "0 (A), 1 (B) or 2 (minimum_time)", choice!(Approach, approach), (VR_APPROACH, F, "formulation: A long horizon, B terminal region |e_N|^2 <= epsilon, minimum_time the shortest feasible horizon up to horizon"), approach_type),
        enumerated("integrator", "0 (Euler) or 1 (RK4)", choice!(Integrator, integrator), (VR_INTEGRATOR, F, "prediction model: forward Euler (paper) or RK4"), integrator_type),
        enumerated("convention", "0 (absolute) or 1 (relative)", choice!(arm_model::Convention, arm.convention), (VR_CONVENTION, F, "angle convention of theta2 and u"), convention_type),
        enumerated("mode", "0 (SQP) or 1 (RTI)", choice!(Mode, mode), (VR_MODE, F, "how much optimisation each step does"), mode_type),
        enumerated("qp_solver", "0 (auto), 1 (Clarabel) or 2 (Riccati)", choice!(QpBackend, solver.qp_solver), (VR_QP_SOLVER, F, "QP solver of the SQP's subproblems"), qp_solver_type),
        enumerated("input_cost", "0 (steady_state) or 1 (paper)", choice!(InputCost, input_cost), (VR_INPUT_COST, T, "input cost (u - u_ref)' R (u - u_ref): u_ref the input that holds the target at rest (steady_state), or 0 (paper: the paper's u' R u, the same for the hanging target)"), input_cost_type),
        option("hessian", Choice("0 (Gauss-Newton), 1 (exact) or 2 (exact, Riccati-convexified)"), None, choice!(Hessian, solver.hessian)),
        option("second_order_correction", Flag, None, flag!(solver.second_order_correction)),
        option("filter_line_search", Flag, None, flag!(solver.filter_line_search)),
        param("delay_compensation", Flag, None, flag!(delay_compensation), (VR_DELAY_COMPENSATION, F, "", "plan from the state predicted one step ahead with the command in flight (for Jacobi masters)")),
        param("state_constraints", Flag, None, flag!(state_constraints), (VR_STATE_CONSTRAINTS, F, "", "false drops the obstacle and speed constraints (the paper's failure case 1)")),
        param("swept_clearance", Flag, None, flag!(swept_clearance), (VR_SWEPT_CLEARANCE, F, "", "the obstacle constraint also holds along the predicted path between the nodes (false: the paper's node-only constraint)")),
        param("measurement_check", Flag, None, flag!(measurement_check), (VR_MEASUREMENT_CHECK, F, "", "reject a measurement no arm within the limits can reach in one step from the expected state (status 4) and plan from the expected state; the first step is checked against the measurement set during initialisation")),
    ]
};

/// Number of [`FIELDS`].
pub const FIELD_COUNT: usize = FIELDS.len();

impl Settings {
    /// Every field's encoding, in [`FIELDS`] order (the obstacles are not in it).
    pub fn fields(&self) -> [f64; FIELD_COUNT] {
        std::array::from_fn(|i| (FIELDS[i].access.get)(self))
    }

    /// `self` with every field set from `values` ([`Settings::fields`]'s form), not yet
    /// validated; refused when a value encodes no value of its field (an unknown enumeration item,
    /// a negative count).
    pub fn with_fields(mut self, values: &[f64; FIELD_COUNT]) -> Result<Settings, NmpcError> {
        for (f, &v) in FIELDS.iter().zip(values) {
            f.store(&mut self, v)?;
        }
        Ok(self)
    }

    /// Append the settings codec's form: [`Settings::fields`], the obstacle count, (x, y, r) per
    /// obstacle, the velocity count, (vx, vy) per velocity.
    pub fn encode(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(&self.fields());
        out.push(self.obstacles.len() as f64);
        for c in &self.obstacles {
            out.extend_from_slice(&[c.center[0], c.center[1], c.r]);
        }
        out.push(self.obstacle_velocities.len() as f64);
        for v in &self.obstacle_velocities {
            out.extend_from_slice(v.as_slice());
        }
    }

    /// Read what [`Settings::encode`] wrote at the front of `v`: the settings (not yet validated)
    /// and how many values they took.
    pub fn decode(v: &[f64]) -> Result<(Settings, usize), NmpcError> {
        let short = || NmpcError::Snapshot(format!("settings truncated at {} values", v.len()));
        let fields = v.get(..FIELD_COUNT).ok_or_else(short)?;
        let values: &[f64; FIELD_COUNT] = fields.try_into().map_err(|_| short())?;
        let mut s = Settings::default()
            .with_fields(values)
            .map_err(|e| NmpcError::Snapshot(e.to_string()))?;
        // A count, then that many rows of `width` values, from `at`: the rows and where they end.
        let rows = |at: usize, width: usize| -> Result<(&[f64], usize), NmpcError> {
            let n = v.get(at).copied().and_then(count).ok_or_else(short)?;
            let end = at + 1 + width * n;
            Ok((v.get(at + 1..end).ok_or_else(short)?, end))
        };
        let (circles, at) = rows(FIELD_COUNT, 3)?;
        s.obstacles = circles
            .chunks_exact(3)
            .map(|c| Circle {
                center: Vector2::new(c[0], c[1]),
                r: c[2],
            })
            .collect();
        let (velocities, end) = rows(at, 2)?;
        s.obstacle_velocities = velocities
            .chunks_exact(2)
            .map(|w| Vector2::new(w[0], w[1]))
            .collect();
        Ok((s, end))
    }
}

impl Settings {
    /// Check every field; the error names the FMU variable ("horizon must be >= 1, was 0").
    pub fn validate(&self) -> Result<(), NmpcError> {
        for f in FIELDS {
            f.check((f.access.get)(self))?;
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
        Ok(())
    }

    /// The input `u_ref` of the input cost `(u - u_ref)' R (u - u_ref)` for the target angles
    /// `target`: the holding input at rest there ([`InputCost::SteadyState`], generalised forces or
    /// joint torques by the arm's convention), or zero ([`InputCost::Paper`]).
    pub fn input_reference(&self, target: [f64; 2]) -> Input {
        match self.input_cost {
            InputCost::SteadyState => self
                .arm
                .holding_input(&State::new(target[0], 0.0, target[1], 0.0)),
            InputCost::Paper => Input::zeros(),
        }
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

    #[test]
    fn every_field_round_trips_through_the_codec() {
        let mut s = Settings {
            approach: Approach::B,
            mode: Mode::Rti,
            horizon: 7,
            q: [3.0, 0.5, 2.0, 0.25],
            delay_compensation: true,
            ..Settings::default()
        };
        s.arm.convention = arm_model::Convention::Relative;
        s.solver.hessian = Hessian::Exact;
        s.solver.qp_solver = QpBackend::Riccati;
        s.obstacles.push(Circle {
            center: Vector2::new(-0.5, 1.25),
            r: 0.2,
        });
        s.obstacle_velocities = vec![Vector2::zeros(), Vector2::new(0.3, -0.1)];
        let mut v = Vec::new();
        s.encode(&mut v);
        v.push(42.0);
        let (back, used) = Settings::decode(&v).unwrap();
        assert_eq!(back, s);
        assert_eq!(used, v.len() - 1);
        for cut in 0..used {
            assert!(Settings::decode(&v[..cut]).is_err(), "{cut} values");
        }
    }

    #[test]
    fn a_value_no_field_can_hold_is_refused_by_name() {
        let d = Settings::default();
        let index = |name| FIELDS.iter().position(|f| f.name == name).unwrap();
        let cases = [
            ("horizon", -3.0, "horizon must be >= 1, was -3"),
            (
                "approach",
                3.0,
                "approach must be 0 (A), 1 (B) or 2 (minimum_time), was 3",
            ),
            (
                "qp_solver",
                0.5,
                "qp_solver must be 0 (auto), 1 (Clarabel) or 2 (Riccati), was 0.5",
            ),
            (
                "swept_clearance",
                2.0,
                "swept_clearance must be 0 or 1, was 2",
            ),
        ];
        for (name, value, message) in cases {
            let mut fields = d.fields();
            fields[index(name)] = value;
            let e = d.clone().with_fields(&fields).unwrap_err();
            assert_eq!(e.to_string(), message);
        }
    }

    #[test]
    fn fmu_rows_have_distinct_names_and_value_references_per_type() {
        let declared: Vec<_> = FIELDS.iter().filter(|f| f.fmu.is_some()).collect();
        for (i, a) in declared.iter().enumerate() {
            for b in &declared[i + 1..] {
                assert_ne!(a.name, b.name);
                let same_type = matches!(
                    (a.kind, b.kind),
                    (Kind::Count | Kind::Choice(_), Kind::Count | Kind::Choice(_))
                        | (Kind::Flag, Kind::Flag)
                ) || ![a.kind, b.kind]
                    .iter()
                    .any(|k| matches!(k, Kind::Count | Kind::Choice(_) | Kind::Flag));
                let (va, vb) = (a.fmu.unwrap().vr, b.fmu.unwrap().vr);
                assert!(
                    !same_type || va != vb,
                    "{} and {} share {va}",
                    a.name,
                    b.name
                );
            }
        }
    }
}
