//! The controller's measurement check (`Settings::measurement_check`, `measurement_bound`): a
//! measurement no arm within the limits reaches in one step from the expected state is rejected
//! (status 4) and planned around; the normal closed loops never see it; a pushed arm is followed
//! after one step; rejections in a row end; angles count mod 2 pi; snapshots carry it.

use std::f64::consts::{FRAC_PI_2, TAU};

use arm_model::obstacle::NONE;
use arm_model::{ArmParams, Input, State, integrate_interval};
use arm_nmpc::closed_loop::{self, ClosedLoopConfig};
use arm_nmpc::controller::{MAX_REJECTIONS, STATUS_MEASUREMENT_REJECTED, measurement_bound};
use arm_nmpc::{Nmpc, Settings, SolveStatus};

fn x0() -> State {
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

fn q15() -> Settings {
    Settings {
        q: [15.0, 0.0, 15.0, 0.0],
        ..Settings::default()
    }
}

fn plant_step(arm: &ArmParams, x: &State, u: &Input, dt: f64) -> State {
    integrate_interval(arm, x, u, dt, NONE, 1e-3).x
}

#[test]
fn bound_of_the_paper_arm_follows_from_its_limits() {
    let s = Settings::default();
    let b = measurement_bound(&s, &x0());
    // |M^-1| <= [[1, 1], [1, 2]] with the links aligned; torques 2 u_max + gravity + centrifugal
    // at omega = 5: (20 + 29.43 + 75, 20 + 9.81 + 25)
    let acc = [124.43 + 54.81, 124.43 + 2.0 * 54.81];
    let want = [
        0.5 * acc[0] * 0.01,
        acc[0] * 0.1,
        0.5 * acc[1] * 0.01,
        acc[1] * 0.1,
    ];
    for i in 0..4 {
        assert!(
            (b[i] - want[i]).abs() < 1e-9,
            "{i}: {} != {}",
            b[i],
            want[i]
        );
    }
    // faster arms and longer steps allow more
    let fast = measurement_bound(&s, &State::new(0.0, 8.0, 0.0, 0.0));
    assert!((0..4).all(|i| fast[i] > b[i]));
    let slow_master = Settings { dt: 0.2, ..s };
    let long = measurement_bound(&slow_master, &x0());
    assert!((long[0] / b[0] - 4.0).abs() < 1e-12 && (long[1] / b[1] - 2.0).abs() < 1e-12);
}

/// The bound holds for what it claims to cover: any two commands within the limits, and a plant
/// 20 % heavier with joint damping 0.5 N m s/rad, from seeded states within the speed limits.
#[test]
fn no_arm_within_the_limits_leaves_the_bound() {
    let s = Settings::default();
    let mut heavy = s.arm;
    heavy.m1 *= 1.2;
    heavy.m2 *= 1.2;
    heavy.damping1 = 0.5;
    heavy.damping2 = 0.5;
    let mut seed = 7u64;
    let mut uniform = move |lo: f64, hi: f64| {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
    };
    let mut worst = 0.0f64;
    for _ in 0..2000 {
        let x = State::new(
            uniform(-TAU, TAU),
            uniform(-5.0, 5.0),
            uniform(-TAU, TAU),
            uniform(-5.0, 5.0),
        );
        let u_model = Input::new(uniform(-10.0, 10.0), uniform(-10.0, 10.0));
        let u_plant = Input::new(
            10.0 * uniform(-1.0, 1.0).signum(),
            10.0 * uniform(-1.0, 1.0).signum(),
        );
        let expected = plant_step(&s.arm, &x, &u_model, s.dt);
        let bound = measurement_bound(&s, &expected);
        for plant in [s.arm, heavy] {
            let got = plant_step(&plant, &x, &u_plant, s.dt);
            for i in 0..4 {
                let ratio = (got[i] - expected[i]).abs() / bound[i];
                worst = worst.max(ratio);
                assert!(ratio <= 1.0, "{x:?}: component {i} at {ratio} of the bound");
            }
        }
    }
    eprintln!("largest deviation: {worst:.3} of the bound");
}

/// The paper's converging swing, Gauss-Seidel and Jacobi with delay compensation: no step is
/// rejected, and the loop is bit for bit the one without the check.
#[test]
fn normal_closed_loops_never_reject_and_are_unchanged() {
    for jacobi in [false, true] {
        let s = Settings {
            delay_compensation: jacobi,
            ..q15()
        };
        let mut config = ClosedLoopConfig::matching(&s, 10.0);
        config.jacobi = jacobi;
        let checked =
            closed_loop::run_with(&mut Nmpc::new(s.clone()).unwrap(), x0(), &config).unwrap();
        let off = Settings {
            measurement_check: false,
            ..s
        };
        let unchecked = closed_loop::run_with(&mut Nmpc::new(off).unwrap(), x0(), &config).unwrap();
        assert!(
            checked.records.iter().all(|r| r.report.rejected.is_none()),
            "jacobi {jacobi}: a rejection in the normal loop"
        );
        assert_eq!(checked.records.len(), 100);
        for (a, b) in checked.records.iter().zip(&unchecked.records) {
            assert_eq!((a.x, a.u), (b.x, b.u), "jacobi {jacobi}: t = {}", a.t);
        }
    }
}

/// fmpy's SSP runner: the controller's inputs were x0 during initialisation, then its first step
/// sees (0, 0, 0, 0), link 1 inside the obstacle.
#[test]
fn a_zero_first_measurement_is_rejected_and_planned_from_the_expected_state() {
    for delay_compensation in [false, true] {
        let s = Settings {
            delay_compensation,
            ..q15()
        };
        let mut c = Nmpc::new(s.clone()).unwrap();
        c.expect_measurement(&x0());
        let u_in_flight = Input::new(-3.0, 2.0);
        let r = c.step(&State::zeros(), &u_in_flight).unwrap();
        let j = r.rejected.expect("the zero measurement is rejected");
        assert_eq!(r.status_code(), STATUS_MEASUREMENT_REJECTED);
        assert_ne!(r.status, SolveStatus::Failed);
        assert_eq!(j.component, 0, "theta1 is furthest out: {j:?}");
        assert_eq!(
            (j.expected, j.measured, j.consecutive),
            (x0(), State::zeros(), 1)
        );
        let from = if delay_compensation {
            integrate_interval(&s.arm, &x0(), &u_in_flight, s.dt, NONE, 1e-3).x
        } else {
            x0()
        };
        assert_eq!(r.planned_from, from);
        assert!(r.predicted_clearance > 0.0, "{r:?}");
        // the next, true measurement follows from x0: accepted, and the check stays quiet
        let held = if delay_compensation { u_in_flight } else { r.u };
        let mut x = plant_step(&s.arm, &x0(), &held, s.dt);
        let mut in_flight = r.u;
        for _ in 0..20 {
            let r = c.step(&x, &in_flight).unwrap();
            assert!(r.rejected.is_none(), "{r:?}");
            let held = if delay_compensation { in_flight } else { r.u };
            x = plant_step(&s.arm, &x, &held, s.dt);
            in_flight = r.u;
        }
    }
}

#[test]
fn without_the_check_the_zero_measurement_is_planned_from() {
    let s = Settings {
        measurement_check: false,
        ..q15()
    };
    let mut c = Nmpc::new(s).unwrap();
    c.expect_measurement(&x0());
    let r = c.step(&State::zeros(), &Input::zeros()).unwrap();
    assert!(r.rejected.is_none());
    assert_eq!(r.planned_from, State::zeros());
    assert_eq!(r.status, SolveStatus::Infeasible);
    assert_eq!(r.status_code(), 2);
}

/// A push (25 rad/s on link 1, beyond the 17.9 rad/s the bound allows) during the swing: that
/// measurement is rejected once, the next one follows from it and is accepted.
#[test]
fn a_pushed_arm_is_rejected_once_then_followed() {
    let s = q15();
    let mut c = Nmpc::new(s.clone()).unwrap();
    let mut x = x0();
    let mut rejected_at = Vec::new();
    for k in 0..30 {
        if k == 10 {
            x[1] += 25.0;
        }
        let r = c.step(&x, &Input::zeros()).unwrap();
        if let Some(j) = r.rejected {
            rejected_at.push(k);
            assert_eq!((j.component, j.consecutive), (1, 1), "{j:?}");
            assert!(
                r.status == SolveStatus::Failed || r.status_code() == STATUS_MEASUREMENT_REJECTED
            );
        } else if k == 11 {
            assert_eq!(
                r.planned_from, x,
                "the pushed arm is planned from as measured"
            );
        }
        x = plant_step(&s.arm, &x, &r.u, s.dt);
    }
    assert_eq!(rejected_at, vec![10]);
}

/// Measurements at rest that never follow from each other (theta1 = x0 -+ 1.5 rad in turn): at
/// most `MAX_REJECTIONS` in a row, then one is accepted.
#[test]
fn rejections_in_a_row_end() {
    let mut c = Nmpc::new(q15()).unwrap();
    let mut counts = Vec::new();
    for k in 0..=MAX_REJECTIONS + 1 {
        let mut x = x0();
        if k > 0 {
            x[0] += if k % 2 == 0 { 1.5 } else { -1.5 };
        }
        let r = c.step(&x, &Input::zeros()).unwrap();
        counts.push(r.rejected.map_or(0, |j| j.consecutive));
        if k == MAX_REJECTIONS + 1 {
            assert_eq!(r.planned_from, x, "accepted as measured");
        }
    }
    let mut want: Vec<u32> = (0..=MAX_REJECTIONS).collect();
    want.push(0);
    assert_eq!(counts, want);
}

/// A sensor that reports angles shifted by whole turns reads the same arm: accepted, and planned
/// from in the lift of the expected state.
#[test]
fn angles_count_mod_two_pi() {
    let mut c = Nmpc::new(q15()).unwrap();
    c.expect_measurement(&x0());
    let shifted = State::new(FRAC_PI_2 + TAU, 0.0, FRAC_PI_2 - 2.0 * TAU, 0.0);
    let r = c.step(&shifted, &Input::zeros()).unwrap();
    assert!(r.rejected.is_none(), "{r:?}");
    assert!(
        (r.planned_from - x0()).abs().max() < 1e-12,
        "{:?}",
        r.planned_from
    );
}

#[test]
fn snapshots_carry_the_expectation_and_reset_forgets_it() {
    let mut a = Nmpc::new(q15()).unwrap();
    a.expect_measurement(&x0());
    let snap = a.snapshot_bytes();
    let mut b = Nmpc::new(q15()).unwrap();
    assert_eq!(b.expected_measurement(), None);
    b.restore_bytes(&snap).unwrap();
    assert_eq!(b.expected_measurement(), Some(x0()));
    let ra = a.step(&State::zeros(), &Input::zeros()).unwrap();
    let rb = b.step(&State::zeros(), &Input::zeros()).unwrap();
    assert_eq!((ra.rejected, ra.u), (rb.rejected, rb.u));
    assert!(ra.rejected.is_some());
    // mid-rejection: the prediction from the rejected measurement and the count survive too
    let snap = a.snapshot_bytes();
    b.restore_bytes(&snap).unwrap();
    let x = State::new(0.0, 40.0, 0.0, 0.0);
    let (ra, rb) = (
        a.step(&x, &Input::zeros()).unwrap(),
        b.step(&x, &Input::zeros()).unwrap(),
    );
    assert_eq!(ra.rejected.map(|j| j.consecutive), Some(2));
    assert_eq!((ra.rejected, ra.u), (rb.rejected, rb.u));
    a.reset();
    assert_eq!(a.expected_measurement(), None);
    let r = a.step(&State::zeros(), &Input::zeros()).unwrap();
    assert!(r.rejected.is_none());
}
