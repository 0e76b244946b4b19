//! Obstacles and the target as inputs of the controller FMU, through its exported C functions: a
//! master that streams an obstacle's positions and one that sets its velocity once get the same
//! commands, the plan predicts the obstacle at its velocity, a bad input is refused with a status
//! and a log line naming it and changes nothing, and the FMU state carries the anchor.
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use std::f64::consts::FRAC_PI_2;

use arm_model::obstacle::{velocity_vr, vr};
use arm_model::{ArmParams, Input, State};
use arm_nmpc::fmu::variables::*;
use reliability_support::*;

const X0: [f64; 4] = [FRAC_PI_2, 0.0, FRAC_PI_2, 0.0];
const MEASUREMENT: [u32; 4] = [VR_THETA1, VR_OMEGA1, VR_THETA2, VR_OMEGA2];
const DT: f64 = 0.1;
/// The obstacle starts at the paper's circle and moves away to the right.
const VX: f64 = 0.2;

fn controller(velocity: f64) -> Fmu {
    let f = Fmu::new(
        fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller),
        "controller",
        true,
    );
    assert_eq!(f.set_real(VR_Q1, 15.0), fmi2OK);
    assert_eq!(f.set_real(VR_Q1 + 2, 15.0), fmi2OK);
    // an iteration budget only, so that the same inputs give the same outputs at any load
    assert_eq!(f.set_real(VR_TIME_LIMIT, 1e6), fmi2OK);
    assert_eq!(f.set_real(velocity_vr(0, 0), velocity), fmi2OK);
    f.init(0.0);
    assert!(f.exit_init() <= fmi2Warning, "{}", f.log_text());
    f
}

/// One Gauss-Seidel step of `f` from `x` at step k; returns (u, predicted clearance) and `x` moves
/// on with the arm's model.
fn step(f: &Fmu, k: usize, x: &mut State) -> ([f64; 2], f64) {
    assert_eq!(f.set_reals(&MEASUREMENT, x.as_slice()), fmi2OK);
    assert!(
        f.do_step(k as f64 * DT, DT) <= fmi2Warning,
        "{}",
        f.log_text()
    );
    let u = [f.get_real(VR_U1), f.get_real(VR_U2)];
    let r = arm_model::integrate_interval(
        &ArmParams::default(),
        x,
        &Input::new(u[0], u[1]),
        DT,
        arm_model::obstacle::NONE,
        1e-3,
    );
    *x = r.x;
    (u, f.get_real(VR_PREDICTED_CLEARANCE))
}

#[test]
fn streamed_positions_and_a_velocity_set_once_give_the_same_commands() {
    let once = controller(VX);
    let streamed = controller(VX);
    let at_rest = controller(0.0);
    let (mut xa, mut xb, mut xc) = (State::from(X0), State::from(X0), State::from(X0));
    let mut differs = false;
    for k in 0..12 {
        // what the FMU computes, anchor + v (t - t0) with t0 = 0
        let x = 0.75 + VX * (k as f64 * DT - 0.0);
        // the velocity as well, so that the plan predicts the motion; the position re-anchors
        assert_eq!(streamed.set_real(vr(0, 0), x), fmi2OK);
        // an obstacle streamed without its velocity is predicted at rest
        assert_eq!(at_rest.set_real(vr(0, 0), x), fmi2OK);
        let (ua, ca) = step(&once, k, &mut xa);
        let (ub, cb) = step(&streamed, k, &mut xb);
        let (uc, cc) = step(&at_rest, k, &mut xc);
        assert_eq!((ua, ca), (ub, cb), "step {k}");
        differs |= ua != uc || ca != cc;
        assert_eq!(
            once.get_real(vr(0, 0)),
            0.75,
            "the input keeps the value set"
        );
    }
    assert!(differs, "the predicted motion changes the plan");
}

#[test]
fn a_bad_obstacle_or_target_input_is_refused_by_name_and_changes_nothing() {
    let f = controller(VX);
    let mut x = State::from(X0);
    step(&f, 0, &mut x);
    f.clear_log();
    let refused: [(u32, f64, &str); 4] = [
        (
            velocity_vr(1, 0),
            f64::NAN,
            "obstacle2_vx must be finite, was NaN",
        ),
        (
            vr(0, 0),
            f64::INFINITY,
            "obstacle_x must be finite, was inf",
        ),
        (vr(0, 2), 0.0, "obstacle_r must be finite and > 0, was 0"),
        (VR_TARGET_THETA1, f64::NAN, "target_theta1 must not be NaN"),
    ];
    for (vr, value, why) in refused {
        assert_eq!(f.set_real(vr, value), fmi2Error, "{why}");
        assert!(f.logged(why), "{why}: {}", f.log_text());
    }
    assert_eq!(f.get_real(velocity_vr(1, 0)), 0.0);
    assert_eq!(f.get_real(vr(0, 0)), 0.75);
    assert_eq!(f.get_real(vr(0, 2)), 0.4);
    assert_eq!(f.get_real(VR_TARGET_THETA1), -FRAC_PI_2);
    // a valid (clear, holdable) target streamed as an input is taken
    assert_eq!(f.set_real(VR_TARGET_THETA1, -1.2), fmi2OK);
    assert_eq!(f.get_real(VR_TARGET_THETA1), -1.2);
    step(&f, 1, &mut x);
    assert!(f.get_integer(VR_STATUS) <= 2, "{}", f.log_text());
}

#[test]
fn the_fmu_state_carries_the_obstacle_anchor() {
    let f = controller(VX);
    let mut x = State::from(X0);
    for k in 0..3 {
        step(&f, k, &mut x);
    }
    // a new anchor at t = 0.3, then the saved state
    assert_eq!(f.set_real(vr(0, 1), 0.1), fmi2OK);
    let mut s = f.get_state();
    // SAFETY: `s` is a live state of this instance.
    unsafe { f.serialize_round_trip(s) };
    let x_saved = x;
    let first: Vec<_> = (3..6).map(|k| step(&f, k, &mut x)).collect();
    // move the obstacle elsewhere, then roll back
    assert_eq!(f.set_real(vr(0, 0), 1.5), fmi2OK);
    assert_eq!(f.set_real(velocity_vr(0, 0), 0.0), fmi2OK);
    // SAFETY: `s` is a live state of this instance.
    assert_eq!(unsafe { f.set_state(s) }, fmi2OK, "{}", f.log_text());
    assert_eq!(f.get_real(vr(0, 1)), 0.1);
    assert_eq!(f.get_real(velocity_vr(0, 0)), VX);
    x = x_saved;
    let again: Vec<_> = (3..6).map(|k| step(&f, k, &mut x)).collect();
    assert_eq!(first, again);
    // SAFETY: `s` is a live state of this instance, not used again.
    assert_eq!(unsafe { f.free_state(&mut s) }, fmi2OK);
}
