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
use arm_model::{Convention, Input, State};
use fmi2_cs::{FmuError, Log, LogStatus, Model, Phase, StateReader, StateWriter, ValueRef};

use crate::controller::{Fallback, Nmpc, STATE_NAMES, SolveStatus, StepReport};
use crate::error::NmpcError;
use crate::ocp::ConstraintFamily;
use crate::settings::{Approach, Integrator, Mode, QpBackend, Settings};
use variables::*;

/// Leading bytes of a saved controller state (format version 2).
const STATE_TAG: &[u8] = b"arm_nmpc/5";

/// Relative tolerance on `communicationStepSize == dt`.
const STEP_TOLERANCE: f64 = 1e-9;

/// Parameters as set by the importer; turned into validated [`Settings`] at initialisation and
/// whenever a tunable one changes.
#[derive(Debug, Clone, PartialEq)]
struct Parameters {
    /// Real and Boolean parameters live here directly; integers are kept raw so that a negative
    /// horizon is reported as such.
    settings: Settings,
    approach: i32,
    horizon: i32,
    integrator: i32,
    convention: i32,
    mode: i32,
    max_iterations: i32,
    obstacle_count: i32,
    qp_solver: i32,
    obstacles: obstacle::Slots,
}

impl Default for Parameters {
    fn default() -> Self {
        let settings = Settings::default();
        let mut obstacles = [[0.0; 3]; MAX_OBSTACLES];
        for (o, c) in obstacles.iter_mut().zip(&settings.obstacles) {
            *o = c.slot();
        }
        Parameters {
            approach: settings.approach.index(),
            horizon: settings.horizon as i32,
            integrator: settings.integrator.index(),
            convention: settings.arm.convention.index(),
            mode: mode_index(settings.mode),
            max_iterations: settings.solver.max_iterations as i32,
            obstacle_count: settings.obstacles.len() as i32,
            qp_solver: settings.solver.qp_solver.index(),
            obstacles,
            settings,
        }
    }
}

fn mode_index(m: Mode) -> i32 {
    match m {
        Mode::Sqp => 0,
        Mode::Rti => 1,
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
    /// The validated settings these parameters describe.
    fn settings(&self) -> Result<Settings, NmpcError> {
        let mut s = self.settings.clone();
        s.approach = Approach::from_index(self.approach)
            .ok_or_else(|| setting_error("approach", "0 (A) or 1 (B)", self.approach as f64))?;
        if self.horizon < 1 {
            return Err(setting_error("horizon", ">= 1", self.horizon as f64));
        }
        s.horizon = self.horizon as usize;
        s.integrator = Integrator::from_index(self.integrator).ok_or_else(|| {
            setting_error("integrator", "0 (Euler) or 1 (RK4)", self.integrator as f64)
        })?;
        s.arm.convention = Convention::from_index(self.convention).ok_or_else(|| {
            setting_error(
                "convention",
                "0 (absolute) or 1 (relative)",
                self.convention as f64,
            )
        })?;
        s.mode = match self.mode {
            0 => Mode::Sqp,
            1 => Mode::Rti,
            m => return Err(setting_error("mode", "0 (SQP) or 1 (RTI)", m as f64)),
        };
        if self.max_iterations < 1 {
            return Err(setting_error(
                "max_iterations",
                ">= 1",
                self.max_iterations as f64,
            ));
        }
        s.solver.max_iterations = self.max_iterations as usize;
        s.solver.qp_solver = QpBackend::from_index(self.qp_solver).ok_or_else(|| {
            setting_error(
                "qp_solver",
                "0 (auto), 1 (Clarabel) or 2 (Riccati)",
                self.qp_solver as f64,
            )
        })?;
        // inactive slots too stay in their declared range, so that the description holds for them
        s.obstacles = obstacle::circles_from_slots(self.obstacle_count, &self.obstacles)?;
        s.validated()
    }
}

/// The Real parameter behind `vr`: its FMU name, whether it is tunable, and its slot.
fn real_param(p: &mut Parameters, vr: ValueRef) -> Option<(&'static str, bool, &mut f64)> {
    let s = &mut p.settings;
    Some(match vr {
        VR_EPSILON => ("epsilon", true, &mut s.epsilon),
        VR_R1 => ("r1", true, &mut s.r[0]),
        VR_R2 => ("r2", true, &mut s.r[1]),
        VR_U1_MAX => ("u1_max", true, &mut s.u_max[0]),
        VR_U2_MAX => ("u2_max", true, &mut s.u_max[1]),
        VR_OMEGA1_MAX => ("omega1_max", true, &mut s.omega_max[0]),
        VR_OMEGA2_MAX => ("omega2_max", true, &mut s.omega_max[1]),
        VR_DT => ("dt", false, &mut s.dt),
        VR_TARGET_THETA1 => ("target_theta1", true, &mut s.target[0]),
        VR_TARGET_THETA2 => ("target_theta2", true, &mut s.target[1]),
        VR_L1 => ("L1", false, &mut s.arm.l1),
        VR_L2 => ("L2", false, &mut s.arm.l2),
        VR_M1 => ("M1", false, &mut s.arm.m1),
        VR_M2 => ("M2", false, &mut s.arm.m2),
        VR_G => ("g", false, &mut s.arm.g),
        VR_TIME_LIMIT => ("time_limit", true, &mut s.solver.time_limit),
        VR_CLEARANCE_MARGIN => ("clearance_margin", true, &mut s.clearance_margin),
        _ if (VR_Q1..VR_Q1 + 4).contains(&vr) => {
            let i = (vr - VR_Q1) as usize;
            (["q1", "q2", "q3", "q4"][i], true, &mut s.q[i])
        }
        _ => {
            let (i, c) = obstacle::component(vr)?;
            (obstacle::NAMES[i][c], true, &mut p.obstacles[i][c])
        }
    })
}

/// The Integer parameter behind `vr`: its FMU name, whether it is tunable, and its slot.
fn integer_param(p: &mut Parameters, vr: ValueRef) -> Option<(&'static str, bool, &mut i32)> {
    Some(match vr {
        VR_APPROACH => ("approach", false, &mut p.approach),
        VR_HORIZON => ("horizon", false, &mut p.horizon),
        VR_INTEGRATOR => ("integrator", false, &mut p.integrator),
        VR_CONVENTION => ("convention", false, &mut p.convention),
        VR_OBSTACLE_COUNT => ("obstacle_count", false, &mut p.obstacle_count),
        VR_MODE => ("mode", false, &mut p.mode),
        VR_QP_SOLVER => ("qp_solver", false, &mut p.qp_solver),
        VR_MAX_ITERATIONS => ("max_iterations", true, &mut p.max_iterations),
        _ => return None,
    })
}

/// The Boolean parameter behind `vr` (both are fixed).
fn boolean_param(p: &mut Parameters, vr: ValueRef) -> Option<(&'static str, &mut bool)> {
    Some(match vr {
        VR_DELAY_COMPENSATION => ("delay_compensation", &mut p.settings.delay_compensation),
        VR_STATE_CONSTRAINTS => ("state_constraints", &mut p.settings.state_constraints),
        VR_SWEPT_CLEARANCE => ("swept_clearance", &mut p.settings.swept_clearance),
        VR_MEASUREMENT_CHECK => ("measurement_check", &mut p.settings.measurement_check),
        _ => return None,
    })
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

fn unknown(kind: &str, vr: ValueRef) -> FmuError {
    FmuError::Error(format!("unknown {kind} value reference {vr}"))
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
            .put_i32(self.iterations);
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
    if let Some(f) = r.fallback {
        m += &match f {
            Fallback::ShiftedPlan { age } => {
                format!(", fallback: input {age} of the last good plan")
            }
            Fallback::Braking => ", fallback: braking input".to_string(),
        };
    }
    m
}

impl Controller {
    fn fresh() -> Controller {
        Controller {
            params: Parameters::default(),
            nmpc: None,
            retune: false,
            x: MEASUREMENT_START,
            out: Outputs::NONE,
            logged_status: 0,
            measured_at_init: false,
        }
    }

    /// Solve from the current measurement and publish the outputs; log per the categories.
    fn solve(&mut self, t: f64, log: &mut dyn Log) -> Result<(), FmuError> {
        let nmpc = self
            .nmpc
            .as_mut()
            .ok_or_else(|| FmuError::Error("not initialised".into()))?;
        if self.retune {
            let settings = self
                .params
                .settings()
                .map_err(|e| FmuError::Error(e.to_string()))?;
            nmpc.update_settings(settings)
                .map_err(|e| FmuError::Error(e.to_string()))?;
            self.retune = false;
        }
        let x = State::from(self.x);
        let u_in_flight = Input::from(self.out.u);
        let report = nmpc
            .step(&x, &u_in_flight)
            .map_err(|e| FmuError::Error(e.to_string()))?;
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
            _ => {
                let mut p = self.params.clone();
                real_param(&mut p, vr)
                    .map(|(_, _, v)| *v)
                    .ok_or_else(|| unknown("Real", vr))?
            }
        })
    }

    fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError> {
        match vr {
            VR_STATUS => Ok(self.out.status),
            VR_ITERATIONS => Ok(self.out.iterations),
            _ => {
                let mut p = self.params.clone();
                integer_param(&mut p, vr)
                    .map(|(_, _, v)| *v)
                    .ok_or_else(|| unknown("Integer", vr))
            }
        }
    }

    fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError> {
        let mut p = self.params.clone();
        boolean_param(&mut p, vr)
            .map(|(_, v)| *v)
            .ok_or_else(|| unknown("Boolean", vr))
    }

    fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError> {
        Err(unknown("String", vr))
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
            _ => {
                let mut candidate = self.params.clone();
                let (name, tunable, slot) =
                    real_param(&mut candidate, vr).ok_or_else(|| unknown("Real", vr))?;
                check_phase(name, tunable, phase)?;
                if value.is_nan() {
                    return Err(FmuError::Error(format!("{name} must not be NaN")));
                }
                *slot = value;
                if phase == Phase::StepComplete {
                    // a tunable change during stepping is checked now and used at the next step
                    candidate
                        .settings()
                        .map_err(|e| FmuError::Error(e.to_string()))?;
                    self.retune = true;
                }
                self.params = candidate;
                Ok(())
            }
        }
    }

    fn set_integer(&mut self, vr: ValueRef, value: i32, phase: Phase) -> Result<(), FmuError> {
        if vr == VR_STATUS || vr == VR_ITERATIONS {
            return Err(output_error(vr));
        }
        let mut candidate = self.params.clone();
        let (name, tunable, slot) =
            integer_param(&mut candidate, vr).ok_or_else(|| unknown("Integer", vr))?;
        check_phase(name, tunable, phase)?;
        *slot = value;
        if phase == Phase::StepComplete {
            candidate
                .settings()
                .map_err(|e| FmuError::Error(e.to_string()))?;
            self.retune = true;
        }
        self.params = candidate;
        Ok(())
    }

    fn set_boolean(&mut self, vr: ValueRef, value: bool, phase: Phase) -> Result<(), FmuError> {
        let (name, slot) =
            boolean_param(&mut self.params, vr).ok_or_else(|| unknown("Boolean", vr))?;
        check_phase(name, false, phase)?;
        *slot = value;
        Ok(())
    }

    fn set_string(&mut self, vr: ValueRef, _value: &str, _phase: Phase) -> Result<(), FmuError> {
        Err(unknown("String", vr))
    }

    fn enter_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> {
        Ok(())
    }

    fn exit_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError> {
        let settings = self
            .params
            .settings()
            .map_err(|e| FmuError::Error(e.to_string()))?;
        log.log(
            LogStatus::Ok,
            LOG_EVENTS,
            &format!("building the NMPC: {settings:?}"),
        );
        let nmpc = Nmpc::new(settings).map_err(|e| FmuError::Error(e.to_string()))?;
        self.nmpc = Some(nmpc);
        self.retune = false;
        // Solve once so that u1, u2 are valid before the first step, then put the controller back
        // as it was: the first fmi2DoStep plans from scratch (DESIGN.md section 6).
        let before = self
            .nmpc
            .as_ref()
            .map(Nmpc::snapshot_bytes)
            .unwrap_or_default();
        self.solve(0.0, log)?;
        if let Some(n) = self.nmpc.as_mut() {
            n.restore_bytes(&before)
                .map_err(|e| FmuError::Error(e.to_string()))?;
            if self.measured_at_init {
                n.expect_measurement(&State::from(self.x));
            }
        }
        self.logged_status = 0;
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, log: &mut dyn Log) -> Result<(), FmuError> {
        let dt = self.params.settings.dt;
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
        self.solve(t, log)
    }

    fn save_state(&self) -> Vec<u8> {
        let mut w = StateWriter::new();
        w.put_bytes(STATE_TAG);
        let p = &self.params;
        let s = &p.settings;
        w.put_i32(p.approach)
            .put_i32(p.horizon)
            .put_i32(p.integrator)
            .put_i32(p.convention);
        w.put_i32(p.mode)
            .put_i32(p.max_iterations)
            .put_i32(p.qp_solver);
        w.put_i32(p.obstacle_count);
        for o in &p.obstacles {
            w.put_f64_slice(o);
        }
        w.put_f64_slice(&[s.epsilon, s.dt, s.solver.time_limit, s.clearance_margin]);
        w.put_f64_slice(&s.q)
            .put_f64_slice(&s.r)
            .put_f64_slice(&s.u_max);
        w.put_f64_slice(&s.omega_max).put_f64_slice(&s.target);
        let a = &s.arm;
        w.put_f64_slice(&[a.l1, a.l2, a.m1, a.m2, a.g]);
        w.put_bool(s.delay_compensation)
            .put_bool(s.state_constraints)
            .put_bool(s.swept_clearance)
            .put_bool(s.measurement_check);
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
        let mut p = Parameters {
            approach: r.get_i32()?,
            horizon: r.get_i32()?,
            integrator: r.get_i32()?,
            convention: r.get_i32()?,
            mode: r.get_i32()?,
            max_iterations: r.get_i32()?,
            qp_solver: r.get_i32()?,
            ..Parameters::default()
        };
        p.obstacle_count = r.get_i32()?;
        for o in p.obstacles.iter_mut() {
            r.get_f64_into(o)?;
        }
        let s = &mut p.settings;
        let mut v4 = [0.0; 4];
        r.get_f64_into(&mut v4)?;
        [s.epsilon, s.dt, s.solver.time_limit, s.clearance_margin] = v4;
        r.get_f64_into(&mut s.q)?;
        r.get_f64_into(&mut s.r)?;
        r.get_f64_into(&mut s.u_max)?;
        r.get_f64_into(&mut s.omega_max)?;
        r.get_f64_into(&mut s.target)?;
        let mut arm = [0.0; 5];
        r.get_f64_into(&mut arm)?;
        [s.arm.l1, s.arm.l2, s.arm.m1, s.arm.m2, s.arm.g] = arm;
        s.delay_compensation = r.get_bool()?;
        s.state_constraints = r.get_bool()?;
        s.swept_clearance = r.get_bool()?;
        s.measurement_check = r.get_bool()?;
        let retune = r.get_bool()?;
        let mut x = [0.0; 4];
        r.get_f64_into(&mut x)?;
        let out = Outputs::read(&mut r)?;
        let logged_status = r.get_i32()?;
        let measured_at_init = r.get_bool()?;
        let nmpc = if r.get_bool()? {
            let block = r.get_block()?;
            let settings = p.settings().map_err(|e| FmuError::Error(e.to_string()))?;
            // reuse the solver when the structure is unchanged (the common roll-back case)
            let mut n = match self.nmpc.take() {
                Some(mut n) if n.settings().check_same_structure(&settings).is_ok() => {
                    n.update_settings(settings)
                        .map_err(|e| FmuError::Error(e.to_string()))?;
                    n
                }
                _ => Nmpc::new(settings).map_err(|e| FmuError::Error(e.to_string()))?,
            };
            n.restore_bytes(block)
                .map_err(|e| FmuError::Error(e.to_string()))?;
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
        };
        Ok(())
    }
}
