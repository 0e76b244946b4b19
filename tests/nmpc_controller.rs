//! The controller around the SQP: refused inputs, warm start, snapshots (bit for bit), tunable and
//! structural settings, the fallback on a failing QP solver, reset, RTI and delay compensation.

use std::f64::consts::FRAC_PI_2;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use arm_model::obstacle::NONE;
use arm_nmpc::closed_loop::PLANT_SUBSTEP;
use arm_nmpc::controller::{BRAKING_GAIN, PREDICTION_SUBSTEP, QpFactory};
use arm_nmpc::qp::stage::StageQp;
use arm_nmpc::qp::{ClarabelQp, QpData, QpOutcome, QpSolver, QpStatus};
use arm_nmpc::{Fallback, Input, Mode, Nmpc, NmpcError, Settings, SolveStatus, State, StepReport};

fn paper_x0() -> State {
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

/// The default settings without the wall-time limit, so that no test outcome depends on the speed
/// of the build or the machine.
fn untimed() -> Settings {
    let mut s = Settings::default();
    s.solver.time_limit = 1e6;
    s
}

fn short() -> Settings {
    Settings {
        horizon: 10,
        q: [15.0, 0.0, 15.0, 0.0],
        ..untimed()
    }
}

/// Everything but the wall time, compared bit for bit.
fn same_report(a: &StepReport, b: &StepReport) -> bool {
    let bits = |v: f64| v.to_bits();
    a.u[0].to_bits() == b.u[0].to_bits()
        && a.u[1].to_bits() == b.u[1].to_bits()
        && a.status == b.status
        && a.stop == b.stop
        && bits(a.cost) == bits(b.cost)
        && a.iterations == b.iterations
        && a.qp_iterations == b.qp_iterations
        && bits(a.kkt_residual) == bits(b.kkt_residual)
        && bits(a.constraint_violation) == bits(b.constraint_violation)
        && bits(a.predicted_clearance) == bits(b.predicted_clearance)
        && bits(a.terminal_error) == bits(b.terminal_error)
        && a.slack == b.slack
        && a.fallback == b.fallback
        && a.cold_start == b.cold_start
        && a.target == b.target
}

fn plant(s: &Settings, x: &State, u: &Input) -> State {
    arm_model::integrate_interval(&s.arm, x, u, s.dt, &s.obstacles, PLANT_SUBSTEP).x
}

#[test]
fn non_finite_measurements_are_refused_by_name() {
    let mut c = Nmpc::new(untimed()).unwrap();
    let e = c
        .step(&State::new(f64::NAN, 0.0, 0.0, 0.0), &Input::zeros())
        .unwrap_err();
    assert_eq!(e.to_string(), "theta1 must be finite, was NaN");
    let e = c
        .step(&State::new(0.0, 0.0, 0.0, f64::INFINITY), &Input::zeros())
        .unwrap_err();
    assert_eq!(e.to_string(), "omega2 must be finite, was inf");
    assert_eq!(c.steps(), 0, "a refused measurement is not a step");

    let mut c = Nmpc::new(Settings {
        delay_compensation: true,
        ..untimed()
    })
    .unwrap();
    let e = c.step(&paper_x0(), &Input::new(f64::NAN, 0.0)).unwrap_err();
    assert_eq!(e.to_string(), "u1 must be finite, was NaN");
}

#[test]
fn bad_settings_are_refused_at_construction() {
    let e = Nmpc::new(Settings {
        horizon: 0,
        ..untimed()
    })
    .unwrap_err();
    assert_eq!(e.to_string(), "horizon must be >= 1, was 0");
    let mut s = untimed();
    s.obstacles[0].r = -0.4;
    let e = Nmpc::new(s).unwrap_err();
    assert_eq!(e.to_string(), "obstacle_r must be finite and > 0, was -0.4");
}

#[test]
fn first_step_is_planned_then_warm_started() {
    let s = short();
    let mut c = Nmpc::new(s.clone()).unwrap();
    let mut x = paper_x0();
    let r0 = c.step(&x, &Input::zeros()).unwrap();
    assert!(r0.cold_start);
    assert_eq!(r0.status, SolveStatus::Solved);
    assert!(c.has_plan());
    x = plant(&s, &x, &r0.u);
    let r1 = c.step(&x, &Input::zeros()).unwrap();
    assert!(!r1.cold_start);
    assert_eq!(r1.status, SolveStatus::Solved);
    // The lift stays the counter-clockwise one.
    assert_eq!(r1.target, r0.target);
    c.reset();
    assert!(!c.has_plan());
    assert_eq!(c.steps(), 0);
    let r2 = c.step(&x, &Input::zeros()).unwrap();
    assert!(r2.cold_start);
}

#[test]
fn snapshot_restore_reproduces_the_steps_bit_for_bit() {
    let s = short();
    let mut a = Nmpc::new(s.clone()).unwrap();
    let mut x = paper_x0();
    for _ in 0..7 {
        let r = a.step(&x, &Input::zeros()).unwrap();
        x = plant(&s, &x, &r.u);
    }
    let snap = a.snapshot();
    let bytes = a.snapshot_bytes();
    let x_at_snap = x;
    let mut reference = Vec::new();
    for _ in 0..10 {
        let r = a.step(&x, &Input::zeros()).unwrap();
        x = plant(&s, &x, &r.u);
        reference.push(r);
    }

    // A fresh controller of the same structure, restored from bytes.
    let mut b = Nmpc::new(s.clone()).unwrap();
    b.restore_bytes(&bytes).unwrap();
    // The original itself, rolled back (it has solved other QPs since).
    a.restore(&snap).unwrap();
    for c in [&mut a, &mut b] {
        let mut x = x_at_snap;
        for want in &reference {
            let r = c.step(&x, &Input::zeros()).unwrap();
            assert!(same_report(&r, want), "{r:?}\nvs\n{want:?}");
            x = plant(&s, &x, &r.u);
        }
        assert_eq!(c.steps(), 17);
    }
}

#[test]
fn snapshot_carries_the_tunable_settings_and_refuses_other_structures() {
    let s = short();
    let mut a = Nmpc::new(s.clone()).unwrap();
    let mut tuned = s.clone();
    tuned.q = [20.0, 0.1, 20.0, 0.1];
    tuned.obstacles[0].r = 0.35;
    a.update_settings(tuned.clone()).unwrap();
    a.step(&paper_x0(), &Input::zeros()).unwrap();
    let snap = a.snapshot();
    let mut b = Nmpc::new(s.clone()).unwrap();
    b.restore(&snap).unwrap();
    assert_eq!(b.settings(), &tuned);
    let ra = a.step(&paper_x0(), &Input::zeros()).unwrap();
    let rb = b.step(&paper_x0(), &Input::zeros()).unwrap();
    assert!(same_report(&ra, &rb));

    let mut other = Nmpc::new(Settings {
        horizon: 12,
        ..short()
    })
    .unwrap();
    let e = other.restore(&snap).unwrap_err();
    assert!(matches!(e, NmpcError::Snapshot(_)));
    assert!(e.to_string().contains("horizon"), "{e}");
    let e = b.restore(&snap[..snap.len() - 3]).unwrap_err();
    assert!(matches!(e, NmpcError::Snapshot(_)), "{e}");
    let e = b.restore_bytes(&[0u8; 7]).unwrap_err();
    assert!(matches!(e, NmpcError::Snapshot(_)), "{e}");
}

#[test]
fn structural_changes_are_refused_and_tunables_take_effect() {
    let s = short();
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r_before = c.step(&paper_x0(), &Input::zeros()).unwrap();
    for (mutate, field) in [
        (
            Box::new(|s: &mut Settings| s.horizon = 11) as Box<dyn Fn(&mut Settings)>,
            "horizon",
        ),
        (
            Box::new(|s: &mut Settings| s.approach = arm_nmpc::Approach::B),
            "approach",
        ),
        (
            Box::new(|s: &mut Settings| s.integrator = arm_nmpc::Integrator::Rk4),
            "integrator",
        ),
        (
            Box::new(|s: &mut Settings| s.arm.convention = arm_model::Convention::Relative),
            "convention",
        ),
        (
            Box::new(|s: &mut Settings| s.obstacles.clear()),
            "obstacle_count",
        ),
        (
            Box::new(|s: &mut Settings| s.state_constraints = false),
            "state_constraints",
        ),
    ] {
        let mut t = s.clone();
        mutate(&mut t);
        let e = c.update_settings(t).unwrap_err();
        assert!(e.to_string().starts_with(field), "{e}");
    }
    let mut bad = s.clone();
    bad.r[0] = 0.0;
    let e = c.update_settings(bad).unwrap_err();
    assert_eq!(e.to_string(), "r1 must be finite and > 0, was 0");
    assert_eq!(c.settings(), &s, "a refused change changes nothing");

    // A lower torque limit takes effect on the next step.
    let mut t = s.clone();
    t.u_max = [3.0, 3.0];
    c.update_settings(t).unwrap();
    c.reset();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert!(r_before.u.amax() > 3.0 + 1e-6, "{}", r_before.u);
    assert!(r.u.amax() <= 3.0 + 1e-9, "{}", r.u);
}

/// Solves of the flaky solver left before it starts failing (usize::MAX: never fails).
static SOLVES_LEFT: AtomicUsize = AtomicUsize::new(usize::MAX);
/// The tests that drive SOLVES_LEFT run one at a time.
static FLAKY_LOCK: Mutex<()> = Mutex::new(());

#[derive(Debug)]
struct Flaky(ClarabelQp);

impl QpSolver for Flaky {
    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        let left = SOLVES_LEFT.load(Ordering::SeqCst);
        if left == 0 {
            return QpOutcome {
                status: QpStatus::Failed,
                iterations: 0,
            };
        }
        if left != usize::MAX {
            SOLVES_LEFT.store(left - 1, Ordering::SeqCst);
        }
        self.0.solve(qp)
    }
    fn primal(&self) -> &[f64] {
        self.0.primal()
    }
    fn dual(&self) -> &[f64] {
        self.0.dual()
    }
}

fn flaky(sqp: &StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    Ok(Box::new(Flaky(ClarabelQp::for_stage_qp(sqp)?)))
}

#[test]
fn qp_failure_applies_the_shifted_plan_then_braking() {
    let _serial = FLAKY_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let factory: QpFactory = flaky;
    let s = short();
    let n = s.horizon;
    SOLVES_LEFT.store(usize::MAX, Ordering::SeqCst);
    let mut c = Nmpc::with_qp_factory(s.clone(), factory).unwrap();
    let mut x = paper_x0();
    let good = c.step(&x, &Input::zeros()).unwrap();
    assert_eq!(good.status, SolveStatus::Solved);
    assert!(good.fallback.is_none());
    let plan_u = c.plan().us.clone();
    SOLVES_LEFT.store(0, Ordering::SeqCst);
    for age in 1..n {
        x = plant(&s, &x, &c.plan().us[0]);
        let r = c.step(&x, &Input::zeros()).unwrap();
        assert_eq!(r.status, SolveStatus::Failed);
        assert_eq!(r.status.code(), 3);
        assert_eq!(r.fallback, Some(Fallback::ShiftedPlan { age }));
        assert_eq!(r.u, plan_u[age]);
        assert!(!c.has_plan(), "a failed solve drops the plan");
    }
    // The last good plan is used up: brake.
    let r = c.step(&x, &Input::zeros()).unwrap();
    assert_eq!(r.fallback, Some(Fallback::Braking));
    let hold = s.arm.holding_input(&x);
    let want = hold - Input::new(x[1], x[3]) * BRAKING_GAIN;
    for j in 0..2 {
        assert_eq!(r.u[j], want[j].clamp(-s.u_max[j], s.u_max[j]));
    }
    // Solves work again: the planner restarts the plan.
    SOLVES_LEFT.store(usize::MAX, Ordering::SeqCst);
    let r = c.step(&x, &Input::zeros()).unwrap();
    assert!(r.cold_start);
    assert_ne!(r.status, SolveStatus::Failed);
}

#[test]
fn qp_failure_without_any_plan_brakes() {
    let _serial = FLAKY_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let factory: QpFactory = flaky;
    SOLVES_LEFT.store(0, Ordering::SeqCst);
    let s = short();
    let mut c = Nmpc::with_qp_factory(s.clone(), factory).unwrap();
    let x = State::new(0.3, 1.0, 2.0, -2.0);
    let r = c.step(&x, &Input::zeros()).unwrap();
    SOLVES_LEFT.store(usize::MAX, Ordering::SeqCst);
    assert_eq!(r.status, SolveStatus::Failed);
    assert_eq!(r.fallback, Some(Fallback::Braking));
    assert!(r.cost.is_nan());
    let want = s.arm.holding_input(&x) - Input::new(x[1], x[3]) * BRAKING_GAIN;
    for j in 0..2 {
        assert_eq!(r.u[j], want[j].clamp(-s.u_max[j], s.u_max[j]));
    }
}

#[test]
fn rti_takes_one_qp_per_warm_step() {
    let s = Settings {
        mode: Mode::Rti,
        ..short()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let mut x = paper_x0();
    let r = c.step(&x, &Input::zeros()).unwrap();
    assert!(r.cold_start);
    assert_eq!(
        r.status,
        SolveStatus::Solved,
        "a cold start runs the full SQP"
    );
    assert!(r.iterations > 1);
    for _ in 0..5 {
        x = plant(&s, &x, &r.u);
        let r = c.step(&x, &Input::zeros()).unwrap();
        assert_eq!(r.iterations, 1);
        assert!(matches!(
            r.status,
            SolveStatus::Solved | SolveStatus::Inexact
        ));
        assert!(r.u.amax() <= s.u_max[0] + 1e-12);
    }
}

#[test]
fn delay_compensation_plans_from_the_predicted_state() {
    let s = Settings {
        delay_compensation: true,
        ..short()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let x = State::new(1.7, 0.4, 1.9, -0.3);
    let in_flight = Input::new(2.0, -1.0);
    let r = c.step(&x, &in_flight).unwrap();
    let want =
        arm_model::integrate_interval(&s.arm, &x, &in_flight, s.dt, NONE, PREDICTION_SUBSTEP).x;
    assert_eq!(r.planned_from, want);
    assert_eq!(c.plan().xs[0], want);
    assert_eq!(r.status, SolveStatus::Solved);

    // Without it the in-flight command is ignored.
    let mut c = Nmpc::new(short()).unwrap();
    let r = c.step(&x, &Input::new(f64::NAN, 0.0)).unwrap();
    assert_eq!(r.planned_from, x);
}
