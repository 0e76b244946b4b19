//! The FMI 2.0 Co-Simulation binding of the controller: parameters as the importer sets them, the
//! NMPC built at `fmi2ExitInitializationMode`, one solve per `fmi2DoStep`, status outputs, warnings
//! on infeasibility and fallback, and the whole controller in the FMU state.
//!
//! Semantics (DESIGN.md section 6): outputs depend on no input at the same instant. `fmi2DoStep(t, h)`
//! reads the measurement set before it, solves, and holds `u1, u2` until the next step; with
//! `delay_compensation` the plan starts from the state predicted one step ahead with the command in
//! flight. At `fmi2ExitInitializationMode` the controller solves once from the measurement set during
//! initialisation, so `u1, u2` are valid before the first step; that solve does not advance the
//! controller (its warm start is restored), so a Gauss-Seidel master's first `fmi2DoStep` at the same
//! point reproduces it exactly.
//!
//! Measurements set during initialisation are what the first step's measurement is checked
//! against (`measurement_check`, [`crate::controller::measurement_bound`]): a master that sets every
//! input to 0 before its first `fmi2DoStep` (fmpy's SSP runner) gets status 4, and the controller
//! plans from the initialisation's measurement.

pub mod variables;

fmi2_cs::export_fmu!(crate::fmu::Controller);

use arm_model::obstacle;
use arm_model::{Input, State};
use fmi2_cs::{FmuError, Log, LogStatus, Model, Phase, StateReader, StateWriter, ValueRef};

use crate::controller::{
    Fallback, Nmpc, STATE_NAMES, SolveStatus, StepReport, TargetCheck, TargetProblem,
};
use crate::error::NmpcError;
use crate::ocp::ConstraintFamily;
use crate::settings::{FIELD_COUNT, Settings};
use variables::*;

/// Leading bytes of a saved controller state; a new layout gets a new tag, so that an older state is
/// refused by name.
const STATE_TAG: &[u8] = b"arm_nmpc/9";

/// Relative tolerance on `communicationStepSize == dt`.
const STEP_TOLERANCE: f64 = 1e-9;

impl From<NmpcError> for FmuError {
    fn from(e: NmpcError) -> FmuError {
        FmuError::Error(e.to_string())
    }
}

/// Parameters as set by the importer, in the settings codec's form (so that a negative horizon or
/// an unknown enumeration item is reported as set); turned into validated [`Settings`] at
/// initialisation and whenever a tunable one changes.
#[derive(Debug, Clone, PartialEq)]
struct Parameters {
    /// Every row of [`FIELDS`], the FMU's parameters and the Rust API's options alike.
    fields: [f64; FIELD_COUNT],
    obstacle_count: f64,
    /// the obstacle inputs and where each obstacle moves from
    obstacles: obstacle::Tracks,
}

impl Default for Parameters {
    fn default() -> Self {
        let settings = Settings::fmu_default();
        let mut slots = [[0.0; 3]; MAX_OBSTACLES];
        for (o, c) in slots.iter_mut().zip(&settings.obstacles) {
            *o = c.slot();
        }
        Parameters {
            fields: settings.fields(),
            obstacle_count: settings.obstacles.len() as f64,
            obstacles: obstacle::tracks_at_rest(&slots),
        }
    }
}

fn setting_error(field: &str, requirement: impl Into<String>, value: f64) -> NmpcError {
    NmpcError::Setting {
        field: field.to_string(),
        requirement: requirement.into(),
        value,
    }
}

impl Parameters {
    /// The validated settings these parameters describe, with each obstacle where it is at time
    /// `t` and its velocity (the plan's node k sees it at `t + k dt`).
    fn settings(&self, t: f64) -> Result<Settings, NmpcError> {
        let mut s = Settings::default().with_fields(&self.fields)?;
        let count = self.obstacle_count;
        if count.fract() != 0.0 || !(0.0..=MAX_OBSTACLES as f64).contains(&count) {
            let requirement = format!("between 0 and {MAX_OBSTACLES}");
            return Err(setting_error("obstacle_count", requirement, count));
        }
        // inactive slots too stay in their declared range, so that the description holds for them
        let (mut circles, velocities) = obstacle::circles_at(count as i32, &self.obstacles, t)?;
        // an obstacle that has moved beyond the declared coordinates stays at their edge, as far
        // from any arm the declared lengths allow
        for c in circles.iter_mut() {
            for (v, (min, max)) in c.center.iter_mut().zip(arm_model::limits::OBSTACLE) {
                *v = v.clamp(min, max);
            }
        }
        s.obstacles = circles;
        s.obstacle_velocities = velocities;
        s.validated()
    }

    /// [`Parameters::settings`] for a plan made at communication point `t`: its node 0 stands for
    /// `t`, or for `t + dt` with delay compensation (the plan starts from the predicted state).
    fn plan_settings(&self, t: f64) -> Result<Settings, NmpcError> {
        let s = self.settings(t)?;
        if s.delay_compensation && self.moving() {
            self.settings(t + s.dt)
        } else {
            Ok(s)
        }
    }

    /// Does an active obstacle move?
    fn moving(&self) -> bool {
        let n = (self.obstacle_count as usize).min(MAX_OBSTACLES);
        self.obstacles[..n].iter().any(obstacle::Track::moving)
    }

    /// The parameter of type `ty` behind `vr`: its FMU name, whether it is tunable, and its slot.
    fn slot(&mut self, ty: Type, vr: ValueRef) -> Option<(&'static str, bool, &mut f64)> {
        if let Some((i, f, d)) = parameter(ty, vr) {
            return Some((f.name, d.tunable, &mut self.fields[i]));
        }
        match ty {
            Type::Integer if vr == VR_OBSTACLE_COUNT => {
                Some(("obstacle_count", false, &mut self.obstacle_count))
            }
            _ => None,
        }
    }

    /// The value of the parameter of type `ty` behind `vr`.
    fn value(&self, ty: Type, vr: ValueRef) -> Option<f64> {
        if let Some((i, _, _)) = parameter(ty, vr) {
            return Some(self.fields[i]);
        }
        match ty {
            Type::Integer if vr == VR_OBSTACLE_COUNT => Some(self.obstacle_count),
            Type::Real => obstacle::input_value(&self.obstacles, vr),
            _ => None,
        }
    }
}

/// May a parameter change in `phase`? Fixed ones only before the end of initialisation; tunable ones
/// also between steps.
fn check_phase(name: &str, tunable: bool, phase: Phase) -> Result<(), FmuError> {
    match phase {
        Phase::Instantiated | Phase::InitializationMode => Ok(()),
        Phase::StepComplete if tunable => Ok(()),
        _ if tunable => Err(FmuError::Error(format!(
            "{name} can change only before a step, not in phase {phase:?}"
        ))),
        _ => Err(FmuError::Error(format!(
            "{name} is a fixed parameter and cannot change after initialisation"
        ))),
    }
}

fn unknown(ty: Type, vr: ValueRef) -> FmuError {
    FmuError::Error(format!("unknown {} value reference {vr}", ty.name()))
}

fn output_error(vr: ValueRef) -> FmuError {
    FmuError::Error(format!(
        "value reference {vr} is an output and cannot be set"
    ))
}

/// The status outputs of the last solve.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outputs {
    u: [f64; 2],
    status: i32,
    iterations: i32,
    qp_iterations: i32,
    horizon_used: i32,
    cost: f64,
    solve_time: f64,
    predicted_clearance: f64,
    terminal_error: f64,
    kkt_residual: f64,
    max_slack: f64,
}

impl Outputs {
    const NONE: Outputs = Outputs {
        u: [0.0; 2],
        status: 0,
        iterations: 0,
        qp_iterations: 0,
        horizon_used: 0,
        cost: 0.0,
        solve_time: 0.0,
        predicted_clearance: 0.0,
        terminal_error: 0.0,
        kkt_residual: 0.0,
        max_slack: 0.0,
    };

    /// Outputs of a report; NaNs of a failed solve become 0 with status 3 saying why, so that no
    /// NaN reaches an importer.
    fn from_report(r: &StepReport) -> Outputs {
        let finite = |v: f64| if v.is_nan() { 0.0 } else { v };
        Outputs {
            u: [r.u[0], r.u[1]],
            status: r.status_code(),
            iterations: r.iterations as i32,
            qp_iterations: i32::try_from(r.qp_iterations).unwrap_or(i32::MAX),
            horizon_used: r.horizon as i32,
            cost: finite(r.cost),
            solve_time: r.solve_time,
            predicted_clearance: finite(r.predicted_clearance),
            terminal_error: finite(r.terminal_error),
            kkt_residual: finite(r.kkt_residual),
            max_slack: r.slack.map_or(0.0, |s| s.value),
        }
    }

    fn write(&self, w: &mut StateWriter) {
        w.put_f64_slice(&self.u)
            .put_i32(self.status)
            .put_i32(self.iterations)
            .put_i32(self.qp_iterations)
            .put_i32(self.horizon_used);
        w.put_f64_slice(&[
            self.cost,
            self.solve_time,
            self.predicted_clearance,
            self.terminal_error,
            self.kkt_residual,
            self.max_slack,
        ]);
    }

    fn read(r: &mut StateReader) -> Result<Outputs, FmuError> {
        let mut o = Outputs::NONE;
        r.get_f64_into(&mut o.u)?;
        o.status = r.get_i32()?;
        o.iterations = r.get_i32()?;
        o.qp_iterations = r.get_i32()?;
        o.horizon_used = r.get_i32()?;
        let mut v = [0.0; 6];
        r.get_f64_into(&mut v)?;
        [
            o.cost,
            o.solve_time,
            o.predicted_clearance,
            o.terminal_error,
            o.kkt_residual,
            o.max_slack,
        ] = v;
        Ok(o)
    }
}

/// One controller instance.
#[derive(Debug)]
pub struct Controller {
    params: Parameters,
    /// Built at `fmi2ExitInitializationMode`.
    nmpc: Option<Nmpc>,
    /// Tunable parameters changed since the NMPC last saw them.
    retune: bool,
    /// The measurement (inputs).
    x: [f64; 4],
    out: Outputs,
    /// The status last reported in a `logNmpcStatus` line (warnings once per change).
    logged_status: i32,
    /// The measurement was set before the end of initialisation (the first step is checked
    /// against it).
    measured_at_init: bool,
    /// The current communication point [s]: the start time, then the end of the last step.
    time: f64,
    /// The target check last logged (None: reachable).
    logged_target: Option<TargetCheck>,
}

fn describe(t: f64, r: &StepReport) -> String {
    let mut m = format!(
        "t = {t:.3} s: status {} ({}{:?}, {:?})",
        r.status_code(),
        if r.rejected.is_some() {
            "measurement rejected, solve "
        } else {
            ""
        },
        r.status,
        r.stop
    );
    if let Some(j) = r.rejected {
        let i = j.component;
        let unit = if i % 2 == 0 { "rad" } else { "rad/s" };
        let e = &j.expected;
        m += &format!(
            ", measurement {} = {:.6} {unit} is {:.6} from the expected {:.6} (bound {:.6}), \
             planned from the expected state ({:.6}, {:.6}, {:.6}, {:.6}) (rejection {} in a row)",
            STATE_NAMES[i],
            j.measured[i],
            (j.measured[i] - e[i]).abs(),
            e[i],
            j.bound[i],
            e[0],
            e[1],
            e[2],
            e[3],
            j.consecutive
        );
    }
    if let Some(s) = r.slack {
        let family = match s.family {
            ConstraintFamily::Obstacle | ConstraintFamily::SweptObstacle => "obstacle clearance",
            ConstraintFamily::Speed => "joint speed limit",
            ConstraintFamily::Terminal => "terminal region",
        };
        let place = if s.family == ConstraintFamily::SweptObstacle {
            format!("the path between nodes {} and {}", s.node, s.node + 1)
        } else {
            format!("node {}", s.node)
        };
        m += &format!(
            ", the {family} constraint needed slack {:.3e} at {place}",
            s.value
        );
    }
    if let Some(c) = &r.target_check {
        m += &format!(", {}", describe_target(c));
    }
    if let Some(f) = r.fallback {
        m += &match f {
            Fallback::ShiftedPlan { age } => {
                format!(", fallback: input {age} of the last good plan")
            }
            Fallback::Braking => ", fallback: braking input".to_string(),
            Fallback::SafePlan { age } => {
                format!(", applied instead: the last safe plan (made {age} steps ago), shifted")
            }
            Fallback::SafetySolve { iterations } => format!(
                ", applied instead: the safety solve's plan (rest where the arm is, {iterations} SQP iterations)"
            ),
        };
    }
    m
}

/// Why the target is not reachable and what the controller does instead, in one sentence.
fn describe_target(c: &TargetCheck) -> String {
    let t = c.target;
    let why = match c.problem {
        TargetProblem::InObstacle {
            obstacle: i,
            clearance,
        } => {
            let name = obstacle::NAMES[i][0].trim_end_matches("_x");
            if clearance < 0.0 {
                format!(
                    "puts the arm {:.3} m inside {name} (clearance {clearance:.3} m)",
                    -clearance
                )
            } else {
                format!("keeps only {clearance:.3} m from {name}, below clearance_margin")
            }
        }
        TargetProblem::NotHoldable { holding } => format!(
            "cannot be held: it needs u = ({:.3}, {:.3}) N m at rest, beyond u_max",
            holding[0], holding[1]
        ),
    };
    let instead = match c.substitute {
        Some(q) => format!(
            "driving to the nearest clear and holdable configuration ({:.4}, {:.4}) rad",
            q[0], q[1]
        ),
        None => "no clear and holdable configuration exists: the OCP keeps the arm clear".into(),
    };
    format!(
        "target (target_theta1, target_theta2) = ({:.4}, {:.4}) rad is not reachable (status 5): it {why}; {instead}",
        t[0], t[1]
    )
}

impl Controller {
    /// Log the target check when it changed since the last line about it (at initialisation and
    /// after a change of the target, the obstacles or the limits).
    fn log_target(&mut self, log: &mut dyn Log) {
        let check = self.nmpc.as_ref().and_then(|n| n.target_check().copied());
        if check == self.logged_target {
            return;
        }
        match &check {
            Some(c) => log.log(LogStatus::Warning, LOG_NMPC_STATUS, &describe_target(c)),
            None => log.log(
                LogStatus::Ok,
                LOG_NMPC_STATUS,
                "the target is reachable again (clear of every obstacle and holdable)",
            ),
        }
        self.logged_target = check;
    }

    /// The value of the parameter of type `ty` behind `vr`.
    fn parameter(&self, ty: Type, vr: ValueRef) -> Result<f64, FmuError> {
        self.params.value(ty, vr).ok_or_else(|| unknown(ty, vr))
    }

    /// Set the parameter of type `ty` behind `vr` to `value` (its encoding). A change between
    /// steps is checked now and used at the next step.
    fn set_parameter(
        &mut self,
        ty: Type,
        vr: ValueRef,
        value: f64,
        phase: Phase,
    ) -> Result<(), FmuError> {
        // Parameters hold no heap data: trying the change on a copy costs no allocation
        let mut candidate = self.params.clone();
        let (name, tunable, slot) = candidate.slot(ty, vr).ok_or_else(|| unknown(ty, vr))?;
        check_phase(name, tunable, phase)?;
        if value.is_nan() {
            return Err(FmuError::Error(format!("{name} must not be NaN")));
        }
        *slot = value;
        if phase == Phase::StepComplete {
            candidate.settings(self.time)?;
            self.retune = true;
        }
        self.params = candidate;
        Ok(())
    }

    /// Set an obstacle input (position, radius or velocity) at the current communication point;
    /// checked now, used from the next step.
    fn set_obstacle(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError> {
        let mut candidate = self.params.clone();
        let stepping = phase == Phase::StepComplete;
        let active = stepping
            && obstacle::component(vr).is_some_and(|(i, _)| (i as f64) < candidate.obstacle_count);
        if let Some(Err(e)) =
            obstacle::set_input(&mut candidate.obstacles, vr, value, self.time, active)
        {
            return Err(FmuError::Error(e.to_string()));
        }
        if stepping && candidate != self.params {
            candidate.settings(self.time)?;
            self.retune = true;
        }
        self.params = candidate;
        Ok(())
    }

    fn fresh() -> Controller {
        Controller {
            params: Parameters::default(),
            nmpc: None,
            retune: false,
            x: MEASUREMENT_START,
            out: Outputs::NONE,
            logged_status: 0,
            measured_at_init: false,
            time: 0.0,
            logged_target: None,
        }
    }

    /// Solve from the current measurement and publish the outputs; log per the categories.
    fn solve(&mut self, t: f64, log: &mut dyn Log) -> Result<(), FmuError> {
        let not_initialised = || FmuError::Error("not initialised".into());
        if self.retune || self.params.moving() {
            let settings = self.params.plan_settings(t)?;
            let nmpc = self.nmpc.as_mut().ok_or_else(not_initialised)?;
            nmpc.update_settings(settings)?;
            self.retune = false;
            self.log_target(log);
        }
        let nmpc = self.nmpc.as_mut().ok_or_else(not_initialised)?;
        let x = State::from(self.x);
        let u_in_flight = Input::from(self.out.u);
        let report = nmpc.step(&x, &u_in_flight)?;
        self.out = Outputs::from_report(&report);
        log.log(
            LogStatus::Ok,
            LOG_SOLVER,
            &format!(
                "{}: u = ({:.6}, {:.6}), cost {:.6}, {} iterations, {:.3} ms",
                describe(t, &report),
                report.u[0],
                report.u[1],
                report.cost,
                report.iterations,
                report.solve_time * 1e3
            ),
        );
        let status = report.status_code();
        if status != self.logged_status {
            if report.rejected.is_some()
                || matches!(report.status, SolveStatus::Infeasible | SolveStatus::Failed)
            {
                log.log(LogStatus::Warning, LOG_NMPC_STATUS, &describe(t, &report));
            } else {
                log.log(LogStatus::Ok, LOG_NMPC_STATUS, &describe(t, &report));
            }
            self.logged_status = status;
        }
        // the controller may turn to another substitute after hopeless steps: say so
        self.log_target(log);
        Ok(())
    }
}

const MEASUREMENT_NAMES: [&str; 4] = ["theta1", "omega1", "theta2", "omega2"];

impl Model for Controller {
    const GUID: &'static str = GUID;
    const LOG_CATEGORIES: &'static [&'static str] = &[
        LOG_EVENTS,
        LOG_NMPC_STATUS,
        LOG_SOLVER,
        "logStatusWarning",
        "logStatusError",
        "logAll",
    ];

    fn instantiate(_instance_name: &str, _resource_location: &str) -> Result<Self, FmuError> {
        Ok(Controller::fresh())
    }

    fn reset(&mut self) -> Result<(), FmuError> {
        *self = Controller::fresh();
        Ok(())
    }

    fn get_real(&self, vr: ValueRef) -> Result<f64, FmuError> {
        let o = &self.out;
        Ok(match vr {
            VR_THETA1..=VR_OMEGA2 => self.x[(vr - VR_THETA1) as usize],
            VR_U1 => o.u[0],
            VR_U2 => o.u[1],
            VR_COST => o.cost,
            VR_SOLVE_TIME => o.solve_time,
            VR_PREDICTED_CLEARANCE => o.predicted_clearance,
            VR_TERMINAL_ERROR => o.terminal_error,
            VR_KKT_RESIDUAL => o.kkt_residual,
            VR_MAX_SLACK => o.max_slack,
            _ => self.parameter(Type::Real, vr)?,
        })
    }

    fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError> {
        match vr {
            VR_STATUS => Ok(self.out.status),
            VR_ITERATIONS => Ok(self.out.iterations),
            VR_QP_ITERATIONS => Ok(self.out.qp_iterations),
            VR_HORIZON_USED => Ok(self.out.horizon_used),
            // set from an i32, so the cast is exact
            _ => Ok(self.parameter(Type::Integer, vr)? as i32),
        }
    }

    fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError> {
        Ok(self.parameter(Type::Boolean, vr)? != 0.0)
    }

    fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError> {
        Err(unknown(Type::String, vr))
    }

    fn set_real(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_THETA1..=VR_OMEGA2 => {
                let i = (vr - VR_THETA1) as usize;
                if !value.is_finite() {
                    return Err(FmuError::Error(format!(
                        "measurement {} must be finite, was {value}; the previous output is kept",
                        MEASUREMENT_NAMES[i]
                    )));
                }
                self.x[i] = value;
                if matches!(phase, Phase::Instantiated | Phase::InitializationMode) {
                    self.measured_at_init = true;
                }
                Ok(())
            }
            VR_U1..=VR_MAX_SLACK => Err(output_error(vr)),
            _ if obstacle::is_input(vr) => self.set_obstacle(vr, value, phase),
            _ => self.set_parameter(Type::Real, vr, value, phase),
        }
    }

    fn set_integer(&mut self, vr: ValueRef, value: i32, phase: Phase) -> Result<(), FmuError> {
        if matches!(
            vr,
            VR_STATUS | VR_ITERATIONS | VR_QP_ITERATIONS | VR_HORIZON_USED
        ) {
            return Err(output_error(vr));
        }
        self.set_parameter(Type::Integer, vr, f64::from(value), phase)
    }

    fn set_boolean(&mut self, vr: ValueRef, value: bool, phase: Phase) -> Result<(), FmuError> {
        self.set_parameter(Type::Boolean, vr, f64::from(u8::from(value)), phase)
    }

    fn set_string(&mut self, vr: ValueRef, _value: &str, _phase: Phase) -> Result<(), FmuError> {
        Err(unknown(Type::String, vr))
    }

    fn setup_experiment(
        &mut self,
        start_time: f64,
        _stop_time: Option<f64>,
        _tolerance: Option<f64>,
    ) -> Result<(), FmuError> {
        // The FMI layer has checked the start time; obstacle anchors are measured from it.
        self.time = start_time;
        Ok(())
    }

    fn enter_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> {
        Ok(())
    }

    fn exit_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError> {
        for t in self.params.obstacles.iter_mut() {
            t.start(self.time);
        }
        let settings = self.params.plan_settings(self.time)?;
        log.log(
            LogStatus::Ok,
            LOG_EVENTS,
            &format!("building the NMPC: {settings:?}"),
        );
        let nmpc = Nmpc::new(settings)?;
        self.nmpc = Some(nmpc);
        self.retune = false;
        self.log_target(log);
        // Solve once so that u1, u2 are valid before the first step, then put the controller back
        // as it was: the first fmi2DoStep plans from scratch (DESIGN.md section 6).
        let before = self
            .nmpc
            .as_ref()
            .map(Nmpc::snapshot_bytes)
            .unwrap_or_default();
        self.solve(self.time, log)?;
        if let Some(n) = self.nmpc.as_mut() {
            n.restore_bytes(&before)?;
            if self.measured_at_init {
                n.expect_measurement(&State::from(self.x));
            }
        }
        self.logged_status = 0;
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, log: &mut dyn Log) -> Result<(), FmuError> {
        let dt = self.parameter(Type::Real, VR_DT)?;
        if !(h.is_finite() && (h - dt).abs() <= STEP_TOLERANCE * dt) {
            return Err(FmuError::Error(format!(
                "communicationStepSize must equal dt = {dt} s (the OCP's sampling time), was {h}"
            )));
        }
        if !t.is_finite() {
            return Err(FmuError::Error(format!(
                "currentCommunicationPoint must be finite, was {t}"
            )));
        }
        obstacle::retime(&mut self.params.obstacles, self.time, t);
        self.time = t;
        self.solve(t, log)?;
        self.time = t + h;
        Ok(())
    }

    fn save_state(&self) -> Vec<u8> {
        let mut w = StateWriter::new();
        w.put_bytes(STATE_TAG);
        let p = &self.params;
        w.put_f64_slice(&p.fields);
        w.put_i32(p.obstacle_count as i32);
        let mut tracks = Vec::with_capacity(MAX_OBSTACLES * obstacle::TRACK_VALUES);
        obstacle::encode_tracks(&p.obstacles, &mut tracks);
        w.put_f64_slice(&tracks).put_f64(self.time);
        w.put_bool(self.retune).put_f64_slice(&self.x);
        self.out.write(&mut w);
        w.put_i32(self.logged_status)
            .put_bool(self.measured_at_init);
        match &self.nmpc {
            Some(n) => w.put_bool(true).put_block(&n.snapshot_bytes()),
            None => w.put_bool(false),
        };
        w.finish()
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), FmuError> {
        let mut r = StateReader::new(bytes);
        r.expect_bytes(STATE_TAG)?;
        let mut p = Parameters::default();
        r.get_f64_into(&mut p.fields)?;
        p.obstacle_count = f64::from(r.get_i32()?);
        let mut tracks = [0.0; MAX_OBSTACLES * obstacle::TRACK_VALUES];
        r.get_f64_into(&mut tracks)?;
        p.obstacles = obstacle::decode_tracks(&tracks);
        let time = r.get_f64()?;
        let retune = r.get_bool()?;
        let mut x = [0.0; 4];
        r.get_f64_into(&mut x)?;
        let out = Outputs::read(&mut r)?;
        let logged_status = r.get_i32()?;
        let measured_at_init = r.get_bool()?;
        let nmpc = if r.get_bool()? {
            let block = r.get_block()?;
            let settings = p.settings(time)?;
            // reuse the solver when the structure is unchanged (the common roll-back case)
            let mut n = match self.nmpc.take() {
                Some(mut n) if n.settings().check_same_structure(&settings).is_ok() => {
                    n.update_settings(settings)?;
                    n
                }
                _ => Nmpc::new(settings)?,
            };
            n.restore_bytes(block)?;
            Some(n)
        } else {
            None
        };
        r.finish()?;
        *self = Controller {
            params: p,
            nmpc,
            retune,
            x,
            out,
            logged_status,
            measured_at_init,
            time,
            logged_target: self.logged_target,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_round_trip_through_the_fmu_state_and_an_older_layout_is_refused_by_name() {
        let mut a = Controller::fresh();
        a.set_real(VR_EPSILON, 0.02, Phase::Instantiated).unwrap();
        a.set_integer(VR_HORIZON, -4, Phase::Instantiated).unwrap();
        a.set_boolean(VR_SWEPT_CLEARANCE, false, Phase::Instantiated)
            .unwrap();
        a.set_real(obstacle::vr(2, 1), 0.5, Phase::Instantiated)
            .unwrap();
        let bytes = a.save_state();
        let mut b = Controller::fresh();
        b.restore_state(&bytes).unwrap();
        assert_eq!(b.get_real(VR_EPSILON).unwrap(), 0.02);
        assert_eq!(b.get_integer(VR_HORIZON).unwrap(), -4);
        assert!(!b.get_boolean(VR_SWEPT_CLEARANCE).unwrap());
        assert_eq!(b.get_real(obstacle::vr(2, 1)).unwrap(), 0.5);
        assert_eq!(b.save_state(), bytes);

        let mut older = bytes.clone();
        older[..STATE_TAG.len()].copy_from_slice(b"arm_nmpc/8");
        let FmuError::Error(why) = b.restore_state(&older).unwrap_err() else {
            panic!("not an error");
        };
        assert!(
            why.contains("\"arm_nmpc/8\"") && why.contains("\"arm_nmpc/9\""),
            "{why}"
        );
    }

    #[test]
    fn a_parameter_is_refused_by_name_where_its_row_says() {
        let mut c = Controller::fresh();
        let e = c.set_real(VR_DT, 0.05, Phase::StepComplete).unwrap_err();
        assert!(matches!(e, FmuError::Error(m) if m.starts_with("dt is a fixed parameter")));
        let e = c.set_integer(VR_HORIZON, 0, Phase::Instantiated);
        assert!(e.is_ok());
        let e = c
            .exit_initialization(&mut fmi2_cs::VecLog::default())
            .unwrap_err();
        assert!(matches!(e, FmuError::Error(m) if m == "horizon must be >= 1, was 0"));
        let e = c.get_integer(VR_OBSTACLE0).unwrap_err();
        assert!(matches!(e, FmuError::Error(m) if m == "unknown Integer value reference 200"));
    }
}
