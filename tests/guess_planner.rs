//! Integration tests of the automatic initial guess (`arm_nmpc::guess`): paper case in both
//! conventions, free space, start in collision, no path, two obstacles, bad input, determinism.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use arm_model::{ArmParams, Circle, Convention, State, clearance};
use arm_nmpc::guess::{
    ConfigGrid, DEFAULT_MARGIN, DEFAULT_RESOLUTION, Guess, GuessProblem, plan, plan_with_grid,
};
use nalgebra::Vector2;

const OMEGA_MAX: [f64; 2] = [5.0, 5.0];
const U_MAX: [f64; 2] = [10.0, 10.0];
const DT: f64 = 0.1;

fn paper_obstacle() -> Vec<Circle> {
    vec![Circle {
        center: Vector2::new(0.75, 0.0),
        r: 0.4,
    }]
}

fn arm(convention: Convention) -> ArmParams {
    ArmParams {
        convention,
        ..ArmParams::default()
    }
}

/// Paper start (straight up) and goal (straight down), mapped to the convention.
fn paper_problem<'a>(
    arm: &'a ArmParams,
    obstacles: &'a [Circle],
    steps: usize,
) -> GuessProblem<'a> {
    let (x0, target) = match arm.convention {
        Convention::Absolute => (
            State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0),
            [-FRAC_PI_2, -FRAC_PI_2],
        ),
        Convention::Relative => (State::new(FRAC_PI_2, 0.0, 0.0, 0.0), [-FRAC_PI_2, 0.0]),
    };
    GuessProblem {
        arm,
        obstacles,
        x0,
        target,
        omega_max: OMEGA_MAX,
        u_max: U_MAX,
        dt: DT,
        steps,
    }
}

fn winding(lift: f64, target: f64) -> f64 {
    (lift - target) / TAU
}

fn is_integer(x: f64) -> bool {
    (x - x.round()).abs() < 1e-9
}

/// Minimum clearance along the whole timed path (dense in time) and along the straight chords
/// between consecutive returned states.
fn dense_min_clearance(g: &Guess, arm: &ArmParams, obstacles: &[Circle]) -> (f64, f64) {
    let n = ((g.duration.max(g.states.len() as f64 * DT)) / 1e-3).ceil() as usize;
    let path_min = (0..=n)
        .map(|k| clearance(arm, &g.path.state(k as f64 * 1e-3), obstacles))
        .fold(f64::INFINITY, f64::min);
    let chord_min = g
        .states
        .windows(2)
        .flat_map(|xs| {
            (0..=50).map(move |k| {
                let s = k as f64 / 50.0;
                xs[0] * (1.0 - s) + xs[1] * s
            })
        })
        .map(|x| clearance(arm, &x, obstacles))
        .fold(f64::INFINITY, f64::min);
    (path_min, chord_min)
}

/// The clearance guarantee of a found path: the margin along the timed path, half of it along the
/// chords between consecutive states. `context` prefixes the messages.
fn assert_keeps_margin(g: &Guess, arm: &ArmParams, obstacles: &[Circle], context: &str) {
    let (path_min, chord_min) = dense_min_clearance(g, arm, obstacles);
    assert!(
        path_min >= DEFAULT_MARGIN,
        "{context}path clearance {path_min}"
    );
    assert!(
        chord_min >= DEFAULT_MARGIN / 2.0,
        "{context}chord clearance {chord_min}"
    );
}

/// Every guarantee of a path found within the `steps` of the horizon: margin, limits, rest at
/// the target.
fn assert_complete_path(
    g: &Guess,
    arm: &ArmParams,
    obstacles: &[Circle],
    steps: usize,
    context: &str,
) {
    assert_keeps_margin(g, arm, obstacles, context);
    assert_limits(g, steps);
    assert_ends_at_rest_on(g, g.target);
}

/// The paper's goal is reached counter-clockwise: theta1 = 3 pi / 2, not -pi / 2.
fn assert_counter_clockwise_lift(g: &Guess, context: &str) {
    assert!(
        (g.target[0] - 1.5 * PI).abs() < 1e-12,
        "{context}theta1 lift {}",
        g.target[0]
    );
}

fn assert_limits(g: &Guess, steps: usize) {
    assert_eq!(g.states.len(), steps + 1);
    assert_eq!(g.inputs.len(), steps);
    for (k, x) in g.states.iter().enumerate().skip(1) {
        assert!(
            x[1].abs() <= OMEGA_MAX[0] + 1e-9 && x[3].abs() <= OMEGA_MAX[1] + 1e-9,
            "state {k}: {x}"
        );
    }
    for (k, u) in g.inputs.iter().enumerate() {
        assert!(
            u[0].abs() <= U_MAX[0] && u[1].abs() <= U_MAX[1],
            "input {k}: {u}"
        );
        assert!(u.iter().all(|v| v.is_finite()));
    }
}

fn assert_ends_at_rest_on(g: &Guess, target_state: [f64; 2]) {
    let last = g.states.last().unwrap();
    assert!(
        g.duration <= (g.states.len() - 1) as f64 * DT,
        "path takes {} s",
        g.duration
    );
    assert!(
        (last[0] - target_state[0]).abs() < 1e-12 && (last[2] - target_state[1]).abs() < 1e-12,
        "{last}"
    );
    assert_eq!((last[1], last[3]), (0.0, 0.0));
}

#[test]
fn paper_case_absolute_turns_counter_clockwise_and_keeps_clearance() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    let g = plan(&paper_problem(&a, &obs, 100)).unwrap();
    assert!(g.path_found && !g.start_in_collision);
    assert_counter_clockwise_lift(&g, "");
    assert!(
        is_integer(winding(g.target[1], -FRAC_PI_2)),
        "theta2 lift {}",
        g.target[1]
    );
    // theta1 moves monotonically counter-clockwise, never through the blocked band.
    for x in &g.states {
        assert!(x[0] >= FRAC_PI_2 - 1e-9 && x[0] <= 1.5 * PI + 1e-9, "{x}");
    }
    assert_complete_path(&g, &a, &obs, 100, "");
    // Holding at the (hanging, zero-torque) goal.
    let u_end = g.inputs.last().unwrap();
    assert!(u_end.norm() < 1e-9, "{u_end}");
}

#[test]
fn paper_case_short_horizon_is_the_first_part_of_the_motion() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    let long = plan(&paper_problem(&a, &obs, 100)).unwrap();
    let short = plan(&paper_problem(&a, &obs, 20)).unwrap();
    assert!(
        short.duration > 20.0 * DT,
        "the motion outlasts a 2 s horizon"
    );
    assert_eq!(short.duration, long.duration);
    assert_eq!(short.target, long.target);
    assert_eq!(&short.states[..], &long.states[..21]);
    assert_eq!(&short.inputs[..], &long.inputs[..20]);
    // Moving towards the goal already.
    assert!(short.states[20][0] > FRAC_PI_2 + 0.1);
}

#[test]
fn paper_case_relative_convention() {
    let a = arm(Convention::Relative);
    let obs = paper_obstacle();
    let g = plan(&paper_problem(&a, &obs, 100)).unwrap();
    assert!(g.path_found && !g.start_in_collision);
    assert_counter_clockwise_lift(&g, "");
    assert!(
        is_integer(winding(g.target[1], 0.0)),
        "elbow lift {}",
        g.target[1]
    );
    assert_complete_path(&g, &a, &obs, 100, "");
}

#[test]
fn obstacle_free_case_is_a_direct_path() {
    let a = arm(Convention::Absolute);
    let p = GuessProblem {
        obstacles: &[],
        ..paper_problem(&a, &[], 100)
    };
    let g = plan(&p).unwrap();
    assert!(g.path_found);
    assert_eq!(g.path.vertices().len(), 2, "{:?}", g.path.vertices());
    // Without obstacles the nearest lift is the literal one, here at equal distance: pi either way.
    assert!((g.target[0] - FRAC_PI_2).abs() - PI < 1e-9);
    assert_ends_at_rest_on(&g, g.target);
    // Unwrapped start far from the origin: the target lift follows it.
    let p = GuessProblem {
        x0: State::new(0.3 + 4.0 * TAU, 0.0, -0.2 - TAU, 0.0),
        target: [0.5, 0.1],
        ..p
    };
    let g = plan(&p).unwrap();
    assert_eq!(g.path.vertices().len(), 2);
    assert!(
        (g.target[0] - (0.5 + 4.0 * TAU)).abs() < 1e-9 && (g.target[1] - (0.1 - TAU)).abs() < 1e-9
    );
}

#[test]
fn start_in_collision_escapes_to_the_nearest_free_node() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    // Link 1 through the obstacle centre.
    let p = GuessProblem {
        x0: State::new(0.05, 0.0, FRAC_PI_2, 0.0),
        ..paper_problem(&a, &obs, 100)
    };
    assert!(clearance(&a, &p.x0, &obs) < 0.0);
    let g = plan(&p).unwrap();
    assert!(g.path_found && g.start_in_collision);
    assert!(
        is_integer(winding(g.target[0], -FRAC_PI_2))
            && is_integer(winding(g.target[1], -FRAC_PI_2))
    );
    // After the escape (first vertex) the path keeps the margin.
    let v = g.path.vertices();
    assert!(clearance(&a, &State::new(v[1][0], 0.0, v[1][1], 0.0), &obs) >= DEFAULT_MARGIN);
    // The escape is short: theta1 = 0.05 is inside the band |theta1| < 32.23 deg, nearest exit.
    assert!(v[1][0] > 0.05 && v[1][0] < 0.7, "{:?}", v[1]);
    assert!((v[1][1] - FRAC_PI_2).abs() < 0.05, "{:?}", v[1]);
    assert_ends_at_rest_on(&g, g.target);
    let last = g.states.last().unwrap();
    assert!(clearance(&a, last, &obs) >= DEFAULT_MARGIN);
}

#[test]
fn no_path_when_the_obstacle_covers_the_base() {
    let a = arm(Convention::Absolute);
    let obs = vec![Circle {
        center: Vector2::new(0.0, 0.0),
        r: 0.5,
    }];
    let g = plan(&paper_problem(&a, &obs, 100)).unwrap();
    assert!(!g.path_found && g.start_in_collision);
    // Straight line to the nearest lift (equal distance both ways here: either is the literal
    // nearest_equivalent of the start).
    assert_eq!(g.path.vertices().len(), 2);
    assert_eq!(
        g.target,
        [arm_model::nearest_equivalent(-FRAC_PI_2, FRAC_PI_2); 2]
    );
    assert_ends_at_rest_on(&g, g.target);
}

#[test]
fn no_path_when_the_target_is_enclosed() {
    let a = arm(Convention::Absolute);
    // Target straight down sits inside this obstacle.
    let obs = vec![Circle {
        center: Vector2::new(0.0, -1.5),
        r: 0.3,
    }];
    let g = plan(&paper_problem(&a, &obs, 100)).unwrap();
    assert!(!g.path_found && !g.start_in_collision);
}

#[test]
fn two_obstacles_force_a_bent_path() {
    // The paper obstacle blocks the clockwise swing of link 1; the second, up and to the left,
    // blocks both straight lines to the two lifts of theta2, so the path must bend.
    let obs = vec![
        Circle {
            center: Vector2::new(0.75, 0.0),
            r: 0.4,
        },
        Circle {
            center: Vector2::new(-0.6, 1.2),
            r: 0.3,
        },
    ];
    for conv in [Convention::Absolute, Convention::Relative] {
        let a = arm(conv);
        let grid = ConfigGrid::new(&a, &obs, DEFAULT_RESOLUTION, DEFAULT_MARGIN).unwrap();
        let p = paper_problem(&a, &obs, 100);
        let start = [p.x0[0], p.x0[2]];
        // The lifts of theta2 within half a turn of the start (both, in the absolute case).
        for k2 in -1..=1 {
            let lift = [1.5 * PI, p.target[1] + k2 as f64 * TAU];
            if (lift[1] - start[1]).abs() > PI + 1e-9 {
                continue;
            }
            assert!(
                !grid.segment_clear(start, lift, 0.0),
                "{conv:?}: straight line to {lift:?}"
            );
        }
        let g = plan_with_grid(&grid, &p).unwrap();
        assert!(g.path_found, "{conv:?}");
        assert!(
            g.path.vertices().len() >= 3,
            "{conv:?}: {:?}",
            g.path.vertices()
        );
        assert_counter_clockwise_lift(&g, &format!("{conv:?}: "));
        assert_complete_path(&g, &a, &obs, 100, &format!("{conv:?}: "));
    }
}

#[test]
fn narrow_passage_above_the_margin_is_used() {
    // Link 1 passes this obstacle with 0.045 m clearance at 132 deg: more than the 0.02 m margin,
    // less than margin plus half a grid cell, so only per-edge certification finds the way.
    let a = arm(Convention::Absolute);
    let obs = vec![
        Circle {
            center: Vector2::new(0.75, 0.0),
            r: 0.4,
        },
        Circle {
            center: Vector2::new(-0.9, 1.0),
            r: 0.3,
        },
    ];
    let g = plan(&paper_problem(&a, &obs, 100)).unwrap();
    assert!(g.path_found);
    assert_counter_clockwise_lift(&g, "");
    let (path_min, _) = dense_min_clearance(&g, &a, &obs);
    assert!(
        (DEFAULT_MARGIN..0.05).contains(&path_min),
        "path clearance {path_min}"
    );
}

#[test]
fn start_at_the_target_holds_still() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    let x = State::new(-FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0);
    let p = GuessProblem {
        x0: x,
        ..paper_problem(&a, &obs, 10)
    };
    let g = plan(&p).unwrap();
    assert!(g.path_found);
    assert_eq!(g.duration, 0.0);
    assert_eq!(g.target, [-FRAC_PI_2, -FRAC_PI_2]);
    assert!(g.states.iter().all(|s| *s == x));
    assert!(
        g.inputs
            .iter()
            .all(|u| (u - a.holding_input(&x)).norm() < 1e-12)
    );
}

#[test]
fn moving_start_keeps_the_measured_state_and_velocity_along_the_path() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    let p = GuessProblem {
        x0: State::new(2.0, 1.5, 2.0, 1.5),
        ..paper_problem(&a, &obs, 30)
    };
    let g = plan(&p).unwrap();
    assert!(g.path_found);
    assert_eq!(g.states[0], p.x0);
    assert_counter_clockwise_lift(&g, "");
    // The path continues the counter-clockwise motion without first stopping.
    assert!(
        g.states[1][1] > 1.0 && g.states[1][0] > 2.0,
        "{}",
        g.states[1]
    );
    assert_limits(&g, 30);
}

#[test]
fn bad_input_is_refused_naming_the_field() {
    let a = arm(Convention::Absolute);
    let obs = paper_obstacle();
    let base = paper_problem(&a, &obs, 20);
    let cases: Vec<(GuessProblem, &str)> = vec![
        (
            GuessProblem {
                x0: State::new(f64::NAN, 0.0, 0.0, 0.0),
                ..base
            },
            "x0.theta1",
        ),
        (
            GuessProblem {
                x0: State::new(0.0, 0.0, 0.0, f64::INFINITY),
                ..base
            },
            "x0.omega2",
        ),
        (
            GuessProblem {
                target: [0.0, f64::NAN],
                ..base
            },
            "target.theta2",
        ),
        (GuessProblem { dt: 0.0, ..base }, "dt"),
        (
            GuessProblem {
                dt: f64::NAN,
                ..base
            },
            "dt",
        ),
        (GuessProblem { steps: 0, ..base }, "steps"),
        (
            GuessProblem {
                omega_max: [5.0, -1.0],
                ..base
            },
            "omega_max[1]",
        ),
        (
            GuessProblem {
                u_max: [f64::NAN, 10.0],
                ..base
            },
            "u_max[0]",
        ),
    ];
    for (p, field) in cases {
        let e = plan(&p).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().starts_with(field), "{e}");
    }
    let e = plan(&GuessProblem { steps: 0, ..base }).unwrap_err();
    assert_eq!(e.to_string(), "steps must be >= 1, was 0");
    // A grid for another obstacle set is refused.
    let grid = ConfigGrid::new(&a, &[], 36, DEFAULT_MARGIN).unwrap();
    assert_eq!(plan_with_grid(&grid, &base).unwrap_err().field, "grid");
}

#[test]
fn planning_is_deterministic_bit_for_bit() {
    for conv in [Convention::Absolute, Convention::Relative] {
        let a = arm(conv);
        let obs = vec![
            Circle {
                center: Vector2::new(0.75, 0.0),
                r: 0.4,
            },
            Circle {
                center: Vector2::new(-1.6, 0.0),
                r: 0.3,
            },
        ];
        let p = paper_problem(&a, &obs, 60);
        let g1 = plan(&p).unwrap();
        let g2 = plan(&p).unwrap();
        let bits = |g: &Guess| {
            g.states
                .iter()
                .flat_map(|x| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                .chain(
                    g.inputs
                        .iter()
                        .flat_map(|u| u.iter().map(|v| v.to_bits()).collect::<Vec<_>>()),
                )
                .collect::<Vec<u64>>()
        };
        assert_eq!(bits(&g1), bits(&g2));
        assert_eq!(g1, g2);
    }
}

#[test]
fn random_scenes_keep_every_guarantee() {
    let mut seed = 7u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut found = 0;
    for trial in 0..40 {
        let conv = if trial % 2 == 0 {
            Convention::Absolute
        } else {
            Convention::Relative
        };
        let a = arm(conv);
        let count = 1 + (rnd() * 3.0) as usize;
        let obs: Vec<Circle> = (0..count)
            .map(|_| {
                let ang = rnd() * TAU;
                let d = 0.5 + rnd() * 1.6;
                Circle {
                    center: Vector2::new(d * ang.cos(), d * ang.sin()),
                    r: 0.1 + rnd() * 0.4,
                }
            })
            .collect();
        let x0 = State::new(
            (rnd() - 0.5) * 20.0,
            (rnd() - 0.5) * 8.0,
            (rnd() - 0.5) * 20.0,
            (rnd() - 0.5) * 8.0,
        );
        let target = [(rnd() - 0.5) * 20.0, (rnd() - 0.5) * 20.0];
        let p = GuessProblem {
            x0,
            target,
            ..paper_problem(&a, &obs, 120)
        };
        let g = plan(&p).unwrap();
        assert_eq!(g.states[0], x0);
        for j in 0..2 {
            assert!(
                is_integer(winding(g.target[j], target[j])),
                "trial {trial}: {:?}",
                g.target
            );
        }
        assert_limits(&g, 120);
        if g.duration <= 12.0 {
            assert_ends_at_rest_on(&g, g.target);
        }
        if g.path_found && !g.start_in_collision {
            found += 1;
            assert_keeps_margin(&g, &a, &obs, &format!("trial {trial}: "));
        }
    }
    assert!(found >= 15, "only {found} scenes had a path");
}
