//! Target handling: the steady-state input cost, the target check (an obstacle at the target, a
//! target the torque limits cannot hold) and its substitute goal, the bounded work of hopeless
//! steps, and identical outputs from identical runs.

use std::f64::consts::{FRAC_PI_2, PI};

use arm_model::Circle;
use arm_nmpc::closed_loop;
use arm_nmpc::controller::{
    HOPELESS_STEPS_TO_HOLD, STATUS_TARGET_UNREACHABLE, SUBSTITUTE_CLEARANCE, TargetProblem,
    check_target,
};
use arm_nmpc::ocp::{Ocp, Trajectory};
use arm_nmpc::settings::InputCost;
use arm_nmpc::{Approach, Input, Nmpc, Settings, SolveStatus, State, StopReason};
use nalgebra::Vector2;

fn circle(x: f64, y: f64, r: f64) -> Circle {
    Circle {
        center: Vector2::new(x, y),
        r,
    }
}

/// J of the trajectory resting at `target` with its holding input, under `cost`.
fn resting_cost(target: [f64; 2], cost: InputCost) -> f64 {
    let s = Settings {
        target,
        input_cost: cost,
        ..Settings::fmu_default()
    };
    let xt = State::new(target[0], 0.0, target[1], 0.0);
    let uh = s.arm.holding_input(&xt);
    let mut ocp = Ocp::new(&s);
    ocp.set_problem(xt, xt);
    let traj = Trajectory {
        xs: vec![xt; s.horizon + 1],
        us: vec![uh; s.horizon],
    };
    ocp.cost(&traj)
}

#[test]
fn steady_state_input_cost_makes_a_held_target_free() {
    let target = [-FRAC_PI_2 - 0.5, -FRAC_PI_2];
    assert_eq!(resting_cost(target, InputCost::SteadyState), 0.0);
    // The paper's u'Ru charges the holding torque on every stage: r1 u1^2 N = 2 (9.406)^2 N.
    let paper = resting_cost(target, InputCost::Paper);
    let n = Settings::fmu_default().horizon as f64;
    assert!(
        (paper - 2.0 * 9.406f64.powi(2) * n).abs() < 0.01 * paper,
        "{paper}"
    );
}

#[test]
fn both_input_costs_coincide_for_the_hanging_target() {
    let target = [-FRAC_PI_2, -FRAC_PI_2];
    let s = Settings::fmu_default();
    let xt = State::new(target[0], 0.0, target[1], 0.0);
    let traj = Trajectory {
        xs: (0..=s.horizon)
            .map(|k| State::new(k as f64 * 0.1, 0.3, -1.0, 0.2))
            .collect(),
        us: (0..s.horizon)
            .map(|k| Input::new(3.0 - k as f64 * 0.2, -1.5))
            .collect(),
    };
    let cost = |input_cost| {
        let mut ocp = Ocp::new(&Settings {
            input_cost,
            ..s.clone()
        });
        ocp.set_problem(traj.xs[0], xt);
        ocp.cost(&traj)
    };
    let (a, b) = (cost(InputCost::SteadyState), cost(InputCost::Paper));
    assert!((a - b).abs() <= 1e-12 * a.abs(), "{a} vs {b}");
}

#[test]
fn a_reachable_target_is_not_reported() {
    assert_eq!(check_target(&Settings::fmu_default()), None);
    let s = Settings {
        target: [-FRAC_PI_2 - 0.5, -FRAC_PI_2],
        ..Settings::fmu_default()
    };
    assert_eq!(check_target(&s), None);
}

#[test]
fn a_target_inside_an_obstacle_is_reported_with_a_clear_holdable_substitute() {
    let s = Settings {
        obstacles: vec![circle(0.0, -1.2, 0.3)],
        ..Settings::fmu_default()
    };
    let c = check_target(&s).expect("the elbow of the hanging arm is inside the circle");
    match c.problem {
        TargetProblem::InObstacle {
            obstacle,
            clearance,
        } => {
            assert_eq!(obstacle, 0);
            assert!((clearance + 0.3).abs() < 1e-9, "{clearance}");
        }
        p => panic!("{p:?}"),
    }
    let q = c.substitute.expect("a clear configuration exists");
    let x = State::new(q[0], 0.0, q[1], 0.0);
    assert!(arm_model::clearance(&s.arm, &x, &s.obstacles) >= SUBSTITUTE_CLEARANCE);
    let hold = s.arm.holding_input(&x);
    assert!(hold[0].abs() <= s.u_max[0] && hold[1].abs() <= s.u_max[1]);
    // Nearest: within a few tenths of a radian of the target, not somewhere else on the torus.
    assert!(
        (q[0] - s.target[0]).hypot(q[1] - s.target[1]) < 0.6,
        "{q:?}"
    );
}

/// The clear holdable configuration nearest `target` on the substitute search's fine grid (0.005
/// rad, offsets from the target), by brute force within `radius`.
fn nearest_by_brute_force(s: &Settings, radius: f64) -> f64 {
    let h = 0.005;
    let k = (radius / h).ceil() as i64;
    let mut best = f64::INFINITY;
    for i in -k..=k {
        for j in -k..=k {
            let (a, b) = (i as f64 * h, j as f64 * h);
            let d = a.hypot(b);
            if d >= best || (i, j) == (0, 0) {
                continue;
            }
            let x = State::new(s.target[0] + a, 0.0, s.target[1] + b, 0.0);
            let hold = s.arm.holding_input(&x);
            let holdable = (0..2).all(|m| hold[m].abs() <= 0.9 * s.u_max[m]);
            if holdable && arm_model::clearance(&s.arm, &x, &s.obstacles) >= SUBSTITUTE_CLEARANCE {
                best = d;
            }
        }
    }
    best
}

#[test]
fn the_substitute_search_finds_the_fine_grids_nearest_and_ends_when_nothing_is_clear() {
    for s in [
        Settings {
            obstacles: vec![circle(0.0, -1.2, 0.3)],
            ..Settings::fmu_default()
        },
        Settings {
            target: [PI, PI],
            ..Settings::fmu_default()
        },
    ] {
        let q = check_target(&s).unwrap().substitute.unwrap();
        let d = (q[0] - s.target[0]).hypot(q[1] - s.target[1]);
        let brute = nearest_by_brute_force(&s, d + 0.01);
        assert!((d - brute).abs() < 1e-9, "search {d}, brute force {brute}");
    }
    // A circle over the shoulder leaves no configuration clear: the check says so (its search
    // covers the torus on the coarse grid only).
    let s = Settings {
        obstacles: vec![circle(0.0, 0.0, 0.3)],
        ..Settings::fmu_default()
    };
    let c = check_target(&s).expect("every configuration touches the circle");
    assert!(matches!(c.problem, TargetProblem::InObstacle { .. }));
    assert_eq!(c.substitute, None);
}

#[test]
fn a_target_beyond_the_torque_limits_is_reported_with_its_holding_torque() {
    let s = Settings {
        target: [PI, PI],
        ..Settings::fmu_default()
    };
    let c = check_target(&s).expect("holding both links horizontal needs 19.62 N m");
    match c.problem {
        TargetProblem::NotHoldable { holding } => {
            assert!((holding[0] + 19.62).abs() < 1e-9 && (holding[1] + 9.81).abs() < 1e-9);
        }
        p => panic!("{p:?}"),
    }
    let q = c.substitute.unwrap();
    let hold = s.arm.holding_input(&State::new(q[0], 0.0, q[1], 0.0));
    assert!(hold[0].abs() <= 0.9 * 10.0 + 1e-9 && hold[1].abs() <= 0.9 * 10.0 + 1e-9);
    // Raising the limits makes the same target reachable.
    let s = Settings {
        u_max: [25.0, 15.0],
        ..s
    };
    assert_eq!(check_target(&s), None);
}

#[test]
fn a_changed_obstacle_is_checked_again() {
    let mut nmpc = Nmpc::new(Settings::fmu_default()).unwrap();
    assert!(nmpc.target_check().is_none());
    let mut s = nmpc.settings().clone();
    s.obstacles[0] = circle(0.0, -1.2, 0.3);
    nmpc.update_settings(s.clone()).unwrap();
    assert!(nmpc.target_check().is_some());
    assert_ne!(nmpc.goal(), s.target);
    s.obstacles[0] = circle(0.75, 0.0, 0.4);
    nmpc.update_settings(s.clone()).unwrap();
    assert!(nmpc.target_check().is_none());
    assert_eq!(nmpc.goal(), s.target);
}

#[test]
fn a_target_in_an_obstacle_is_reported_every_step_and_the_arm_stays_clear() {
    let s = Settings {
        obstacles: vec![circle(0.0, -1.2, 0.3)],
        ..Settings::fmu_default()
    };
    let x0 = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let first_goal = nmpc.goal();
    let run = closed_loop::run_with(
        &mut nmpc,
        x0,
        &closed_loop::ClosedLoopConfig::matching(&s, 15.0),
    )
    .unwrap();
    assert!(
        run.records
            .iter()
            .all(|r| r.report.status_code() == STATUS_TARGET_UNREACHABLE)
    );
    let clearance = run.min_plant_clearance();
    assert!(clearance >= 0.0, "{clearance}");
    // Its plans to the first substitute, below left of the circle, cut into the obstacle (link 1
    // falls through the angles its torque cannot hold): it brakes on those steps instead of
    // following them.
    let hopeless: Vec<_> = run
        .records
        .iter()
        .filter(|r| r.report.stop == StopReason::Hopeless)
        .collect();
    assert_eq!(hopeless.len(), HOPELESS_STEPS_TO_HOLD as usize);
    assert!(hopeless.iter().all(|r| r.report.fallback.is_some()));
    // Then it heads for the configuration nearest the target within link 1's holdable band at
    // the top (|cos theta1| <= 0.9 u1_max / ((M1 + M2) g L1)), link 2 hanging, and comes to rest
    // there, clear.
    let goal = nmpc.goal();
    assert_ne!(goal, first_goal);
    let edge = (0.9 * s.u_max[0] / (2.0 * 9.81)).acos();
    let from_target = arm_model::wrap_angle(goal[0] - s.target[0]).abs();
    assert!((from_target - (FRAC_PI_2 + edge)).abs() < 0.006, "{goal:?}");
    assert!(
        arm_model::wrap_angle(goal[1] - s.target[1]).abs() < 0.006,
        "{goal:?}"
    );
    let hold = s.arm.holding_input(&State::new(goal[0], 0.0, goal[1], 0.0));
    assert!(hold[0].abs() <= 0.9 * s.u_max[0] + 1e-9, "{hold:?}");
    let at_goal = arm_nmpc::controller::wrapped_error(&run.final_state, goal);
    assert!(at_goal < 0.05, "{at_goal} {:?}", run.final_state);
    assert!(
        arm_nmpc::controller::wrapped_error(&run.records[100].x, goal) < 0.05,
        "at rest there by 10 s"
    );
}

#[test]
fn the_substitute_turned_to_stays_while_an_obstacle_moves() {
    // A small circle drifting far out of reach: the settings change every step.
    let mut s = Settings {
        obstacles: vec![circle(0.0, -1.2, 0.3), circle(2.5, 2.5, 0.1)],
        ..Settings::fmu_default()
    };
    s.obstacle_velocities = vec![Vector2::zeros(), Vector2::new(0.0, 0.01)];
    let x0 = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let first_goal = nmpc.goal();
    let run = closed_loop::run_with(
        &mut nmpc,
        x0,
        &closed_loop::ClosedLoopConfig::matching(&s, 12.0),
    )
    .unwrap();
    let goal = nmpc.goal();
    assert_ne!(goal, first_goal);
    assert_eq!(nmpc.target_check().and_then(|c| c.substitute), Some(goal));
    let hopeless = run
        .records
        .iter()
        .filter(|r| r.report.stop == StopReason::Hopeless)
        .count();
    assert_eq!(hopeless, HOPELESS_STEPS_TO_HOLD as usize);
    assert!(run.min_plant_clearance() >= 0.0);
    let at_goal = arm_nmpc::controller::wrapped_error(&run.final_state, goal);
    assert!(at_goal < 0.05, "{at_goal} {:?}", run.final_state);
}

#[test]
fn a_hopeless_step_stops_after_elastic_iterations() {
    // B, N = 10, eps = 0.01 from the top: the terminal set is out of reach in 1 s (DESIGN.md 2).
    let mut s = Settings {
        approach: Approach::B,
        horizon: 10,
        epsilon: 0.01,
        ..Settings::default()
    };
    s.solver.elastic_iterations = Settings::fmu_default().solver.elastic_iterations;
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let x0 = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
    let r = nmpc.step(&x0, &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
    assert_eq!(r.stop, StopReason::Hopeless);
    assert!(r.iterations <= s.solver.elastic_iterations + 1, "{r:?}");
    assert!(r.u.iter().all(|v| v.is_finite()));
}

#[test]
fn two_runs_give_identical_outputs() {
    // The default budget has no wall-clock part: an infeasible start and a substituted target
    // run the same way whatever the machine's load.
    let cases = [
        Settings {
            approach: Approach::B,
            horizon: 10,
            epsilon: 0.01,
            ..Settings::default()
        },
        Settings {
            obstacles: vec![circle(0.0, -1.2, 0.3)],
            ..Settings::fmu_default()
        },
    ];
    assert_eq!(Settings::fmu_default().solver.time_limit, 0.0);
    let x0 = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
    for s in cases {
        let a = closed_loop::run(&s, x0, 6.0).unwrap();
        let b = closed_loop::run(&s, x0, 6.0).unwrap();
        for (ra, rb) in a.records.iter().zip(&b.records) {
            assert_eq!(ra.u, rb.u, "t = {}", ra.t);
            assert_eq!(ra.x, rb.x, "t = {}", ra.t);
            assert_eq!(ra.report.status_code(), rb.report.status_code());
            assert_eq!(ra.report.iterations, rb.report.iterations);
        }
        assert_eq!(a.final_state, b.final_state);
    }
}

/// Above left (clear, holdable), then below right, under the paper's obstacle (the suite's
/// `task_target_change_below_right`).
const ABOVE_LEFT: [f64; 2] = [FRAC_PI_2 + 0.4, FRAC_PI_2 + 1.0];
const BELOW_RIGHT: [f64; 2] = [-FRAC_PI_2 + 0.45, -FRAC_PI_2 + 0.8];

#[test]
fn a_target_change_drops_the_plan_and_re_plans_from_the_guess_planner() {
    let s = Settings {
        target: ABOVE_LEFT,
        ..Settings::fmu_default()
    };
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let x0 = State::new(ABOVE_LEFT[0], 0.0, ABOVE_LEFT[1], 0.0);
    let first = nmpc.step(&x0, &Input::zeros()).unwrap();
    assert!(first.cold_start);
    nmpc.step(&x0, &Input::zeros()).unwrap();
    assert!(nmpc.has_plan());
    // A change of anything but the target keeps the plan (and warm starts from it).
    let mut retuned = s.clone();
    retuned.q[0] = 14.0;
    nmpc.update_settings(retuned.clone()).unwrap();
    assert!(nmpc.has_plan());
    assert!(!nmpc.step(&x0, &Input::zeros()).unwrap().cold_start);
    // A new target drops it: the next step plans from the guess planner, whose path fixes the
    // target's lift (counter-clockwise past the obstacle: theta1 = 2 pi - 1.12).
    let moved = Settings {
        target: BELOW_RIGHT,
        ..retuned
    };
    nmpc.update_settings(moved).unwrap();
    assert!(!nmpc.has_plan());
    let r = nmpc.step(&x0, &Input::zeros()).unwrap();
    assert!(r.cold_start);
    assert!(
        (r.target[0] - (BELOW_RIGHT[0] + 2.0 * PI)).abs() < 1e-12,
        "{:?}",
        r.target
    );
}

#[test]
fn a_target_change_from_above_left_to_below_right_converges_clear() {
    let s = Settings {
        target: ABOVE_LEFT,
        ..Settings::fmu_default()
    };
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let top = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
    let first = closed_loop::run_with(
        &mut nmpc,
        top,
        &closed_loop::ClosedLoopConfig::matching(&s, 6.0),
    )
    .unwrap();
    assert!(first.converged_since(0.05).is_some());
    let changed = Settings {
        target: BELOW_RIGHT,
        ..s
    };
    nmpc.update_settings(changed.clone()).unwrap();
    let second = closed_loop::run_with(
        &mut nmpc,
        first.final_state,
        &closed_loop::ClosedLoopConfig::matching(&changed, 24.0),
    )
    .unwrap();
    let since = second.converged_since(0.05);
    assert!(
        since.is_some_and(|t| t <= 20.0),
        "{since:?} {:?}",
        second.final_state
    );
    let clearance = first
        .min_plant_clearance()
        .min(second.min_plant_clearance());
    assert!(clearance >= 0.0, "{clearance}");
}
