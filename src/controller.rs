//! The controller: one NMPC step (measurement in, input and report out), the warm start, the
//! equivalent target, delay compensation, the fallback on failure, tunable settings, and snapshots.
//!
//! One step:
//! 1. Refuse a non-finite measurement (and in-flight command, with delay compensation). Check it
//!    against the state expected from the last step ([`measurement_bound`]): a state no arm within
//!    the limits could reach in one `dt` is rejected and the step plans from the expected state.
//! 2. With delay compensation, predict the state one `dt` ahead with the command in flight
//!    (`arm_model::integrate_interval`, RK4 substeps of 1 ms) and plan from there.
//! 3. Warm start: the previous plan shifted by one stage (last input = the braking input at the
//!    old terminal state; last state = `F` of it), `x_0` = the (predicted) measurement; the
//!    equivalent target per joint is the lift `target + 2 pi k` nearest to the warm start's terminal
//!    state. Without a plan (first step, after `reset`, after a failure) the initial guess planner
//!    (`guess::plan_with_grid`) supplies the trajectory and the lift its path ends at.
//! 4. SQP (or one real-time iteration, full SQP on a cold start), then the status.
//! 5. On `Failed`: the fallback input, the plan is dropped (the planner runs again next step).
//!
//! Measurement check (`measurement_check`, default on): the expected state is the prediction one
//! `dt` after the state the last step planned from, with the command the plant holds meanwhile
//! (the one in flight with delay compensation, else the step's own output), or the measurement an
//! FMU was given during initialisation ([`Nmpc::expect_measurement`]). Angles are compared mod
//! 2 pi and taken in the lift nearest the expected state. A rejected measurement ends the
//! rejections when the next one follows from it (a pushed arm costs one step), and after
//! [`MAX_REJECTIONS`] in a row the next measurement is accepted whatever it is.
//!
//! Fallback: the next input of the last good (non-failed) plan, shifted by the number of steps since
//! it was made, while that plan has inputs left; otherwise braking: the holding input minus
//! `BRAKING_GAIN * omega`, clipped to the limits.

use std::f64::consts::PI;
use std::time::Instant;

use arm_model::obstacle::NONE;
use arm_model::{ArmParams, Input, State, integrate_interval, nearest_equivalent, wrap_angle};

use crate::error::NmpcError;
use crate::guess::{self, ConfigGrid, GuessProblem};
use crate::min_time::MinTime;
use crate::model;
use crate::ocp::{ConstraintFamily, Ocp, SlackInfo, Trajectory};
use crate::qp::stage::StageQp;
use crate::qp::{ClarabelQp, QpSolver, RiccatiQp, RiccatiWithFallback};
use crate::safety::{self, SafePlan};
use crate::settings::{Approach, Mode, QpBackend, Settings};
use crate::sqp::{self, SqpLimits, SqpProfile, SqpWorkspace, StopReason};

/// Damping of the braking fallback [N m s/rad].
pub const BRAKING_GAIN: f64 = 2.0;
/// Approach B's cold guess arrives at the target after this fraction of the horizon when the
/// planner's own timing takes longer than the horizon (see [`guess::Guess::arriving_by`]); 0.8 found
/// the feasible optimum from rest at the top for N = 20, 25, 30 and Q = diag(1|15, 0, 1|15, 0)
/// where 0.6, 0.7 and 1.0 each missed one.
pub const ARRIVAL_FRACTION: f64 = 0.8;
/// Time [s] along the horizon over which a moving obstacle's circle keeps growing with its speed
/// ([`obstacle_growth`]): the time the arm needs to turn away from a circle that turned.
pub const OBSTACLE_TUBE_TIME: f64 = 0.2;
/// Substep of the delay-compensation prediction [s].
pub const PREDICTION_SUBSTEP: f64 = 1e-3;

/// FMU `status` of a step whose measurement was rejected ([`StepReport::status_code`]).
pub const STATUS_MEASUREMENT_REJECTED: i32 = 4;
/// FMU `status` of every step while the target is not reachable ([`TargetCheck`]): the controller
/// drives to its substitute instead.
pub const STATUS_TARGET_UNREACHABLE: i32 = 5;
/// Clearance [m] the substitute of an unreachable target keeps from every obstacle: the planner
/// grid's margin plus what half a grid cell moves the tip, so that the planner's goal cell is free
/// (else its path is the straight line through the obstacle) and the OCP can come to rest there.
pub const SUBSTITUTE_CLEARANCE: f64 = 0.1;
/// The substitute's holding input stays within this fraction of the torque limits, leaving room
/// to regulate around it.
pub const SUBSTITUTE_TORQUE_FRACTION: f64 = 0.9;
/// Angle step [rad] of the search for the substitute (rings of this spacing around the target).
const SUBSTITUTE_STEP: f64 = 0.005;
/// Angle step [rad] of the substitute search's first, whole-torus pass: its count of
/// configurations, not the fine step's 1.6 million, bounds the work of a target check.
const SUBSTITUTE_COARSE_STEP: f64 = 10.0 * SUBSTITUTE_STEP;
/// Hopeless steps in a row (each braking against an obstacle slack) after which the controller
/// gives up an unreachable target's substitute and holds the clear, holdable configuration
/// nearest the arm instead: the substitute is then out of reach from where the arm is.
pub const HOPELESS_STEPS_TO_HOLD: u32 = 3;
/// Rejections in a row after which the next measurement is accepted whatever it is: a sensor
/// whose readings never follow from each other would otherwise leave the loop open for good.
pub const MAX_REJECTIONS: u32 = 3;
/// Names of the state components, as the FMU's inputs.
pub const STATE_NAMES: [&str; 4] = ["theta1", "omega1", "theta2", "omega2"];

/// Outcome of one step's solve (FMU `status`, with [`STATUS_MEASUREMENT_REJECTED`]).
///
/// Precedence, highest first: `Failed` (no usable plan) > `Infeasible` (the returned plan needs a
/// slack above `slack_threshold`, however the SQP stopped) > `Inexact` (a limit or reduced
/// accuracy, every elastic constraint within the threshold) > `Solved`. So a plan that violates
/// the obstacle, speed or terminal constraints is never reported as merely inexact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum SolveStatus {
    /// KKT residuals within tolerance, every elastic constraint satisfied.
    Solved = 0,
    /// Iteration or time limit, line search stalled, or solved to reduced accuracy only; every
    /// elastic constraint satisfied (within `slack_threshold`).
    Inexact = 1,
    /// The returned plan has a slack above the threshold (see [`StepReport::slack`] and
    /// [`StepReport::stop`]): after convergence the OCP itself is infeasible; at a limit the SQP
    /// found no feasible plan in time.
    Infeasible = 2,
    /// QP failure or non-finite numbers: the fallback input was applied (see
    /// [`StepReport::fallback`]).
    Failed = 3,
}

impl SolveStatus {
    /// FMU integer encoding.
    pub fn code(self) -> i32 {
        self as i32
    }
}

/// Which fallback input was applied on `Failed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// Input `age` of the last good plan (`age` = steps since that plan was made).
    ShiftedPlan { age: usize },
    /// Holding input minus `BRAKING_GAIN * omega`, clipped.
    Braking,
    /// The solve's plan was not safe ([`crate::safety`]): the first input of the last safe plan,
    /// made `age` steps ago, shifted and rolled out from this step's state.
    SafePlan { age: usize },
    /// The solve's plan was not safe and no safe plan was left: the first input of the safety
    /// solve's plan ([`crate::safety`]), found in `iterations` SQP iterations.
    SafetySolve { iterations: usize },
}

/// Why a target cannot be the controller's goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetProblem {
    /// At rest on the target some point of the arm is closer than `clearance_margin` to obstacle
    /// `obstacle` (0-based), or inside it: `clearance` = d - r [m] there.
    InObstacle { obstacle: usize, clearance: f64 },
    /// Holding the target at rest needs `holding` [N m], beyond a torque limit.
    NotHoldable { holding: Input },
}

/// The result of checking the target against the obstacles and the torque limits
/// ([`check_target`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetCheck {
    /// The target as set (theta1, theta2) [rad].
    pub target: [f64; 2],
    pub problem: TargetProblem,
    /// The goal used instead: the configuration nearest the target (in the two angles) whose arm
    /// keeps [`SUBSTITUTE_CLEARANCE`] from every obstacle and whose holding input is within
    /// [`SUBSTITUTE_TORQUE_FRACTION`] of the limits; `None` when no configuration is. After
    /// [`HOPELESS_STEPS_TO_HOLD`] hopeless steps towards it, the one the controller turns to
    /// instead (in link 1's holdable band, or where the arm is: [`reachable_substitute`]).
    pub substitute: Option<[f64; 2]>,
}

/// Clearance of the arm at rest at `q` to its closest obstacle: (its index, d - r).
fn closest_obstacle(s: &Settings, q: [f64; 2]) -> Option<(usize, f64)> {
    let x = State::new(q[0], 0.0, q[1], 0.0);
    s.obstacles
        .iter()
        .enumerate()
        .map(|(i, c)| (i, arm_model::clearance(&s.arm, &x, std::slice::from_ref(c))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Is `q` clear by `margin` and holdable within `fraction` of the limits?
fn acceptable_goal(s: &Settings, q: [f64; 2], margin: f64, fraction: f64) -> bool {
    let hold = s.arm.holding_input(&State::new(q[0], 0.0, q[1], 0.0));
    let holdable = (0..2).all(|i| hold[i].abs() <= fraction * s.u_max[i]);
    let clear = !s.state_constraints || closest_obstacle(s, q).is_none_or(|(_, h)| h >= margin);
    holdable && clear
}

/// Check the target of `s`: `None` when the arm at rest there keeps `clearance_margin` from every
/// obstacle (with state constraints) and its holding input is within the torque limits.
/// Otherwise the problem and the substitute goal, found on square rings of [`SUBSTITUTE_STEP`]
/// around the target, nearest first (Euclidean in the two angles).
pub fn check_target(s: &Settings) -> Option<TargetCheck> {
    let target = s.target;
    let hold = s
        .arm
        .holding_input(&State::new(target[0], 0.0, target[1], 0.0));
    let problem = match closest_obstacle(s, target) {
        Some((obstacle, clearance)) if s.state_constraints && clearance < s.clearance_margin => {
            TargetProblem::InObstacle {
                obstacle,
                clearance,
            }
        }
        _ if (0..2).any(|i| hold[i].abs() > s.u_max[i]) => {
            TargetProblem::NotHoldable { holding: hold }
        }
        _ => return None,
    };
    Some(TargetCheck {
        target,
        problem,
        substitute: nearest_acceptable(s, target),
    })
}

/// The configuration nearest `center` (Euclidean in the two angles) that keeps
/// [`SUBSTITUTE_CLEARANCE`] from every obstacle and is holdable within
/// [`SUBSTITUTE_TORQUE_FRACTION`] of the limits; `center` itself is not tried. Found on square
/// rings of [`SUBSTITUTE_COARSE_STEP`], then refined on [`SUBSTITUTE_STEP`] around that one.
fn nearest_acceptable(s: &Settings, center: [f64; 2]) -> Option<[f64; 2]> {
    let accept = |q| acceptable_goal(s, q, SUBSTITUTE_CLEARANCE, SUBSTITUTE_TORQUE_FRACTION);
    let h = SUBSTITUTE_COARSE_STEP;
    let rings = (PI / h).ceil() as i64;
    let mut best: Option<(f64, [f64; 2])> = None;
    for k in 1..=rings {
        // A point on ring k is at least k h away: nothing nearer than the best can follow.
        if best.is_some_and(|(d, _)| d <= k as f64 * h) {
            break;
        }
        for i in -k..=k {
            for j in -k..=k {
                if i.abs() != k && j.abs() != k {
                    continue;
                }
                let (a, b) = (i as f64 * h, j as f64 * h);
                let d = a.hypot(b);
                if best.is_some_and(|(bd, _)| bd <= d) {
                    continue;
                }
                let q = [center[0] + a, center[1] + b];
                if accept(q) {
                    best = Some((d, q));
                }
            }
        }
    }
    best.map(|(_, q)| refine(center, q, |q| q != center && accept(q)))
}

/// The configuration nearest `center` among those within one [`SUBSTITUTE_COARSE_STEP`] of
/// the acceptable `found` (on [`SUBSTITUTE_STEP`]) that `accept` takes; `found` if none nearer.
fn refine(center: [f64; 2], found: [f64; 2], accept: impl Fn([f64; 2]) -> bool) -> [f64; 2] {
    let h = SUBSTITUTE_STEP;
    let r = (SUBSTITUTE_COARSE_STEP / h).round() as i64;
    let dist = |q: [f64; 2]| wrap_angle(q[0] - center[0]).hypot(wrap_angle(q[1] - center[1]));
    let mut best = (dist(found), found);
    for i in -r..=r {
        for j in -r..=r {
            let q = [found[0] + i as f64 * h, found[1] + j as f64 * h];
            let d = dist(q);
            if d < best.0 && accept(q) {
                best = (d, q);
            }
        }
    }
    best.1
}

/// The interval of link 1's angle around `theta1` (that lift) in which the arm at rest, with
/// link 2 at `theta2`, holds link 1 within [`SUBSTITUTE_TORQUE_FRACTION`] of its torque limit
/// (in steps of [`SUBSTITUTE_STEP`], at most one turn); `None` when `theta1` itself is not.
fn link1_band(s: &Settings, theta1: f64, theta2: f64) -> Option<[f64; 2]> {
    let holds = |a: f64| {
        let u = s.arm.holding_input(&State::new(a, 0.0, theta2, 0.0));
        u[0].abs() <= SUBSTITUTE_TORQUE_FRACTION * s.u_max[0]
    };
    if !holds(theta1) {
        return None;
    }
    let steps = (PI / SUBSTITUTE_STEP).ceil() as i64;
    let edge = |dir: f64| {
        let mut k = 0;
        while k < steps && holds(theta1 + dir * (k + 1) as f64 * SUBSTITUTE_STEP) {
            k += 1;
        }
        theta1 + dir * k as f64 * SUBSTITUTE_STEP
    };
    Some([edge(-1.0), edge(1.0)])
}

/// The configuration nearest `center` (Euclidean in the two angles, wrapped) whose link 1 angle
/// lies in `band` and that is clear and holdable as in [`nearest_acceptable`]: on a grid of
/// [`SUBSTITUTE_COARSE_STEP`] from the band's lower edge, refined on [`SUBSTITUTE_STEP`].
fn nearest_acceptable_in(s: &Settings, center: [f64; 2], band: [f64; 2]) -> Option<[f64; 2]> {
    let accept = |q: [f64; 2]| {
        (band[0]..=band[1]).contains(&q[0])
            && acceptable_goal(s, q, SUBSTITUTE_CLEARANCE, SUBSTITUTE_TORQUE_FRACTION)
    };
    let h = SUBSTITUTE_COARSE_STEP;
    let n1 = ((band[1] - band[0]) / h).floor() as i64;
    let n2 = (PI / h).ceil() as i64;
    let mut best: Option<(f64, [f64; 2])> = None;
    for i in 0..=n1 {
        let a = band[0] + i as f64 * h;
        let d1 = wrap_angle(a - center[0]).abs();
        for j in 0..=n2 {
            let db = j as f64 * h;
            let d = d1.hypot(db);
            // further from the target along link 2 only gets further: the next link 1 angle
            if best.is_some_and(|(bd, _)| bd <= d) {
                break;
            }
            let found = [center[1] + db, center[1] - db]
                .into_iter()
                .take(if j == 0 { 1 } else { 2 })
                .map(|b| [a, b])
                .find(|&q| accept(q));
            if let Some(q) = found {
                best = Some((d, q));
                break;
            }
        }
    }
    best.map(|(_, q)| refine(center, q, accept))
}

/// The goal after [`HOPELESS_STEPS_TO_HOLD`] hopeless steps towards `goal` from `x`: the
/// configuration nearest the target that is clear, holdable and in the holdable band of link 1
/// the arm is in ([`link1_band`], [`nearest_acceptable_in`]), i.e. one it reaches without letting
/// link 1 fall through angles where its torque cannot hold it; when that is `goal` itself, or
/// there is none, the clear holdable configuration nearest the arm (it stays).
fn reachable_substitute(s: &Settings, goal: [f64; 2], x: &State) -> [f64; 2] {
    let here = [x[0], x[2]];
    let in_band = link1_band(s, here[0], here[1])
        .and_then(|band| nearest_acceptable_in(s, s.target, band))
        .filter(|q| wrap_angle(q[0] - goal[0]).hypot(wrap_angle(q[1] - goal[1])) > SUBSTITUTE_STEP);
    let stay = || {
        let ok = acceptable_goal(s, here, SUBSTITUTE_CLEARANCE, SUBSTITUTE_TORQUE_FRACTION);
        ok.then_some(here).or_else(|| nearest_acceptable(s, here))
    };
    in_band.or_else(stay).unwrap_or(goal)
}

/// The goal for `s`: its target, or the substitute of an unreachable one (the target itself when
/// there is none: the OCP's constraints still keep the arm out of the obstacles).
fn goal_of(s: &Settings, check: &Option<TargetCheck>) -> [f64; 2] {
    check.and_then(|c| c.substitute).unwrap_or(s.target)
}

/// Time [s] from the obstacle positions a plan starts from to the end of its first command: one
/// `dt`, and one more with delay compensation, whose command reaches the plant a step late.
pub fn obstacle_lead_time(s: &Settings) -> f64 {
    if s.delay_compensation {
        2.0 * s.dt
    } else {
        s.dt
    }
}

/// How much [m] the plan grows the circle of an obstacle moving at `speed` [m/s] at a node `t`
/// [s] into the horizon: by what it covers in the lead time ([`obstacle_lead_time`]) and, along the
/// horizon, in up to [`OBSTACLE_TUBE_TIME`] more, so that a change of its velocity by up to its
/// speed (a stop or a turn), which the constant-velocity prediction cannot foresee, stays outside
/// the circle the arm keeps clear of while the command is on its way and the next plans turn it.
pub fn obstacle_growth(s: &Settings, speed: f64, t: f64) -> f64 {
    speed * (obstacle_lead_time(s) + t.clamp(0.0, OBSTACLE_TUBE_TIME))
}

/// `s` with its target replaced by `goal` (what the minimum-time search plans to).
fn aimed_at(s: &Settings, goal: [f64; 2]) -> Settings {
    Settings {
        target: goal,
        ..s.clone()
    }
}

/// A measurement the check refused; the step planned from `expected` instead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejection {
    /// Index (into [`STATE_NAMES`]) of the component furthest outside its bound, relative to it.
    pub component: usize,
    /// The measurement, its angles in the lift nearest `expected`.
    pub measured: State,
    /// The state expected at this step.
    pub expected: State,
    /// The allowed |measured - expected| per component ([`measurement_bound`]).
    pub bound: State,
    /// Rejections in a row, this one included.
    pub consecutive: u32,
}

/// Everything one step reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Input to apply [N m].
    pub u: Input,
    pub status: SolveStatus,
    /// Why the SQP stopped.
    pub stop: StopReason,
    /// J at the returned plan (exact sums of DESIGN.md section 4, equivalent target); NaN on
    /// `Failed`.
    pub cost: f64,
    /// SQP iterations (QPs solved).
    pub iterations: usize,
    /// Interior-point iterations over all QPs.
    pub qp_iterations: u32,
    /// max(stationarity, complementarity), absolute (NaN when no QP was solved).
    pub kkt_residual: f64,
    /// The scale the KKT residual is judged against: converged means
    /// `kkt_residual <= kkt_tol * kkt_scale` and hard equalities within `feasibility_tol`.
    pub kkt_scale: f64,
    /// Largest hard-equality residual (x_0 = measurement, dynamics) at the plan.
    pub equality_residual: f64,
    /// Largest violation of any constraint of the original OCP at the plan (hard and elastic).
    pub constraint_violation: f64,
    /// Minimum predicted clearance d - r over nodes 1..N [m] (+inf without obstacles).
    pub predicted_clearance: f64,
    /// |e_N| with the angles wrapped (Euclidean over the 4 components).
    pub terminal_error: f64,
    /// Wall time of the whole step [s].
    pub solve_time: f64,
    /// Largest slack above the threshold, if any (which family, value, node).
    pub slack: Option<SlackInfo>,
    /// Which fallback was applied: on `Failed`, braking on a hopeless step whose plan cuts into
    /// an obstacle, and the last safe plan on a step whose plan is not safe.
    pub fallback: Option<Fallback>,
    /// The initial-guess planner supplied the warm start.
    pub cold_start: bool,
    /// The equivalent target (theta1, theta2) of this solve [rad].
    pub target: [f64; 2],
    /// The state the plan starts from (the measurement, or its prediction with delay compensation).
    pub planned_from: State,
    /// The measurement was rejected (the plan starts from the expected state).
    pub rejected: Option<Rejection>,
    /// The target is not reachable; the step drove to its substitute.
    pub target_check: Option<TargetCheck>,
    /// Horizon of the OCP whose plan is applied: `horizon`, or with the minimum-time approach
    /// the one it decided (0: its regulator).
    pub horizon: usize,
}

/// Where the last step's time went (diagnostics, [`Nmpc::last_profile`]; wall times [s]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepProfile {
    /// The initial-guess planner (cold steps only).
    pub planner: f64,
    /// The SQP run, by phase.
    pub sqp: SqpProfile,
}

impl StepReport {
    /// FMU `status`: the solve's code, except [`STATUS_TARGET_UNREACHABLE`] while the target is
    /// not reachable, else [`STATUS_MEASUREMENT_REJECTED`] when the measurement was rejected, as
    /// long as the solve did not fail (a fallback outranks both: that input is applied).
    pub fn status_code(&self) -> i32 {
        if self.status == SolveStatus::Failed {
            self.status.code()
        } else if self.target_check.is_some() {
            STATUS_TARGET_UNREACHABLE
        } else if self.rejected.is_some() {
            STATUS_MEASUREMENT_REJECTED
        } else {
            self.status.code()
        }
    }

    /// Whether the step applied a fallback only where the controller's contract allows one: on a
    /// failed solve (always), braking on a hopeless infeasible one, or the safe answer
    /// ([`crate::safety`]) on an infeasible or inexact one.
    pub fn fallback_is_consistent(&self) -> bool {
        let hopeless_brake = self.stop == StopReason::Hopeless
            && self.status == SolveStatus::Infeasible
            && self.fallback == Some(Fallback::Braking);
        let safe_answer =
            matches!(
                self.fallback,
                Some(Fallback::SafePlan { .. } | Fallback::SafetySolve { .. })
            ) && matches!(self.status, SolveStatus::Infeasible | SolveStatus::Inexact);
        self.fallback.is_some() == (self.status == SolveStatus::Failed)
            || hopeless_brake
            || safe_answer
    }
}

/// Builds the QP solver for a stage-wise QP (called at construction and when tunable settings
/// change; the solver is then re-solved with new values of the same pattern, in its flat form).
pub type QpFactory = fn(&StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError>;

/// [`QpFactory`] of [`QpBackend::Clarabel`].
pub fn clarabel_factory(sqp: &StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    Ok(Box::new(ClarabelQp::for_stage_qp(sqp)?))
}

/// [`QpFactory`] of [`QpBackend::Riccati`]: an error if the QP is inconsistent.
pub fn riccati_factory(sqp: &StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    Ok(Box::new(RiccatiQp::new(sqp)?))
}

/// [`QpFactory`] of [`QpBackend::Auto`]: Riccati (with Clarabel for the QPs it fails on or,
/// with B's cone, needs more than 50 iterations for), else Clarabel.
pub fn auto_factory(sqp: &StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    match RiccatiWithFallback::new(sqp) {
        Ok(s) => Ok(Box::new(s)),
        Err(_) => clarabel_factory(sqp),
    }
}

/// The factory `settings.solver.qp_solver` asks for.
pub fn factory_for(backend: QpBackend) -> QpFactory {
    match backend {
        QpBackend::Auto => auto_factory,
        QpBackend::Clarabel => clarabel_factory,
        QpBackend::Riccati => riccati_factory,
    }
}

/// The NMPC controller. Construction allocates everything; a warm step allocates nothing with the
/// Riccati QP solver (`tests/nmpc_step_allocations.rs`), while Clarabel allocates inside its solve.
pub struct Nmpc {
    settings: Settings,
    ocp: Ocp,
    /// A factory given to [`Nmpc::with_qp_factory`] (None: the one the settings ask for).
    factory: Option<QpFactory>,
    qp: Box<dyn QpSolver + Send>,
    ws: SqpWorkspace,
    grid: ConfigGrid,
    /// The obstacles or the arm changed since `grid` was built: it is rebuilt when the planner
    /// next runs, so that an obstacle moving every step costs no grid per step.
    grid_stale: bool,
    /// The plan (last solution); the warm start is built from it in place.
    traj: Trajectory,
    plan_valid: bool,
    /// The target checked against the obstacles and limits ([`check_target`]).
    target_check: Option<TargetCheck>,
    /// The target the OCP drives to: the settings' one, or its substitute when unreachable.
    goal: [f64; 2],
    target_lift: [f64; 2],
    last_good: Vec<Input>,
    last_good_valid: bool,
    last_good_age: usize,
    steps: u64,
    last_u: Input,
    /// The state the next measurement is checked against (None: accept it).
    expected: Option<State>,
    /// The prediction from the last rejected measurement: the next measurement that follows from
    /// it is accepted.
    expected_from_rejected: Option<State>,
    /// Rejected measurements in a row.
    rejections: u32,
    /// The next step starts from the plan [`Nmpc::seed_plan`] put in, unshifted.
    seeded: bool,
    /// Hopeless steps in a row that braked against an obstacle slack ([`HOPELESS_STEPS_TO_HOLD`]).
    hopeless_steps: u32,
    /// The last safe plan, applied while a later solve's plan is not ([`crate::safety`]).
    safe: SafePlan,
    /// The safety solve's multipliers (apart from the tracking solve's, which warm-start the
    /// next step).
    safety_ws: SqpWorkspace,
    /// Whether a step whose plan is not safe applies the safe answer (off for the minimum-time
    /// search's candidates, whose plans the search judges itself).
    safe_answer: bool,
    /// The minimum-time search (approach `MinTime` only), which plans instead of this OCP.
    min_time: Option<Box<MinTime>>,
    /// The last step's profile.
    profile: StepProfile,
}

impl std::fmt::Debug for Nmpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Nmpc")
            .field("settings", &self.settings)
            .field("plan_valid", &self.plan_valid)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

fn clip(u: &Input, u_max: &[f64; 2]) -> Input {
    Input::new(
        u[0].clamp(-u_max[0], u_max[0]),
        u[1].clamp(-u_max[1], u_max[1]),
    )
}

/// The holding input at `x` minus `BRAKING_GAIN * omega`, clipped to the limits.
pub(crate) fn braking_input(arm: &ArmParams, x: &State, u_max: &[f64; 2]) -> Input {
    let hold = arm.holding_input(x);
    clip(&(hold - Input::new(x[1], x[3]) * BRAKING_GAIN), u_max)
}

/// How far a measurement may lie from the state expected one `dt` after a known state
/// (`expected`, with `settings`' arm and limits), per component [rad, rad/s, rad, rad/s]:
///
/// ```text
/// M(q) (qdd - qdd_expected) = du + dh
///   |du_j| <= 2 u_max_j                  any command within the limits (covers every master's
///                                        ordering and a master's zero start)
///   |dh_j| <= G_j + C_j + d_j w          model error up to the model's whole gravity, centrifugal
///                                        and damping torque: G = g [(M1+M2) L1 + M2 L2, M2 L2],
///                                        C = M2 L1 L2 w^2 [3, 1], w = max(omega_max, |omega_expected|)
/// |qdd_i - qdd_expected_i| <= a_i = sum_j max_q |M^-1(q)_ij| (2 u_max_j + G_j + C_j + d_j w)
/// |omega_i - omega_expected_i| <= a_i dt,   |theta_i - theta_expected_i| <= a_i dt^2 / 2
/// ```
///
/// Each |M^-1_ij| is largest with the links aligned (the cosine in M is +-1) in both conventions,
/// so the maximum over q is taken at those two configurations.
pub fn measurement_bound(settings: &Settings, expected: &State) -> State {
    let a = &settings.arm;
    let mut m_inv = nalgebra::Matrix2::<f64>::zeros();
    for q2 in [0.0, PI] {
        match a.mass_matrix(&State::new(0.0, 0.0, q2, 0.0)).try_inverse() {
            Some(inv) => m_inv = m_inv.zip_map(&inv, |m, v| m.max(v.abs())),
            None => return State::repeat(f64::INFINITY),
        }
    }
    let w = settings.omega_max[0]
        .max(settings.omega_max[1])
        .max(expected[1].abs())
        .max(expected[3].abs());
    let b = a.m2 * a.l1 * a.l2;
    let tau = nalgebra::Vector2::new(
        2.0 * settings.u_max[0]
            + a.g * ((a.m1 + a.m2) * a.l1 + a.m2 * a.l2)
            + 3.0 * b * w * w
            + a.damping1 * w,
        2.0 * settings.u_max[1] + a.g * a.m2 * a.l2 + b * w * w + a.damping2 * w,
    );
    let acc = m_inv * tau;
    let dt = settings.dt;
    State::new(
        0.5 * acc[0] * dt * dt,
        acc[0] * dt,
        0.5 * acc[1] * dt * dt,
        acc[1] * dt,
    )
}

/// `x` with each angle moved by 2 pi k to the lift nearest `reference` (unchanged within pi).
fn lift_angles(x: &State, reference: &State) -> State {
    let mut out = *x;
    for i in [0, 2] {
        if (x[i] - reference[i]).abs() > PI {
            out[i] = nearest_equivalent(x[i], reference[i]);
        }
    }
    out
}

/// The largest |x - reference|_i / bound_i (angles mod 2 pi) and its component.
fn worst_deviation(x: &State, reference: &State, bound: &State) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for i in 0..4 {
        let d = if i % 2 == 0 {
            wrap_angle(x[i] - reference[i]).abs()
        } else {
            (x[i] - reference[i]).abs()
        };
        let ratio = d / bound[i];
        if ratio > worst.0 {
            worst = (ratio, i);
        }
    }
    worst
}

/// |x - x_target| with the angles wrapped mod 2 pi (Euclidean over the 4 components).
pub fn wrapped_error(x: &State, target: [f64; 2]) -> f64 {
    let e1 = wrap_angle(x[0] - target[0]);
    let e2 = wrap_angle(x[2] - target[1]);
    (e1 * e1 + x[1] * x[1] + e2 * e2 + x[3] * x[3]).sqrt()
}

fn build_grid(s: &Settings) -> Result<ConfigGrid, NmpcError> {
    let obstacles: &[arm_model::Circle] = if s.state_constraints {
        &s.obstacles
    } else {
        &[]
    };
    ConfigGrid::new(
        &s.arm,
        obstacles,
        guess::DEFAULT_RESOLUTION,
        // The planned path keeps at least the OCP's own margin, so that it starts feasible.
        guess::DEFAULT_MARGIN.max(2.0 * s.clearance_margin),
    )
    .map_err(|e| NmpcError::Setup(format!("initial-guess grid: {e}")))
}

/// Build the QP solver from a trajectory that depends on the settings only (resting at the target
/// with the holding input), so that its internal scaling, and every later solve, is reproducible.
fn build_qp(
    ocp: &mut Ocp,
    factory: QpFactory,
    goal: [f64; 2],
) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    let s = ocp.settings().clone();
    let xt = State::new(goal[0], 0.0, goal[1], 0.0);
    let uh = clip(&s.arm.holding_input(&xt), &s.u_max);
    let n = s.horizon;
    let traj = Trajectory {
        xs: vec![xt; n + 1],
        us: vec![uh; n],
    };
    ocp.set_problem(xt, xt);
    ocp.linearize(&traj);
    ocp.fill_qp(&traj, None);
    let mut qp = factory(ocp.stage_qp())?;
    if s.mode == Mode::Sqp {
        qp.set_accuracy(QP_ACCURACY * s.solver.kkt_tol);
    }
    Ok(qp)
}

/// In SQP mode the QPs are solved one decade tighter than the SQP's KKT tolerance (where the
/// solver lets the caller choose), since the next iteration corrects what a QP leaves; in RTI mode
/// the one QP is the whole solve and keeps the solver's defaults.
const QP_ACCURACY: f64 = 0.1;

const SNAPSHOT_MAGIC: f64 = 1_313_689_667.0; // "NMPC"
const SNAPSHOT_VERSION: f64 = 13.0;

impl Nmpc {
    /// Validate `settings` and allocate the OCP, the QP solver, the planner grid and all buffers.
    pub fn new(settings: Settings) -> Result<Nmpc, NmpcError> {
        Nmpc::build(settings, None)
    }

    /// [`Nmpc::new`] with another QP solver (e.g. a structure-exploiting one, or a test double).
    /// `settings.solver.qp_solver` is then ignored.
    pub fn with_qp_factory(settings: Settings, factory: QpFactory) -> Result<Nmpc, NmpcError> {
        Nmpc::build(settings, Some(factory))
    }

    /// [`Nmpc::new`] on a planner grid already built for the same arm and obstacles (the
    /// minimum-time search's candidate solvers share one).
    pub(crate) fn with_grid(settings: Settings, grid: ConfigGrid) -> Result<Nmpc, NmpcError> {
        Nmpc::build_on(settings, None, Some(grid))
    }

    fn build(settings: Settings, factory: Option<QpFactory>) -> Result<Nmpc, NmpcError> {
        Nmpc::build_on(settings, factory, None)
    }

    fn build_on(
        settings: Settings,
        factory: Option<QpFactory>,
        grid: Option<ConfigGrid>,
    ) -> Result<Nmpc, NmpcError> {
        settings.validate()?;
        let target_check = check_target(&settings);
        let goal = goal_of(&settings, &target_check);
        let mut ocp = Ocp::new(&settings);
        let qp = build_qp(
            &mut ocp,
            factory.unwrap_or(factory_for(settings.solver.qp_solver)),
            goal,
        )?;
        let ws = SqpWorkspace::new(&ocp);
        let safety_ws = SqpWorkspace::new(&ocp);
        let grid = match grid {
            Some(g) => g,
            None => build_grid(&settings)?,
        };
        let min_time = if settings.approach == Approach::MinTime {
            Some(Box::new(MinTime::new(&aimed_at(&settings, goal), &grid)?))
        } else {
            None
        };
        let n = settings.horizon;
        Ok(Nmpc {
            ocp,
            factory,
            qp,
            ws,
            grid,
            grid_stale: false,
            traj: Trajectory::zeros(n),
            plan_valid: false,
            target_check,
            goal,
            target_lift: goal,
            last_good: vec![Input::zeros(); n],
            last_good_valid: false,
            last_good_age: 0,
            steps: 0,
            last_u: Input::zeros(),
            expected: None,
            expected_from_rejected: None,
            rejections: 0,
            seeded: false,
            hopeless_steps: 0,
            safe: SafePlan::new(n),
            safety_ws,
            safe_answer: true,
            min_time,
            profile: StepProfile::default(),
            settings,
        })
    }

    /// The minimum-time search (approach `MinTime` only): its last decision and plan.
    pub fn min_time(&self) -> Option<&MinTime> {
        self.min_time.as_deref()
    }

    /// The margin of the predicted intervals' swept rows, a fraction of `clearance_margin`
    /// ([`Ocp::set_predicted_swept_margin`]; 0 unless set).
    pub(crate) fn set_predicted_swept_margin(&mut self, fraction: f64) {
        self.ocp.set_predicted_swept_margin(fraction);
    }

    /// Whether the SQP may convexify with the terminal cone's curvature
    /// ([`Ocp::set_cone_curvature`]; on unless set).
    pub(crate) fn set_cone_curvature(&mut self, on: bool) {
        self.ocp.set_cone_curvature(on);
    }

    /// Turn the safe answer of steps whose plan is not safe off or on ([`crate::safety`]; on by
    /// default): off, every step applies its own solve's answer.
    pub fn set_safe_answer(&mut self, on: bool) {
        self.safe_answer = on;
    }

    /// Change the SQP iteration limit (not a structural setting; the OCP and QP are unchanged).
    pub(crate) fn set_iteration_limit(&mut self, max_iterations: usize) {
        self.settings.solver.max_iterations = max_iterations.max(1);
    }

    /// Make `xs`, `us` (this controller's horizon) the next step's warm start as they are (no
    /// shift; `xs[0]` is replaced by the state planned from), with the equivalent target
    /// `target_lift`. The multipliers are dropped: they belong to another problem.
    pub(crate) fn seed_plan(&mut self, xs: &[State], us: &[Input], target_lift: [f64; 2]) {
        self.traj.xs.copy_from_slice(xs);
        self.traj.us.copy_from_slice(us);
        self.target_lift = target_lift;
        self.ws.forget_duals();
        self.plan_valid = true;
        self.seeded = true;
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The target's problem and substitute, if it is not reachable ([`check_target`]).
    pub fn target_check(&self) -> Option<&TargetCheck> {
        self.target_check.as_ref()
    }

    /// The target the controller drives to (the settings' one or its substitute).
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// The current plan (the last solution; meaningless before the first step or after a failure).
    pub fn plan(&self) -> &Trajectory {
        &self.traj
    }

    /// Whether a plan is kept for the next warm start.
    pub fn has_plan(&self) -> bool {
        self.plan_valid
    }

    /// Where the last step's time went (zero for a minimum-time step).
    pub fn last_profile(&self) -> &StepProfile {
        &self.profile
    }

    /// Steps taken since construction or `reset`.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Forget every plan and counter (the next step plans from scratch).
    pub fn reset(&mut self) {
        self.plan_valid = false;
        self.last_good_valid = false;
        self.last_good_age = 0;
        self.steps = 0;
        self.last_u = Input::zeros();
        self.target_lift = self.goal;
        self.expected = None;
        self.expected_from_rejected = None;
        self.rejections = 0;
        self.seeded = false;
        self.hopeless_steps = 0;
        self.safe.forget();
        if let Some(m) = self.min_time.as_mut() {
            m.reset();
        }
    }

    /// Check the next measurement against `x` (e.g. the measurement an FMU was given during
    /// initialisation, before its first step); a non-finite `x` clears the expectation.
    pub fn expect_measurement(&mut self, x: &State) {
        self.expected = x.iter().all(|v| v.is_finite()).then_some(*x);
        self.expected_from_rejected = None;
        self.rejections = 0;
    }

    /// The state the next measurement is checked against, if any.
    pub fn expected_measurement(&self) -> Option<State> {
        self.expected
    }

    /// The measurement check of one step: the state to plan from and the rejection, if any.
    fn check_measurement(&mut self, x: &State) -> (State, Option<Rejection>) {
        let Some(expected) = self.expected.filter(|_| self.settings.measurement_check) else {
            self.rejections = 0;
            return (*x, None);
        };
        let bound = measurement_bound(&self.settings, &expected);
        let lifted = lift_angles(x, &expected);
        let (ratio, component) = worst_deviation(&lifted, &expected, &bound);
        if ratio <= 1.0 {
            self.rejections = 0;
            self.expected_from_rejected = None;
            return (lifted, None);
        }
        if let Some(r) = self.expected_from_rejected {
            let from_rejected = lift_angles(x, &r);
            let bound_r = measurement_bound(&self.settings, &r);
            if worst_deviation(&from_rejected, &r, &bound_r).0 <= 1.0 {
                self.rejections = 0;
                self.expected_from_rejected = None;
                return (from_rejected, None);
            }
        }
        if self.rejections >= MAX_REJECTIONS {
            self.rejections = 0;
            self.expected_from_rejected = None;
            return (lifted, None);
        }
        self.rejections += 1;
        let rejection = Rejection {
            component,
            measured: lifted,
            expected,
            bound,
            consecutive: self.rejections,
        };
        (expected, Some(rejection))
    }

    /// Change tunable settings (weights, limits, epsilon, target, obstacle geometry, dt, arm
    /// parameters, mode, delay compensation, solver options). Refuses a structural change (horizon,
    /// approach, integrator, convention, obstacle count, state_constraints), naming the field.
    /// Rebuilds the QP solver (allocates) only if something changed.
    pub fn update_settings(&mut self, settings: Settings) -> Result<(), NmpcError> {
        settings.validate()?;
        self.settings.check_same_structure(&settings)?;
        if settings == self.settings {
            return Ok(());
        }
        let geometry_changed = settings.arm != self.settings.arm
            || settings.obstacles != self.settings.obstacles
            || settings.clearance_margin != self.settings.clearance_margin;
        let mut target_check = check_target(&settings);
        let mut goal = goal_of(&settings, &target_check);
        if let Some(c) = target_check
            .as_mut()
            .filter(|_| self.keeps_turned_substitute(&settings))
        {
            goal = self.goal;
            c.substitute = Some(goal);
        }
        let mut ocp = self.ocp.clone();
        ocp.set_settings(&settings);
        let factory = self
            .factory
            .unwrap_or(factory_for(settings.solver.qp_solver));
        let qp = build_qp(&mut ocp, factory, goal)?;
        if let Some(m) = self.min_time.as_mut() {
            m.update_settings(&aimed_at(&settings, goal))?;
        }
        // A new target re-plans globally (the guess planner from the arm, around the obstacles
        // where they are now): the shifted plan and its lift belong to the old target and can
        // lead the wrong way round an obstacle into a local minimum.
        if settings.target != self.settings.target {
            self.plan_valid = false;
            self.seeded = false;
            self.hopeless_steps = 0;
        }
        self.ocp = ocp;
        self.qp = qp;

        self.target_check = target_check;
        self.goal = goal;
        self.grid_stale |= geometry_changed;
        self.settings = settings;
        Ok(())
    }

    /// One controller step from the measurement `x`. `u_in_flight` (the command being applied
    /// during the coming interval, i.e. this controller's previous output) is used only with
    /// delay compensation.
    pub fn step(&mut self, x: &State, u_in_flight: &Input) -> Result<StepReport, NmpcError> {
        let start = Instant::now();
        for (i, name) in ["theta1", "omega1", "theta2", "omega2"].iter().enumerate() {
            if !x[i].is_finite() {
                return Err(NmpcError::Measurement {
                    component: name,
                    value: x[i],
                });
            }
        }
        let (x_checked, rejected) = self.check_measurement(x);
        let x = &x_checked;
        let s = &self.settings;
        let x_start = if s.delay_compensation {
            for (i, name) in ["u1", "u2"].iter().enumerate() {
                if !u_in_flight[i].is_finite() {
                    return Err(NmpcError::Measurement {
                        component: name,
                        value: u_in_flight[i],
                    });
                }
            }
            integrate_interval(&s.arm, x, u_in_flight, s.dt, NONE, PREDICTION_SUBSTEP).x
        } else {
            *x
        };

        self.profile = StepProfile::default();
        if let Some(m) = self.min_time.as_mut() {
            let mut report = m.step(&x_start);
            report.planned_from = x_start;
            report.rejected = rejected;
            report.target_check = self.target_check;
            if self.settings.measurement_check {
                self.predict_next_measurement(x, &x_start, u_in_flight, &report);
            }
            self.last_u = report.u;
            self.steps += 1;
            report.solve_time = start.elapsed().as_secs_f64();
            return Ok(report);
        }

        let cold = !self.plan_valid;
        let seeded = std::mem::take(&mut self.seeded) && !cold;
        if cold {
            // The last QP's multipliers belong to the dropped plan.
            self.ws.forget_duals();
            let planner = Instant::now();
            self.cold_guess(&x_start);
            self.profile.planner = planner.elapsed().as_secs_f64();
        } else if seeded {
            self.traj.xs[0] = x_start;
        } else {
            self.shift_plan(&x_start);
        }
        let xt = State::new(self.target_lift[0], 0.0, self.target_lift[1], 0.0);
        self.ocp.set_problem(x_start, xt);
        if !cold && !seeded {
            self.choose_tail();
        }
        let s = &self.settings;
        let n = s.horizon;
        let rti = s.mode == Mode::Rti && !cold;
        let limits = SqpLimits {
            max_iterations: if rti { 1 } else { s.solver.max_iterations },
            full_step: rti,
            // The real-time iteration's one QP stays Gauss-Newton: with the Lagrangian's Hessian
            // its loop depended on which of the nearly dependent rows' multipliers the QP solver
            // returned (A, N = 20, Q15: closed-loop cost 5872 with Clarabel, 6209 with Riccati,
            // against 5933 with both when Gauss-Newton).
            warm_hessian: !rti,
            elastic_iterations: s.solver.elastic_iterations,
            max_qp_iterations: u32::try_from(s.solver.max_qp_iterations).unwrap_or(u32::MAX),
            start,
            time_limit: s.solver.time_limit,
        };
        let summary = sqp::solve(
            &mut self.ocp,
            self.qp.as_mut(),
            &mut self.ws,
            &mut self.traj,
            &limits,
        );
        self.profile.sqp = summary.profile;

        let threshold = self.settings.solver.slack_threshold;
        let u_max = self.settings.u_max;
        let mut report = StepReport {
            u: Input::zeros(),
            status: SolveStatus::Failed,
            stop: summary.stop,
            cost: f64::NAN,
            iterations: summary.iterations,
            qp_iterations: summary.qp_iterations,
            kkt_residual: summary.stationarity.max(summary.complementarity),
            kkt_scale: summary.scale,
            equality_residual: summary.equality,
            constraint_violation: f64::NAN,
            predicted_clearance: f64::NAN,
            terminal_error: f64::NAN,
            solve_time: 0.0,
            slack: None,
            fallback: None,
            cold_start: cold,
            target: self.target_lift,
            planned_from: x_start,
            rejected,
            target_check: self.target_check,
            horizon: n,
        };
        let plan_finite = self.traj.xs.iter().all(|x| x.iter().all(|v| v.is_finite()))
            && self.traj.us.iter().all(|u| u.iter().all(|v| v.is_finite()));
        if summary.stop.usable() && plan_finite {
            let worst = self.ocp.max_violation(&self.traj);
            report.slack = worst.filter(|w| w.value > threshold);
            report.status = if report.slack.is_some() {
                SolveStatus::Infeasible
            } else if summary.stop == StopReason::Converged {
                SolveStatus::Solved
            } else {
                SolveStatus::Inexact
            };
            report.u = clip(&self.traj.us[0], &u_max);
            // A hopeless run whose best plan still cuts into an obstacle would steer the arm
            // there: brake instead (the next step plans afresh).
            let into_obstacle = report.slack.is_some_and(|w| {
                matches!(
                    w.family,
                    ConstraintFamily::Obstacle | ConstraintFamily::SweptObstacle
                )
            });
            if summary.stop == StopReason::Hopeless && into_obstacle {
                report.u = braking_input(&self.settings.arm, x, &u_max);
                report.fallback = Some(Fallback::Braking);
                self.hopeless_steps += 1;
            } else {
                self.hopeless_steps = 0;
            }
            // Real-time iterations keep their one QP a step and improve their own plan.
            if self.safe_answer && self.settings.mode == Mode::Sqp {
                self.apply_safe_answer(&x_start, start, &mut report);
            }
            if self.target_check.is_some() && self.hopeless_steps >= HOPELESS_STEPS_TO_HOLD {
                let goal = reachable_substitute(&self.settings, self.goal, &x_start);
                self.set_substitute(goal);
                report.target_check = self.target_check;
                self.hopeless_steps = 0;
            }
            report.cost = self.ocp.cost(&self.traj);
            report.constraint_violation = self
                .ocp
                .hard_violation(&self.traj)
                .max(worst.map_or(0.0, |w| w.value))
                .max(0.0);
            report.predicted_clearance = self.ocp.predicted_clearance(&self.traj);
            report.terminal_error = wrapped_error(&self.traj.xs[n], self.target_lift);
            // A plan the SQP left short of convergence with a slack is a poor warm start (shifted,
            // it keeps the line search stalled), so the next step plans afresh from the planner's
            // collision-free path; not in RTI mode, whose single iterations improve the plan step by step.
            let converged = matches!(
                summary.stop,
                StopReason::Converged | StopReason::ReducedAccuracy
            );
            let stalled_with_slack = report.slack.is_some() && !converged;
            self.plan_valid = rti || !stalled_with_slack;
            self.last_good.copy_from_slice(&self.traj.us);
            self.last_good_valid = true;
            self.last_good_age = 0;
        } else {
            report.status = SolveStatus::Failed;
            self.plan_valid = false;
            self.safe.forget();
            self.last_good_age += 1;
            if self.last_good_valid && self.last_good_age < n {
                report.u = clip(&self.last_good[self.last_good_age], &u_max);
                report.fallback = Some(Fallback::ShiftedPlan {
                    age: self.last_good_age,
                });
            } else {
                report.u = braking_input(&self.settings.arm, x, &u_max);
                report.fallback = Some(Fallback::Braking);
            }
        }
        if self.settings.measurement_check {
            self.predict_next_measurement(x, &x_start, u_in_flight, &report);
        }
        self.last_u = report.u;
        self.steps += 1;
        report.solve_time = start.elapsed().as_secs_f64();
        Ok(report)
    }

    /// The state expected at the next step: `x` (the state this step planned from, before delay
    /// compensation) one `dt` on under the command the plant holds meanwhile; and the same from a
    /// rejected measurement.
    fn predict_next_measurement(
        &mut self,
        x: &State,
        x_start: &State,
        u_in_flight: &Input,
        report: &StepReport,
    ) {
        let s = &self.settings;
        let held = if s.delay_compensation {
            *u_in_flight
        } else {
            report.u
        };
        let predict = |from: &State| {
            let next = integrate_interval(&s.arm, from, &held, s.dt, NONE, PREDICTION_SUBSTEP).x;
            next.iter().all(|v| v.is_finite()).then_some(next)
        };
        self.expected = if s.delay_compensation {
            x_start.iter().all(|v| v.is_finite()).then_some(*x_start)
        } else {
            predict(x)
        };
        self.expected_from_rejected = report.rejected.and_then(|r| predict(&r.measured));
    }

    /// Whether the goal stays through a change to `settings`: it is a substitute the controller
    /// turned to after hopeless steps ([`reachable_substitute`]), the target is the same and
    /// still reported, and the goal is still clear and holdable (a moving obstacle changes the
    /// settings every step; the first substitute would bring back the hopeless steps).
    fn keeps_turned_substitute(&self, settings: &Settings) -> bool {
        let Some(old) = self.target_check.filter(|c| c.substitute.is_some()) else {
            return false;
        };
        let first = nearest_acceptable(&self.settings, old.target);
        settings.target == self.settings.target
            && first.is_some_and(|q| q != self.goal)
            && acceptable_goal(
                settings,
                self.goal,
                SUBSTITUTE_CLEARANCE,
                SUBSTITUTE_TORQUE_FRACTION,
            )
    }

    /// Make `goal` the goal, and the substitute the target check reports when it has one.
    fn set_substitute(&mut self, goal: [f64; 2]) {
        self.goal = goal;
        if let Some(c) = self
            .target_check
            .as_mut()
            .filter(|c| c.substitute.is_some())
        {
            c.substitute = Some(goal);
        }
    }

    /// The safe answer of a step with a usable plan ([`crate::safety`]): keep the plan as the
    /// safe plan if it is safe (and apply it in place of a hopeless run's braking); else apply
    /// the last safe plan shifted, else the safety solve's plan, where one of them is better.
    fn apply_safe_answer(&mut self, x_start: &State, start: Instant, report: &mut StepReport) {
        let u_max = self.settings.u_max;
        match self.keep_safe(x_start) {
            None => {
                if report.fallback == Some(Fallback::Braking) {
                    // The hopeless run's plan is clear once rolled out (its slack is within
                    // the margin): a better answer than braking.
                    report.u = clip(&self.traj.us[0], &u_max);
                    report.fallback = None;
                }
            }
            Some(contact) => {
                if let Some(age) = self.safe_step(x_start) {
                    report.u = clip(&self.safe.plan().us[0], &u_max);
                    report.fallback = Some(Fallback::SafePlan { age });
                } else if let Some((u, iterations)) =
                    self.safety_solve(x_start, contact, start, &mut report.qp_iterations)
                {
                    report.u = clip(&u, &u_max);
                    report.fallback = Some(Fallback::SafetySolve { iterations });
                }
            }
        }
    }

    /// Keep this step's plan as the safe plan if its inputs, rolled out from `x0`, are safe;
    /// else the node of the rollout's first unsafe row (N + 1 on non-finite numbers: nothing
    /// is known to be better).
    fn keep_safe(&mut self, x0: &State) -> Option<usize> {
        let n = self.settings.horizon;
        let unsafe_row = safety::unsafe_row(&self.settings);
        let contact = match self.safe.propose(&self.settings, x0, &self.traj) {
            Some(c) => self.ocp.first_violation(c, unsafe_row),
            None => Some(n + 1),
        };
        if contact.is_none() {
            self.safe.accept(true);
        }
        contact
    }

    /// Shift the last safe plan to this step (planned from `x0`) if the part of it that was
    /// checked when it was solved for is still safe from here: its age, else None (and it is
    /// dropped). The stages its shifts appended are not asked to be safe: the plan is used up
    /// after `horizon` steps.
    fn safe_step(&mut self, x0: &State) -> Option<usize> {
        let s = &self.settings;
        let (arm, u_max) = (s.arm, s.u_max);
        let checked = s.horizon.saturating_sub(self.safe.age() + 1);
        let unsafe_row = safety::unsafe_row(s);
        let safe = match self.safe.shifted(s, x0, |x| braking_input(&arm, x, &u_max)) {
            Some(c) if checked > 0 => self
                .ocp
                .first_violation(c, unsafe_row)
                .is_none_or(|k| k > checked),
            _ => false,
        };
        if safe {
            Some(self.safe.accept(false))
        } else {
            self.safe.forget();
            None
        }
    }

    /// The safety solve: the OCP with the arm's rest at `x0`'s angles as its target, from the
    /// braking rollout, at most [`safety::SAFETY_ITERATIONS`] SQP iterations. Its inputs are
    /// rolled out from `x0`: safe, the plan is kept as the safe plan; else it is still applied
    /// when its first unsafe row comes later than `contact`, the tracking plan's. Returns the
    /// input to apply and the iterations, or None. The tracking problem is set again afterwards.
    /// The rest of the step's interior-point budget after the `spent` iterations (to which its
    /// own are added) and a wall-clock `time_limit` (opt-in) from `start` bound it; no budget
    /// left, no safety solve.
    fn safety_solve(
        &mut self,
        x0: &State,
        contact: usize,
        start: Instant,
        spent: &mut u32,
    ) -> Option<(Input, usize)> {
        let s = &self.settings;
        let budget = u32::try_from(s.solver.max_qp_iterations).unwrap_or(u32::MAX);
        if budget > 0 && *spent >= budget {
            return None;
        }
        let (arm, u_max) = (s.arm, s.u_max);
        self.safe
            .braking(s, x0, |x| braking_input(&arm, x, &u_max))?;
        let xt = State::new(self.target_lift[0], 0.0, self.target_lift[1], 0.0);
        self.ocp
            .set_problem(*x0, State::new(x0[0], 0.0, x0[2], 0.0));
        self.safety_ws.forget_duals();
        let limits = SqpLimits {
            max_iterations: safety::SAFETY_ITERATIONS,
            full_step: false,
            warm_hessian: false,
            elastic_iterations: 0,
            max_qp_iterations: if budget > 0 { budget - *spent } else { 0 },
            start,
            time_limit: self.settings.solver.time_limit,
        };
        let summary = sqp::solve(
            &mut self.ocp,
            self.qp.as_mut(),
            &mut self.safety_ws,
            self.safe.candidate_mut(),
            &limits,
        );
        self.ocp.set_problem(*x0, xt);
        *spent = spent.saturating_add(summary.qp_iterations);
        if !summary.stop.usable() {
            return None;
        }
        let unsafe_row = safety::unsafe_row(&self.settings);
        let c = self.safe.reroll(&self.settings, x0)?;
        let u = c.us[0];
        let solved_contact = self.ocp.first_violation(c, unsafe_row);
        match solved_contact {
            None => {
                self.safe.accept(true);
                Some((u, summary.iterations))
            }
            Some(k) if k > contact => Some((u, summary.iterations)),
            Some(_) => None,
        }
    }

    /// Warm start from the planner (allocates: only on cold starts).
    fn cold_guess(&mut self, x0: &State) {
        if self.grid_stale {
            // Validated settings build a grid; on an error the old grid's plan is still checked
            // by the OCP.
            if let Ok(g) = build_grid(&self.settings) {
                self.grid = g;
                self.grid_stale = false;
            }
        }
        let s = &self.settings;
        let obstacles: &[arm_model::Circle] = if s.state_constraints {
            &s.obstacles
        } else {
            &[]
        };
        let problem = GuessProblem {
            arm: &s.arm,
            obstacles,
            x0: *x0,
            target: self.goal,
            omega_max: s.omega_max,
            u_max: s.u_max,
            dt: s.dt,
            steps: s.horizon,
        };
        let horizon_time = s.horizon as f64 * s.dt;
        let planned = guess::plan_with_grid(&self.grid, &problem).map(|g| {
            if s.approach == Approach::B && g.duration > horizon_time {
                g.arriving_by(&problem, ARRIVAL_FRACTION * horizon_time)
            } else {
                g
            }
        });
        match planned {
            Ok(g) if g.states.len() == s.horizon + 1 && g.inputs.len() == s.horizon => {
                self.traj.xs.copy_from_slice(&g.states);
                self.traj.us.copy_from_slice(&g.inputs);
                self.target_lift = g.target;
            }
            _ => {
                // Validated settings make the planner's input valid; stay safe anyway: rest here.
                let rest = State::new(x0[0], 0.0, x0[2], 0.0);
                let uh = clip(&s.arm.holding_input(&rest), &s.u_max);
                self.traj.xs.fill(rest);
                self.traj.xs[0] = *x0;
                self.traj.us.fill(uh);
                self.target_lift = [
                    nearest_equivalent(self.goal[0], x0[0]),
                    nearest_equivalent(self.goal[1], x0[2]),
                ];
            }
        }
    }

    /// Of the two last stages a shifted plan can end with, braking or holding at the old
    /// terminal state (now `xs[N-1]`), keep the one whose plan has the lower cost plus
    /// penalties ([`Ocp::tail_score`]: both follow the model, so the defects are the same, and
    /// the rest of the plan is). Braking wins where the
    /// held arm runs on past the speed limit or into the obstacle (A, N = 30, Q15: a speed slack
    /// of 2.9 rad/s at node N every step of a parked phase, and the plan stayed parked); holding
    /// wins where braking strands the plan short of approach B's terminal region (B, N = 10: the
    /// braked plans never swung down).
    fn choose_tail(&mut self) {
        let s = &self.settings;
        let n = s.horizon;
        let x_end = self.traj.xs[n - 1];
        let hold = clip(&s.arm.holding_input(&x_end), &s.u_max);
        let x_hold = model::step(&s.arm, s.integrator, &x_end, &hold, s.dt);
        if !x_hold.iter().all(|v| v.is_finite()) {
            return;
        }
        let braked = self.ocp.tail_score(&self.traj);
        let (u_brake, x_brake) = (self.traj.us[n - 1], self.traj.xs[n]);
        self.traj.us[n - 1] = hold;
        self.traj.xs[n] = x_hold;
        let held = self.ocp.tail_score(&self.traj);
        let keep_held = held.is_finite() && (!braked.is_finite() || held < braked);
        if !keep_held {
            self.traj.us[n - 1] = u_brake;
            self.traj.xs[n] = x_brake;
        }
    }

    /// Shift the plan one stage in place and pick the equivalent target.
    fn shift_plan(&mut self, x0: &State) {
        let s = &self.settings;
        let n = s.horizon;
        let old_terminal = self.traj.xs[n];
        self.traj.xs.copy_within(1.., 0);
        self.traj.us.copy_within(1.., 0);
        self.ocp.shift_swept_cache();
        // The braking input; [`Nmpc::choose_tail`] may switch to the holding one.
        let u_last = braking_input(&s.arm, &old_terminal, &s.u_max);
        self.traj.us[n - 1] = u_last;
        self.traj.xs[n] = model::step(&s.arm, s.integrator, &old_terminal, &u_last, s.dt);
        if !self.traj.xs[n].iter().all(|v| v.is_finite()) {
            self.traj.xs[n] = old_terminal;
        }
        self.traj.xs[0] = *x0;
        self.ws.shift_duals(&self.ocp);
        let terminal = self.traj.xs[n];
        self.target_lift = [
            nearest_equivalent(self.goal[0], terminal[0]),
            nearest_equivalent(self.goal[1], terminal[2]),
        ];
    }

    /// The whole controller state (plans, counters, tunable settings) as numbers. Restoring it
    /// into a controller of the same structure and stepping reproduces the original bit for bit.
    pub fn snapshot(&self) -> Vec<f64> {
        let s = &self.settings;
        let n = s.horizon;
        let mut v = Vec::with_capacity(64 + 8 * (n + 1) + 4 * n + 3 * s.obstacles.len());
        v.extend_from_slice(&[SNAPSHOT_MAGIC, SNAPSHOT_VERSION]);
        s.encode(&mut v);
        v.push(f64::from(u8::from(self.plan_valid)));
        v.extend_from_slice(&self.goal);
        v.push(f64::from(self.hopeless_steps));
        v.extend_from_slice(&self.target_lift);
        for x in &self.traj.xs {
            v.extend_from_slice(x.as_slice());
        }
        for u in &self.traj.us {
            v.extend_from_slice(u.as_slice());
        }
        v.push(f64::from(u8::from(self.last_good_valid)));
        v.push(self.last_good_age as f64);
        for u in &self.last_good {
            v.extend_from_slice(u.as_slice());
        }
        v.push(self.steps as f64);
        v.extend_from_slice(self.last_u.as_slice());
        for e in [self.expected, self.expected_from_rejected] {
            v.push(f64::from(u8::from(e.is_some())));
            v.extend_from_slice(e.unwrap_or_else(State::zeros).as_slice());
        }
        v.push(f64::from(self.rejections));
        self.safe.snapshot_into(&mut v);
        // The multipliers the next step starts from (each of the QP's row count).
        match self.ws.duals() {
            Some((y, qp_y)) => {
                v.push(1.0);
                v.extend_from_slice(y);
                v.extend_from_slice(qp_y);
            }
            None => v.push(0.0),
        }
        if let Some(m) = &self.min_time {
            m.snapshot_into(&mut v);
        }
        v
    }

    /// [`Nmpc::snapshot`] as little-endian bytes.
    pub fn snapshot_bytes(&self) -> Vec<u8> {
        self.snapshot()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()
    }

    /// Restore from [`Nmpc::snapshot_bytes`].
    pub fn restore_bytes(&mut self, bytes: &[u8]) -> Result<(), NmpcError> {
        if !bytes.len().is_multiple_of(8) {
            return Err(NmpcError::Snapshot(format!(
                "length {} is not a multiple of 8",
                bytes.len()
            )));
        }
        let v: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("chunk of 8")))
            .collect();
        self.restore(&v)
    }

    /// Restore from [`Nmpc::snapshot`]. The structure must match this controller's; the tunable
    /// settings of the snapshot are applied (as by [`Nmpc::update_settings`]).
    pub fn restore(&mut self, v: &[f64]) -> Result<(), NmpcError> {
        let mut r = Reader { v, pos: 0 };
        if r.take()? != SNAPSHOT_MAGIC || r.take()? != SNAPSHOT_VERSION {
            return Err(NmpcError::Snapshot(
                "not an arm_nmpc snapshot of this version".into(),
            ));
        }
        let (s, used) = Settings::decode(&v[r.pos..])?;
        r.pos += used;
        // the plan's layout depends on the structure: refuse another before reading it
        self.settings
            .check_same_structure(&s)
            .map_err(|e| match e {
                NmpcError::Structural {
                    field,
                    current,
                    requested,
                } => NmpcError::Snapshot(format!(
                    "{field} is {requested} in the snapshot, {current} in this controller"
                )),
                e => e,
            })?;
        let n = s.horizon;
        let plan_valid = r.take()? != 0.0;
        let mut goal = [0.0; 2];
        r.fill(&mut goal)?;
        let hopeless_steps = r.take_count()?;
        let hopeless_steps = u32::try_from(hopeless_steps)
            .map_err(|_| NmpcError::Snapshot(format!("{hopeless_steps} hopeless steps")))?;
        let mut target_lift = [0.0; 2];
        r.fill(&mut target_lift)?;
        let mut traj = Trajectory::zeros(n);
        for x in traj.xs.iter_mut() {
            r.fill(x.as_mut_slice())?;
        }
        for u in traj.us.iter_mut() {
            r.fill(u.as_mut_slice())?;
        }
        let last_good_valid = r.take()? != 0.0;
        let last_good_age = r.take_count()?;
        let mut last_good = vec![Input::zeros(); n];
        for u in last_good.iter_mut() {
            r.fill(u.as_mut_slice())?;
        }
        let steps = r.take_count()? as u64;
        let mut last_u = Input::zeros();
        r.fill(last_u.as_mut_slice())?;
        let mut expectations = [None; 2];
        for e in expectations.iter_mut() {
            let valid = r.take()? != 0.0;
            let mut x = State::zeros();
            r.fill(x.as_mut_slice())?;
            *e = valid.then_some(x);
        }
        let rejections = r.take_count()?;
        let rejections = u32::try_from(rejections)
            .map_err(|_| NmpcError::Snapshot(format!("{rejections} rejections")))?;
        let safe_valid = r.take()? != 0.0;
        let safe_age = r.take_count()?;
        let mut safe_plan = Trajectory::zeros(n);
        for x in safe_plan.xs.iter_mut() {
            r.fill(x.as_mut_slice())?;
        }
        for u in safe_plan.us.iter_mut() {
            r.fill(u.as_mut_slice())?;
        }
        let duals = if r.take()? != 0.0 {
            let mut y = vec![0.0; self.ocp.lay.rows];
            let mut qp_y = vec![0.0; self.ocp.lay.rows];
            r.fill(&mut y)?;
            r.fill(&mut qp_y)?;
            Some((y, qp_y))
        } else {
            None
        };
        let min_time_part = match &self.min_time {
            Some(_) => {
                let len = 2 + 4 * (n + 1) + 2 * n;
                let mut part = vec![0.0; len];
                r.fill(&mut part)?;
                part
            }
            None => Vec::new(),
        };
        if r.pos != v.len() {
            return Err(NmpcError::Snapshot(format!(
                "{} trailing values",
                v.len() - r.pos
            )));
        }
        self.update_settings(s)?;
        self.plan_valid = plan_valid;
        self.set_substitute(goal);
        self.hopeless_steps = hopeless_steps;
        self.target_lift = target_lift;
        self.traj = traj;
        self.last_good_valid = last_good_valid;
        self.last_good_age = last_good_age;
        self.last_good = last_good;
        self.steps = steps;
        self.last_u = last_u;
        [self.expected, self.expected_from_rejected] = expectations;
        self.rejections = rejections;
        self.safe.restore(safe_valid, safe_age, safe_plan);
        self.ws.set_duals(
            duals
                .as_ref()
                .map(|(y, qp_y)| (y.as_slice(), qp_y.as_slice())),
        );
        if let Some(m) = self.min_time.as_mut() {
            let mut values = min_time_part.iter().copied();
            m.restore_from(|| {
                values
                    .next()
                    .ok_or_else(|| NmpcError::Snapshot("truncated minimum-time part".into()))
            })?;
        }
        Ok(())
    }
}

struct Reader<'a> {
    v: &'a [f64],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self) -> Result<f64, NmpcError> {
        let x = *self
            .v
            .get(self.pos)
            .ok_or_else(|| NmpcError::Snapshot(format!("truncated at value {}", self.pos)))?;
        self.pos += 1;
        Ok(x)
    }
    fn fill(&mut self, out: &mut [f64]) -> Result<(), NmpcError> {
        for o in out.iter_mut() {
            *o = self.take()?;
        }
        Ok(())
    }
    fn take_count(&mut self) -> Result<usize, NmpcError> {
        let x = self.take()?;
        if x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 1e15 {
            Ok(x as usize)
        } else {
            Err(NmpcError::Snapshot(format!(
                "value {} should be a count, was {x}",
                self.pos - 1
            )))
        }
    }
}
