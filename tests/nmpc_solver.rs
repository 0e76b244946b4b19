//! QPs through the `QpSolver` trait and NLPs through the SQP, with known solutions: status first,
//! then the numbers. Also the KKT residual on the paper's first OCP and the terminal cone of
//! approach B (active, satisfied) and its infeasible case.

use std::f64::consts::{FRAC_PI_2, PI};

use arm_model::obstacle::NONE;
use arm_nmpc::controller::TargetProblem;
use arm_nmpc::controller::wrapped_error;
use arm_nmpc::qp::{ClarabelQp, Cone, Csc, QpData, QpSolver, QpStatus};
use arm_nmpc::{
    Approach, ConstraintFamily, Hessian, Input, Integrator, Nmpc, Settings, SolveStatus,
    SolverOptions, State, StopReason,
};
use nalgebra::{Matrix2, Vector2};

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

fn solve_with(s: &mut dyn QpSolver, qp: &QpData) -> QpStatus {
    s.solve(qp).status
}

#[test]
fn qp_box_constrained_projection_through_the_trait() {
    // min 1/2 |z - c|^2 with -1 <= z <= 1: z = clamp(c), duals = |c| - 1 on the active side.
    let c = [3.0, -0.25, -2.0];
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    for i in 0..3 {
        let mut r = vec![0.0; 3];
        r[i] = 1.0;
        rows.push(r.clone());
        b.push(1.0);
        r[i] = -1.0;
        rows.push(r);
        b.push(1.0);
    }
    let rows_ref: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
    let eye: [&[f64]; 3] = [&[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]];
    let qp = QpData {
        p: Csc::upper_from_dense(&eye),
        q: c.iter().map(|v| -v).collect(),
        a: Csc::from_dense(&rows_ref),
        b,
        cones: vec![Cone::Nonneg(6)],
    };
    let mut solver = ClarabelQp::new(&qp).unwrap();
    assert_eq!(solve_with(&mut solver, &qp), QpStatus::Solved);
    let z = solver.primal();
    for (zi, want) in z.iter().zip([1.0, -0.25, -1.0]) {
        assert!((zi - want).abs() < 1e-7, "{zi} vs {want}");
    }
    let y = solver.dual();
    assert!(
        (y[0] - 2.0).abs() < 1e-6 && (y[5] - 1.0).abs() < 1e-6,
        "{y:?}"
    );
}

#[test]
fn qp_equality_constrained_least_norm() {
    // min 1/2 |z|^2 s.t. z1 + 2 z2 + 3 z3 = 14: z = 14 a / |a|^2 = (1, 2, 3).
    let eye: [&[f64]; 3] = [&[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]];
    let qp = QpData {
        p: Csc::upper_from_dense(&eye),
        q: vec![0.0; 3],
        a: Csc::from_dense(&[&[1.0, 2.0, 3.0]]),
        b: vec![14.0],
        cones: vec![Cone::Zero(1)],
    };
    let mut solver = ClarabelQp::new(&qp).unwrap();
    assert_eq!(solve_with(&mut solver, &qp), QpStatus::Solved);
    for (zi, want) in solver.primal().iter().zip([1.0, 2.0, 3.0]) {
        assert!((zi - want).abs() < 1e-7);
    }
}

#[test]
fn nlp_resting_at_the_target_stays_there() {
    let s = untimed();
    let mut c = Nmpc::new(s.clone()).unwrap();
    let x = State::new(-FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0);
    let r = c.step(&x, &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Solved);
    assert!(r.cost < 1e-10, "J = {}", r.cost);
    assert!(r.u.norm() < 1e-6, "u = {}", r.u);
    assert!(r.terminal_error < 1e-6);
    assert_eq!(r.target, [-FRAC_PI_2, -FRAC_PI_2]);
}

/// N = 1 with forward Euler: the angles of x_1 do not depend on u_0, its rates are affine in u_0,
/// so the NLP is a QP in u_0 with the closed form `u = -(B' W B + R)^-1 B' W a`.
#[test]
fn nlp_one_stage_has_its_closed_form_solution() {
    let s = Settings {
        horizon: 1,
        q: [1.0, 3.0, 2.0, 0.5],
        state_constraints: false,
        ..untimed()
    };
    let x0 = State::new(0.4, 0.3, 2.0, -0.6);
    let arm = s.arm;
    let dt = s.dt;
    let a0 = arm.accelerations(&x0, &Input::zeros());
    let a = Vector2::new(x0[1] + dt * a0[0], x0[3] + dt * a0[1]);
    let mut bm = Matrix2::zeros();
    for j in 0..2 {
        let mut e = Input::zeros();
        e[j] = 1.0;
        let aj = arm.accelerations(&x0, &e);
        bm[(0, j)] = dt * (aj[0] - a0[0]);
        bm[(1, j)] = dt * (aj[1] - a0[1]);
    }
    let w = Matrix2::new(s.q[1], 0.0, 0.0, s.q[3]);
    let r = Matrix2::new(s.r[0], 0.0, 0.0, s.r[1]);
    let u_star = -(bm.transpose() * w * bm + r).try_inverse().unwrap() * bm.transpose() * w * a;
    assert!(
        u_star.amax() < s.u_max[0],
        "bounds must be inactive: {u_star}"
    );

    let mut c = Nmpc::new(s.clone()).unwrap();
    let rep = c.step(&x0, &Input::zeros()).unwrap();
    assert_eq!(rep.status, SolveStatus::Solved);
    assert!((rep.u - u_star).amax() < 1e-6, "{} vs {u_star}", rep.u);
    // The exact sums at the returned plan.
    let xt = State::new(rep.target[0], 0.0, rep.target[1], 0.0);
    let x1 = c.plan().xs[1];
    let stage = |x: &State| (0..4).map(|i| s.q[i] * (x[i] - xt[i]).powi(2)).sum::<f64>();
    let j = stage(&x0) + stage(&x1) + s.r[0] * rep.u[0].powi(2) + s.r[1] * rep.u[1].powi(2);
    assert!(
        (rep.cost - j).abs() < 1e-8 * j.max(1.0),
        "{} vs {j}",
        rep.cost
    );
}

/// The same problem with an input bound that cuts the unconstrained optimum: u_1 sits on it.
#[test]
fn nlp_one_stage_with_an_active_input_bound() {
    let s = Settings {
        horizon: 1,
        q: [0.0, 50.0, 0.0, 0.0],
        r: [0.01, 0.01],
        u_max: [1.0, 1.0],
        state_constraints: false,
        ..untimed()
    };
    // Link 1 horizontal: gravity pulls with (M1 + M2) g L1 = 19.6 N m, far above the bound.
    let x0 = State::new(0.0, 0.0, FRAC_PI_2, 0.0);
    let mut c = Nmpc::new(s).unwrap();
    let rep = c.step(&x0, &Input::zeros()).unwrap();
    assert_eq!(rep.status, SolveStatus::Solved);
    assert!((rep.u[0] - 1.0).abs() < 1e-6, "u1 = {}", rep.u[0]);
    assert!(rep.constraint_violation < 1e-8);
}

#[test]
fn kkt_residual_below_tolerance_on_the_papers_first_ocp() {
    for q in [[1.0, 0.0, 1.0, 0.0], [15.0, 0.0, 15.0, 0.0]] {
        let s = Settings { q, ..untimed() };
        let tol = s.solver.kkt_tol;
        let mut c = Nmpc::new(s.clone()).unwrap();
        let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
        assert_eq!(r.status, SolveStatus::Solved, "q = {q:?}: {r:?}");
        assert_eq!(r.stop, StopReason::Converged);
        assert!(r.kkt_residual <= tol * r.kkt_scale, "{r:?}");
        assert!(r.equality_residual <= s.solver.feasibility_tol);
        assert!(r.constraint_violation < 1e-6, "{r:?}");
        assert!(r.predicted_clearance > -1e-6, "{r:?}");
        assert!(r.slack.is_none());
        // The counter-clockwise lift of the target (theta1 = 3 pi / 2).
        assert!((r.target[0] - 1.5 * PI).abs() < 1e-12, "{:?}", r.target);
        // J is the exact sum at the plan.
        let plan = c.plan();
        let xt = State::new(r.target[0], 0.0, r.target[1], 0.0);
        let mut j = 0.0;
        for x in &plan.xs {
            j += (0..4).map(|i| q[i] * (x[i] - xt[i]).powi(2)).sum::<f64>();
        }
        for u in &plan.us {
            j += s.r[0] * u[0] * u[0] + s.r[1] * u[1] * u[1];
        }
        assert!((j - r.cost).abs() < 1e-9 * j, "{j} vs {}", r.cost);
    }
}

#[test]
fn exact_hessian_and_second_order_correction_reach_the_same_optimum() {
    let base = Settings {
        q: [15.0, 0.0, 15.0, 0.0],
        ..untimed()
    };
    let mut c = Nmpc::new(base.clone()).unwrap();
    let reference = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(reference.status, SolveStatus::Solved);
    for solver in [
        SolverOptions {
            hessian: Hessian::Exact,
            ..untimed().solver
        },
        SolverOptions {
            second_order_correction: true,
            ..untimed().solver
        },
        SolverOptions {
            hessian: Hessian::GaussNewton,
            ..untimed().solver
        },
    ] {
        let s = Settings {
            solver,
            ..base.clone()
        };
        let mut c = Nmpc::new(s.clone()).unwrap();
        let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
        assert_eq!(r.status, SolveStatus::Solved, "{solver:?}: {r:?}");
        assert!(r.kkt_residual <= s.solver.kkt_tol * r.kkt_scale);
        assert!(
            (r.cost - reference.cost).abs() < 1e-3 * reference.cost,
            "{solver:?}"
        );
        assert!(
            (r.u - reference.u).amax() < 1e-2,
            "{solver:?}: {} vs {}",
            r.u,
            reference.u
        );
    }
}

/// The filter line search is an option: off, the first OCP of A N=30 Q15 (the peer's exact node
/// constraint) reaches the same optimum with the l1 merit test alone, in more iterations.
#[test]
fn the_filter_line_search_can_be_switched_off_and_saves_iterations() {
    let base = Settings {
        q: [15.0, 0.0, 15.0, 0.0],
        horizon: 30,
        clearance_margin: 0.0,
        swept_clearance: false,
        ..untimed()
    };
    assert!(base.solver.filter_line_search, "on by default");
    let mut on = Nmpc::new(base.clone()).unwrap();
    let r_on = on.step(&paper_x0(), &Input::zeros()).unwrap();
    let mut off_settings = base.clone();
    off_settings.solver.filter_line_search = false;
    let mut off = Nmpc::new(off_settings).unwrap();
    let r_off = off.step(&paper_x0(), &Input::zeros()).unwrap();
    for r in [&r_on, &r_off] {
        assert_eq!(r.status, SolveStatus::Solved, "{r:?}");
    }
    assert!(
        (r_on.cost - r_off.cost).abs() < 1e-3 * r_on.cost,
        "{} vs {}",
        r_on.cost,
        r_off.cost
    );
    assert!(
        2 * r_on.iterations <= r_off.iterations,
        "filter {} against merit alone {} SQP iterations",
        r_on.iterations,
        r_off.iterations
    );
}

#[test]
fn kkt_residual_below_tolerance_with_rk4_and_with_the_relative_convention() {
    let s = Settings {
        integrator: Integrator::Rk4,
        ..untimed()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Solved, "{r:?}");
    assert!(r.kkt_residual <= s.solver.kkt_tol * r.kkt_scale);

    let mut s = untimed();
    s.arm.convention = arm_model::Convention::Relative;
    s.target = [-FRAC_PI_2, 0.0];
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c
        .step(&State::new(FRAC_PI_2, 0.0, 0.0, 0.0), &Input::zeros())
        .unwrap();
    assert_eq!(r.status, SolveStatus::Solved, "{r:?}");
    assert!(r.kkt_residual <= s.solver.kkt_tol * r.kkt_scale);
    assert!(r.predicted_clearance > -1e-6);
}

/// `clearance_margin` moves the node constraint to d - r >= margin; the reported clearance stays
/// the true d - r, and margin 0 is the paper's exact node constraint (active at 0). Node rows
/// only here (the swept rows' minimum would be the reported clearance).
#[test]
fn the_clearance_margin_shifts_the_node_constraint() {
    for margin in [0.0, 0.05] {
        let s = Settings {
            q: [15.0, 0.0, 15.0, 0.0],
            clearance_margin: margin,
            swept_clearance: false,
            ..untimed()
        };
        let mut c = Nmpc::new(s.clone()).unwrap();
        let mut x = paper_x0();
        let mut closest = f64::INFINITY;
        for _ in 0..25 {
            let r = c.step(&x, &Input::zeros()).unwrap();
            assert!(
                matches!(r.status, SolveStatus::Solved | SolveStatus::Inexact),
                "{r:?}"
            );
            let plan_min = c.plan().xs[1..]
                .iter()
                .map(|x| arm_model::clearance(&s.arm, x, &s.obstacles))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(r.predicted_clearance, plan_min);
            assert!(plan_min >= margin - 1e-6, "{plan_min} vs margin {margin}");
            closest = closest.min(plan_min);
            x = arm_model::integrate_interval(&s.arm, &x, &r.u, s.dt, NONE, 1e-3).x;
        }
        // The swing's overshoot presses the plan onto the (shifted) constraint.
        assert!(
            closest < margin + 1e-3,
            "closest {closest} vs margin {margin}"
        );
    }
    let e = Settings {
        clearance_margin: -0.01,
        ..untimed()
    }
    .validated()
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "clearance_margin must be finite and >= 0, was -0.01"
    );
}

#[test]
fn several_circles_are_all_kept_clear() {
    let mut s = untimed();
    s.obstacles.push(arm_model::Circle {
        center: Vector2::new(-1.2, 0.9),
        r: 0.3,
    });
    s.obstacles.push(arm_model::Circle {
        center: Vector2::new(0.0, -2.6),
        r: 0.3,
    });
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Solved, "{r:?}");
    for x in &c.plan().xs[1..] {
        assert!(arm_model::clearance(&s.arm, x, &s.obstacles) > -1e-6);
    }
}

#[test]
fn terminal_cone_is_active_and_satisfied_with_a_long_enough_horizon() {
    let eps: f64 = 0.01;
    let s = Settings {
        approach: Approach::B,
        horizon: 30,
        epsilon: eps,
        ..untimed()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Solved, "{r:?}");
    assert!(r.slack.is_none());
    let xt = State::new(r.target[0], 0.0, r.target[1], 0.0);
    let e_n = (c.plan().xs[30] - xt).norm();
    // Active: the optimum sits on the boundary of the terminal ball.
    assert!((e_n - eps.sqrt()).abs() < 1e-6, "|e_N| = {e_n}");
    assert!(r.terminal_error <= eps.sqrt() + 1e-6);
    // CasADi + IPOPT on the same OCP (scripts/peer_casadi.py, from its straight-line guess):
    // J = 3036.8. From the cold guess that arrives within the horizon the SQP finds a better
    // local optimum, J = 2851.2 (from the planner's truncated guess it found IPOPT's).
    assert!((r.cost - 2851.2).abs() < 1.0, "J = {}", r.cost);
    assert!(wrapped_error(&c.plan().xs[30], s.target) <= eps.sqrt() + 1e-6);
}

#[test]
fn approach_b_short_horizon_small_epsilon_is_infeasible_at_t0() {
    let s = Settings {
        approach: Approach::B,
        horizon: 10,
        epsilon: 0.01,
        ..untimed()
    };
    let mut c = Nmpc::new(s).unwrap();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible, "{r:?}");
    assert_eq!(r.status.code(), 2);
    let slack = r.slack.expect("the slack that made it infeasible");
    assert_eq!(slack.family, ConstraintFamily::Terminal);
    assert_eq!(slack.node, 10);
    assert!(slack.value > 1.0, "{slack:?}");
    assert!(r.terminal_error > 1.0);
    // The obstacle is still respected (its slacks are not what gave way).
    assert!(r.predicted_clearance > -1e-6, "{r:?}");
}

/// Approach B with the target inside the obstacle (link 1 pointing at its centre): the target
/// check reports it (status 5, the obstacle and its clearance named) and the plan heads for the
/// clear, holdable substitute instead of cutting through the circle.
#[test]
fn a_target_inside_the_obstacle_is_reported_and_the_plan_keeps_clear() {
    let s = Settings {
        approach: Approach::B,
        horizon: 30,
        epsilon: 0.01,
        q: [15.0, 0.0, 15.0, 0.0],
        target: [0.0, 0.0],
        ..untimed()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.status_code(), 5, "{r:?}");
    let check = r.target_check.expect("the target check");
    let TargetProblem::InObstacle {
        obstacle,
        clearance,
    } = check.problem
    else {
        panic!("{check:?}");
    };
    assert_eq!(obstacle, 0);
    assert!(clearance < 0.0, "{check:?}");
    let goal = check.substitute.expect("a clear, holdable substitute");
    let at_goal = State::new(goal[0], 0.0, goal[1], 0.0);
    assert!(
        arm_model::clearance(&s.arm, &at_goal, &s.obstacles) > 0.05,
        "{goal:?}"
    );
    assert!(r.predicted_clearance > -1e-6, "{r:?}");
    for x in &c.plan().xs[1..] {
        assert!(
            arm_model::clearance(&s.arm, x, &s.obstacles) > -1e-6,
            "{x:?}"
        );
    }
}

/// Status precedence: a plan with an active slack is `Infeasible` even when the SQP stopped at its
/// iteration limit, so that the FMU never calls a plan far from the terminal region solved.
#[test]
fn an_active_slack_at_the_iteration_limit_is_infeasible() {
    let mut s = Settings {
        approach: Approach::B,
        horizon: 10,
        epsilon: 0.01,
        ..untimed()
    };
    s.solver.max_iterations = 2;
    let mut c = Nmpc::new(s).unwrap();
    // The solve's own report is checked: its plan, not the safe answer's, is applied.
    c.set_safe_answer(false);
    let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
    assert_eq!(r.stop, StopReason::IterationLimit, "{r:?}");
    let slack = r.slack.expect("an active slack");
    assert_eq!(slack.family, ConstraintFamily::Terminal);
    assert_eq!(r.status, SolveStatus::Infeasible, "{r:?}");
    assert_eq!(r.status.code(), 2);
    assert!(r.fallback.is_none());
}

/// The step's interior-point budget counts, never times: the run stops at the first QP that
/// brings its sum to the budget (the same run capped one SQP iteration earlier stays below it),
/// returns that iterate with an honest status, and the same inputs stop at the same count.
#[test]
fn the_work_budget_stops_the_step_at_its_interior_point_count() {
    let mut s = Settings {
        target: [-1.1207963267948966, -0.7707963267948966],
        ..Settings::fmu_default()
    };
    assert_eq!(
        s.solver.max_qp_iterations,
        arm_nmpc::settings::FMU_QP_ITERATIONS
    );
    s.solver.max_qp_iterations = 0;
    let free = Nmpc::new(s.clone())
        .unwrap()
        .step(&paper_x0(), &Input::zeros())
        .unwrap();
    let budget = free.qp_iterations / 3;
    assert!(free.iterations > 3 && budget > 0, "{free:?}");
    s.solver.max_qp_iterations = budget as usize;
    let step = |s: &Settings| {
        Nmpc::new(s.clone())
            .unwrap()
            .step(&paper_x0(), &Input::zeros())
            .unwrap()
    };
    let r = step(&s);
    assert_eq!(r.stop, StopReason::WorkBudget, "{r:?}");
    assert!(r.qp_iterations >= budget, "{r:?}");
    assert!(r.iterations < free.iterations, "{r:?} against {free:?}");
    assert_ne!(r.status, SolveStatus::Solved, "{r:?}");
    assert!(
        r.u.iter().all(|v| v.is_finite()) && r.fallback.is_none(),
        "{r:?}"
    );
    let mut earlier = s.clone();
    earlier.solver.max_qp_iterations = 0;
    earlier.solver.max_iterations = r.iterations - 1;
    let before = step(&earlier);
    assert_eq!(before.iterations, r.iterations - 1);
    assert!(before.qp_iterations < budget, "{before:?}");
    let again = step(&s);
    assert_eq!(
        (again.iterations, again.qp_iterations, again.u),
        (r.iterations, r.qp_iterations, r.u)
    );
}

/// Approach B, eps = 0.01, from rest at the top: CasADi + IPOPT (scripts/peer_casadi.py, the same
/// OCP) finds a feasible optimum for N = 20 (J = 7032.748, after a counter-swing of link 2) and
/// N = 25 (J = 6256.647). With the planner's guess cut off at the horizon (the planned swing takes
/// 3.2 s) the elastic SQP stopped at infeasible stationary points (terminal slack 2.25 and 0.52);
/// the cold guess that arrives within the horizon reaches IPOPT's optimum (N = 20 in 133 SQP
/// iterations, above the default limit of 100: IPOPT takes 338).
#[test]
fn approach_b_eps001_first_ocp_reaches_the_ipopt_optimum() {
    for (n, ipopt_cost) in [(20, 7032.748), (25, 6256.647)] {
        let mut s = Settings {
            approach: Approach::B,
            horizon: n,
            epsilon: 0.01,
            q: [15.0, 0.0, 15.0, 0.0],
            ..untimed()
        };
        s.solver.max_iterations = 300;
        let mut c = Nmpc::new(s.clone()).unwrap();
        let r = c.step(&paper_x0(), &Input::zeros()).unwrap();
        assert_eq!(r.status, SolveStatus::Solved, "N = {n}: {r:?}");
        assert!(r.slack.is_none(), "N = {n}: {r:?}");
        assert!(r.terminal_error <= 0.1 + 1e-6, "N = {n}: {r:?}");
        assert!(
            (r.cost - ipopt_cost).abs() < 1e-3 * ipopt_cost,
            "N = {n}: J = {} vs IPOPT {ipopt_cost}",
            r.cost
        );
    }
}
