//! Faults and model mismatch in the Rust closed loop (controller `Nmpc` + accurate RK4 plant with
//! dense clearance, Gauss-Seidel at dt = 0.1 s) on the paper's swing (start straight up, goal
//! straight down, obstacle (0.75, 0) r = 0.4), approach A (N = 20, Q = diag(15, 0, 15, 0), the
//! converging case of DESIGN.md) and approach B (N = 20, eps = 0.1):
//! - measurement noise, seeded Gaussian (0.01 rad, 0.05 rad/s);
//! - a plant with 20 % heavier masses; a plant with joint damping 0.5 N m s/rad;
//! - a stuck measurement (the same value held for k steps during the swing);
//! - torque saturation in the plant at 8 N m while the controller thinks 10.
//!
//! Asserted: every step returns a status and a finite command within the limits, no NaN in the
//! report unless status 3; and the controller either keeps the plant out of the obstacle (no
//! penetration deeper than `COLLISION_TOL`) or has announced trouble (status 2/3) on the step of
//! the collision, the one before or the one after. The numbers of every case go to
//! `target/results/reliability/faults.txt`.

use arm_model::{ArmParams, Input, State, integrate_interval};
use arm_nmpc::closed_loop::CONVERGENCE_TOL;
use arm_nmpc::controller::wrapped_error;
use arm_nmpc::{Approach, Nmpc, Settings, SolveStatus, StepReport};
use reliability_support::{Rng, write_result};

const COLLISION_TOL: f64 = 0.02;
const SECONDS: f64 = 10.0;

#[derive(Debug, Clone)]
struct Fault {
    name: String,
    /// (angle sigma [rad], rate sigma [rad/s], seed)
    noise: Option<(f64, f64, u64)>,
    plant: ArmParams,
    /// (first step, number of steps) the measurement stays at its value of the first step
    stuck: Option<(usize, usize)>,
    /// |u| clipped to this in the plant [N m]
    saturation: Option<f64>,
}

impl Fault {
    fn none(name: &str, s: &Settings) -> Fault {
        Fault {
            name: name.into(),
            noise: None,
            plant: s.arm,
            stuck: None,
            saturation: None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Rec {
    report: StepReport,
    clearance: f64,
}

#[derive(Debug)]
struct Outcome {
    case: String,
    steps: usize,
    by_status: [usize; 4],
    min_clearance: f64,
    collisions: usize,
    unannounced: Vec<(usize, f64, i32)>,
    converged_at: Option<f64>,
    final_error: f64,
    invalid: Vec<String>,
}

fn settings(approach: Approach) -> Settings {
    Settings {
        approach,
        horizon: 20,
        q: [15.0, 0.0, 15.0, 0.0],
        epsilon: 0.1,
        ..Settings::default()
    }
}

fn run(s: &Settings, f: &Fault) -> Outcome {
    let mut nmpc = Nmpc::new(s.clone()).unwrap();
    let half_pi = std::f64::consts::FRAC_PI_2;
    let mut x = State::new(half_pi, 0.0, half_pi, 0.0);
    let mut rng = f.noise.map(|n| Rng::new(n.2));
    let steps = (SECONDS / s.dt).round() as usize;
    let mut held = x;
    let mut recs = Vec::with_capacity(steps);
    let mut in_flight = Input::zeros();
    let mut invalid = Vec::new();
    let mut since: Option<f64> = None;
    for k in 0..steps {
        let mut measured = x;
        if let (Some((sa, sr, _)), Some(rng)) = (f.noise, rng.as_mut()) {
            for (i, sigma) in [sa, sr, sa, sr].into_iter().enumerate() {
                measured[i] += sigma * rng.gaussian();
            }
        }
        match f.stuck {
            Some((first, _)) if k == first => held = measured,
            Some((first, n)) if k > first && k < first + n => measured = held,
            _ => {}
        }
        let r = nmpc
            .step(&measured, &in_flight)
            .expect("finite measurement");
        let code = r.status.code();
        if !r.fallback_is_consistent() {
            invalid.push(format!(
                "step {k}: status {code} with fallback {:?}",
                r.fallback
            ));
        }
        if !(r.u.iter().all(|v| v.is_finite())
            && r.u[0].abs() <= s.u_max[0]
            && r.u[1].abs() <= s.u_max[1])
        {
            invalid.push(format!("step {k}: command {:?}", r.u));
        }
        if r.status != SolveStatus::Failed
            && [r.cost, r.terminal_error, r.predicted_clearance]
                .iter()
                .any(|v| v.is_nan())
        {
            invalid.push(format!("step {k}: NaN in the report of status {code}"));
        }
        let mut u = r.u;
        if let Some(sat) = f.saturation {
            u = Input::new(u[0].clamp(-sat, sat), u[1].clamp(-sat, sat));
        }
        let interval = integrate_interval(&f.plant, &x, &u, s.dt, &s.obstacles, 1e-3);
        recs.push(Rec {
            report: r,
            clearance: interval.min_clearance,
        });
        in_flight = u;
        if wrapped_error(&x, s.target) < CONVERGENCE_TOL {
            since.get_or_insert(k as f64 * s.dt);
        } else {
            since = None;
        }
        x = interval.x;
    }
    let mut by_status = [0usize; 4];
    let mut collisions = 0;
    let mut unannounced = Vec::new();
    for (k, r) in recs.iter().enumerate() {
        by_status[r.report.status.code() as usize] += 1;
        if r.clearance < -COLLISION_TOL {
            collisions += 1;
            let announced = recs[k.saturating_sub(1)..(k + 2).min(recs.len())]
                .iter()
                .any(|n| n.report.status.code() >= 2);
            if !announced {
                unannounced.push((k, r.clearance, r.report.status.code()));
            }
        }
    }
    let final_error = wrapped_error(&x, s.target);
    Outcome {
        case: format!("{:?} {}", s.approach, f.name),
        steps,
        by_status,
        min_clearance: recs
            .iter()
            .map(|r| r.clearance)
            .fold(f64::INFINITY, f64::min),
        collisions,
        unannounced,
        converged_at: since.filter(|_| final_error < CONVERGENCE_TOL),
        final_error,
        invalid,
    }
}

fn cases(s: &Settings) -> Vec<Fault> {
    let mut v = vec![Fault::none("nominal", s)];
    for seed in 1..=5 {
        v.push(Fault {
            noise: Some((0.01, 0.05, seed)),
            ..Fault::none(&format!("noise 0.01 rad / 0.05 rad/s, seed {seed}"), s)
        });
    }
    let mut heavy = Fault::none("plant masses +20 %", s);
    heavy.plant.m1 *= 1.2;
    heavy.plant.m2 *= 1.2;
    v.push(heavy);
    let mut damped = Fault::none("plant damping 0.5 N m s/rad", s);
    damped.plant.damping1 = 0.5;
    damped.plant.damping2 = 0.5;
    v.push(damped);
    for (first, n) in [(5, 3), (10, 3), (10, 5), (15, 5), (20, 10)] {
        v.push(Fault {
            stuck: Some((first, n)),
            ..Fault::none(
                &format!(
                    "measurement stuck for {n} steps from t = {:.1} s",
                    first as f64 * 0.1
                ),
                s,
            )
        });
    }
    v.push(Fault {
        saturation: Some(8.0),
        ..Fault::none("plant saturates |u| at 8 N m (controller: 10)", s)
    });
    let mut all = Fault::none("noise + masses +20 % + damping + saturation 8 N m", s);
    all.noise = Some((0.01, 0.05, 9));
    all.plant.m1 *= 1.2;
    all.plant.m2 *= 1.2;
    all.plant.damping1 = 0.5;
    all.plant.damping2 = 0.5;
    all.saturation = Some(8.0);
    v.push(all);
    v
}

fn all_outcomes() -> Vec<Outcome> {
    let mut out = Vec::new();
    std::thread::scope(|scope| {
        let handles: Vec<_> = [Approach::A, Approach::B]
            .into_iter()
            .map(|a| {
                scope.spawn(move || {
                    let s = settings(a);
                    cases(&s).iter().map(|f| run(&s, f)).collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            out.extend(h.join().unwrap());
        }
    });
    out
}

fn table(outcomes: &[Outcome]) -> String {
    let mut t = String::from(
        "| case | status 0/1/2/3 | converged at | final abs(e) | min plant clearance [m] | steps in \
         collision (> 2 cm) | of which unannounced |\n|---|---|---|---|---|---|---|\n",
    );
    for o in outcomes {
        t += &format!(
            "| {} | {:?} | {} | {:.3} | {:.4} | {} | {} |\n",
            o.case,
            o.by_status,
            o.converged_at.map_or("no".into(), |t| format!("{t:.1} s")),
            o.final_error,
            o.min_clearance,
            o.collisions,
            o.unannounced.len()
        );
    }
    t
}

/// Every fault case runs to the end with valid reports; the table of outcomes is written.
#[test]
fn faults_and_mismatch_keep_valid_reports_and_are_tabulated() {
    let started = std::time::Instant::now();
    let outcomes = all_outcomes();
    let t = table(&outcomes);
    let secs = started.elapsed().as_secs_f64();
    eprintln!("{t}");
    write_result(
        env!("CARGO_MANIFEST_DIR"),
        "faults.txt",
        &format!("Rust closed loop, {SECONDS} s per case, {secs:.0} s in all\n{t}"),
    );
    for o in &outcomes {
        assert!(o.invalid.is_empty(), "{}: {:?}", o.case, o.invalid);
        assert_eq!(o.by_status.iter().sum::<usize>(), o.steps);
    }
    // Without a fault the swing is clear and ends near the bottom (error < 1; convergence to 0.05
    // takes longer than this run: tests/nmpc_closed_loop.rs checks it over 30 s).
    for o in outcomes.iter().filter(|o| o.case.ends_with("nominal")) {
        assert!(o.final_error < 1.0 && o.collisions == 0, "{}\n{t}", o.case);
    }
    // Where a fault drives the arm into the obstacle, the controller has said so.
    for o in &outcomes {
        assert!(
            o.unannounced.is_empty(),
            "{}: collisions without status 2/3 (step, clearance, status): {:?}\n{t}",
            o.case,
            o.unannounced
        );
    }
}
