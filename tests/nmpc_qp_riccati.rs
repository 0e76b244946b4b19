//! The Riccati QP backend in the controller: the `qp_solver` setting, and closed loops with it
//! against Clarabel's (same outcome, closed-loop cost within 1 %), and the QP-level comparison on
//! the SQP's QPs along closed loops (Riccati against Clarabel at its most accurate).

use std::cell::RefCell;
use std::f64::consts::FRAC_PI_2;

use arm_model::Convention;
use arm_nmpc::closed_loop::{self, CONVERGENCE_TOL};
use arm_nmpc::ocp::{OBSTACLE, Ocp, SPEED};
use arm_nmpc::qp::clarabel_qp::ClarabelOptions;
use arm_nmpc::qp::flat::FlatLayout;
use arm_nmpc::qp::flat::FlatQp;
use arm_nmpc::qp::stage::StageQp;
use arm_nmpc::qp::{ClarabelQp, QpData, QpOutcome, QpSolver, QpStatus, RiccatiQp};
use arm_nmpc::{
    Approach, Integrator, Mode, Nmpc, NmpcError, QpBackend, Settings, SolveStatus, State,
};

fn paper_x0() -> State {
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

fn untimed(backend: QpBackend) -> Settings {
    let mut s = Settings {
        q: [15.0, 0.0, 15.0, 0.0],
        ..Settings::default()
    };
    s.solver.time_limit = 1e6;
    s.solver.qp_solver = backend;
    s
}

/// Approach B's terminal cone is a second-order cone on the last stage, which the Riccati solver
/// handles: alone and as Auto (with Clarabel as its fallback), the first step of B N = 20
/// eps = 0.01 Q15 gives the same input as Clarabel's.
#[test]
fn riccati_solves_approach_b_like_clarabel() {
    let mut inputs = Vec::new();
    for backend in [QpBackend::Riccati, QpBackend::Auto, QpBackend::Clarabel] {
        let mut s = untimed(backend);
        s.approach = Approach::B;
        s.epsilon = 0.01;
        s.q = [15.0, 0.0, 15.0, 0.0];
        let mut c = Nmpc::new(s).unwrap();
        let r = c.step(&paper_x0(), &arm_nmpc::Input::zeros()).unwrap();
        assert_eq!(r.status, SolveStatus::Solved, "{backend:?}: {r:?}");
        inputs.push(r.u);
    }
    for u in &inputs[..2] {
        assert!((u - inputs[2]).amax() <= 1e-4, "{inputs:?}");
    }
}

#[test]
fn backend_names_and_indices_round_trip() {
    for b in [QpBackend::Auto, QpBackend::Clarabel, QpBackend::Riccati] {
        assert_eq!(QpBackend::from_index(b.index()), Some(b));
    }
    assert_eq!(QpBackend::parse("riccati"), Some(QpBackend::Riccati));
    assert_eq!(QpBackend::parse("ipopt"), None);
    assert_eq!(QpBackend::from_index(3), None);
    assert_eq!(Settings::default().solver.qp_solver, QpBackend::Auto);
}

/// A N = 20 Q15 for 30 s, SQP and RTI: Riccati converges like Clarabel, clear of the obstacle, at
/// a closed-loop cost within 1 %, without a failed step.
#[test]
fn closed_loop_with_riccati_matches_clarabel() {
    for mode in [Mode::Sqp, Mode::Rti] {
        let mut runs = Vec::new();
        for backend in [QpBackend::Clarabel, QpBackend::Riccati] {
            let s = Settings {
                mode,
                ..untimed(backend)
            };
            let run = closed_loop::run(&s, paper_x0(), 30.0).unwrap();
            let since = run.converged_since(CONVERGENCE_TOL);
            let cost = run.closed_loop_cost(&s.q, &s.r);
            let failed = run
                .records
                .iter()
                .filter(|r| r.report.status == SolveStatus::Failed)
                .count();
            eprintln!(
                "{mode:?} {backend:?}: converged since {since:?}, cost {cost:.3}, min clearance \
                 {:.4}, failed {failed}",
                run.min_plant_clearance()
            );
            assert!(since.is_some_and(|t| t < 30.0), "{mode:?} {backend:?}");
            assert!(run.min_plant_clearance() >= 0.0, "{mode:?} {backend:?}");
            assert_eq!(failed, 0, "{mode:?} {backend:?}");
            runs.push(cost);
        }
        let (c, r) = (runs[0], runs[1]);
        assert!(
            (c - r).abs() <= 0.01 * c,
            "{mode:?}: cost {r} vs Clarabel's {c}"
        );
    }
}

// The QP-level comparison of the Riccati solver with Clarabel on the SQP's QPs along closed loops.

/// Largest disagreements of Riccati with Clarabel over the QPs of a closed loop.
#[derive(Debug, Default, Clone)]
struct Agreement {
    qps: usize,
    status_mismatch: usize,
    /// Status mismatches where the Riccati solver did not fail.
    status_mismatch_solved: usize,
    primal: f64,
    dual: f64,
    /// QPs with a multiplier off by more than 1e-5 (relative to max(1, |y_i|)).
    dual_over: usize,
    /// QPs with a primal off by more than 1e-6 (relative to max(1, |z|_inf)).
    primal_over: usize,
    objective: f64,
    /// QPs whose (Clarabel) solution has an active input bound, speed and obstacle row, and
    /// a positive slack.
    active: [usize; 4],
    riccati_iterations: u64,
    clarabel_iterations: u64,
    riccati_failed: usize,
}

thread_local! {
    static AGREEMENT: RefCell<Agreement> = RefCell::new(Agreement::default());
    static LAYOUT: RefCell<Option<FlatLayout>> = const { RefCell::new(None) };
}

fn objective(qp: &QpData, z: &[f64]) -> f64 {
    let p = &qp.p;
    let mut f = 0.0;
    for j in 0..qp.n() {
        f += qp.q[j] * z[j];
        for k in p.colptr[j]..p.colptr[j + 1] {
            let i = p.rowval[k];
            let w = if i == j { 0.5 } else { 1.0 };
            f += w * p.nzval[k] * z[i] * z[j];
        }
    }
    f
}

/// Solves with both, compares, hands on Clarabel's solution (the loop follows Clarabel).
struct Both {
    c: ClarabelQp,
    r: RiccatiQp,
}

impl QpSolver for Both {
    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        let oc = self.c.solve(qp);
        let or = self.r.solve(qp);
        let l = LAYOUT.with(|l| l.borrow().clone().unwrap());
        AGREEMENT.with(|a| {
            let mut a = a.borrow_mut();
            a.qps += 1;
            a.clarabel_iterations += u64::from(oc.iterations);
            a.riccati_iterations += u64::from(or.iterations);
            if oc.status != or.status {
                a.status_mismatch += 1;
                if or.status != QpStatus::Failed {
                    a.status_mismatch_solved += 1;
                }
            }
            if or.status == QpStatus::Failed {
                a.riccati_failed += 1;
            }
            if oc.status == QpStatus::Failed || or.status == QpStatus::Failed {
                return;
            }
            let (zc, zr) = (self.c.primal(), self.r.primal());
            let (yc, yr) = (self.c.dual(), self.r.dual());
            let zs = zc.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let e = zc
                .iter()
                .zip(zr)
                .fold(0.0f64, |m, (c, r)| m.max((c - r).abs()));
            a.primal = a.primal.max(e / zs);
            if e / zs > 1e-6 {
                a.primal_over += 1;
            }
            // Each multiplier relative to its own size (the slack bounds' are ~1e6).
            let e = yc
                .iter()
                .zip(yr)
                .fold(0.0f64, |m, (c, r)| m.max((c - r).abs() / c.abs().max(1.0)));
            a.dual = a.dual.max(e);
            if e > 1e-5 {
                a.dual_over += 1;
            }
            let (fc, fr) = (objective(qp, zc), objective(qp, zr));
            let eo = (fc - fr).abs() / fc.abs().max(1.0);
            a.objective = a.objective.max(eo);
            let act = |r0: usize, r1: usize| yc[r0..r1].iter().any(|v| *v > 1e-6);
            if act(l.row_box[0], l.row_fam[SPEED][0]) {
                a.active[0] += 1;
            }
            if act(l.row_fam[SPEED][0], l.row_fam[OBSTACLE][0]) {
                a.active[1] += 1;
            }
            if act(l.row_fam[OBSTACLE][0], l.row_sl) {
                a.active[2] += 1;
            }
            if zc[l.n_w..l.cols].iter().any(|v| *v > 1e-6) {
                a.active[3] += 1;
            }
        });
        oc
    }
    fn primal(&self) -> &[f64] {
        self.c.primal()
    }
    fn dual(&self) -> &[f64] {
        self.c.dual()
    }
}

fn both(sqp: &StageQp) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
    Ok(Box::new(Both {
        // The reference at its most accurate.
        c: ClarabelQp::with_options(
            FlatQp::new(sqp).qp(),
            ClarabelOptions {
                iterative_refinement: true,
                tolerance: 1e-11,
                ..ClarabelOptions::default()
            },
        )?,
        r: RiccatiQp::new(sqp)?,
    }))
}

fn compare_closed_loop(s: &Settings, x0: State, duration: f64) -> Agreement {
    AGREEMENT.with(|a| *a.borrow_mut() = Agreement::default());
    LAYOUT.with(|l| *l.borrow_mut() = Some(Ocp::new(s).flat_layout().clone()));
    let mut nmpc = Nmpc::with_qp_factory(s.clone(), both).unwrap();
    // The tracking solves' QPs are compared; the safety solves' would add their own.
    nmpc.set_safe_answer(false);
    let config = closed_loop::ClosedLoopConfig::matching(s, duration);
    closed_loop::run_with(&mut nmpc, x0, &config).unwrap();
    AGREEMENT.with(|a| a.borrow().clone())
}

/// The paper's start: both links straight up, at rest.
fn top() -> State {
    use std::f64::consts::FRAC_PI_2;
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

fn paper_a(horizon: usize, integrator: Integrator, convention: Convention) -> Settings {
    let mut s = Settings {
        horizon,
        integrator,
        q: [15.0, 0.0, 15.0, 0.0],
        ..Settings::default()
    };
    s.arm.convention = convention;
    s.solver.time_limit = 1e6;
    s
}

fn check(name: &str, a: &Agreement, slack_active: bool) {
    eprintln!("{name}: {a:?}");
    assert!(a.qps > 20, "{name}: {a:?}");
    if slack_active {
        // With a positive slack the multipliers of its rows are rho = 1e6 and W = lambda / s
        // spans 1e20 early: the recursion loses the dual residual before the gap closes on
        // a few QPs (Failed; the Auto backend repeats those with Clarabel), and Clarabel's own
        // complementarity is only ~1e-5 there, so only the objective is compared.
        assert!(a.status_mismatch * 100 <= a.qps, "{name}: {a:?}");
        assert!(a.objective <= 1e-8, "{name}: {a:?}");
        return;
    }
    // The same status on every QP, but for rare failures of the recursion, which the Auto
    // backend repeats with Clarabel (1 of the 368 QPs of the N = 30 RK4 relative loop, one
    // of the first QPs of a step, with the shifted multipliers in its Hessian).
    assert_eq!(a.status_mismatch_solved, 0, "{name}: {a:?}");
    assert!(a.riccati_failed * 100 <= a.qps, "{name}: {a:?}");
    // A few QPs are nearly degenerate: the convexified Hessian is flat up to the 1e-6
    // regularisation along some directions, so an objective within 1e-8 leaves the primal
    // (and the multipliers) free to ~1e-5. Since the first QP of each step has the
    // Lagrangian's Hessian at the shifted multipliers there are more of them: the relative
    // loop below parks near the top (the plan postpones its swing), each step takes 10 SQP
    // iterations instead of 4, and 22 of its 557 QPs part by more than 1e-6 (at most 5.1e-5).
    assert!(a.primal <= 1e-4, "{name}: {a:?}");
    assert!(a.primal_over * 20 <= a.qps, "{name}: {a:?}");
    // The swept row of interval k at tau = 1 and the node row of k + 1 are nearly dependent
    // (with Euler they differ by the margin and the 1/2 dt^2 qdd term): where both are active
    // the split of their multipliers is ill-determined (2.4e-3 relative on 2 of 821 QPs).
    // The active rows' proximal curvature (1e4 per unit row, `Ocp::augment_active`) makes the
    // augmented blocks stiffer: 5 of 257 QPs part by more than 1e-5 (at most 3.1e-4) on the
    // first closed loop below; with the shifted multipliers in the first QPs' Hessians, 46 of
    // the parked relative loop's 557 (at most 1.6e-3).
    assert!(a.dual <= 1e-2, "{name}: {a:?}");
    assert!(a.dual_over * 10 <= a.qps, "{name}: {a:?}");
    // Primal feasibility is asked to 1e-8 and multipliers reach 1e3 here: the objectives may
    // part by ~1e-5 absolute (measured 1.2e-8 relative with the swept-clearance rows, N = 20).
    assert!(a.objective <= 1e-7, "{name}: {a:?}");
}

/// The SQP's QPs along closed loops of approach A (6 s each): Riccati against Clarabel at
/// tolerance 1e-11 with iterative refinement.
#[test]
fn agrees_with_clarabel_on_the_papers_first_ocp() {
    let top = top();
    // Faster than omega_max = 5 at the start: the speed slack of node 1 is active.
    let spinning = State::new(
        std::f64::consts::FRAC_PI_2,
        6.5,
        std::f64::consts::FRAC_PI_2,
        0.0,
    );
    let mut active = [0usize; 4];
    for (n, integrator, convention, x0) in [
        (10, Integrator::Euler, Convention::Absolute, top),
        (20, Integrator::Euler, Convention::Absolute, top),
        (30, Integrator::Euler, Convention::Absolute, top),
        (20, Integrator::Rk4, Convention::Absolute, top),
        (20, Integrator::Euler, Convention::Relative, top),
        (30, Integrator::Rk4, Convention::Relative, top),
        (20, Integrator::Euler, Convention::Absolute, spinning),
    ] {
        let s = paper_a(n, integrator, convention);
        let a = compare_closed_loop(&s, x0, 6.0);
        let name = format!(
            "N {n} {integrator:?} {convention:?} from {:?}",
            x0.as_slice()
        );
        check(&name, &a, x0 == spinning);
        for i in 0..4 {
            active[i] += a.active[i];
        }
    }
    // Input bounds, speeds, obstacles and slacks were all active in some QPs.
    assert!(active.iter().all(|&k| k > 0), "{active:?}");
}

/// Approach B's QPs (the terminal region a second-order cone) along closed loops (6 s each,
/// the loop following Clarabel): Riccati against Clarabel at 1e-11. Clarabel reports reduced
/// accuracy on most of them at that tolerance, so the statuses are not compared; the
/// objectives are. B's elastic QPs have slacks at 1e6 per unit: as in approach A, the
/// recursion loses the dual residual on some of those (Failed; the Auto backend repeats them
/// with Clarabel).
#[test]
fn agrees_with_clarabel_on_approach_b() {
    // (N, eps, Q, most failed QPs in %, most interior-point iterations relative to
    // Clarabel's in %): the paper-Q loops spend most QPs in elastic mode, where the
    // recursion is slow (the Auto backend hands a QP to Clarabel after 50 iterations).
    for (n, eps, q, most_failed, most_iterations) in [
        (20, 0.01, 15.0, 1, 150),
        (10, 0.01, 1.0, 8, 300),
        (20, 0.1, 1.0, 7, 300),
    ] {
        let mut s = Settings {
            approach: Approach::B,
            horizon: n,
            epsilon: eps,
            q: [q, 0.0, q, 0.0],
            ..Settings::default()
        };
        s.solver.time_limit = 1e6;
        let a = compare_closed_loop(&s, top(), 6.0);
        let name = format!("B N {n} eps {eps} Q {q}");
        eprintln!("{name}: {a:?}");
        assert!(a.qps > 100, "{name}: {a:?}");
        // Within the reduced accuracy (1e-6 of 1/2 z'Pz, where a QP ends with an active cone's
        // iterate on its boundary): measured 5.8e-8, 1.1e-7, 4.0e-6.
        assert!(a.objective <= 1e-5, "{name}: {a:?}");
        assert!(
            a.riccati_failed * 100 <= most_failed * a.qps,
            "{name}: {a:?}"
        );
        assert!(
            a.riccati_iterations * 100 <= most_iterations * a.clarabel_iterations,
            "{name}: {a:?}"
        );
    }
}
