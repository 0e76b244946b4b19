//! Concurrency: 8 controller instances (in-process) and 8 plant instances (the packaged plant
//! binary, dlopen'ed once), coupled in 8 pairs with different starts and settings, stepped on 8
//! threads at once, give the same results bit for bit as the same pairs run one at a time.
//!
//! The compared record holds every output both FMUs give except `solve_time` (wall time). The
//! solver's wall-time limit is raised to 100 s here: with the default (1 s) a solve that hits it
//! under load legitimately stops earlier, and the point is that instances share nothing.
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

use std::sync::Barrier;

use arm_nmpc::fmu::variables::*;
use reliability_support::coupled::{ControllerVrs, Pair};
use reliability_support::*;

const PAIRS: usize = 8;
const STEPS: usize = 40;

/// Pair `k`: its own start, horizon, approach and weights.
fn pair(k: usize) -> Pair {
    let api = fmu_api!(arm_nmpc::fmu; arm_nmpc::fmu::Controller);
    let x0 = [
        1.2 + 0.1 * k as f64,
        0.1 * (k % 3) as f64,
        1.6 - 0.05 * k as f64,
        0.0,
    ];
    Pair::new(
        api,
        ControllerVrs::from_variables(&model_info().variables),
        &format!("pair{k}"),
        x0,
        |c| {
            assert_eq!(c.set_integer(VR_HORIZON, [15, 20, 25, 20][k % 4]), fmi2OK);
            assert_eq!(c.set_integer(VR_APPROACH, i32::from(k % 4 == 3)), fmi2OK);
            assert_eq!(c.set_real(VR_Q1, [1.0, 15.0][k % 2]), fmi2OK);
            assert_eq!(c.set_real(VR_Q1 + 2, [1.0, 15.0][k % 2]), fmi2OK);
            assert_eq!(c.set_real(VR_TIME_LIMIT, 100.0), fmi2OK);
        },
    )
}

fn run(k: usize, start: Option<&Barrier>) -> Vec<Vec<u64>> {
    let mut p = pair(k);
    if let Some(b) = start {
        b.wait();
    }
    (0..STEPS).map(|_| p.step().bits()).collect()
}

#[test]
fn eight_coupled_pairs_on_eight_threads_match_one_at_a_time_bit_for_bit() {
    let started = std::time::Instant::now();
    let alone: Vec<_> = (0..PAIRS).map(|k| run(k, None)).collect();
    let alone_secs = started.elapsed().as_secs_f64();
    let started = std::time::Instant::now();
    let barrier = Barrier::new(PAIRS);
    let together: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..PAIRS)
            .map(|k| {
                let b = &barrier;
                s.spawn(move || run(k, Some(b)))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let together_secs = started.elapsed().as_secs_f64();
    let mut distinct = std::collections::BTreeSet::new();
    for k in 0..PAIRS {
        for (step, (a, b)) in alone[k].iter().zip(&together[k]).enumerate() {
            assert_eq!(
                a, b,
                "pair {k} step {step}: threaded result differs from the lone run"
            );
        }
        distinct.insert(alone[k].last().cloned());
    }
    // The pairs really are different problems (the comparison would be weak otherwise).
    assert_eq!(distinct.len(), PAIRS);
    let summary = format!(
        "concurrency: {PAIRS} controller + {PAIRS} plant instances in {PAIRS} pairs, {STEPS} steps \
         each: one at a time {alone_secs:.1} s, on {PAIRS} threads {together_secs:.1} s; every \
         output equal bit for bit"
    );
    eprintln!("{summary}");
    write_result(env!("CARGO_MANIFEST_DIR"), "concurrency.txt", &summary);
}
