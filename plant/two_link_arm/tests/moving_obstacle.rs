//! The obstacles as inputs of the plant through its exported C functions: a velocity moves the
//! obstacle within the step for the dense `clearance`, a changed position re-anchors it, a bad
//! input is refused by name and changes nothing, and the FMU state carries the anchor.

use arm_model::obstacle::{self, velocity_vr, vr};
use arm_model::{ArmParams, Circle, State};
use fmi2_cs::ffi::{fmi2Error, fmi2OK};
use nalgebra::Vector2;
use reliability_support::*;
use two_link_arm::variables::{VR_CLEARANCE, VR_OBSTACLE_NOW0};

fn api() -> Api {
    fmu_api!(two_link_arm; two_link_arm::Plant)
}

/// The clearance of the default arm at rest straight up to the paper's circle moved to `x`.
fn clearance_with_circle_at(x: f64) -> f64 {
    let up = State::from([
        std::f64::consts::FRAC_PI_2,
        0.0,
        std::f64::consts::FRAC_PI_2,
        0.0,
    ]);
    let c = Circle::new(Vector2::new(x, 0.0), 0.4).unwrap();
    arm_model::clearance(&ArmParams::default(), &up, &[c])
}

#[test]
fn the_plant_moves_its_obstacle_within_the_step_and_re_anchors_it_on_a_changed_position() {
    let f = Fmu::new(api(), "moving", false);
    f.init(0.0);
    // set before the end of initialisation: the velocity from the start position at t0
    assert_eq!(f.set_real(velocity_vr(0, 0), -0.5), fmi2OK);
    assert_eq!(f.exit_init(), fmi2OK, "{}", f.log_text());
    assert_eq!(f.get_real(VR_OBSTACLE_NOW0), 0.75);
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK, "{}", f.log_text());
    // the arm (straight up, at rest) is closest to the circle at the end of the step
    let now = f.get_real(VR_OBSTACLE_NOW0);
    assert!((now - 0.70).abs() < 1e-12, "{now}");
    let c = f.get_real(VR_CLEARANCE);
    assert!((c - clearance_with_circle_at(0.70)).abs() < 1e-9, "{c}");
    // the input keeps what was set; the same value again is no change
    assert_eq!(f.get_real(vr(0, 0)), 0.75);
    assert_eq!(f.set_real(vr(0, 0), 0.75), fmi2OK);
    assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
    assert!((f.get_real(VR_OBSTACLE_NOW0) - 0.65).abs() < 1e-12);
    // a changed position re-anchors at the current communication point, t = 0.2
    assert_eq!(f.set_real(vr(0, 0), 1.0), fmi2OK);
    assert_eq!(f.do_step(0.2, 0.1), fmi2OK);
    assert!((f.get_real(VR_OBSTACLE_NOW0) - 0.95).abs() < 1e-12);
    let c = f.get_real(VR_CLEARANCE);
    assert!((c - clearance_with_circle_at(0.95)).abs() < 1e-9, "{c}");
}

#[test]
fn a_bad_obstacle_input_is_refused_by_name_and_changes_nothing() {
    let f = Fmu::ready(api(), "bad", 0.0);
    assert_eq!(f.set_real(velocity_vr(0, 1), f64::NAN), fmi2Error);
    assert!(
        f.logged("obstacle_vy must be finite, was NaN"),
        "{}",
        f.log_text()
    );
    assert_eq!(f.set_real(vr(0, 0), 5e3), fmi2Error);
    assert!(
        f.logged("obstacle_x must be in [-1000, 1000], was 5000"),
        "{}",
        f.log_text()
    );
    assert_eq!(f.set_real(vr(0, 2), 0.0), fmi2Error);
    assert!(
        f.logged("obstacle_r must be finite and > 0"),
        "{}",
        f.log_text()
    );
    assert_eq!(f.set_real(VR_OBSTACLE_NOW0, 0.0), fmi2Error);
    assert_eq!(f.get_real(velocity_vr(0, 1)), 0.0);
    assert_eq!(f.get_real(vr(0, 0)), 0.75);
    assert_eq!(f.get_real(vr(0, 2)), 0.4);
    // still usable, the obstacle where it was
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK, "{}", f.log_text());
    assert_eq!(f.get_real(VR_OBSTACLE_NOW0), 0.75);
}

#[test]
fn the_fmu_state_carries_the_anchor_and_the_velocity() {
    let f = Fmu::ready(api(), "state", 0.0);
    assert_eq!(f.set_real(velocity_vr(0, 0), -0.5), fmi2OK);
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    let mut s = f.get_state();
    // SAFETY: `s` is a live state of this instance.
    unsafe { f.serialize_round_trip(s) };
    let mut after = [0.0; 2];
    assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
    after[0] = f.get_real(VR_CLEARANCE);
    // a changed velocity and position, then back to the saved state
    assert_eq!(f.set_real(velocity_vr(0, 0), 0.0), fmi2OK);
    assert_eq!(f.set_real(vr(0, 0), 2.0), fmi2OK);
    // SAFETY: `s` is a live state of this instance.
    assert_eq!(unsafe { f.set_state(s) }, fmi2OK, "{}", f.log_text());
    assert!((f.get_real(VR_OBSTACLE_NOW0) - 0.70).abs() < 1e-12);
    assert_eq!(f.get_real(velocity_vr(0, 0)), -0.5);
    assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
    after[1] = f.get_real(VR_CLEARANCE);
    assert_eq!(after[0], after[1]);
    assert!((f.get_real(VR_OBSTACLE_NOW0) - 0.65).abs() < 1e-12);
    // SAFETY: `s` is a live state of this instance, not used again.
    assert_eq!(unsafe { f.free_state(&mut s) }, fmi2OK);
    assert_eq!(obstacle::MAX_OBSTACLES, 8);
}
