//! The measurement check through the controller FMU's exported C functions: the measurement set
//! during initialisation is what the first `fmi2DoStep` is checked against (fmpy's SSP runner sets
//! every input to 0 before it), the rejection is reported on `status` (4) and in the log
//! (logNmpcStatus, naming the measurement, the expected state and the bound), FMU states carry
//! it, and `measurement_check = false` switches it off.
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use std::f64::consts::FRAC_PI_2;

use arm_nmpc::fmu::variables::*;
use reliability_support::*;

const X0: [f64; 4] = [FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];
const MEASUREMENT: [u32; 4] = [VR_THETA1, VR_OMEGA1, VR_THETA2, VR_OMEGA2];

/// Initialised with the measurement x0 set during initialisation (`set_at_init`) and
/// `measurement_check` as given; logging on.
fn controller(set_at_init: bool, check: bool) -> Fmu {
    let f = Fmu::new(
        fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller),
        "controller",
        true,
    );
    assert_eq!(f.set_real(VR_Q1, 15.0), fmi2OK);
    assert_eq!(f.set_real(VR_Q1 + 2, 15.0), fmi2OK);
    assert_eq!(f.set_boolean(VR_DELAY_COMPENSATION, true), fmi2OK);
    assert_eq!(f.set_boolean(VR_MEASUREMENT_CHECK, check), fmi2OK);
    f.init(0.0);
    if set_at_init {
        assert_eq!(f.set_reals(&MEASUREMENT, &X0), fmi2OK);
    }
    assert!(f.exit_init() <= fmi2Warning, "{}", f.log_text());
    f
}

fn zero_step(f: &Fmu) -> (fmi2Status, i32) {
    assert_eq!(f.set_reals(&MEASUREMENT, &[0.0; 4]), fmi2OK);
    let s = f.do_step(0.0, 0.1);
    (s, f.get_integer(VR_STATUS))
}

#[test]
fn a_zero_first_measurement_after_x0_at_initialisation_is_rejected_with_status_4() {
    let f = controller(true, true);
    f.clear_log();
    let (s, status) = zero_step(&f);
    // the warning it logs makes the step return fmi2Warning
    assert_eq!((s, status), (fmi2Warning, 4), "{}", f.log_text());
    assert!(
        f.get_real(VR_PREDICTED_CLEARANCE) > 0.0,
        "planned from x0, clear of the obstacle"
    );
    let lines = f.lines();
    let line = lines
        .iter()
        .find(|l| l.category == LOG_NMPC_STATUS)
        .unwrap_or_else(|| panic!("no logNmpcStatus line: {}", f.log_text()));
    assert_eq!(line.status, fmi2Warning);
    for needle in [
        "status 4 (measurement rejected",
        "measurement theta1 = 0.000000 rad",
        "expected 1.570796",
        "bound 0.896",
        "planned from the expected state (1.570796, 0.000000, 1.570796, 0.000000)",
    ] {
        assert!(
            line.message.contains(needle),
            "{needle:?} not in {:?}",
            line.message
        );
    }
    // the true measurement follows from x0 and is accepted
    assert_eq!(f.set_reals(&MEASUREMENT, &X0), fmi2OK);
    assert!(f.do_step(0.1, 0.1) <= fmi2Warning, "{}", f.log_text());
    assert_ne!(f.get_integer(VR_STATUS), 4);
}

#[test]
fn without_a_measurement_at_initialisation_the_first_one_is_accepted() {
    let f = controller(false, true);
    let (s, status) = zero_step(&f);
    // planned from (0, 0, 0, 0): link 1 inside the obstacle, an infeasible OCP
    assert_eq!((s, status), (fmi2Warning, 2), "{}", f.log_text());
}

#[test]
fn measurement_check_false_plans_from_the_zero_measurement() {
    let f = controller(true, false);
    let (s, status) = zero_step(&f);
    assert_eq!((s, status), (fmi2Warning, 2), "{}", f.log_text());
}

#[test]
fn fmu_states_carry_the_expected_measurement() {
    let f = controller(true, true);
    let mut state = f.get_state();
    // SAFETY: `state` is a live state of this FMU until freed below.
    unsafe { f.serialize_round_trip(state) };
    assert_eq!(zero_step(&f).1, 4);
    // SAFETY: as above.
    assert_eq!(unsafe { f.set_state(state) }, fmi2OK, "{}", f.log_text());
    assert_eq!(zero_step(&f).1, 4, "{}", f.log_text());
    // SAFETY: as above; freed once.
    assert_eq!(unsafe { f.free_state(&mut state) }, fmi2OK);
}
