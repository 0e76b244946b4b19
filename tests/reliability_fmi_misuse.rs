//! Reliability of the controller FMU under misuse: a seeded random run of at least 100 000 calls
//! through the crate's own exported FMI functions (in-process), with random call sequences, value
//! references, values, step sizes (h != dt, 0, negative, NaN) and pointers, against the oracle of
//! `plant/tools/reliability_support/src/misuse.rs`. Every successful DoStep is a real NMPC solve, so
//! they and the NMPC builds are budgeted (most calls are cheap gets, sets and illegal calls).
//! `RELIABILITY_CALLS` and `RELIABILITY_SEED` change the length and the seed.
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use arm_nmpc::fmu::variables::{
    VR_DT, VR_HORIZON, VR_ITERATIONS, VR_MAX_ITERATIONS, VR_OBSTACLE0, VR_SOLVE_TIME, VR_STATUS,
    VR_TIME_LIMIT, VR_U1, VR_U1_MAX, VR_U2, VR_U2_MAX, model_info,
};
use fmi2_cs::description::Variable;
use reliability_support::misuse::{Run, Stats, Target, Value, outputs_not_nan};
use reliability_support::*;

/// Bounds the run keeps the work-defining parameters in, so that the budgeted NMPC solves fit the
/// test's time (the FMU itself accepts up to 1000, any count and any time limit; those are
/// exercised by `tests/reliability_known_bugs.rs` and the NMPC tests).
const MAX_HORIZON: i32 = 40;
const MAX_ITERATIONS: i32 = 100;
const MAX_TIME_LIMIT: f64 = 0.5;

fn bounded(var: &Variable, v: Value) -> Value {
    match v {
        // Known bug C1: NaN on an inactive obstacle is accepted while stepping (the NaN check is
        // skipped in StepComplete, and validation only sees the active obstacles); +inf is as
        // invalid and is not subject to the oracle's NaN rule.
        Value::Real(x) if var.vr >= VR_OBSTACLE0 && x.is_nan() => Value::Real(f64::INFINITY),
        // A radius 0 is in the declared range and refused for an active obstacle
        // (`tests/fmu_signals.rs`): the smallest positive one keeps the oracle's rule "a finite
        // input in range is accepted".
        Value::Real(0.0) if arm_model::obstacle::component(var.vr).is_some_and(|(_, c)| c == 2) => {
            Value::Real(f64::MIN_POSITIVE)
        }
        Value::Real(x) if var.vr == VR_TIME_LIMIT && x.is_finite() && x > MAX_TIME_LIMIT => {
            Value::Real(MAX_TIME_LIMIT)
        }
        Value::Integer(n) if var.vr == VR_HORIZON && n > MAX_HORIZON => Value::Integer(MAX_HORIZON),
        Value::Integer(n) if var.vr == VR_MAX_ITERATIONS && n > MAX_ITERATIONS => {
            Value::Integer(MAX_ITERATIONS)
        }
        v => v,
    }
}

/// After every solve: no NaN output, a status code of the contract, |u| within the limits.
fn check_after_step(f: &Fmu, vars: &[Variable]) -> Result<(), String> {
    outputs_not_nan(f, vars)?;
    let status = f.get_integer(VR_STATUS);
    if !(0..=5).contains(&status) {
        return Err(format!("status {status} is not 0..=5"));
    }
    let iterations = f.get_integer(VR_ITERATIONS);
    if iterations < 0 {
        return Err(format!("iterations {iterations} < 0"));
    }
    let t = f.get_real(VR_SOLVE_TIME);
    if !(t.is_finite() && t >= 0.0) {
        return Err(format!("solve_time {t}"));
    }
    for (u, max) in [(VR_U1, VR_U1_MAX), (VR_U2, VR_U2_MAX)] {
        let (u, max) = (f.get_real(u), f.get_real(max));
        if u.is_nan() || u.abs() > max {
            return Err(format!("|u| = {} exceeds its limit {max}", u.abs()));
        }
    }
    Ok(())
}

#[test]
fn random_misuse_of_the_controller_fmu_is_refused_logged_and_leaves_the_standard_phase() {
    let calls = env_usize("RELIABILITY_CALLS", 100_000);
    let seed = env_usize("RELIABILITY_SEED", 11) as u64;
    let target = Target {
        api: fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller),
        vars: model_info().variables,
        categories: <arm_nmpc::fmu::Controller as fmi2_cs::Model>::LOG_CATEGORIES,
        step_vr: Some(VR_DT),
        plain_steps: &[],
        bounded,
        check_after_step,
        tolerated_nan: &[],
        max_good_steps_per_life: 20,
        max_good_steps: calls / 50,
        max_expensive: calls / 200,
    };
    let (run, secs) = Run::timed(&target, seed, calls);
    let s = &run.stats;
    let summary = format!(
        "controller FMU misuse: seed {seed}, {} calls in {secs:.1} s: {} illegal, {} successful \
         steps (NMPC solves), {} refused steps, {} steps blocked by the budget, {} NMPC builds or \
         restores, {} resets from Error, {} state restores, {} instances, {} values bounded, \
         {} log lines, {}",
        s.calls,
        s.illegal,
        s.good_steps,
        s.refused_steps,
        s.budget_blocked_steps,
        s.expensive,
        s.resets_from_error,
        s.state_restores,
        s.instantiated,
        s.bounded_values,
        s.log_lines,
        s.slowest_and_table()
    );
    Stats::report(
        &format!("misuse_controller_{calls}_seed{seed}.txt"),
        &summary,
    );
    assert!(s.calls >= calls);
    assert!(s.illegal > calls / 50, "{summary}");
    assert!(s.good_steps > calls / 400, "{summary}");
    assert!(s.resets_from_error > calls / 1000, "{summary}");
    assert!(s.state_restores > calls / 20_000, "{summary}");
    assert_eq!(s.nan_in_initialization, 0, "{summary}");
    s.assert_succeeded_and_refused(
        &[
            "fmi2SetReal",
            "fmi2SetInteger",
            "fmi2GetReal",
            "fmi2DoStep",
            "fmi2ExitInitializationMode",
        ],
        &summary,
    );
}
