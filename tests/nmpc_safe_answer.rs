//! The safe answer of a step whose solve ends unsafe (`arm_nmpc::safety`): problems of the
//! reliability Monte Carlo (seed 2024) whose plant entered an obstacle that an offline OCP shows
//! avoidable (`scripts/min_time.py classify`), run as the FMU campaign runs them
//! (`scripts/campaigns/monte_carlo.toml`: the FMU's defaults, the paper's limits and input cost,
//! 100 SQP iterations) in the Rust closed loop with the accurate plant. The plant must stay clear,
//! the solves that ended unsafe stay reported as infeasible, and the safe answer's work stays
//! bounded.
//!
//! `AVOID_TRACE=<id,id,...>` prints those problems' loops step by step.

use arm_nmpc::closed_loop::{self, ClosedLoopConfig, ClosedLoopRun};
use arm_nmpc::monte_carlo::problem;
use arm_nmpc::safety::SAFETY_ITERATIONS;
use arm_nmpc::settings::InputCost;
use arm_nmpc::{Fallback, Nmpc, Settings, SolveStatus, State};

/// Simulated seconds per problem (the campaign's `stop_time`).
const SECONDS: f64 = 8.0;

/// Problem `id` with the campaign's controller settings.
fn campaign_problem(id: usize) -> (Settings, State) {
    let p = problem(2024, id);
    let m = &p.settings;
    let mut s = Settings::fmu_default();
    s.arm.convention = m.arm.convention;
    s.approach = m.approach;
    s.integrator = m.integrator;
    s.horizon = m.horizon;
    s.epsilon = m.epsilon;
    s.q = m.q;
    s.target = m.target;
    s.obstacles = m.obstacles.clone();
    s.input_cost = InputCost::Paper;
    s.solver.max_iterations = 100;
    s.solver.time_limit = 0.0;
    (s.validated().expect("valid settings"), p.x0)
}

fn run(id: usize) -> (Settings, ClosedLoopRun) {
    let (s, x0) = campaign_problem(id);
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let run =
        closed_loop::run_with(&mut nmpc, x0, &ClosedLoopConfig::matching(&s, SECONDS)).unwrap();
    (s, run)
}

/// Problems 22 (approach B, RK4, N = 28: the last safe plan carries the arm past the obstacle
/// while the solves end infeasible) and 90 (approach A, Euler, N = 11: braking crept into the
/// obstacle) entered the obstacle (-0.149 m, -0.069 m) before the safe answer.
#[test]
fn formerly_avoidable_collisions_stay_clear() {
    for id in [22, 90] {
        let (s, run) = run(id);
        let clearance = run.min_plant_clearance();
        assert!(
            clearance >= 0.0,
            "problem {id}: plant clearance {clearance:.4} m"
        );
        let mut safe_answers = 0;
        for (k, r) in run.records.iter().enumerate() {
            let Some(f) = r.report.fallback else {
                continue;
            };
            if let Fallback::SafePlan { age } = f {
                assert!(
                    age >= 1 && age < s.horizon,
                    "problem {id} step {k}: age {age}"
                );
            }
            if let Fallback::SafetySolve { iterations } = f {
                assert!(
                    iterations <= SAFETY_ITERATIONS,
                    "problem {id} step {k}: {iterations} safety iterations"
                );
            }
            if matches!(f, Fallback::SafePlan { .. } | Fallback::SafetySolve { .. }) {
                safe_answers += 1;
                // The solve's own outcome is still reported: it did not converge to a safe plan.
                assert!(
                    matches!(
                        r.report.status,
                        SolveStatus::Infeasible | SolveStatus::Inexact
                    ),
                    "problem {id} step {k}: {:?}",
                    r.report
                );
            }
            for j in 0..2 {
                assert!(
                    r.u[j].abs() <= s.u_max[j],
                    "problem {id} step {k}: u {:?}",
                    r.u
                );
            }
        }
        assert!(
            safe_answers > 0,
            "problem {id}: no step needed the safe answer"
        );
    }
}

/// Two runs of a problem whose steps use the safe answer give the same loop bit for bit.
#[test]
fn the_safe_answer_is_deterministic() {
    let (_, a) = run(90);
    let (_, b) = run(90);
    for (ra, rb) in a.records.iter().zip(&b.records) {
        assert_eq!(ra.x, rb.x);
        assert_eq!(ra.u, rb.u);
        assert_eq!(ra.report.fallback, rb.report.fallback);
    }
}

#[test]
fn trace_when_asked() {
    let Ok(ids) = std::env::var("AVOID_TRACE") else {
        return;
    };
    for id in ids
        .split(',')
        .map(|v| v.trim().parse::<usize>().expect("problem id"))
    {
        let (_, run) = run(id);
        eprintln!(
            "problem {id}: plant clearance {:.4} m",
            run.min_plant_clearance()
        );
        for (k, r) in run.records.iter().enumerate() {
            let rep = &r.report;
            eprintln!(
                "k {k:3} x [{:6.2} {:5.2} {:6.2} {:5.2}] u [{:6.2} {:6.2}] {:?} {:?} it {:3} \
                 cold {} {:?} slack {:?} pred {:.3} plant {:.4}",
                r.x[0],
                r.x[1],
                r.x[2],
                r.x[3],
                r.u[0],
                r.u[1],
                rep.status,
                rep.stop,
                rep.iterations,
                u8::from(rep.cold_start),
                rep.fallback,
                rep.slack.map(|w| (w.family, w.value, w.node)),
                rep.predicted_clearance,
                r.plant_min_clearance
            );
        }
    }
}
