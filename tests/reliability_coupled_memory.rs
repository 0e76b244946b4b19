//! Memory of the coupled system of both FMUs over a long run: 10 000 communication steps in CI
//! (`RELIABILITY_COUPLED_STEPS=100000` for the long run), the controller FMU linked in-process, the
//! plant FMU from its packaged binary, Gauss-Seidel at 0.1 s, the target switched between
//! straight down and straight up every 500 steps so that the arm keeps swinging past the obstacle.
//!
//! Two measures: the counting global allocator of this binary sees every allocation of the
//! controller (and of the harness) exactly; glibc's `mallinfo2` sees the whole process, the plant's
//! own allocator included. Both are sampled every 500 steps after a warm-up of 1 000 steps.
//!
//! `harness = false` (Cargo.toml): `main` runs the test alone, see
//! `reliability_support::run_alone`.

use arm_nmpc::fmu::variables::*;
use reliability_support::coupled::{ControllerVrs, Pair};
use reliability_support::*;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// glibc's per-thread cache keeps up to 7 freed chunks of each small size and mallinfo2 counts
/// them as in use: rebuilding the QP solver (the target switches every 500 steps) parks up to
/// ~230 kB there with the Riccati backend, a bounded cache and no leak (flat with the cache off,
/// valgrind: 0 bytes lost). The measured run is this test re-run with the cache off.
const NO_TCACHE: &str = "glibc.malloc.tcache_count=0";

fn coupled_fmus_run_long_with_flat_memory_and_no_collision_unreported() {
    if std::env::var("GLIBC_TUNABLES").as_deref() != Ok(NO_TCACHE) {
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "coupled_fmus_run_long_with_flat_memory_and_no_collision_unreported",
                "--nocapture",
                "--test-threads",
                "1",
            ])
            .env("GLIBC_TUNABLES", NO_TCACHE)
            .status()
            .expect("re-run the test without glibc's thread cache");
        assert!(
            status.success(),
            "the run without glibc's thread cache failed: {status}"
        );
        return;
    }
    let steps = env_usize("RELIABILITY_COUPLED_STEPS", 10_000).max(2000);
    let api = fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller);
    let half_pi = std::f64::consts::FRAC_PI_2;
    let started = std::time::Instant::now();
    let mut pair = Pair::new(
        api,
        ControllerVrs::from_variables(&model_info().variables),
        "long",
        [half_pi, 0.0, half_pi, 0.0],
        |_| {},
    );
    let targets = [[-half_pi, -half_pi], [half_pi, half_pi]];
    let mut statuses = [0usize; 4];
    let mut min_clearance = f64::INFINITY;
    let mut unreported = Vec::new();
    // Allocated up front: their growth would show in the samples.
    let mut rust_samples = Vec::with_capacity(steps / 500 + 1);
    let mut malloc_samples = Vec::with_capacity(steps / 500 + 1);
    let mut rss_samples = Vec::with_capacity(steps / 500 + 1);
    let (mut rust0, mut malloc0, mut rss0) = (0isize, 0usize, 0usize);
    for k in 0..steps {
        if k % 500 == 0 {
            pair.set_target(targets[(k / 500) % 2]);
        }
        let r = pair.step();
        assert!(r.bits().len() == 12 && !r.u.iter().any(|v| v.is_nan()) && !r.cost.is_nan());
        statuses[r.status.clamp(0, 3) as usize] += 1;
        min_clearance = min_clearance.min(r.plant_clearance);
        // A collision deeper than 1 mm must have been announced (status 2/3) at this step.
        if r.plant_clearance < -1e-3 && r.status < 2 {
            unreported.push((k, r.plant_clearance, r.status));
        }
        if k + 1 == 1000 {
            (rust0, malloc0, rss0) = (live().0, malloc_in_use(), rss_bytes());
        }
        if k >= 1000 && (k + 1) % 500 == 0 {
            rust_samples.push(live().0 - rust0);
            malloc_samples.push(malloc_in_use() as isize - malloc0 as isize);
            rss_samples.push(rss_bytes() as isize - rss0 as isize);
        }
    }
    let secs = started.elapsed().as_secs_f64();
    drop(pair);
    let max = |v: &[isize]| v.iter().copied().max().unwrap_or(0);
    let min = |v: &[isize]| v.iter().copied().min().unwrap_or(0);
    let summary = format!(
        "coupled FMUs: {steps} steps ({:.1} simulated hours) in {secs:.0} s; controller statuses \
         0/1/2/3: {statuses:?}; plant min clearance {min_clearance:.4} m; collisions deeper than \
         1 mm with status 0/1: {}; after the 1000-step warm-up, sampled every 500 steps: Rust \
         heap (controller in-process) min {} / max {} / last {} B, whole-process malloc in use \
         min {} / max {} / last {} B, RSS min {} / max {} / last {} kB",
        steps as f64 * 0.1 / 3600.0,
        unreported.len(),
        min(&rust_samples),
        max(&rust_samples),
        rust_samples.last().unwrap_or(&0),
        min(&malloc_samples),
        max(&malloc_samples),
        malloc_samples.last().unwrap_or(&0),
        min(&rss_samples) / 1024,
        max(&rss_samples) / 1024,
        rss_samples.last().unwrap_or(&0) / 1024,
    );
    let every = (malloc_samples.len() / 20).max(1);
    let series: Vec<isize> = malloc_samples.iter().step_by(every).copied().collect();
    let summary = format!("{summary}; malloc series (every {every}th sample): {series:?}");
    eprintln!("{summary}");
    write_result(
        env!("CARGO_MANIFEST_DIR"),
        &format!("coupled_memory_{steps}.txt"),
        &summary,
    );
    assert!(
        unreported.is_empty(),
        "{summary}\nunreported collisions (step, clearance, status): {unreported:?}"
    );
    // Exactly flat for the controller's own heap; a small constant for the whole process (run
    // without glibc's thread cache, see NO_TCACHE).
    assert!(rust_samples.iter().all(|&s| s.abs() <= 256), "{summary}");
    assert!(
        malloc_samples.iter().all(|&s| s.abs() <= 64 * 1024),
        "{summary}"
    );
}

fn main() {
    run_alone(
        "coupled_fmus_run_long_with_flat_memory_and_no_collision_unreported",
        coupled_fmus_run_long_with_flat_memory_and_no_collision_unreported,
    );
}
