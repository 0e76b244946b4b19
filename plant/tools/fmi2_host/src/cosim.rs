//! The closed loop of the controller FMU arm_nmpc and the plant FMU two_link_arm, the Rust twin of
//! scripts/cosim.py: the same master sequences, the same rows, CSV columns, checks and table, so the
//! two harnesses can be compared number for number.
//!
//! Master sequences (`t_k = k dt`; the plant is initialised at `x0`, the controller with its inputs
//! set to `x0`, so its init-time solve plans from `x0`):
//! - Gauss-Seidel: at each `t_k` read `x(t_k)`, set it on the controller, step the controller (it
//!   solves from `x(t_k)`), read `u_k`, set it on the plant, step the plant: `u_k` is held over
//!   `[t_k, t_k + dt)`.
//! - Jacobi: the exchange after initialisation gives the plant the init-time command; at each `t_k`
//!   both step with the values exchanged at `t_k`, then outputs are exchanged, so a solve from
//!   `x(t_k)` acts over `[t_{k+1}, t_{k+2})`; `delay_compensation` defaults to true.
//!
//! Row `k` holds the plant outputs at `t_k`, the command held over `[t_k, t_{k+1})` and the
//! controller outputs of the solve that produced it (`status = -1` and NaN where none did).
#![forbid(unsafe_code)]

use std::fmt;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::description::Value;
use crate::error::{FmiError, LogLine, Status};
use crate::fmu::Fmu;
use crate::instance::{Instance, InstanceOptions};
use crate::scenario::{STATE, Scenario};

/// Convergence: |x - x_target| (Euclidean over the 4 states, angles wrapped) below this ...
pub const CONVERGENCE_TOL: f64 = 0.05;
/// ... from some time to the end, for at least this long \[s\].
pub const CONVERGENCE_HOLD: f64 = 1.0;

pub const PLANT_OUTPUTS: [&str; 10] = [
    "theta1",
    "omega1",
    "theta2",
    "omega2",
    "elbow_x",
    "elbow_y",
    "tip_x",
    "tip_y",
    "clearance",
    "energy",
];
pub const CONTROLLER_REAL: [&str; 8] = [
    "u1",
    "u2",
    "cost",
    "solve_time",
    "predicted_clearance",
    "terminal_error",
    "kkt_residual",
    "max_slack",
];
pub const CONTROLLER_INT: [&str; 4] = ["status", "iterations", "horizon_used", "qp_iterations"];
/// Controller log categories the harness switches on and keeps.
pub const LOG_CATEGORIES: [&str; 3] = ["logNmpcStatus", "logStatusWarning", "logStatusError"];

pub const STATUS_INFEASIBLE: i32 = 2;
/// The controller's `status` while its target is not reachable (in an obstacle, or not holdable).
pub const STATUS_TARGET_UNREACHABLE: i32 = 5;
pub const STATUS_FALLBACK: i32 = 3;

/// Who steps first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ordering {
    GaussSeidel,
    Jacobi,
}

impl Ordering {
    pub fn name(self) -> &'static str {
        match self {
            Ordering::GaussSeidel => "gauss-seidel",
            Ordering::Jacobi => "jacobi",
        }
    }

    pub fn parse(s: &str) -> Result<Ordering, String> {
        match s {
            "gauss-seidel" => Ok(Ordering::GaussSeidel),
            "jacobi" => Ok(Ordering::Jacobi),
            other => Err(format!(
                "ordering must be gauss-seidel or jacobi, was {other:?}"
            )),
        }
    }
}

/// How to run a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Stop time \[s\]; `None`: the scenario's.
    pub stop_time: Option<f64>,
    pub ordering: Ordering,
    /// `None`: true for Jacobi, false for Gauss-Seidel.
    pub delay_compensation: Option<bool>,
    /// Jacobi only: start every exchanged value at 0, as fmpy's SSP master does.
    pub zero_start: bool,
    /// Print the FMUs' log lines to stderr as they arrive.
    pub echo_log: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            stop_time: None,
            ordering: Ordering::GaussSeidel,
            delay_compensation: None,
            zero_start: false,
            echo_log: false,
        }
    }
}

/// One communication point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub time: f64,
    /// In the order of [`PLANT_OUTPUTS`].
    pub plant: [f64; 10],
    /// In the order of [`CONTROLLER_REAL`].
    pub controller: [f64; 8],
    pub status: i32,
    pub iterations: i32,
    pub horizon_used: i32,
    pub qp_iterations: i32,
}

impl Row {
    /// A column by its CSV name.
    pub fn get(&self, name: &str) -> Option<f64> {
        if name == "time" {
            return Some(self.time);
        }
        if let Some(i) = PLANT_OUTPUTS.iter().position(|n| *n == name) {
            return Some(self.plant[i]);
        }
        if let Some(i) = CONTROLLER_REAL.iter().position(|n| *n == name) {
            return Some(self.controller[i]);
        }
        match name {
            "status" => Some(f64::from(self.status)),
            "iterations" => Some(f64::from(self.iterations)),
            "horizon_used" => Some(f64::from(self.horizon_used)),
            "qp_iterations" => Some(f64::from(self.qp_iterations)),
            _ => None,
        }
    }

    fn column(&self, name: &str) -> f64 {
        self.get(name).unwrap_or(f64::NAN)
    }
}

/// Controller outputs of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOutputs {
    pub real: [f64; 8],
    pub status: i32,
    pub iterations: i32,
    pub horizon_used: i32,
    pub qp_iterations: i32,
}

const NO_SOLVE: ControllerOutputs = ControllerOutputs {
    real: [
        0.0,
        0.0,
        f64::NAN,
        f64::NAN,
        f64::NAN,
        f64::NAN,
        f64::NAN,
        f64::NAN,
    ],
    status: -1,
    iterations: 0,
    horizon_used: 0,
    qp_iterations: 0,
};

/// A closed-loop run.
#[derive(Debug, Clone)]
pub struct Run {
    pub scenario: String,
    pub ordering: Ordering,
    pub delay_compensation: bool,
    pub rows: Vec<Row>,
    /// The controller's kept log lines with the time of the step they came from.
    pub log: Vec<(f64, LogLine)>,
    /// The controller outputs of its init-time solve.
    pub init_outputs: ControllerOutputs,
    /// Wall time of [`simulate`], instantiation included \[s\].
    pub wall_time: f64,
}

/// A run that could not be completed.
#[derive(Debug)]
pub enum CosimError {
    /// The scenario or the options are unusable.
    Setup(String),
    /// An FMI call failed.
    Fmi(Box<FmiFailure>),
}

/// Where and how an FMI call of a run failed, with both instances' logs.
#[derive(Debug)]
pub struct FmiFailure {
    pub scenario: String,
    pub ordering: Ordering,
    /// Rows completed before the failure.
    pub row: usize,
    pub error: FmiError,
    pub controller_log: Vec<LogLine>,
    pub plant_log: Vec<LogLine>,
}

impl fmt::Display for CosimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CosimError::Setup(m) => f.write_str(m),
            CosimError::Fmi(failure) => {
                let FmiFailure {
                    scenario,
                    ordering,
                    row,
                    error,
                    controller_log,
                    plant_log,
                } = &**failure;
                write!(
                    f,
                    "{scenario} ({}) failed at row {row}: {error}",
                    ordering.name()
                )?;
                for (who, log) in [("controller", controller_log), ("plant", plant_log)] {
                    write!(f, "\n{who} log (last lines):")?;
                    for line in log.iter().rev().take(10).rev() {
                        write!(f, "\n  {line}")?;
                    }
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for CosimError {}

struct Loop {
    plant: Instance,
    ctrl: Instance,
    state_vrs_plant: Vec<u32>,
    state_vrs_ctrl: Vec<u32>,
    plant_out_vrs: Vec<u32>,
    ctrl_real_vrs: Vec<u32>,
    ctrl_int_vrs: Vec<u32>,
    u_vrs: Vec<u32>,
}

impl Loop {
    fn plant_outputs(&mut self) -> Result<[f64; 10], FmiError> {
        let mut y = [0.0; 10];
        self.plant.get_real(&self.plant_out_vrs, &mut y)?;
        Ok(y)
    }

    fn controller_outputs(&mut self) -> Result<ControllerOutputs, FmiError> {
        let mut real = [0.0; 8];
        let mut int = [0; 4];
        self.ctrl.get_real(&self.ctrl_real_vrs, &mut real)?;
        self.ctrl.get_integer(&self.ctrl_int_vrs, &mut int)?;
        Ok(ControllerOutputs {
            real,
            status: int[0],
            iterations: int[1],
            horizon_used: int[2],
            qp_iterations: int[3],
        })
    }

    fn measure(&mut self, x: &[f64]) -> Result<(), FmiError> {
        self.ctrl.set_real(&self.state_vrs_ctrl, &x[..4])
    }

    fn command(&mut self, c: &ControllerOutputs) -> Result<(), FmiError> {
        self.plant.set_real(&self.u_vrs, &c.real[..2])
    }
}

fn initialise(inst: &mut Instance, params: &[(String, Value)]) -> Result<(), FmiError> {
    inst.setup_experiment(None, 0.0, None)?;
    for (name, value) in params {
        inst.set(name, value.clone())?;
    }
    inst.enter_initialization_mode()?;
    inst.exit_initialization_mode()
}

fn keep(line: &LogLine) -> bool {
    line.status != Status::Ok || LOG_CATEGORIES.contains(&line.category.as_str())
}

/// The number of steps of `dt` to `stop_time`, `None` unless it is a positive multiple of `dt`.
pub fn steps(stop_time: f64, dt: f64) -> Option<usize> {
    let steps = (stop_time / dt).round();
    let fits = steps.is_finite()
        && steps >= 1.0
        && (steps * dt - stop_time).abs() <= 1e-9 * stop_time.max(1.0);
    fits.then_some(steps as usize)
}

/// Run `scenario` through the two FMUs; see the module docs for the sequences.
pub fn simulate(
    controller: &Fmu,
    plant: &Fmu,
    scenario: &Scenario,
    options: &Options,
) -> Result<Run, CosimError> {
    let ordering = options.ordering;
    if options.zero_start && ordering != Ordering::Jacobi {
        return Err(CosimError::Setup(
            "zero_start reproduces fmpy's SSP master and needs ordering jacobi".into(),
        ));
    }
    let delay_compensation = options
        .delay_compensation
        .unwrap_or(ordering == Ordering::Jacobi);
    let stop_time = options.stop_time.unwrap_or(scenario.stop_time);
    let dt = scenario.dt;
    let steps = steps(stop_time, dt).ok_or_else(|| {
        CosimError::Setup(format!(
            "stop_time must be a positive multiple of dt = {dt}, was {stop_time}"
        ))
    })?;

    let started = Instant::now();
    let mut rows: Vec<Row> = Vec::with_capacity(steps + 1);
    let mut log = Vec::new();
    // Before both instances exist there is no row and no log to report.
    let instantiate_failure = |error| {
        CosimError::Fmi(Box::new(FmiFailure {
            scenario: scenario.name.clone(),
            ordering,
            row: 0,
            error,
            controller_log: Vec::new(),
            plant_log: Vec::new(),
        }))
    };
    let plant_inst = plant
        .instantiate(
            "plant",
            InstanceOptions {
                echo_log: options.echo_log,
                ..InstanceOptions::default()
            },
        )
        .map_err(instantiate_failure)?;
    let ctrl_inst = controller
        .instantiate(
            "controller",
            InstanceOptions {
                logging_on: true,
                echo_log: options.echo_log,
                ..InstanceOptions::default()
            },
        )
        .map_err(instantiate_failure)?;
    let vrs = |inst: &Instance, names: &[&str]| inst.value_references(names);
    let setup = (|| -> Result<Loop, FmiError> {
        Ok(Loop {
            state_vrs_plant: vrs(&plant_inst, &STATE)?,
            state_vrs_ctrl: vrs(&ctrl_inst, &STATE)?,
            plant_out_vrs: vrs(&plant_inst, &PLANT_OUTPUTS)?,
            ctrl_real_vrs: vrs(&ctrl_inst, &CONTROLLER_REAL)?,
            ctrl_int_vrs: vrs(&ctrl_inst, &CONTROLLER_INT)?,
            u_vrs: vrs(&plant_inst, &["u1", "u2"])?,
            plant: plant_inst,
            ctrl: ctrl_inst,
        })
    })();
    let mut lp = setup.map_err(|error| CosimError::Setup(error.to_string()))?;

    let mut seen = 0usize;
    let body = (|| -> Result<ControllerOutputs, FmiError> {
        let mut collect = |ctrl: &Instance, t: f64, log: &mut Vec<(f64, LogLine)>| {
            let lines = ctrl.log();
            for line in &lines[seen.min(lines.len())..] {
                if keep(line) {
                    log.push((t, line.clone()));
                }
            }
            seen = lines.len();
        };
        lp.ctrl.set_debug_logging(true, &LOG_CATEGORIES)?;
        let mut plant_params = scenario.plant_parameters();
        plant_params.extend(scenario.overrides("two_link_arm"));
        initialise(&mut lp.plant, &plant_params)?;
        let mut x = [0.0; 4];
        lp.plant.get_real(&lp.state_vrs_plant, &mut x)?;
        let mut params = scenario.controller_parameters(delay_compensation);
        params.extend(
            STATE
                .iter()
                .zip(x)
                .map(|(n, v)| ((*n).to_owned(), Value::Real(v))),
        );
        params.extend(scenario.overrides("arm_nmpc"));
        initialise(&mut lp.ctrl, &params)?;
        collect(&lp.ctrl, 0.0, &mut log);
        let init_outputs = lp.controller_outputs()?;
        let push = |rows: &mut Vec<Row>, t: f64, y: [f64; 10], c: &ControllerOutputs| {
            rows.push(Row {
                time: t,
                plant: y,
                controller: c.real,
                status: c.status,
                iterations: c.iterations,
                horizon_used: c.horizon_used,
                qp_iterations: c.qp_iterations,
            })
        };
        let schedule = scenario
            .events()
            .map_err(|message| FmiError::InvalidArgument { message })?;
        let apply = |lp: &mut Loop, k: usize| -> Result<(), FmiError> {
            for (model, name, value) in schedule.get(&k).map(Vec::as_slice).unwrap_or_default() {
                let inst = if *model == "arm_nmpc" {
                    &mut lp.ctrl
                } else {
                    &mut lp.plant
                };
                inst.set(name, Value::Real(*value))?;
            }
            Ok(())
        };
        match ordering {
            Ordering::GaussSeidel => {
                for k in 0..=steps {
                    let t = k as f64 * dt;
                    apply(&mut lp, k)?;
                    let y = lp.plant_outputs()?;
                    lp.measure(&y)?;
                    lp.ctrl.do_step(t, dt, true)?;
                    collect(&lp.ctrl, t, &mut log);
                    let c = lp.controller_outputs()?;
                    push(&mut rows, t, y, &c);
                    if k == steps {
                        break;
                    }
                    lp.command(&c)?;
                    lp.plant.do_step(t, dt, true)?;
                }
            }
            Ordering::Jacobi => {
                let mut c = if options.zero_start {
                    lp.measure(&[0.0; 4])?;
                    NO_SOLVE
                } else {
                    init_outputs
                };
                lp.command(&c)?;
                for k in 0..=steps {
                    let t = k as f64 * dt;
                    let y = lp.plant_outputs()?;
                    push(&mut rows, t, y, &c);
                    if k == steps {
                        break;
                    }
                    apply(&mut lp, k)?;
                    lp.ctrl.do_step(t, dt, true)?;
                    lp.plant.do_step(t, dt, true)?;
                    collect(&lp.ctrl, t, &mut log);
                    c = lp.controller_outputs()?;
                    let mut x = [0.0; 4];
                    lp.plant.get_real(&lp.state_vrs_plant, &mut x)?;
                    lp.measure(&x)?;
                    lp.command(&c)?;
                }
            }
        }
        Ok(init_outputs)
    })();
    let init_outputs = body.map_err(|error| {
        CosimError::Fmi(Box::new(FmiFailure {
            scenario: scenario.name.clone(),
            ordering,
            row: rows.len(),
            error,
            controller_log: lp.ctrl.log(),
            plant_log: lp.plant.log(),
        }))
    })?;
    // Terminate is best effort, as in the Python harness; Drop frees both instances.
    let _ = lp.ctrl.terminate();
    let _ = lp.plant.terminate();
    drop(lp);
    Ok(Run {
        scenario: scenario.name.clone(),
        ordering,
        delay_compensation,
        rows,
        log,
        init_outputs,
        wall_time: started.elapsed().as_secs_f64(),
    })
}

// ------------------------------------------------------------------------------------- checks

/// Python's `a % b` / numpy's `mod` for floats: the result has the sign of `b`.
fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m != 0.0 && ((b < 0.0) != (m < 0.0)) {
        m + b
    } else if m == 0.0 {
        0.0f64.copysign(b)
    } else {
        m
    }
}

/// Angle mapped to (-pi, pi].
pub fn wrap(angle: f64) -> f64 {
    use std::f64::consts::PI;
    PI - py_mod(PI - angle, 2.0 * PI)
}

/// `x - x_target` with angles wrapped relative to the target.
pub fn error(row: &Row, scenario: &Scenario) -> [f64; 4] {
    [
        wrap(row.plant[0] - scenario.final_target()[0]),
        row.plant[1],
        wrap(row.plant[2] - scenario.final_target()[1]),
        row.plant[3],
    ]
}

/// The closed-loop checks of cosim.py (`checks`), field for field.
#[derive(Debug, Clone, PartialEq)]
pub struct Checks {
    pub converged: bool,
    /// The first time from which |e| < tol to the end.
    pub convergence_time: Option<f64>,
    pub final_error: f64,
    pub min_clearance: f64,
    /// (time, clearance) of every sample below 0.
    pub negative_clearance: Vec<(f64, f64)>,
    pub max_abs_u: [f64; 2],
    pub u_max: [f64; 2],
    pub u_within_limits: bool,
    pub max_abs_omega: [f64; 2],
    pub omega_max: [f64; 2],
    pub omega_within_limits: bool,
    /// Sum over the applied steps of e'Qe + u'Ru.
    pub cost: f64,
    pub solve_time_median: f64,
    pub solve_time_max: f64,
    pub infeasible_steps: usize,
    pub fallback_steps: usize,
    pub inexact_steps: usize,
    pub infeasible_at_start: bool,
    pub first_feasible_time: Option<f64>,
    /// Some step reported the target as not reachable (status 5).
    pub target_reported: bool,
    /// At rest where the run ends (|x - x_end| < tol, angles wrapped) for the last second.
    pub settled: bool,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Compute the checks of a run.
pub fn checks(run: &Run, scenario: &Scenario) -> Result<Checks, String> {
    let rows = &run.rows;
    if rows.len() < 2 {
        return Err(format!("a run needs at least 2 rows, had {}", rows.len()));
    }
    let c = |k: &str| scenario.controller_number(k);
    let err: Vec<f64> = rows
        .iter()
        .map(|r| {
            let e = error(r, scenario);
            (((e[0] * e[0] + e[1] * e[1]) + e[2] * e[2]) + e[3] * e[3]).sqrt()
        })
        .collect();
    let first_in = err
        .iter()
        .rposition(|e| e.is_nan() || *e >= CONVERGENCE_TOL)
        .map_or(0, |i| i + 1);
    let last_t = rows[rows.len() - 1].time;
    let converged =
        first_in < rows.len() && last_t - rows[first_in].time >= CONVERGENCE_HOLD - 1e-9;
    let end = &rows[rows.len() - 1].plant;
    let settled = last_t - rows[0].time >= CONVERGENCE_HOLD - 1e-9
        && rows
            .iter()
            .filter(|r| r.time >= last_t - CONVERGENCE_HOLD - 1e-9)
            .all(|r| {
                let e = [
                    wrap(r.plant[0] - end[0]),
                    r.plant[1],
                    wrap(r.plant[2] - end[2]),
                    r.plant[3],
                ];
                (((e[0] * e[0] + e[1] * e[1]) + e[2] * e[2]) + e[3] * e[3]).sqrt() < CONVERGENCE_TOL
            });
    let clearance: Vec<f64> = rows.iter().map(|r| r.column("clearance")).collect();
    let negative_clearance = rows
        .iter()
        .zip(&clearance)
        .filter(|(_, c)| **c < 0.0)
        .map(|(r, c)| (r.time, *c))
        .collect();
    let applied = &rows[..rows.len() - 1];
    let u_max = [c("u1_max")?, c("u2_max")?];
    let omega_max = [c("omega1_max")?, c("omega2_max")?];
    let max_abs = |rs: &[Row], n: &str| {
        rs.iter()
            .map(|r| r.column(n).abs())
            .fold(f64::NAN, f64::max)
    };
    let max_abs_u = [max_abs(applied, "u1"), max_abs(applied, "u2")];
    let max_abs_omega = [max_abs(rows, "omega1"), max_abs(rows, "omega2")];
    let q = [c("q1")?, c("q2")?, c("q3")?, c("q4")?];
    let r = [c("r1")?, c("r2")?];
    let mut state_cost = 0.0;
    let mut input_cost = 0.0;
    for row in applied {
        let e = error(row, scenario);
        state_cost += (0..4).map(|i| e[i] * e[i] * q[i]).sum::<f64>();
        input_cost += (0..2)
            .map(|i| row.controller[i] * row.controller[i] * r[i])
            .sum::<f64>();
    }
    let solved: Vec<&Row> = rows.iter().filter(|r| r.status >= 0).collect();
    let solve_times: Vec<f64> = solved.iter().map(|r| r.column("solve_time")).collect();
    let count = |s: i32| rows.iter().filter(|r| r.status == s).count();
    Ok(Checks {
        converged,
        convergence_time: converged.then(|| rows[first_in].time),
        final_error: err[err.len() - 1],
        min_clearance: clearance.iter().copied().fold(f64::INFINITY, f64::min),
        negative_clearance,
        u_within_limits: max_abs_u
            .iter()
            .zip(u_max)
            .all(|(m, lim)| *m <= lim * (1.0 + 1e-9)),
        omega_within_limits: max_abs_omega
            .iter()
            .zip(omega_max)
            .all(|(m, lim)| *m <= lim * (1.0 + 1e-6)),
        max_abs_u,
        u_max,
        max_abs_omega,
        omega_max,
        cost: state_cost + input_cost,
        solve_time_median: median(solve_times.clone()),
        solve_time_max: solve_times.iter().copied().fold(f64::NAN, f64::max),
        infeasible_steps: count(STATUS_INFEASIBLE),
        fallback_steps: count(STATUS_FALLBACK),
        inexact_steps: count(1),
        infeasible_at_start: solved
            .first()
            .is_some_and(|r| r.status == STATUS_INFEASIBLE),
        first_feasible_time: rows
            .iter()
            .find(|r| r.status == 0 || r.status == 1)
            .map(|r| r.time),
        target_reported: count(STATUS_TARGET_UNREACHABLE) > 0,
        settled,
    })
}

fn py_bool(b: bool) -> &'static str {
    if b { "True" } else { "False" }
}

fn py_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "None".to_owned(), |v| format!("{v:?}"))
}

/// Where the outcome differs from the scenario's `expect` table (messages as cosim.py words them).
pub fn mismatches(chk: &Checks, scenario: &Scenario) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for (key, want) in &scenario.expect {
        if key == "max_convergence_time" {
            let want = want.as_f64().ok_or_else(|| {
                format!("expect.max_convergence_time must be a number, was {want}")
            })?;
            let got = chk.convergence_time;
            // the same slack as cosim.py: a time on the grid k dt may be off by rounding
            if got.is_none_or(|g| g > want + 1e-9) {
                out.push(format!(
                    "convergence by {want:?} s expected, got {}",
                    py_opt(got)
                ));
            }
            continue;
        }
        if key == "max_final_error" {
            let want = want
                .as_f64()
                .ok_or_else(|| format!("expect.max_final_error must be a number, was {want}"))?;
            if chk.final_error.is_nan() || chk.final_error >= want {
                out.push(format!(
                    "final error below {want:?} expected, got {}",
                    format_g(chk.final_error, 3)
                ));
            }
            continue;
        }
        let got = match key.as_str() {
            "converged" => chk.converged,
            "infeasible_at_start" => chk.infeasible_at_start,
            "clearance_nonnegative" => chk.min_clearance >= 0.0,
            "u_within_limits" => chk.u_within_limits,
            "omega_within_limits" => chk.omega_within_limits,
            "target_reported" => chk.target_reported,
            "settled" => chk.settled,
            other => {
                return Err(format!(
                    "scenario {:?}: unknown expectation {other:?}",
                    scenario.name
                ));
            }
        };
        let Value::Boolean(want) = want else {
            return Err(format!("expect.{key} must be a boolean, was {want}"));
        };
        if got != *want {
            out.push(format!(
                "{key} = {} expected, got {}",
                py_bool(*want),
                py_bool(got)
            ));
        }
    }
    Ok(out)
}

// ------------------------------------------------------------------------------------- report

/// `f"{v:.{p}f}"` of Python (NaN as "nan").
fn fixed(v: f64, p: usize) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:.p$}")
    }
}

pub const COLUMNS: [&str; 9] = [
    "scenario",
    "converged",
    "min clear [m]",
    "max|u| [N m]",
    "max|w| [rad/s]",
    "cost",
    "solve med/max [ms]",
    "infeas/fallb",
    "expected",
];

fn cells(name: &str, chk: &Checks, bad: &[String]) -> [String; 9] {
    let conv = match chk.convergence_time {
        Some(t) if chk.converged => format!("yes @ {} s", fixed(t, 1)),
        _ => format!("no (|e|={})", fixed(chk.final_error, 2)),
    };
    let clear = if chk.min_clearance.is_finite() {
        format!("{:+.3}", chk.min_clearance)
    } else {
        fixed(chk.min_clearance, 3)
    };
    [
        name.to_owned(),
        conv,
        clear,
        chk.max_abs_u.map(|m| fixed(m, 2)).join("/"),
        chk.max_abs_omega.map(|m| fixed(m, 2)).join("/"),
        fixed(chk.cost, 0),
        format!(
            "{}/{}",
            fixed(1e3 * chk.solve_time_median, 1),
            fixed(1e3 * chk.solve_time_max, 1)
        ),
        format!("{}/{}", chk.infeasible_steps, chk.fallback_steps),
        if bad.is_empty() { "ok" } else { "MISMATCH" }.to_owned(),
    ]
}

/// The plain-text check table of cosim.py for `[(name, checks, mismatches)]`.
pub fn table(rows: &[(String, Checks, Vec<String>)]) -> String {
    let mut all: Vec<[String; 9]> = vec![COLUMNS.map(str::to_owned)];
    all.extend(rows.iter().map(|(n, c, b)| cells(n, c, b)));
    let widths: Vec<usize> = (0..9)
        .map(|i| all.iter().map(|c| c[i].chars().count()).max().unwrap_or(0))
        .collect();
    let line = |cells: &[String; 9]| {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let mut lines: Vec<String> = all.iter().map(line).collect();
    lines.insert(
        1,
        widths
            .iter()
            .map(|w| "-".repeat(*w))
            .collect::<Vec<_>>()
            .join("  "),
    );
    for (name, _, bad) in rows {
        for m in bad {
            lines.push(format!("{name}: {m}"));
        }
    }
    lines.join("\n")
}

/// C's `%.17g`, as numpy's savetxt writes the Python harness's CSV, so both files match byte for
/// byte when the numbers do.
pub fn format_g17(v: f64) -> String {
    format_g(v, 17)
}

/// C's `%.{precision}g` (also Python's `{:.{precision}g}` for finite values), precision >= 1.
pub fn format_g(v: f64, precision: usize) -> String {
    let p = precision.max(1);
    if v.is_nan() {
        return "nan".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "inf" } else { "-inf" }.into();
    }
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            s.to_owned()
        }
    };
    let sci = format!("{v:.*e}", p - 1);
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let x: i32 = exp.parse().unwrap_or(0);
    if !(-4..p as i32).contains(&x) {
        let sign = if x < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa), x.abs())
    } else {
        strip(&format!("{v:.*}", (p as i32 - 1 - x) as usize))
    }
}

/// The CSV header of a run: time, plant outputs, controller Real then Integer outputs.
pub fn csv_header() -> String {
    let mut names = vec!["time"];
    names.extend(PLANT_OUTPUTS);
    names.extend(CONTROLLER_REAL);
    names.extend(CONTROLLER_INT);
    names.join(",")
}

/// The trajectory as CSV text, one row per communication point (cosim.py's `write_csv`).
pub fn csv(run: &Run) -> String {
    let mut out = csv_header();
    out.push('\n');
    for r in &run.rows {
        out.push_str(&format_g17(r.time));
        for v in r.plant.iter().chain(&r.controller) {
            out.push(',');
            out.push_str(&format_g17(*v));
        }
        let _ = writeln!(
            out,
            ",{},{},{},{}",
            r.status, r.iterations, r.horizon_used, r.qp_iterations
        );
    }
    out
}

/// Write [`csv`] to `path`, creating its folder.
pub fn write_csv(run: &Run, path: &Path) -> std::io::Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(path, csv(run))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_g_matches_c_at_three_digits() {
        // Python: f"{v:.3g}"
        for (v, want) in [
            (3.0831, "3.08"),
            (0.0912, "0.0912"),
            (1.5e-5, "1.5e-05"),
            (1234.5, "1.23e+03"),
            (0.05, "0.05"),
            (-2.0, "-2"),
        ] {
            assert_eq!(format_g(v, 3), want, "{v}");
        }
    }

    #[test]
    fn g17_matches_c_printf() {
        // expected strings printed by Python's "%.17g" % v (C printf)
        let cases = [
            (0.0, "0"),
            (-0.0, "-0"),
            (0.1, "0.10000000000000001"),
            (std::f64::consts::FRAC_PI_2, "1.5707963267948966"),
            (30.0, "30"),
            (1e-5, "1.0000000000000001e-05"),
            (123456789012345680.0, "1.2345678901234568e+17"),
            (0.0001, "0.0001"),
            (2.5e-300, "2.5e-300"),
            (1e17, "1e+17"),
            (0.30000000000000004, "0.30000000000000004"),
            (-123.456, "-123.456"),
            (f64::INFINITY, "inf"),
            (f64::NAN, "nan"),
        ];
        for (v, want) in cases {
            assert_eq!(format_g17(v), want, "{v:e}");
        }
    }

    #[test]
    fn wrap_maps_into_minus_pi_pi() {
        use std::f64::consts::PI;
        assert_eq!(wrap(PI), PI);
        assert_eq!(wrap(-PI), PI);
        assert!((wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert_eq!(wrap(0.25), 0.25);
    }
}
