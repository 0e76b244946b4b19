//! Memory of the controller FMU, measured with a counting global allocator in this test binary
//! (the controller is linked in-process and called through its exported FMI functions):
//! 1 000 instantiate / set / initialise (NMPC build + first solve) / step / terminate / free cycles
//! (every tenth also with approach B, an FMU-state round trip, a retune, a refused step and a
//! restore) return the live heap to its baseline exactly, and a 2 000-step run of
//! one instance (measurement from the plant model, target switched every 200 steps) keeps it flat
//! after its warm-up. `RELIABILITY_CYCLES`, `RELIABILITY_CONTROLLER_STEPS` change the lengths.
//!
//! One test function: the counter is global, so nothing else may run in this binary meanwhile.
//!
//! `harness = false` (Cargo.toml): `main` runs the test alone, see
//! `reliability_support::run_alone`.

use std::sync::atomic::Ordering;

use arm_model::{Input, State, integrate_interval};
use arm_nmpc::fmu::variables::*;
use reliability_support::*;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn api() -> Api {
    fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller)
}

const MEASUREMENT: [u32; 4] = [VR_THETA1, VR_OMEGA1, VR_THETA2, VR_OMEGA2];

/// One full life of an instance, touching every kind of call that allocates.
fn cycle(k: usize) {
    if !k.is_multiple_of(10) {
        return short_cycle(k);
    }
    let f = Fmu::new(api(), "nmpc", k.is_multiple_of(2));
    f.rec.drop_lines.store(true, Ordering::Relaxed);
    let horizon = [10, 15, 20][k % 3];
    assert_eq!(f.set_integer(VR_HORIZON, horizon), fmi2OK);
    assert_eq!(f.set_integer(VR_APPROACH, (k % 2) as i32), fmi2OK);
    let x0 = [1.4 + 1e-3 * (k % 50) as f64, 0.0, 1.5, 0.0];
    assert_eq!(f.set_reals(&MEASUREMENT, &x0), fmi2OK);
    f.init(0.0);
    assert!(f.exit_init() <= fmi2Warning, "{}", f.log_text());
    let mut state = f.get_state();
    // SAFETY: `state` is a live state of this instance.
    unsafe { f.serialize_round_trip(state) };
    assert!(f.do_step(0.0, 0.1) <= fmi2Warning, "{}", f.log_text());
    // A tunable change rebuilds the QP solver at the next step.
    assert_eq!(f.set_real(VR_Q1, 2.0), fmi2OK);
    assert!(f.do_step(0.1, 0.1) <= fmi2Warning, "{}", f.log_text());
    // A refused step size logs and moves to Error; restoring the state recovers.
    assert_eq!(f.do_step(0.2, 0.05), fmi2Error);
    // SAFETY: live component and state.
    unsafe {
        assert_eq!(f.set_state(state), fmi2OK);
        assert_eq!(f.free_state(&mut state), fmi2OK);
    }
    assert_eq!(f.terminate(), fmi2OK);
    assert_eq!(f.reset(), fmi2OK);
}

/// The common life: instantiate, set, initialise (NMPC build and first solve), one step, free.
fn short_cycle(k: usize) {
    let f = Fmu::new(api(), "nmpc", false);
    let x0 = [1.4 + 1e-3 * (k % 50) as f64, 0.0, 1.5, 0.0];
    assert_eq!(f.set_integer(VR_HORIZON, 10), fmi2OK);
    assert_eq!(f.set_reals(&MEASUREMENT, &x0), fmi2OK);
    f.init(0.0);
    assert!(f.exit_init() <= fmi2Warning, "{}", f.log_text());
    assert!(f.do_step(0.0, 0.1) <= fmi2Warning, "{}", f.log_text());
    assert_eq!(f.terminate(), fmi2OK);
}

fn controller_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_while_stepping() {
    let cycles = env_usize("RELIABILITY_CYCLES", 1000);
    let steps = env_usize("RELIABILITY_CONTROLLER_STEPS", 2000);
    let started = std::time::Instant::now();
    for k in 0..6 {
        cycle(k);
    }
    let (bytes0, allocs0) = live();
    let total0 = TOTAL_ALLOCS.load(Ordering::Relaxed);
    for k in 0..cycles {
        cycle(k);
    }
    let (bytes1, allocs1) = live();
    let per_cycle = (TOTAL_ALLOCS.load(Ordering::Relaxed) - total0) / cycles.max(1);
    let cycle_secs = started.elapsed().as_secs_f64();

    // The stepping run: warm-up of 400 steps (two target switches: every buffer has been
    // allocated), then the live heap is sampled every 200 steps.
    let f = Fmu::new(api(), "long", false);
    f.init(0.0);
    assert!(f.exit_init() <= fmi2Warning);
    let arm = arm_nmpc::Settings::default().arm;
    let obstacles = arm_nmpc::Settings::default().obstacles;
    let mut x = State::new(
        std::f64::consts::FRAC_PI_2,
        0.0,
        std::f64::consts::FRAC_PI_2,
        0.0,
    );
    let targets = [
        [-std::f64::consts::FRAC_PI_2; 2],
        [std::f64::consts::FRAC_PI_2; 2],
    ];
    let mut base = None;
    // Allocated up front: its growth would show in the samples.
    let mut samples = Vec::with_capacity(steps / 200 + 1);
    let mut statuses = [0usize; 4];
    for k in 0..steps.max(400) {
        if k.is_multiple_of(200) {
            let t = targets[(k / 200) % 2];
            assert_eq!(
                f.set_reals(&[VR_TARGET_THETA1, VR_TARGET_THETA2], &t),
                fmi2OK
            );
        }
        assert_eq!(f.set_reals(&MEASUREMENT, x.as_slice()), fmi2OK);
        assert!(
            f.do_step(0.1 * k as f64, 0.1) <= fmi2Warning,
            "{}",
            f.log_text()
        );
        f.take_lines();
        statuses[f.get_integer(VR_STATUS).clamp(0, 3) as usize] += 1;
        let u = Input::new(f.get_real(VR_U1), f.get_real(VR_U2));
        x = integrate_interval(&arm, &x, &u, 0.1, &obstacles, 1e-3).x;
        if k + 1 == 400 {
            base = Some(live().0);
        }
        if k >= 400 && (k + 1).is_multiple_of(200) {
            samples.push(live().0 - base.unwrap());
        }
    }
    drop(f);
    let summary = format!(
        "controller memory: {cycles} cycles in {cycle_secs:.1} s: live heap {bytes0} B / \
         {allocs0} allocations before, {bytes1} B / {allocs1} after ({per_cycle} allocations per \
         cycle); {steps}-step run (statuses 0/1/2/3: {statuses:?}): live heap relative to step \
         400, every 200 steps: {samples:?} B"
    );
    eprintln!("{summary}");
    write_result(
        env!("CARGO_MANIFEST_DIR"),
        "memory_controller.txt",
        &summary,
    );
    assert_eq!(bytes1, bytes0, "{summary}");
    assert_eq!(allocs1, allocs0, "{summary}");
    assert!(samples.iter().all(|&s| s == 0), "{summary}");
}

fn main() {
    run_alone(
        "controller_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_while_stepping",
        controller_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_while_stepping,
    );
}
