//! Memory of the plant FMU, measured with a counting global allocator in this test binary (the
//! plant is linked in-process and called through its exported FMI functions):
//! - 1 000 instantiate / set / initialise / step / FMU-state round trip / terminate / free cycles
//!   return the live heap to its baseline exactly;
//! - a 100 000-step run (`RELIABILITY_PLANT_STEPS`) keeps the live heap flat.
//!
//! One test function: the counter is global, so nothing else may run in this binary meanwhile.
//!
//! `harness = false` (Cargo.toml): `main` runs the test alone, see
//! `reliability_support::run_alone`.

use reliability_support::*;
use two_link_arm::variables::*;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn api() -> Api {
    fmu_api!(two_link_arm; two_link_arm::Plant)
}

/// One full life of an instance, touching every kind of call that allocates.
fn cycle(k: usize) {
    let f = Fmu::new(api(), "plant", k.is_multiple_of(2));
    f.rec
        .drop_lines
        .store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(f.set_real(VR_THETA1_0, 1.0 + 1e-3 * k as f64), fmi2OK);
    assert_eq!(f.set_real(VR_DAMPING1, 0.1), fmi2OK);
    f.init(0.0);
    assert_eq!(f.exit_init(), fmi2OK, "{}", f.log_text());
    let mut state = f.get_state();
    // SAFETY: `state` is a live state of this instance.
    unsafe { f.serialize_round_trip(state) };
    for i in 0..10 {
        assert_eq!(f.set_real(VR_U1, (i as f64).sin()), fmi2OK);
        assert_eq!(f.do_step(0.1 * i as f64, 0.1), fmi2OK);
    }
    // A refused call logs (allocates a message) and changes the phase.
    assert_eq!(f.set_real(VR_U2, f64::NAN), fmi2Error);
    // SAFETY: live component and state.
    unsafe {
        assert_eq!(f.set_state(state), fmi2OK);
        assert_eq!(f.free_state(&mut state), fmi2OK);
    }
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    assert_eq!(f.terminate(), fmi2OK);
    assert_eq!(f.reset(), fmi2OK);
}

fn plant_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_over_a_long_run() {
    let cycles = env_usize("RELIABILITY_CYCLES", 1000);
    let steps = env_usize("RELIABILITY_PLANT_STEPS", 100_000);
    for k in 0..5 {
        cycle(k);
    }
    let (bytes0, allocs0) = live();
    let total0 = TOTAL_ALLOCS.load(std::sync::atomic::Ordering::Relaxed);
    let mut worst = 0isize;
    for k in 0..cycles {
        cycle(k);
        worst = worst.max(live().0 - bytes0);
    }
    let (bytes1, allocs1) = live();
    let per_cycle = (TOTAL_ALLOCS.load(std::sync::atomic::Ordering::Relaxed) - total0) / cycles;

    // The long run: one instance, inputs changing every step, live heap sampled every 1 000 steps.
    let f = Fmu::new(api(), "long", false);
    f.init(0.0);
    assert_eq!(f.exit_init(), fmi2OK);
    let mut samples = Vec::with_capacity(steps / 1000 + 2);
    let (run0, _) = live();
    for i in 0..steps {
        let u = [
            3.0 * (i as f64 * 0.01).sin(),
            2.0 * (i as f64 * 0.013).cos(),
        ];
        assert_eq!(f.set_reals(&[VR_U1, VR_U2], &u), fmi2OK);
        assert_eq!(f.do_step(0.1 * i as f64, 0.1), fmi2OK);
        if (i + 1).is_multiple_of(1000) {
            samples.push(live().0 - run0);
        }
    }
    let theta = f.get_real(VR_THETA1);
    drop(f);
    let summary = format!(
        "plant memory: {cycles} cycles: live heap {bytes0} B / {allocs0} allocations before, \
         {bytes1} B / {allocs1} after (largest difference after a cycle {worst} B, {per_cycle} allocations per \
         cycle); {steps}-step run: live heap relative to its start, every 1000 steps: min {} B, \
         max {} B, last {} B (final theta1 {theta:.3})",
        samples.iter().min().unwrap_or(&0),
        samples.iter().max().unwrap_or(&0),
        samples.last().unwrap_or(&0),
    );
    eprintln!("{summary}");
    write_result(env!("CARGO_MANIFEST_DIR"), "memory_plant.txt", &summary);
    assert_eq!(bytes1, bytes0, "{summary}");
    assert_eq!(allocs1, allocs0, "{summary}");
    assert!(samples.iter().all(|&s| s == samples[0]), "{summary}");
}

fn main() {
    run_alone(
        "plant_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_over_a_long_run",
        plant_memory_returns_to_baseline_after_1000_cycles_and_stays_flat_over_a_long_run,
    );
}
