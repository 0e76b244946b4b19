//! Regression tests of controller-FMU bugs found by the reliability work (each failed before its
//! fix).
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use arm_nmpc::fmu::variables::*;
use reliability_support::*;

/// BUG C1 (fixed): NaN set on an inactive obstacle (obstacle2_r with obstacle_count = 1) between steps is
/// accepted with fmi2OK and reads back NaN. `Controller::set_real` skips its NaN check in
/// StepComplete and relies on `Settings::validate`, which sees only the active obstacles.
/// DESIGN.md section 5: NaN is refused with fmi2Error and a log line naming the variable.
#[test]
fn nan_on_an_inactive_obstacle_is_refused_while_stepping() {
    let f = Fmu::new(
        fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller),
        "bug",
        false,
    );
    f.init(0.0);
    assert!(f.exit_init() <= fmi2Warning, "{}", f.log_text());
    let s = f.set_real(VR_OBSTACLE0 + 5, f64::NAN);
    assert_eq!(
        s,
        fmi2Error,
        "obstacle2_r = NaN returned {s}; reads back {}",
        f.get_real(VR_OBSTACLE0 + 5)
    );
}
