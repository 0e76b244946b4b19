//! Closed loops against the accurate plant (RK4 1 ms substeps, zero-order hold, dense clearance),
//! absolute convention, Euler prediction model unless said otherwise. Slow in debug builds: run with
//! `cargo test --release --test nmpc_closed_loop`.

use std::f64::consts::FRAC_PI_2;

use arm_nmpc::closed_loop::{self, CONVERGENCE_TOL, ClosedLoopConfig, ClosedLoopRun, StepRecord};
use arm_nmpc::controller::wrapped_error;
use arm_nmpc::{
    Approach, ConstraintFamily, Integrator, Mode, Nmpc, Settings, SolveStatus, State, StopReason,
};

const Q15: [f64; 4] = [15.0, 0.0, 15.0, 0.0];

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

/// How many steps of the run ended with `status`.
fn steps_with(run: &ClosedLoopRun, status: SolveStatus) -> usize {
    run.records
        .iter()
        .filter(|r| r.report.status == status)
        .count()
}

fn describe(run: &ClosedLoopRun) -> String {
    let failed = steps_with(run, SolveStatus::Failed);
    format!(
        "converged_since {:?}, min plant clearance {:.4}, failed {failed}, final {:?}",
        run.converged_since(CONVERGENCE_TOL),
        run.min_plant_clearance(),
        run.final_state.as_slice()
    )
}

/// Every step solved, none with more than `max_iterations` SQP iterations.
fn assert_every_step_solved_within(run: &ClosedLoopRun, max_iterations: usize) {
    assert_eq!(
        steps_with(run, SolveStatus::Solved),
        run.records.len(),
        "{}",
        describe(run)
    );
    let most = run.records.iter().map(|r| r.report.iterations).max();
    assert!(most.is_some_and(|m| m <= max_iterations), "{most:?}");
}

fn assert_converges_clear(run: &ClosedLoopRun) {
    let since = run.converged_since(CONVERGENCE_TOL);
    assert!(since.is_some_and(|t| t < 30.0), "{}", describe(run));
    assert!(!run.any_fallback(), "{}", describe(run));
    assert!(run.min_plant_clearance() >= 0.0, "{}", describe(run));
}

#[test]
fn approach_a_n20_q15_converges_clear_of_the_obstacle() {
    let s = Settings {
        q: Q15,
        horizon: 20,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert_converges_clear(&run);
    // The overshoot passes close to the obstacle (DESIGN.md section 2).
    assert!(run.min_plant_clearance() < 0.1, "{}", describe(&run));
    // The swing's indefinite reduced Hessians are convexified along the active rows or mirrored
    // instead of handed to Gauss-Newton: every step converges, far from the iteration limit
    // (with Gauss-Newton there: one step at the limit of 100, 1288 SQP iterations in all; now 14
    // at most, 674, with the filter line search and the active rows' proximal curvature).
    assert_every_step_solved_within(&run, 20);
}

/// DESIGN.md section 2 says N = 30 converges too. With the exact node constraint
/// (`clearance_margin = 0`, the CasADi peer's OCP) it does, at 12.6 s, as IPOPT's loop does with
/// the same warm start (scripts/peer_casadi.py). Before the shifted plan's last stage braked it
/// held instead, and both loops swung back up over the left and parked with link 1 up
/// (theta1 = 1.63, final wrapped error 3.08): the held tail broke the speed limit by 2.9 rad/s at
/// node N every step, and postponing the next swing was the optimum of every OCP.
#[test]
fn approach_a_n30_q15_euler_converges_like_the_ipopt_peer() {
    let s = Settings {
        q: Q15,
        horizon: 30,
        clearance_margin: 0.0,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert_converges_clear(&run);
    // It did swing past the bottom (3 pi / 2) first.
    let max_theta1 = run.records.iter().map(|r| r.x[0]).fold(f64::MIN, f64::max);
    assert!(max_theta1 > 5.5, "{max_theta1}");
    // The cold first solve: 19 SQP iterations with the filter line search, 69 with the l1 merit
    // test alone before the proximal curvature (steps cut to 1/16 along the curved dynamics and
    // obstacle rows).
    let first = run.records[0].report.iterations;
    assert!(first <= 30, "first solve: {first} SQP iterations");
    // Every step converges: the one at t = 0.6 s, where the reduced Hessian stays indefinite
    // until two more rows become active, took 100 (the limit) with the active rows' curvature
    // 1e3 and its pull onto the rows, 68 with the filter, 25 with the proximal curvature 1e4, 21
    // with the QPs at 1e-7.
    assert_every_step_solved_within(&run, 40);
    // Each QP starts from the last QP's multipliers (also across steps): 1903 interior-point
    // iterations for 562 QPs (3.4 a QP) against 5410 (9.6) from Mehrotra's start every time.
    let qps: usize = run.records.iter().map(|r| r.report.iterations).sum();
    let ipm: u32 = run.records.iter().map(|r| r.report.qp_iterations).sum();
    assert!(
        ipm as usize <= 6 * qps,
        "{ipm} interior-point iterations, {qps} QPs"
    );
}

#[test]
fn approach_a_n30_q15_rk4_model_converges() {
    let s = Settings {
        q: Q15,
        horizon: 30,
        integrator: Integrator::Rk4,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    let since = run.converged_since(CONVERGENCE_TOL);
    assert!(since.is_some_and(|t| t < 30.0), "{}", describe(&run));
    assert!(!run.any_fallback());
    // Dense in time: the swept rows constrain the path between the nodes (with the node-only
    // constraint and no margin the plant dipped 0.06 mm into the circle).
    assert!(run.min_plant_clearance() >= 0.0, "{}", describe(&run));
}

/// A, N = 20, Q = diag(15, 0, 15, 0) with the RK4 model: with the paper's node-only constraint
/// and no margin (`swept_clearance = false`, `clearance_margin = 0`) the plant dips 1.5 mm into
/// the circle between two nodes at t = 2.4 s; the default swept rows keep its dense clearance >= 0.
#[test]
fn approach_a_n20_q15_rk4_keeps_clear_between_the_nodes() {
    let s = Settings {
        q: Q15,
        horizon: 20,
        integrator: Integrator::Rk4,
        ..untimed()
    };
    assert!(s.swept_clearance);
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert_converges_clear(&run);
    // The plans keep clear along the whole predicted path, and report the true clearance d - r.
    for r in &run.records {
        assert!(
            r.report.predicted_clearance >= -1e-4,
            "t = {}: {:?}",
            r.t,
            r.report
        );
    }
    // The paper's node-only OCP without the margin cuts into the circle between two nodes.
    let node_only = Settings {
        swept_clearance: false,
        clearance_margin: 0.0,
        ..s
    };
    let run = closed_loop::run(&node_only, paper_x0(), 30.0).unwrap();
    assert!(run.min_plant_clearance() < 0.0, "{}", describe(&run));
}

#[test]
fn approach_a_papers_weights_do_not_converge_and_stay_near_the_top() {
    let s = untimed();
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert!(
        run.converged_since(CONVERGENCE_TOL).is_none(),
        "{}",
        describe(&run)
    );
    // Never even close: postponing the swing is the optimum of every finite-horizon OCP.
    for r in &run.records {
        assert!(
            wrapped_error(&r.x, s.target) > 1.0,
            "t = {}: {:?}",
            r.t,
            r.x
        );
        // Link 1 stays in the upper half plane.
        assert!(r.x[0].sin() > 0.5, "t = {}: {:?}", r.t, r.x);
    }
    // And the controller says it solved those OCPs: not a solver failure.
    let solved = steps_with(&run, SolveStatus::Solved);
    assert!(solved >= 290, "{solved} of 300 solved");
    assert!(!run.any_fallback());
    assert!(run.min_plant_clearance() >= 0.0);
}

/// A, N = 30, the paper's weights: no convergence (DESIGN.md section 2), but the arm must stay
/// clear. With the exact-Hessian SQP one warm start once ran into a plan with speed and obstacle
/// slacks that the line search could not leave; shifted step after step, it took the arm through
/// the obstacle (-0.40 m). Such a plan is no longer kept as the warm start.
#[test]
fn approach_a_n30_papers_weights_stays_clear() {
    let s = Settings {
        horizon: 30,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert!(run.min_plant_clearance() >= 0.0, "{}", describe(&run));
    assert!(!run.any_fallback(), "{}", describe(&run));
    let infeasible = steps_with(&run, SolveStatus::Infeasible);
    assert!(
        infeasible <= 3,
        "{infeasible} infeasible steps: {}",
        describe(&run)
    );
}

#[test]
fn approach_b_n10_eps001_is_infeasible_at_t0() {
    let s = Settings {
        approach: Approach::B,
        horizon: 10,
        epsilon: 0.01,
        ..untimed()
    };
    let mut c = Nmpc::new(s.clone()).unwrap();
    let cfg = ClosedLoopConfig::matching(&s, 1.0);
    let run = closed_loop::run_with(&mut c, paper_x0(), &cfg).unwrap();
    let first = &run.records[0].report;
    assert_eq!(first.status, SolveStatus::Infeasible, "{first:?}");
    assert!(first.slack.is_some());
    assert!(run.min_plant_clearance() >= 0.0);
}

/// B, N = 10, eps = 0.01, paper Q over 30 s: infeasible at first, the elastic SQP swings down and
/// its terminal constraint becomes feasible on the way. With the active rows' curvature and the
/// mirrored blocks applied in elastic mode 274 of the 300 steps ended Infeasible (cost 97 000).
/// While a stalled plan with the terminal slack was kept as the next warm start, the count
/// depended on any change of the SQP's iterates (20 to 180 steps for equally valid variants; 111
/// with the shifted multipliers, the arm parked short of the region at 100 SQP iterations per
/// step until a failed QP forced a fresh plan); dropped like the other stalled plans with slack,
/// 16.
#[test]
fn approach_b_n10_eps001_swings_down_and_reaches_its_terminal_region() {
    let s = Settings {
        approach: Approach::B,
        horizon: 10,
        epsilon: 0.01,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    let infeasible = steps_with(&run, SolveStatus::Infeasible);
    assert!(
        infeasible <= 40,
        "{infeasible} infeasible steps: {}",
        describe(&run)
    );
    let x = run.final_state;
    assert!(wrapped_error(&x, s.target) < 0.15, "{}", describe(&run));
    assert!(run.min_plant_clearance() >= 0.0, "{}", describe(&run));
}

/// B, N = 20, eps = 0.01, Q = diag(15, 0, 15, 0) (bench_peer's B20eps001): the terminal region is
/// out of reach on some steps. The obstacle and speed slacks are priced far above the terminal
/// slack, so the plant never touches the obstacle (it went through it, -0.38 m, when all slacks
/// had one price) and no converged step trades an obstacle slack for terminal progress.
#[test]
fn approach_b_n20_eps001_keeps_clear_of_the_obstacle() {
    let s = Settings {
        approach: Approach::B,
        horizon: 20,
        epsilon: 0.01,
        q: Q15,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert!(run.min_plant_clearance() >= 0.0, "{}", describe(&run));
    let converged = |r: &&StepRecord| {
        matches!(
            r.report.stop,
            StopReason::Converged | StopReason::ReducedAccuracy
        )
    };
    for r in run.records.iter().filter(converged) {
        // (A speed slack can be forced: at high speed the Euler model's first nodes cannot obey
        // the limit from the accurate plant's measurement with bounded torques.)
        if let Some(slack) = r.report.slack {
            assert_ne!(
                slack.family,
                ConstraintFamily::Obstacle,
                "t = {}: {:?}",
                r.t,
                r.report
            );
        }
        assert!(r.report.predicted_clearance > -1e-4, "{:?}", r.report);
    }
    assert!(run.records.iter().filter(converged).count() > 250);
}

/// The closed loops of bench_peer's B20eps001 (Q = diag(15, 0, 15, 0)) and B20eps001Q1 (the
/// paper's Q) reach CasADi + IPOPT's outcome on the same OCPs: converged at 9.6 s and 29.9 s, clear
/// of the obstacle (IPOPT >= 0.297 m). They stayed at the top before (a local minimum of the
/// elastic OCP that the warm start kept), reporting slack 2.25 for 75 and 295 steps. Both run
/// 30 s, as bench_peer does: with the paper's weak Q the ring-down only just enters the 0.05 ball
/// before the end (and ours leaves it again between 30 and 35 s).
#[test]
fn approach_b_n20_eps001_converges_like_the_ipopt_peer() {
    for (q, ipopt_converged_at, duration) in [(Q15, 9.6, 30.0), ([1.0, 0.0, 1.0, 0.0], 29.9, 30.0)]
    {
        let s = Settings {
            approach: Approach::B,
            horizon: 20,
            epsilon: 0.01,
            q,
            ..untimed()
        };
        let run = closed_loop::run(&s, paper_x0(), duration).unwrap();
        let since = run.converged_since(CONVERGENCE_TOL);
        assert!(
            since.is_some_and(|t| (t - ipopt_converged_at).abs() <= 0.5),
            "q = {q:?}: {}",
            describe(&run)
        );
        assert!(run.min_plant_clearance() >= 0.25, "{}", describe(&run));
        assert!(!run.any_fallback(), "{}", describe(&run));
        let infeasible = steps_with(&run, SolveStatus::Infeasible);
        // IPOPT: 4 and 1 infeasible steps.
        assert!(infeasible <= 8, "{infeasible} infeasible steps");
        if q == Q15 {
            // The terminal cone's curvature convexifies the Lagrangian's Hessian on the plans
            // pressed against the terminal region and in warm elastic steps: no warm step
            // converges slowly or runs to the iteration limit.
            let warm = run.records[1..].iter().map(|r| r.report.iterations);
            let (most, total) = (warm.clone().max(), warm.sum::<usize>());
            assert!(
                most.is_some_and(|m| m <= 60) && total <= 600,
                "warm steps: at most {most:?}, {total} SQP iterations"
            );
        }
    }
}

#[test]
fn real_time_iteration_converges_clear_of_the_obstacle() {
    let s = Settings {
        q: Q15,
        mode: Mode::Rti,
        ..untimed()
    };
    let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
    assert_converges_clear(&run);
    assert!(run.records[1..].iter().all(|r| r.report.iterations == 1));
}

/// A Jacobi master applies every command one step late. Without compensation the closed loop
/// fails (it never settles; with the old `d^2 - r^2` obstacle rows it even hit the obstacle);
/// planning from the predicted state restores the Gauss-Seidel behaviour.
#[test]
fn delay_compensation_fixes_the_jacobi_delay() {
    let s = Settings {
        q: Q15,
        ..untimed()
    };
    let mut cfg = ClosedLoopConfig::matching(&s, 30.0);
    cfg.jacobi = true;
    let mut plain = Nmpc::new(s.clone()).unwrap();
    let late = closed_loop::run_with(&mut plain, paper_x0(), &cfg).unwrap();
    assert!(
        late.converged_since(CONVERGENCE_TOL).is_none() || late.min_plant_clearance() < 0.0,
        "{}",
        describe(&late)
    );

    let compensated_settings = Settings {
        delay_compensation: true,
        ..s
    };
    let mut compensated = Nmpc::new(compensated_settings).unwrap();
    let run = closed_loop::run_with(&mut compensated, paper_x0(), &cfg).unwrap();
    assert_converges_clear(&run);
}
