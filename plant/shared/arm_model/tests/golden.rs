//! Golden test: `integrate_interval` against the independent sympy/scipy reference trajectories in
//! this crate's tests/golden (scripts/golden_reference.py, DOP853 at 1e-12), stepped like the plant
//! FMU: 0.1 s communication steps with the input held, 1 ms RK4 substeps (0.5 ms where 1 ms is not
//! enough).

use std::path::PathBuf;

use arm_model::obstacle::NONE;
use arm_model::{ArmParams, Convention, Input, State, integrate_interval};

const COMM_STEP: f64 = 0.1;
const SAMPLES_PER_STEP: usize = 10;
const TOLERANCE: f64 = 1e-6;

struct Row {
    time: f64,
    x: State,
    u: Input,
}

fn load(name: &str) -> Vec<Row> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("time,theta1,omega1,theta2,omega2,u1,u2"),
        "{name}: header"
    );
    let rows: Vec<Row> = lines
        .map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.parse().unwrap_or_else(|e| panic!("{name}: {s:?}: {e}")))
                .collect();
            assert_eq!(v.len(), 7, "{name}: row {line:?}");
            Row {
                time: v[0],
                x: State::new(v[1], v[2], v[3], v[4]),
                u: Input::new(v[5], v[6]),
            }
        })
        .collect();
    assert_eq!(rows.len(), 501, "{name}: 5 s at 0.01 s");
    rows
}

/// Steps the whole trajectory from its first row with `max_substep`; returns the largest error in
/// any state component at the communication points and at the 0.01 s samples (stepped separately,
/// input still held).
fn max_errors(name: &str, convention: Convention, max_substep: f64) -> (f64, f64) {
    let rows = load(name);
    let p = ArmParams {
        convention,
        ..ArmParams::default()
    };
    let mut x = rows[0].x;
    let mut comm_err: f64 = 0.0;
    let mut sample_err: f64 = 0.0;
    for k in 0..rows.len() / SAMPLES_PER_STEP {
        let start = &rows[k * SAMPLES_PER_STEP];
        let end = &rows[(k + 1) * SAMPLES_PER_STEP];
        assert!((end.time - start.time - COMM_STEP).abs() < 1e-12);
        let mut xs = x;
        for j in 1..=SAMPLES_PER_STEP {
            let row = &rows[k * SAMPLES_PER_STEP + j];
            xs = integrate_interval(&p, &xs, &start.u, COMM_STEP / 10.0, NONE, max_substep).x;
            sample_err = sample_err.max((xs - row.x).amax());
        }
        x = integrate_interval(&p, &x, &start.u, COMM_STEP, NONE, max_substep).x;
        comm_err = comm_err.max((x - end.x).amax());
    }
    (comm_err, sample_err)
}

#[test]
fn forced_absolute_matches_reference_with_1ms_substeps() {
    let rows = load("forced_absolute.csv");
    // the reference really is forced, with the documented zero-order hold
    for (i, r) in rows.iter().enumerate() {
        let k = (i / SAMPLES_PER_STEP) as f64;
        assert!((r.u[0] - 3.0 * (0.7 * k).sin()).abs() < 1e-15);
        assert!((r.u[1] - 2.0 * (1.3 * k).cos()).abs() < 1e-15);
    }
    let (comm, sample) = max_errors("forced_absolute.csv", Convention::Absolute, 1e-3);
    println!(
        "forced_absolute, 1 ms: max error {comm:e} (0.1 s steps), {sample:e} (0.01 s samples)"
    );
    assert!(
        comm < TOLERANCE && sample < TOLERANCE,
        "{comm:e} {sample:e}"
    );
}

/// The free swings are chaotic and fast (|omega2| up to 11 rad/s): with 1 ms RK4 substeps the
/// global error reaches ~3e-6 (first above 1e-6 near t = 4.6 s), so 1e-6 needs 0.5 ms substeps
/// here. That the remaining error is RK4 truncation, not a model difference, shows in its
/// fourth-order convergence from 0.5 ms to 0.25 ms.
fn check_free_case(name: &str, convention: Convention) {
    let (coarse, coarse_s) = max_errors(name, convention, 1e-3);
    let (fine, fine_s) = max_errors(name, convention, 5e-4);
    let (finer, _) = max_errors(name, convention, 2.5e-4);
    println!(
        "{name}: max error 1 ms {coarse:e} ({coarse_s:e} at 0.01 s), 0.5 ms {fine:e} ({fine_s:e}), \
         0.25 ms {finer:e}"
    );
    assert!(
        fine < TOLERANCE && fine_s < TOLERANCE,
        "{name}: 0.5 ms: {fine:e} {fine_s:e}"
    );
    let order = (fine / finer).log2();
    assert!(order > 3.5 && order < 4.5, "{name}: observed order {order}");
    assert!(coarse > fine, "{name}: refining did not reduce the error");
}

#[test]
fn free_swing_absolute_matches_reference() {
    check_free_case("free_absolute.csv", Convention::Absolute);
}

#[test]
fn free_swing_relative_matches_reference() {
    check_free_case("free_relative.csv", Convention::Relative);
}

#[test]
fn relative_reference_is_the_absolute_motion() {
    let abs = load("free_absolute.csv");
    let rel = load("free_relative.csv");
    let p = ArmParams {
        convention: Convention::Relative,
        ..ArmParams::default()
    };
    for (a, r) in abs.iter().zip(&rel) {
        assert!((p.to_absolute(&r.x) - a.x).amax() < 1e-8, "t = {}", a.time);
    }
}
