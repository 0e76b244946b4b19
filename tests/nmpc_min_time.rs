//! Approach 2, minimum time (`Approach::MinTime`), in the Rust closed loop against the accurate
//! plant: the horizon decision shrinks, every applied plan is feasible and clear, the regulator
//! holds the target once inside, and a search that finds nothing is reported as such.

use std::f64::consts::{FRAC_PI_2, PI};

use arm_model::Circle;
use arm_nmpc::closed_loop::{self, CONVERGENCE_TOL};
use arm_nmpc::controller::wrapped_error;
use arm_nmpc::min_time::{COLD_ITERATIONS, STEP_ITERATIONS};
use arm_nmpc::{Approach, Input, Integrator, Nmpc, Settings, SolveStatus, State};

/// The default task's minimum-time settings (scenario MT_N25 of `scripts/scenarios.toml`).
fn min_time_settings(bound: usize) -> Settings {
    Settings {
        approach: Approach::MinTime,
        horizon: bound,
        epsilon: 0.0009,
        q: [15.0, 0.0, 15.0, 0.0],
        integrator: Integrator::Rk4,
        ..Settings::default()
    }
}

fn top() -> State {
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

#[test]
fn default_task_horizon_shrinks_plans_are_clear_and_the_arm_arrives_by_the_bound() {
    let s = min_time_settings(25);
    let run = closed_loop::run(&s, top(), 5.0).unwrap();
    let first = &run.records[0].report;
    // The first step's work is capped too: a feasible plan, possibly inexact.
    assert!(
        matches!(first.status, SolveStatus::Solved | SolveStatus::Inexact),
        "{first:?}"
    );
    assert_eq!(first.horizon, 25, "the first plan uses the bound");
    let arrival = run
        .converged_since(CONVERGENCE_TOL)
        .expect("arrives and stays");
    // 1.25 times the physical limit of 1.6 s (scripts/min_time.py, 16 intervals).
    assert!(arrival <= 2.0 + 1e-9, "arrived at {arrival} s");
    let mut previous = usize::MAX;
    let mut regulating = false;
    let (mut searched, mut shrank) = (0, 0);
    for r in &run.records {
        let rep = &r.report;
        assert!(
            matches!(rep.status, SolveStatus::Solved | SolveStatus::Inexact),
            "t = {}: {rep:?}",
            r.t
        );
        assert!(r.plant_min_clearance >= 0.0, "t = {}: plant clearance", r.t);
        for i in 0..2 {
            assert!(rep.u[i].abs() <= s.u_max[i] + 1e-12);
        }
        if rep.horizon == 0 {
            regulating = true;
            continue;
        }
        assert!(!regulating, "t = {}: searched again after arrival", r.t);
        // Where the shifted plan no longer reaches the region (model error), one stage is added.
        assert!(
            rep.horizon <= previous,
            "t = {}: horizon {} after {previous}",
            r.t,
            rep.horizon
        );
        searched += 1;
        if rep.horizon < previous {
            shrank += 1;
        }
        assert!(rep.predicted_clearance >= 0.0, "t = {}: {rep:?}", r.t);
        assert!(
            rep.terminal_error <= s.epsilon.sqrt() + s.solver.slack_threshold,
            "t = {}: the plan ends outside the region: {}",
            r.t,
            rep.terminal_error
        );
        previous = rep.horizon;
    }
    assert!(regulating, "never reached the regulator");
    assert!(
        shrank + 2 >= searched,
        "shrank on {shrank} of {searched} steps"
    );
    for r in run.records.iter().filter(|r| r.t >= arrival) {
        assert!(
            wrapped_error(&r.x, s.target) < CONVERGENCE_TOL,
            "t = {}",
            r.t
        );
    }
}

#[test]
fn the_regulator_holds_a_pose_that_needs_torque_with_the_steady_state_input() {
    let mut s = min_time_settings(10);
    s.target = [1.2, 0.3];
    let at_target = State::new(1.2, 0.0, 0.3, 0.0);
    let u_ss = s.arm.holding_input(&at_target);
    assert!(u_ss.norm() > 1.0, "the pose needs a holding torque");
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let rep = nmpc.step(&at_target, &Input::zeros()).unwrap();
    assert_eq!((rep.status, rep.horizon), (SolveStatus::Solved, 0));
    assert!((rep.u - u_ss).norm() < 1e-9, "{:?} vs {u_ss:?}", rep.u);
    let decision = nmpc.min_time().unwrap().decision();
    assert_eq!((decision.horizon, decision.probes), (0, 0));

    let near = State::new(1.2 + 0.02, 0.0, 0.3 - 0.01, 0.0);
    let run = closed_loop::run(&s, near, 5.0).unwrap();
    for r in &run.records {
        assert_eq!(r.report.horizon, 0, "t = {}: left the regulator", r.t);
        assert!(wrapped_error(&r.x, s.target) < 0.03, "t = {}", r.t);
    }
    assert!(wrapped_error(&run.final_state, s.target) < 1e-3);
}

#[test]
fn a_search_that_finds_no_feasible_horizon_is_reported_as_infeasible() {
    // 0.3 s is far too short for the swing down.
    let s = min_time_settings(3);
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    for k in 0..3 {
        let rep = nmpc.step(&top(), &Input::zeros()).unwrap();
        assert_eq!(rep.status, SolveStatus::Infeasible, "step {k}: {rep:?}");
        assert_eq!(rep.status_code(), 2);
        assert!(rep.slack.is_some());
        assert!(rep.u.iter().all(|v| v.is_finite()));
        let d = nmpc.min_time().unwrap().decision();
        assert!(!d.feasible && d.horizon >= 1 && d.horizon <= 3, "{d:?}");
    }
}

#[test]
fn a_snapshot_restores_the_search_bit_for_bit() {
    let s = min_time_settings(20);
    let mut a = Nmpc::new(s.clone()).unwrap();
    let run = closed_loop::run_with(
        &mut a,
        top(),
        &closed_loop::ClosedLoopConfig::matching(&s, 0.5),
    )
    .unwrap();
    let x = run.final_state;
    let snap = a.snapshot_bytes();
    let mut b = Nmpc::new(s).unwrap();
    b.restore_bytes(&snap).unwrap();
    let ra = a.step(&x, &Input::zeros()).unwrap();
    let rb = b.step(&x, &Input::zeros()).unwrap();
    assert_eq!(ra.u, rb.u);
    assert_eq!(ra.horizon, rb.horizon);
    assert!(ra.horizon > 0 && ra.horizon < 20, "{ra:?}");
}

#[test]
fn approach_two_is_the_minimum_time_item() {
    assert_eq!(Approach::from_index(2), Some(Approach::MinTime));
    assert_eq!(Approach::MinTime.index(), 2);
    assert_eq!(Approach::from_index(3), None);
    let mut s = min_time_settings(20);
    let nmpc = Nmpc::new(s.clone()).unwrap();
    assert!(nmpc.min_time().is_some());
    s.approach = Approach::B;
    assert!(Nmpc::new(s).unwrap().min_time().is_none());
}

/// The tasks of `scripts/min_time_tasks.toml`: (name, x0, target, obstacles, relative convention,
/// the physical limit of scripts/min_time.py [s], the arrival this controller reaches [s]).
type Task = (&'static str, State, [f64; 2], Vec<Circle>, bool, f64, f64);

fn suite() -> Vec<Task> {
    let c = |x: f64, y: f64, r: f64| Circle::new(nalgebra::Vector2::new(x, y), r).unwrap();
    let paper = vec![c(0.75, 0.0, 0.4)];
    let down = [-FRAC_PI_2, -FRAC_PI_2];
    vec![
        ("paper", top(), down, paper.clone(), false, 1.6, 1.7),
        (
            "above_right",
            top(),
            [1.2, 0.3],
            paper.clone(),
            false,
            1.7,
            1.8,
        ),
        (
            "below_right",
            top(),
            [-1.2, -0.3],
            paper.clone(),
            false,
            1.8,
            2.1,
        ),
        (
            "left_horizontal",
            top(),
            [2.0, PI],
            paper.clone(),
            false,
            1.5,
            2.5,
        ),
        (
            "near_torque_limit",
            top(),
            [-1.0708, -0.3],
            paper.clone(),
            false,
            1.8,
            2.1,
        ),
        (
            "two_obstacles",
            top(),
            down,
            vec![c(0.75, 0.0, 0.4), c(-1.0, 1.0, 0.3)],
            false,
            1.9,
            2.4,
        ),
        (
            "three_obstacles",
            top(),
            down,
            vec![c(0.75, 0.0, 0.4), c(-1.0, 1.0, 0.3), c(-1.3, -0.8, 0.3)],
            false,
            2.1,
            2.4,
        ),
        (
            "from_hanging",
            State::new(-FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0),
            [2.0, 0.6],
            paper.clone(),
            false,
            1.5,
            2.2,
        ),
        (
            "relative_paper",
            State::new(FRAC_PI_2, 0.0, 0.0, 0.0),
            [-FRAC_PI_2, 0.0],
            paper,
            true,
            1.8,
            1.9,
        ),
    ]
}

#[test]
fn every_suite_task_arrives_clear_within_the_limits_with_bounded_work_per_step() {
    for (name, x0, target, obstacles, relative, limit, arrives_by) in suite() {
        let mut s = min_time_settings(25);
        s.target = target;
        s.obstacles = obstacles;
        if relative {
            s.arm.convention = arm_model::Convention::Relative;
        }
        let run = closed_loop::run(&s, x0, 5.0).unwrap();
        let arrival = run
            .converged_since(CONVERGENCE_TOL)
            .unwrap_or_else(|| panic!("{name}: never arrives"));
        assert!(
            arrival <= arrives_by + 1e-9 && arrival >= limit - 1e-9,
            "{name}: arrived at {arrival} s (limit {limit} s)"
        );
        for (k, r) in run.records.iter().enumerate() {
            let rep = &r.report;
            // The real-time bound: iteration counts, never a clock.
            let cap = if k == 0 {
                COLD_ITERATIONS
            } else {
                STEP_ITERATIONS
            };
            assert!(
                rep.iterations <= cap,
                "{name}, t = {}: {} iterations",
                r.t,
                rep.iterations
            );
            // A step whose capped SQP ends with a speed slack of a few mrad/s at node 1 (the plant
            // reaches the limit a little faster than the RK4 prediction) reports status 2; any
            // other slack is a plan that does not reach the region or is not clear.
            let speed_slack = rep.status == SolveStatus::Infeasible
                && rep.slack.is_some_and(|k| {
                    k.family == arm_nmpc::ConstraintFamily::Speed && k.value <= 0.01
                });
            assert!(
                matches!(rep.status, SolveStatus::Solved | SolveStatus::Inexact) || speed_slack,
                "{name}, t = {}: {rep:?}",
                r.t
            );
            assert!(r.plant_min_clearance >= 0.0, "{name}, t = {}", r.t);
            for i in 0..2 {
                assert!(rep.u[i].abs() <= s.u_max[i] + 1e-12, "{name}, t = {}", r.t);
            }
        }
    }
}
