//! Regression tests of the plant bugs P1-P5 found by the reliability work (each failed before its
//! fix). Hangs are caught by a watchdog thread (the test fails after the limit instead of hanging).
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use std::sync::mpsc;
use std::time::Duration;

use reliability_support::*;
use two_link_arm::variables::*;

fn api() -> Api {
    fmu_api!(two_link_arm; two_link_arm::Plant)
}

/// Run `f` on its own thread; fail if it has not returned within `seconds` (it is then left
/// spinning; the test process ends with the test run).
fn within<T: Send + 'static>(
    seconds: u64,
    what: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(seconds)) {
        Ok(v) => v,
        Err(_) => panic!("{what} did not return within {seconds} s"),
    }
}

fn ready(setup: impl Fn(&Fmu)) -> Fmu {
    let f = Fmu::new(api(), "bug", false);
    setup(&f);
    f.init(0.0);
    assert_eq!(f.exit_init(), fmi2OK, "{}", f.log_text());
    f
}

/// BUG P1 (fixed): `fmi2DoStep` with a huge finite step never returns: `arm_model::integrate_interval`
/// takes `ceil(h / max_substep)` substeps, which saturates to `usize::MAX` for h = 1e300.
/// Expected: a bounded number of substeps, or fmi2Error naming communicationStepSize.
#[test]
fn huge_step_size_returns() {
    let s = within(10, "fmi2DoStep(0, 1e300)", || {
        ready(|_| {}).do_step(0.0, 1e300)
    });
    assert_ne!(s, fmi2OK);
}

/// BUG P2 (fixed): `max_substep = 1e-300` is accepted (> 0), and then one `fmi2DoStep(h = 0.1)` takes
/// 1e299 substeps. Expected: a lower bound on max_substep (fmi2Error at initialisation naming it).
#[test]
fn tiny_max_substep_is_refused_or_returns() {
    let s = within(10, "fmi2DoStep with max_substep = 1e-300", || {
        let f = Fmu::new(api(), "bug", false);
        f.set_real(VR_MAX_SUBSTEP, 1e-300);
        f.init(0.0);
        if f.exit_init() != fmi2OK {
            return fmi2Error;
        }
        f.do_step(0.0, 0.1)
    });
    assert!(s == fmi2OK || s == fmi2Error);
}

/// BUG P3 (fixed): an FMU-state round trip is not the identity before initialisation ends. With
/// `M1 = inf` set (refused only at fmi2ExitInitializationMode), `energy` reads 29.43 J in
/// InitializationMode (the default arm), and NaN after fmi2GetFMUstate + fmi2SetFMUstate:
/// `Plant::restore_state` uses the unvalidated parameters as the model when they do not validate.
#[test]
fn fmu_state_round_trip_keeps_outputs() {
    let f = Fmu::new(api(), "bug", false);
    assert_eq!(f.set_real(VR_M1, f64::INFINITY), fmi2OK);
    f.init(0.0);
    let before = f.get_real(VR_ENERGY);
    let mut st = f.get_state();
    // SAFETY: `st` is a live state of this instance, freed once.
    unsafe {
        assert_eq!(f.set_state(st), fmi2OK);
        assert_eq!(f.free_state(&mut st), fmi2OK);
    }
    let after = f.get_real(VR_ENERGY);
    assert_eq!(
        before.to_bits(),
        after.to_bits(),
        "energy {before} before, {after} after"
    );
}

/// BUG P4 (fixed): the physical parameters have no upper bound (the controller's have, see
/// `arm_nmpc::settings::limits`): `L1 = 1e300` is accepted, and `energy` is NaN right after
/// initialisation (`L1^2` overflows; 0 * inf). Expected: fmi2Error naming L1.
#[test]
fn absurd_link_length_is_refused_or_outputs_stay_numbers() {
    let f = Fmu::new(api(), "bug", false);
    assert_eq!(f.set_real(VR_L1, 1e300), fmi2OK);
    f.init(0.0);
    if f.exit_init() == fmi2OK {
        let e = f.get_real(VR_ENERGY);
        assert!(!e.is_nan(), "energy is NaN with L1 = 1e300");
    }
}

/// BUG P5 (fixed): a step can end in a finite but overflowing state (omega1_0 = 1e6 rad/s, accepted;
/// RK4 with 0.5 ms substeps diverges) and returns fmi2OK with `energy` = NaN. The step checks
/// only that the state is finite. Expected: fmi2Discard (state kept), or a bound on the rates.
#[test]
fn a_step_that_returns_ok_has_no_nan_output() {
    // omega1_0 = 1e6 is now refused (rates are bounded); drive the overflow through the input
    let f = ready(|f| {
        f.set_real(VR_OMEGA1_0, 1e3);
    });
    assert_eq!(f.set_real(VR_U1, 1e300), fmi2OK);
    let mut t = 0.0;
    for _ in 0..20 {
        let s = f.do_step(t, 1e-3);
        if s != fmi2OK {
            assert_eq!(s, fmi2Discard, "{}", f.log_text());
            return;
        }
        t += 1e-3;
        let e = f.get_real(VR_ENERGY);
        assert!(
            !e.is_nan(),
            "fmi2DoStep returned fmi2OK at t = {t} but energy is NaN"
        );
    }
}
