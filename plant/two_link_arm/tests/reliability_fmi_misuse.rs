//! Reliability of the plant FMU under misuse: a seeded random run of at least 100 000 calls through
//! the crate's own exported FMI functions (in-process), with random call sequences, value
//! references, values, step sizes and pointers, against the oracle of
//! `plant/tools/reliability_support/src/misuse.rs`. `RELIABILITY_CALLS` and `RELIABILITY_SEED`
//! change the length and the seed.
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use reliability_support::misuse::{Run, Stats, Target, Value, outputs_not_nan};
use reliability_support::*;
use two_link_arm::variables::model_info;

/// Every value reaches the FMU as drawn (the plant bounds its parameters and steps itself: the
/// bugs P1, P2 and P4 of `reliability_known_bugs.rs` were fixed there), but a radius 0, which is
/// in the declared range and refused for an active obstacle (`tests/moving_obstacle.rs`), becomes
/// the smallest positive one, so that the oracle's rule "a finite input in range is accepted"
/// holds.
fn bounded(var: &fmi2_cs::description::Variable, v: Value) -> Value {
    match v {
        Value::Real(0.0) if arm_model::obstacle::component(var.vr).is_some_and(|(_, c)| c == 2) => {
            Value::Real(f64::MIN_POSITIVE)
        }
        v => v,
    }
}

#[test]
fn random_misuse_of_the_plant_fmu_is_refused_logged_and_leaves_the_standard_phase() {
    // The plant is cheap: ten times the required 100 000 calls by default (about 6 s).
    let calls = env_usize("RELIABILITY_CALLS", 1_000_000);
    let seed = env_usize("RELIABILITY_SEED", 7) as u64;
    let target = Target {
        api: fmu_api!(two_link_arm; two_link_arm::Plant),
        vars: model_info().variables,
        categories: <two_link_arm::Plant as fmi2_cs::Model>::LOG_CATEGORIES,
        step_vr: None,
        plain_steps: &[0.1, 0.1, 0.05, 0.01, 1e-3, 0.5, 2.0, 5e-324],
        bounded,
        check_after_step: outputs_not_nan,
        tolerated_nan: &[],
        max_good_steps_per_life: usize::MAX,
        max_good_steps: usize::MAX,
        max_expensive: usize::MAX,
    };
    let (run, secs) = Run::timed(&target, seed, calls);
    let s = &run.stats;
    let summary = format!(
        "plant FMU misuse: seed {seed}, {} calls in {secs:.1} s: {} illegal, {} successful steps, \
         {} discarded, {} refused, {} resets from Error, {} state restores, {} instances, \
         {} values bounded, {} NaN outputs after restoring unvalidated parameters and {} NaN \
         energy outputs, {} log lines, \
         {}",
        s.calls,
        s.illegal,
        s.good_steps,
        s.discarded_steps,
        s.refused_steps,
        s.resets_from_error,
        s.state_restores,
        s.instantiated,
        s.bounded_values,
        s.nan_in_initialization,
        s.tolerated_nan,
        s.log_lines,
        s.slowest_and_table()
    );
    Stats::report(&format!("misuse_plant_{calls}_seed{seed}.txt"), &summary);
    // The run must have reached the interesting places, or it proves little.
    assert!(s.calls >= calls);
    assert!(s.illegal > calls / 50, "{summary}");
    assert!(s.good_steps > calls / 50, "{summary}");
    assert!(s.discarded_steps > 0, "no step was discarded: {summary}");
    assert!(s.resets_from_error > calls / 1000, "{summary}");
    assert!(s.state_restores > calls / 1000, "{summary}");
    s.assert_succeeded_and_refused(
        &[
            "fmi2SetReal",
            "fmi2GetReal",
            "fmi2DoStep",
            "fmi2ExitInitializationMode",
        ],
        &summary,
    );
}
