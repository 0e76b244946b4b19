//! Solver robustness: a seeded Monte Carlo of closed loops (`arm_nmpc::closed_loop`, accurate RK4
//! plant with dense clearance) over random problems: start states within the limits, one or two
//! obstacles at random positions and radii, random goals, both conventions, approach A (random N
//! and weights) and approach B (random epsilon and N), Euler or RK4 prediction, a 0.5 s solve time
//! limit. Every problem is kept only if the initial-guess planner finds a collision-free path from
//! the start to the goal (`guess::plan`: `path_found`, start not in collision) and both ends have
//! clearance.
//!
//! Asserted on every step: a status (and a fallback exactly on status 3); a finite command within
//! the limits; no NaN in cost, terminal error, predicted clearance or violation unless status 3;
//! the solve time within the time limit plus a slack (one SQP iteration after the check, and the
//! planner on cold starts); a step reported as solved (0) has no active slack and no constraint
//! violation; and no collision deeper than `COLLISION_TOL` in the plant on any step whose status
//! was 0 or 1, unless the controller announced trouble (status 2/3) on this or the previous step.
//! The distribution of outcomes goes to `target/results/reliability/monte_carlo_<n>.txt`. The
//! problems come from `arm_nmpc::monte_carlo`; `RELIABILITY_MC_EMIT` writes them as JSON for
//! `scripts/campaigns/monte_carlo.toml`, which runs them through the FMUs with the same assertions.
//!
//! `RELIABILITY_MC_PROBLEMS` (default 60, about 3 min; 500 take about 25 min on 2 shared cores), `RELIABILITY_MC_SECONDS` (simulated seconds per
//! problem, default 8), `RELIABILITY_MC_THREADS` (default 2), `RELIABILITY_SEED`.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use arm_nmpc::closed_loop::{self, ClosedLoopConfig, ClosedLoopRun};
use arm_nmpc::monte_carlo::{Problem, TIME_LIMIT, problem};
use arm_nmpc::{Nmpc, SolveStatus};
use reliability_support::{env_usize, write_result};

/// Allowed overrun of the time limit: the limit is checked between SQP iterations, and the
/// initial-guess planner of a cold start runs before the first check.
const TIME_SLACK: f64 = 0.25;
/// Deepest plant penetration tolerated on a step reported 0/1 [m]: none, up to rounding. The swept
/// rows constrain the second-order path of the held input, which leaves the plant's by O(dt^3);
/// the margin ramp on the applied interval covers that (without it: 14 of 40 000 steps, at most
/// 4.8 mm deep, in the 500-problem run).
const COLLISION_TOL: f64 = 1e-4;

/// Outcome counts over all problems.
#[derive(Debug, Default)]
struct Tally {
    problems: usize,
    converged: usize,
    steps: usize,
    by_status: [usize; 4],
    fallbacks: usize,
    cold_starts: usize,
    inexact_with_slack: usize,
    time_limit_hits: usize,
    max_solve_time: f64,
    solve_times: Vec<f64>,
    /// min plant clearance per problem
    min_clearances: Vec<f64>,
    /// (problem, step, clearance, status) of every plant penetration below -1e-6
    penetrations: Vec<(usize, usize, f64, i32)>,
    violations: Vec<String>,
    /// Plant collisions deeper than COLLISION_TOL on steps reported 0/1 (bug C2): kept apart so
    /// that the CI test asserts everything else and the ignored test asserts these.
    silent_collisions: Vec<String>,
    /// Steps reported 1 (inexact) whose applied plan itself predicts a collision deeper than
    /// COLLISION_TOL at a node (bug C3): the status does not say the OCP could not be kept clear.
    inexact_predicting_collision: Vec<String>,
    by_convention_approach: [[usize; 2]; 2],
    /// |x - x_target| (angles wrapped) at the end of each problem
    final_errors: Vec<f64>,
    /// problems that end at rest (|omega| < 0.05 rad/s) but not converged
    settled_off_target: usize,
}

fn check_run(p: &Problem, run: &ClosedLoopRun, tally: &mut Tally) {
    let s = &p.settings;
    let mut previous_status = 0;
    tally.problems += 1;
    tally.by_convention_approach[s.arm.convention.index() as usize][s.approach.index() as usize] +=
        1;
    if run.converged_since(closed_loop::CONVERGENCE_TOL).is_some() {
        tally.converged += 1;
    }
    tally.min_clearances.push(run.min_plant_clearance());
    let e_end = arm_nmpc::controller::wrapped_error(&run.final_state, s.target);
    tally.final_errors.push(e_end);
    let at_rest = run.final_state[1].abs() < 0.05 && run.final_state[3].abs() < 0.05;
    if at_rest && e_end >= closed_loop::CONVERGENCE_TOL {
        tally.settled_off_target += 1;
    }
    for (k, rec) in run.records.iter().enumerate() {
        let r = &rec.report;
        let code = r.status.code();
        tally.steps += 1;
        tally.by_status[code as usize] += 1;
        tally.solve_times.push(r.solve_time);
        tally.max_solve_time = tally.max_solve_time.max(r.solve_time);
        tally.cold_starts += usize::from(r.cold_start);
        if r.fallback.is_some() {
            tally.fallbacks += 1;
        }
        if r.status == SolveStatus::Inexact && r.slack.is_some() {
            tally.inexact_with_slack += 1;
        }
        if r.stop == arm_nmpc::StopReason::TimeLimit {
            tally.time_limit_hits += 1;
        }
        let mut bad = |what: String| {
            tally.violations.push(format!(
                "{} step {k} (t = {:.1}): {what}",
                p.describe(),
                rec.t
            ));
        };
        if !r.fallback_is_consistent() {
            bad(format!("status {code} with fallback {:?}", r.fallback));
        }
        if !(r.u.iter().all(|v| v.is_finite())
            && r.u[0].abs() <= s.u_max[0]
            && r.u[1].abs() <= s.u_max[1])
        {
            bad(format!("command {:?} not finite within the limits", r.u));
        }
        if r.status != SolveStatus::Failed {
            let numbers = [
                r.cost,
                r.terminal_error,
                r.predicted_clearance,
                r.constraint_violation,
            ];
            if numbers.iter().any(|v| v.is_nan()) {
                bad(format!("NaN in a report of status {code}: {numbers:?}"));
            }
        }
        if r.solve_time.is_nan() || r.solve_time > s.solver.time_limit + TIME_SLACK {
            bad(format!(
                "solve time {:.3} s (limit {})",
                r.solve_time, s.solver.time_limit
            ));
        }
        if r.status == SolveStatus::Solved
            && (r.slack.is_some() || r.constraint_violation > 1e-3 || r.predicted_clearance < -1e-3)
        {
            bad(format!(
                "reported solved with slack {:?}, violation {:.2e}, predicted clearance {:.2e}",
                r.slack, r.constraint_violation, r.predicted_clearance
            ));
        }
        if r.status == SolveStatus::Inexact && r.predicted_clearance < -COLLISION_TOL {
            tally.inexact_predicting_collision.push(format!(
                "{} step {k} (t = {:.1}): status 1 ({:?}) applies a plan with predicted clearance \
                 {:.4} m (slack {:?}); plant clearance {:.4} m",
                p.describe(),
                rec.t,
                r.stop,
                r.predicted_clearance,
                r.slack,
                rec.plant_min_clearance
            ));
        }
        let c = rec.plant_min_clearance;
        if c.is_nan() {
            bad("plant clearance NaN".into());
        }
        if c < -1e-6 {
            tally.penetrations.push((p.id, k, c, code));
        }
        if c < -COLLISION_TOL && code < 2 && previous_status < 2 {
            tally.silent_collisions.push(format!(
                "{} step {k} (t = {:.1}): plant collides ({c:.4} m) on a step reported {code} \
                 (previous {previous_status}), predicted clearance {:.4} m, omega = ({:.2}, {:.2})",
                p.describe(),
                rec.t,
                r.predicted_clearance,
                rec.x[1],
                rec.x[3]
            ));
        }
        previous_status = code;
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// `RELIABILITY_MC_EMIT=<path>`: write problems `0..RELIABILITY_MC_PROBLEMS` of `RELIABILITY_SEED`
/// as a JSON list to `path` (`Problem::to_json`), for `scripts/campaign.py`, which runs them through
/// the FMUs; no closed loop runs here. The test binary is the one `cargo test` already built, so
/// the campaign needs no build of its own.
#[test]
fn monte_carlo_emit_problems_when_asked() {
    let Ok(path) = std::env::var("RELIABILITY_MC_EMIT") else {
        return;
    };
    let problems = env_usize("RELIABILITY_MC_PROBLEMS", 60);
    let seed = env_usize("RELIABILITY_SEED", 2024) as u64;
    let items: Vec<String> = (0..problems)
        .map(|id| format!("  {}", problem(seed, id).to_json()))
        .collect();
    std::fs::write(&path, format!("[\n{}\n]\n", items.join(",\n")))
        .unwrap_or_else(|e| panic!("RELIABILITY_MC_EMIT={path}: {e}"));
}

/// `RELIABILITY_MC_ONLY=<id>`: print one problem's closed loop step by step (for bug reports).
#[test]
fn monte_carlo_trace_one_problem_when_asked() {
    let Ok(id) = std::env::var("RELIABILITY_MC_ONLY") else {
        return;
    };
    let id: usize = id
        .parse()
        .expect("RELIABILITY_MC_ONLY must be a problem id");
    let seed = env_usize("RELIABILITY_SEED", 2024) as u64;
    let seconds = env_usize("RELIABILITY_MC_SECONDS", 8) as f64;
    let p = problem(seed, id);
    eprintln!("{}", p.describe());
    let mut nmpc = Nmpc::new(p.settings.clone()).unwrap();
    let run = closed_loop::run_with(
        &mut nmpc,
        p.x0,
        &ClosedLoopConfig::matching(&p.settings, seconds),
    )
    .unwrap();
    for (k, r) in run.records.iter().enumerate() {
        let e = arm_nmpc::controller::wrapped_error(&r.x, p.settings.target);
        eprintln!(
            "k {k:3} t {:4.1} x [{:7.3} {:6.2} {:7.3} {:6.2}] u [{:6.2} {:6.2}] status {} {:?} \
             it {:2} pred {:7.4} plant {:7.4} |e| {:.3} target {:?} {:.1} ms",
            r.t,
            r.x[0],
            r.x[1],
            r.x[2],
            r.x[3],
            r.u[0],
            r.u[1],
            r.report.status.code(),
            r.report.stop,
            r.report.iterations,
            r.report.predicted_clearance,
            r.plant_min_clearance,
            e,
            r.report.target,
            r.report.solve_time * 1e3
        );
    }
}

/// Run `problems` problems of `seed`; returns the summary and the tally.
fn monte_carlo(problems: usize, seed: u64, seconds: f64, threads: usize) -> (String, Tally) {
    let started = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let tally = Mutex::new(Tally::default());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let id = next.fetch_add(1, Ordering::Relaxed);
                    if id >= problems {
                        break;
                    }
                    let p = problem(seed, id);
                    let mut nmpc = Nmpc::new(p.settings.clone()).expect("valid settings");
                    let config = ClosedLoopConfig::matching(&p.settings, seconds);
                    let run = closed_loop::run_with(&mut nmpc, p.x0, &config)
                        .unwrap_or_else(|e| panic!("{}: step error {e}", p.describe()));
                    let mut t = Tally::default();
                    check_run(&p, &run, &mut t);
                    merge(&mut tally.lock().unwrap(), t);
                }
            });
        }
    });
    let secs = started.elapsed().as_secs_f64();
    let mut t = tally.into_inner().unwrap();
    let mut times = std::mem::take(&mut t.solve_times);
    let mut mins = t.min_clearances.clone();
    let mut errors = t.final_errors.clone();
    let reported_ok: Vec<f64> = t
        .penetrations
        .iter()
        .filter(|p| p.3 < 2)
        .map(|p| p.2)
        .collect();
    let depth = |lo: f64, hi: f64| reported_ok.iter().filter(|&&c| c < lo && c >= hi).count();
    let summary = format!(
        "Monte Carlo: {} problems x {seconds} s (seed {seed}) in {secs:.0} s on {threads} threads; \
         problems by (convention, approach) [[abs A, abs B], [rel A, rel B]] = {:?}\n\
         outcome: converged (|e| < 0.05 at the end and since) {} ({:.0} %), at rest off target {}, \
         final |e| median {:.3} / 90 % {:.3}\n\
         steps: {}; status 0 solved {}, 1 inexact {}, 2 infeasible {}, 3 failed {} (fallbacks \
         {}); status 1 with an active slack: {}; time-limit stops: {}; cold starts: {}\n\
         solve time: median {:.1} ms, 99 % {:.1} ms, max {:.1} ms (limit {TIME_LIMIT} s)\n\
         plant min clearance per problem: min {:.4} m, 1 % {:.4} m, 5 % {:.4} m, median {:.4} m\n\
         steps with plant penetration < -1e-6 m: {} in all, {} on steps reported 0/1, of which \
         depth (0, 1 mm]: {}, (1 mm, 1 cm]: {}, (1 cm, 2 cm]: {}, > 2 cm: {} (deepest {:.4} m)\n\
         silent collisions (> {COLLISION_TOL} m, status 0/1 on this and the previous step): {}\n\
         steps reported 1 whose own plan predicts a collision (> {COLLISION_TOL} m): {}\n\
         other violations of the assertions: {}",
        t.problems,
        t.by_convention_approach,
        t.converged,
        100.0 * t.converged as f64 / t.problems.max(1) as f64,
        t.settled_off_target,
        quantile(&mut errors, 0.5),
        quantile(&mut errors, 0.9),
        t.steps,
        t.by_status[0],
        t.by_status[1],
        t.by_status[2],
        t.by_status[3],
        t.fallbacks,
        t.inexact_with_slack,
        t.time_limit_hits,
        t.cold_starts,
        quantile(&mut times, 0.5) * 1e3,
        quantile(&mut times, 0.99) * 1e3,
        t.max_solve_time * 1e3,
        quantile(&mut mins, 0.0),
        quantile(&mut mins, 0.01),
        quantile(&mut mins, 0.05),
        quantile(&mut mins, 0.5),
        t.penetrations.len(),
        reported_ok.len(),
        depth(-1e-6, -1e-3),
        depth(-1e-3, -1e-2),
        depth(-1e-2, -2e-2),
        depth(-2e-2, f64::NEG_INFINITY),
        reported_ok.iter().copied().fold(0.0f64, f64::min),
        t.silent_collisions.len(),
        t.inexact_predicting_collision.len(),
        t.violations.len(),
    );
    // Where the plant did enter an obstacle on an announced step: the deepest step per problem.
    let mut deepest: Vec<(usize, usize, f64, i32)> = Vec::new();
    for &p in &t.penetrations {
        match deepest.iter_mut().find(|d| d.0 == p.0) {
            Some(d) if p.2 < d.2 => *d = p,
            Some(_) => {}
            None => deepest.push(p),
        }
    }
    deepest.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut summary = summary;
    summary += &format!(
        "\nproblems whose plant entered an obstacle: {}; deepest (problem, step, clearance, status): {}",
        deepest.len(),
        deepest
            .iter()
            .take(8)
            .map(|d| format!("({}, {}, {:.4}, {})", d.0, d.1, d.2, d.3))
            .collect::<Vec<_>>()
            .join(" ")
    );
    (summary, t)
}

fn listing(items: &[String]) -> String {
    items.iter().take(40).map(|v| format!("\n  {v}")).collect()
}

/// Every check, including no silent collision. Bug C2 (fixed by the swept-clearance rows): the
/// OCP constrained the clearance at the nodes only, and at the speed limit (0.5 rad per 0.1 s
/// interval) a link swept through a small obstacle between two clear nodes with status 0, e.g.
/// problem 11 of seed 2024 (relative, A, N = 15, q = 1): at t = 2.0, 4.9 and 7.4 s the arm,
/// spinning at omega1 = 5 rad/s, passed through the circle (-0.8080, -1.3133, r = 0.3624), plant
/// clearance -0.3624 m. Bug C3 (fixed: status 2 whenever the applied plan has an active slack):
/// a status-1 plan predicting a collision at a node. Longer run: `RELIABILITY_MC_PROBLEMS=500
/// cargo test --release -p arm_nmpc --test reliability_monte_carlo`; `RELIABILITY_MC_ONLY=11
/// cargo test ... monte_carlo_trace -- --nocapture` traces one problem.
#[test]
fn monte_carlo_closed_loops_report_every_failure() {
    let problems = env_usize("RELIABILITY_MC_PROBLEMS", 60);
    let seconds = env_usize("RELIABILITY_MC_SECONDS", 8) as f64;
    let threads = env_usize("RELIABILITY_MC_THREADS", 2).max(1);
    let seed = env_usize("RELIABILITY_SEED", 2024) as u64;
    let (summary, t) = monte_carlo(problems, seed, seconds, threads);
    eprintln!("{summary}");
    let text = format!(
        "{summary}\nsilent collisions:{}\nstatus 1 predicting a collision:{}\nviolations:{}\n",
        listing(&t.silent_collisions),
        listing(&t.inexact_predicting_collision),
        listing(&t.violations)
    );
    write_result(
        env!("CARGO_MANIFEST_DIR"),
        &format!("monte_carlo_{problems}.txt"),
        &text,
    );
    assert_eq!(t.problems, problems);
    assert!(
        t.violations.is_empty()
            && t.silent_collisions.is_empty()
            && t.inexact_predicting_collision.is_empty(),
        "{summary}\nviolations:{}\nC2 (silent collisions):{}\nC3:{}",
        listing(&t.violations),
        listing(&t.silent_collisions),
        listing(&t.inexact_predicting_collision)
    );
}

fn merge(all: &mut Tally, t: Tally) {
    all.problems += t.problems;
    all.converged += t.converged;
    all.steps += t.steps;
    for i in 0..4 {
        all.by_status[i] += t.by_status[i];
    }
    for i in 0..2 {
        for j in 0..2 {
            all.by_convention_approach[i][j] += t.by_convention_approach[i][j];
        }
    }
    all.fallbacks += t.fallbacks;
    all.cold_starts += t.cold_starts;
    all.inexact_with_slack += t.inexact_with_slack;
    all.time_limit_hits += t.time_limit_hits;
    all.max_solve_time = all.max_solve_time.max(t.max_solve_time);
    all.solve_times.extend(t.solve_times);
    all.min_clearances.extend(t.min_clearances);
    all.penetrations.extend(t.penetrations);
    all.violations.extend(t.violations);
    all.silent_collisions.extend(t.silent_collisions);
    all.inexact_predicting_collision
        .extend(t.inexact_predicting_collision);
    all.final_errors.extend(t.final_errors);
    all.settled_off_target += t.settled_off_target;
}
