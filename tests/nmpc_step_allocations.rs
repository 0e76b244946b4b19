//! Zero heap allocations per warm controller step, counted by a counting global allocator in this
//! test binary: the Riccati QP backend (SQP and real-time iteration) and Auto, on the A N = 20 Q15
//! closed loop through the swing past the obstacle (active inputs, speeds, obstacle). (Clarabel
//! itself allocates 2-100 times per step, inside its solve.) One warm step gets a measurement the
//! check rejects (`measurement_check`), so that path is counted too.
//!
//! One test function: the counter is global, so nothing else may run in this binary meanwhile.
//!
//! `harness = false` (Cargo.toml): `main` runs the test alone, see
//! `reliability_support::run_alone`.

use std::f64::consts::FRAC_PI_2;
use std::sync::atomic::Ordering;

use arm_model::integrate_interval;
use arm_nmpc::{Input, Mode, Nmpc, QpBackend, Settings, State};
use reliability_support::{CountingAlloc, TOTAL_ALLOCS, run_alone};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// The step whose measurement is (0, 0, 0, 0), far from where the swinging arm is.
const REJECTED_STEP: usize = 60;

fn warm_steps_allocate_nothing() {
    for (backend, mode) in [
        (QpBackend::Riccati, Mode::Sqp),
        (QpBackend::Riccati, Mode::Rti),
        (QpBackend::Auto, Mode::Sqp),
    ] {
        let mut s = Settings {
            q: [15.0, 0.0, 15.0, 0.0],
            mode,
            ..Settings::default()
        };
        s.solver.time_limit = 1e6;
        s.solver.qp_solver = backend;
        let mut c = Nmpc::new(s.clone()).unwrap();
        let mut x = State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0);
        let (mut warm, mut allocating) = (0usize, Vec::new());
        let mut sqp_iterations = 0usize;
        for k in 0..120 {
            let was_warm = c.has_plan();
            let measured = if k == REJECTED_STEP {
                State::zeros()
            } else {
                x
            };
            let before = TOTAL_ALLOCS.load(Ordering::SeqCst);
            let r = c.step(&measured, &Input::zeros()).unwrap();
            let allocs = TOTAL_ALLOCS.load(Ordering::SeqCst) - before;
            assert_eq!(r.rejected.is_some(), k == REJECTED_STEP, "step {k}");
            if was_warm {
                warm += 1;
                sqp_iterations += r.iterations;
                if allocs > 0 {
                    allocating.push((k, allocs));
                }
            }
            x = integrate_interval(&s.arm, &x, &r.u, s.dt, &s.obstacles, 1e-3).x;
        }
        eprintln!(
            "{backend:?} {mode:?}: {warm} warm steps ({sqp_iterations} SQP iterations), \
             allocating steps (step, allocations): {allocating:?}"
        );
        assert!(warm >= 110, "{backend:?} {mode:?}: only {warm} warm steps");
        assert!(
            allocating.is_empty(),
            "{backend:?} {mode:?}: {allocating:?}"
        );
    }
}

fn main() {
    run_alone("warm_steps_allocate_nothing", warm_steps_allocate_nothing);
}
