//! The Riccati QP backend in the controller: the `qp_solver` setting, and closed loops with it
//! against Clarabel's (same outcome, closed-loop cost within 1 %). The QP-level comparison on the
//! SQP's QPs is in `src/qp/riccati.rs`'s tests.

use std::f64::consts::FRAC_PI_2;

use arm_nmpc::closed_loop::{self, CONVERGENCE_TOL};
use arm_nmpc::{Approach, Mode, Nmpc, QpBackend, Settings, SolveStatus, State};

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
