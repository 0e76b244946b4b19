//! Criterion benchmarks of the NMPC: one full SQP solve and one real-time iteration (warm, from a
//! state in the middle of the swing and from a settled one) for N = 10, 20, 30, 50 with each QP
//! backend (Clarabel, Riccati), one QP solve of each backend at the swing, the cold first solve
//! (planner + SQP) for N = 20, a whole 20 s closed loop (A, N = 20, Q = diag(15, 0, 15, 0)), and
//! every step of approach 2's (minimum time, bound 25) swing on the default task: the worst of
//! them is its real-time figure; and on the peer's OCPs (`scripts/bench_peer.py`'s scenarios) and
//! on A, N = 20, Q15 with the FMU's swept rows, the cold first step and the warm steps with the
//! most interior-point iterations, each from the closed loop's own snapshot before it.
//!
//! Each warm measurement restores the same controller snapshot and steps once, so every sample
//! solves the same OCP from the same warm start.

use std::f64::consts::FRAC_PI_2;
use std::hint::black_box;

use arm_nmpc::closed_loop::{self, ClosedLoopConfig};
use arm_nmpc::ocp::Ocp;
use arm_nmpc::qp::{ClarabelQp, QpSolver, RiccatiQp};
use arm_nmpc::{Approach, Input, Integrator, Mode, Nmpc, QpBackend, Settings, State};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

const Q15: [f64; 4] = [15.0, 0.0, 15.0, 0.0];

fn paper_x0() -> State {
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

/// A controller after `steps` closed-loop steps, its snapshot and the plant state it faces next.
fn warmed(settings: &Settings, steps: usize) -> (Nmpc, Vec<f64>, State) {
    let mut nmpc = Nmpc::new(settings.clone()).expect("valid settings");
    let cfg = ClosedLoopConfig::matching(settings, steps as f64 * settings.dt);
    let run = closed_loop::run_with(&mut nmpc, paper_x0(), &cfg).expect("closed loop");
    let snap = nmpc.snapshot();
    (nmpc, snap, run.final_state)
}

fn warm_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("warm_step");
    group.sample_size(30);
    group.warm_up_time(std::time::Duration::from_millis(500));
    group.measurement_time(std::time::Duration::from_secs(2));
    for backend in [QpBackend::Clarabel, QpBackend::Riccati] {
        for mode in [Mode::Sqp, Mode::Rti] {
            for n in [10, 20, 30, 50] {
                let mut s = Settings {
                    q: Q15,
                    horizon: n,
                    mode,
                    ..Settings::default()
                };
                s.solver.qp_solver = backend;
                warm_step(&mut group, &s, backend, mode, n);
            }
        }
    }
    group.finish();
}

/// One warm step of `s` 1.5 s into the swing (the hard part of the transition) and at 25 s
/// (settled, or for N >= 30 parked with link 1 up, see tests/nmpc_closed_loop.rs).
fn warm_step(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    s: &Settings,
    backend: QpBackend,
    mode: Mode,
    n: usize,
) {
    let backend = format!("{backend:?}").to_lowercase();
    for (phase, steps) in [("swing", 15), ("settled", 250)] {
        let (mut nmpc, snap, x) = warmed(s, steps);
        let name = match mode {
            Mode::Sqp => format!("{backend}_sqp_{phase}"),
            Mode::Rti => format!("{backend}_rti_{phase}"),
        };
        group.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
            b.iter(|| {
                nmpc.restore(&snap).expect("own snapshot");
                black_box(nmpc.step(&x, &Input::zeros()).expect("finite"))
            })
        });
    }
}

/// One QP of the SQP (Gauss-Newton, at the plan 1.5 s into the swing) with each backend.
fn qp_solve(c: &mut Criterion) {
    let mut group = c.benchmark_group("qp_solve");
    group.sample_size(30);
    group.warm_up_time(std::time::Duration::from_millis(500));
    group.measurement_time(std::time::Duration::from_secs(2));
    for n in [10, 20, 30, 50] {
        let s = Settings {
            q: Q15,
            horizon: n,
            ..Settings::default()
        };
        let (nmpc, _, x) = warmed(&s, 15);
        let plan = nmpc.plan().clone();
        let mut ocp = Ocp::new(&s);
        let target = State::new(s.target[0], 0.0, s.target[1], 0.0);
        ocp.set_problem(x, target);
        assert!(ocp.linearize(&plan));
        ocp.fill_qp(&plan, None);
        let qp = ocp.qp().clone();
        let mut clarabel = ClarabelQp::new(&qp).expect("clarabel");
        let mut riccati = RiccatiQp::new(ocp.stage_qp()).expect("stage-wise");
        group.bench_with_input(BenchmarkId::new("clarabel", n), &n, |b, _| {
            b.iter(|| black_box(clarabel.solve(&qp)))
        });
        group.bench_with_input(BenchmarkId::new("riccati", n), &n, |b, _| {
            b.iter(|| black_box(riccati.solve(&qp)))
        });
    }
    group.finish();
}

fn cold_first_solve(c: &mut Criterion) {
    let s = Settings {
        q: Q15,
        ..Settings::default()
    };
    let mut nmpc = Nmpc::new(s).expect("valid settings");
    let mut group = c.benchmark_group("cold_first_solve");
    group.sample_size(20);
    group.bench_function("sqp_n20", |b| {
        b.iter(|| {
            nmpc.reset();
            black_box(nmpc.step(&paper_x0(), &Input::zeros()).expect("finite"))
        })
    });
    group.finish();
}

fn closed_loop_20s(c: &mut Criterion) {
    let s = Settings {
        q: Q15,
        ..Settings::default()
    };
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(10);
    group.bench_function("a_n20_q15_20s", |b| {
        b.iter(|| black_box(closed_loop::run(&s, paper_x0(), 20.0).expect("closed loop")))
    });
    group.finish();
}

/// Each step of approach 2's swing (scenario MT_N25) until it reaches the regulator, from the
/// controller's snapshot before that step.
fn min_time_steps(c: &mut Criterion) {
    let s = Settings {
        approach: Approach::MinTime,
        horizon: 25,
        epsilon: 0.0009,
        q: Q15,
        integrator: Integrator::Rk4,
        ..Settings::default()
    };
    let mut nmpc = Nmpc::new(s.clone()).expect("valid settings");
    let one_step = ClosedLoopConfig::matching(&s, s.dt);
    let mut steps = Vec::new();
    let mut x = paper_x0();
    for _ in 0..25 {
        let snap = nmpc.snapshot();
        let run = closed_loop::run_with(&mut nmpc, x, &one_step).expect("closed loop");
        if run.records[0].report.horizon == 0 {
            break;
        }
        steps.push((snap, x));
        x = run.final_state;
    }
    let mut group = c.benchmark_group("min_time_step");
    group.sample_size(10);
    group.warm_up_time(std::time::Duration::from_millis(300));
    group.measurement_time(std::time::Duration::from_secs(1));
    for (k, (snap, x)) in steps.iter().enumerate() {
        group.bench_with_input(BenchmarkId::new("mt_n25", k), x, |b, x| {
            b.iter(|| {
                nmpc.restore(snap).expect("own snapshot");
                black_box(nmpc.step(x, &Input::zeros()).expect("finite"))
            })
        });
    }
    group.finish();
}

/// The peer's scenarios (exact node constraint, no swept rows, as `nmpc_loop` solves them) and
/// A, N = 20, Q15 with the FMU's defaults otherwise (swept rows, clearance margin): name,
/// settings, seconds of closed loop searched for the hardest steps.
fn worst_step_scenarios() -> Vec<(&'static str, Settings, f64)> {
    let peer = |approach, horizon, epsilon| Settings {
        approach,
        horizon,
        epsilon,
        q: Q15,
        clearance_margin: 0.0,
        swept_clearance: false,
        ..Settings::default()
    };
    vec![
        ("a20q15", peer(Approach::A, 20, 0.1), 30.0),
        ("a30q15", peer(Approach::A, 30, 0.1), 30.0),
        ("b20eps001", peer(Approach::B, 20, 0.01), 30.0),
        (
            "a20q15_swept",
            Settings {
                q: Q15,
                ..Settings::default()
            },
            5.0,
        ),
    ]
}

/// Warm steps benchmarked per scenario besides the cold first one.
const WORST_STEPS: usize = 3;

/// The cold first step and the [`WORST_STEPS`] warm steps with the most interior-point
/// iterations (a load-independent proxy of their cost) of each [`worst_step_scenarios`] loop,
/// each restored from the snapshot taken before it in the loop.
fn worst_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("worst_step");
    group.sample_size(10);
    group.warm_up_time(std::time::Duration::from_millis(200));
    group.measurement_time(std::time::Duration::from_secs(1));
    for (name, s, duration) in worst_step_scenarios() {
        let mut nmpc = Nmpc::new(s.clone()).expect("valid settings");
        let one_step = ClosedLoopConfig::matching(&s, s.dt);
        let mut steps = Vec::new();
        let mut x = paper_x0();
        for k in 0..(duration / s.dt).round() as usize {
            let snap = nmpc.snapshot();
            let run = closed_loop::run_with(&mut nmpc, x, &one_step).expect("closed loop");
            let r = run.records[0].report;
            steps.push((k, r.qp_iterations, r.iterations, snap, x));
            x = run.final_state;
        }
        let mut warm: Vec<usize> = (1..steps.len()).collect();
        warm.sort_by_key(|&i| std::cmp::Reverse(steps[i].1));
        for i in std::iter::once(0).chain(warm.into_iter().take(WORST_STEPS)) {
            let (k, ip, sqp, snap, x) = &steps[i];
            nmpc.restore(snap).expect("own snapshot");
            let again = nmpc.step(x, &Input::zeros()).expect("finite");
            // The restored step must solve the same OCP from the same warm start.
            assert_eq!((again.qp_iterations, again.iterations), (*ip, *sqp));
            let id = format!("{name}_k{k}_sqp{sqp}_ip{ip}");
            group.bench_function(id, |b| {
                b.iter(|| {
                    nmpc.restore(snap).expect("own snapshot");
                    black_box(nmpc.step(x, &Input::zeros()).expect("finite"))
                })
            });
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    qp_solve,
    warm_steps,
    cold_first_solve,
    closed_loop_20s,
    min_time_steps,
    worst_steps
);
criterion_main!(benches);
