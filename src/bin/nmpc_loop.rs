//! `nmpc_loop`: the Rust closed loop (controller + accurate plant, no FMI) of one benchmark scenario,
//! printed as JSON on stdout for `scripts/bench_peer.py` (schema in that script's docstring), timed in
//! Rust around each controller step.
//!
//! ```text
//! cargo run --release --bin nmpc_loop -- --scenario A20Q15 [--stop-time 30] [--integrator euler|rk4] [--mode sqp|rti] [--clearance-margin M] [--swept-clearance 0|1] [--horizon N] [--qp-solver auto|clarabel|riccati]
//! ```
//!
//! Each step also carries `"profile"` ([`arm_nmpc::StepProfile`]): wall time [s] of the planner and
//! of the SQP's phases (`linearize`, `qp` with its `qp_fallback` part, `line_search`, `kkt`; `swept`
//! is the swept rows' evaluations inside them) and the counts `qp_solves`, `soc_solves`,
//! `fallbacks`, `backtracks`, `elastic_iterations`, `defect_closings`, `swept_evaluations`.
//!
//! The clearance margin defaults to 0 and the swept clearance to off: the exact node constraint that
//! the CasADi peer solves, so that both sides solve the same OCP (the FMU's defaults are
//! `Settings::default()`'s).
#![forbid(unsafe_code)]

use std::process::ExitCode;

use arm_nmpc::closed_loop;
use arm_nmpc::{Approach, Integrator, Mode, QpBackend, Settings, State, StepProfile};

/// The scenarios of `scripts/bench_peer.py`: (name, approach, horizon, epsilon, q1 = q3).
const SCENARIOS: &[(&str, Approach, usize, f64, f64)] = &[
    ("A20Q15", Approach::A, 20, 0.1, 15.0),
    ("A30Q15", Approach::A, 30, 0.1, 15.0),
    ("B20eps001", Approach::B, 20, 0.01, 15.0),
    ("A20Q1", Approach::A, 20, 0.1, 1.0),
    ("B20eps001Q1", Approach::B, 20, 0.01, 1.0),
    ("B10eps001Q1", Approach::B, 10, 0.01, 1.0),
];

fn json_number(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        "null".to_string()
    }
}

/// A step's profile as a JSON object (times in seconds).
fn profile_json(p: &StepProfile) -> String {
    let q = &p.sqp;
    let times = [
        ("planner", p.planner),
        ("linearize", q.linearize),
        ("qp", q.qp),
        ("qp_fallback", q.qp_fallback),
        ("line_search", q.line_search),
        ("kkt", q.kkt),
        ("swept", q.swept),
    ];
    let counts = [
        ("qp_solves", q.qp_solves),
        ("soc_solves", q.soc_solves),
        ("fallbacks", q.fallbacks),
        ("backtracks", q.backtracks),
        ("elastic_iterations", q.elastic_iterations),
        ("defect_closings", q.defect_closings),
        ("swept_evaluations", q.swept_evaluations),
    ];
    let fields: Vec<String> = times
        .iter()
        .map(|(k, v)| format!("\"{k}\": {}", json_number(*v)))
        .chain(counts.iter().map(|(k, v)| format!("\"{k}\": {v}")))
        .collect();
    format!("{{{}}}", fields.join(", "))
}

fn parse(args: &[String]) -> Result<(String, Settings, f64), String> {
    let mut name = None;
    let mut stop_time = 30.0;
    let mut integrator = Integrator::Euler;
    let mut mode = Mode::Sqp;
    let mut horizon = None;
    let mut clearance_margin = 0.0;
    let mut swept_clearance = false;
    let mut qp_solver = QpBackend::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--scenario" => name = Some(value()?.clone()),
            "--stop-time" => {
                stop_time = value()?.parse().map_err(|e| format!("--stop-time: {e}"))?
            }
            "--horizon" => horizon = Some(value()?.parse().map_err(|e| format!("--horizon: {e}"))?),
            "--clearance-margin" => {
                clearance_margin = value()?
                    .parse()
                    .map_err(|e| format!("--clearance-margin: {e}"))?
            }
            "--swept-clearance" => {
                swept_clearance = match value()?.as_str() {
                    "0" => false,
                    "1" => true,
                    other => return Err(format!("--swept-clearance must be 0 or 1, was {other}")),
                }
            }
            "--integrator" => {
                integrator = match value()?.as_str() {
                    "euler" => Integrator::Euler,
                    "rk4" => Integrator::Rk4,
                    other => return Err(format!("--integrator must be euler or rk4, was {other}")),
                }
            }
            "--mode" => {
                mode = match value()?.as_str() {
                    "sqp" => Mode::Sqp,
                    "rti" => Mode::Rti,
                    other => return Err(format!("--mode must be sqp or rti, was {other}")),
                }
            }
            "--qp-solver" => {
                let v = value()?;
                qp_solver = QpBackend::parse(v).ok_or_else(|| {
                    format!("--qp-solver must be auto, clarabel or riccati, was {v}")
                })?
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    let name = name.ok_or("--scenario is required")?;
    let &(_, approach, n, eps, q) = SCENARIOS
        .iter()
        .find(|s| s.0 == name)
        .ok_or_else(|| format!("unknown scenario {name}"))?;
    let mut settings = Settings {
        approach,
        horizon: horizon.unwrap_or(n),
        epsilon: eps,
        q: [q, 0.0, q, 0.0],
        integrator,
        mode,
        clearance_margin,
        swept_clearance,
        ..Settings::default()
    };
    settings.solver.qp_solver = qp_solver;
    Ok((name, settings, stop_time))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (name, settings, stop_time) = match parse(&args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("nmpc_loop: {e}");
            return ExitCode::from(2);
        }
    };
    let half_pi = std::f64::consts::FRAC_PI_2;
    let x0 = State::new(half_pi, 0.0, half_pi, 0.0);
    let run = match closed_loop::run(&settings, x0, stop_time) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("nmpc_loop: {e}");
            return ExitCode::from(1);
        }
    };
    let mut out = format!("{{\"scenario\": \"{name}\", \"steps\": [");
    for (i, r) in run.records.iter().enumerate() {
        if i > 0 {
            out.push_str(",\n");
        }
        let x: Vec<String> = r.x.iter().map(|&v| json_number(v)).collect();
        out.push_str(&format!(
            "{{\"t\": {}, \"x\": [{}], \"u\": [{}, {}], \"status\": {}, \"solve_time\": {}, \"iterations\": {}, \"qp_iterations\": {}, \"cost\": {}}}",
            json_number(r.t),
            x.join(", "),
            json_number(r.u[0]),
            json_number(r.u[1]),
            r.report.status.code(),
            json_number(r.report.solve_time),
            r.report.iterations,
            r.report.qp_iterations,
            json_number(r.report.cost)
        ));
        out.truncate(out.len() - 1);
        out.push_str(&format!(", \"profile\": {}}}", profile_json(&r.profile)));
    }
    out.push_str("]}");
    println!("{out}");
    ExitCode::SUCCESS
}
