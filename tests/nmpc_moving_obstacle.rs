//! The controller predicts each obstacle at constant velocity over the horizon: node k keeps clear
//! of the circle where its velocity takes it by t_k = k dt, and so does the path between the nodes.
#![forbid(unsafe_code)]

use std::f64::consts::FRAC_PI_2;

use arm_model::{Circle, Obstacle, clearance};
use arm_nmpc::controller::{OBSTACLE_TUBE_TIME, obstacle_growth, obstacle_lead_time};
use arm_nmpc::{Input, Nmpc, Settings, SolveStatus, State};
use nalgebra::Vector2;

/// A circle out of the arm's reach that moves into the left half of its swing, and its velocity
/// [m/s].
fn falling() -> (Circle, Vector2<f64>) {
    let c = Circle {
        center: Vector2::new(-2.6, -0.3),
        r: 0.25,
    };
    (c, Vector2::new(0.5, 0.0))
}

fn settings(moving: bool, swept: bool) -> Settings {
    let (c, v) = falling();
    let mut s = Settings {
        q: [15.0, 0.0, 15.0, 0.0],
        swept_clearance: swept,
        ..Settings::default()
    };
    s.solver.time_limit = 1e6;
    s.obstacles.push(c);
    if moving {
        s.obstacle_velocities = vec![Vector2::zeros(), v];
    }
    s
}

/// Lowest clearance of the plan's nodes 1..N to the falling circle where it is at each node.
fn clearance_to_moved(s: &Settings, c: &Nmpc) -> f64 {
    let (circle, v) = falling();
    c.plan().xs[1..]
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let t = (i + 1) as f64 * s.dt;
            clearance(&s.arm, x, &[circle.translated(&(v * t))])
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_plan_keeps_clear_of_where_a_moving_circle_will_be() {
    let x0 = State::new(FRAC_PI_2 + 0.1, 0.0, FRAC_PI_2 + 0.1, 0.0);
    // node rows only: with swept rows this cold start ends infeasible on the circle's path
    {
        let s = settings(true, false);
        let mut c = Nmpc::new(s.clone()).unwrap();
        let r = c.step(&x0, &Input::zeros()).unwrap();
        assert!(
            matches!(r.status, SolveStatus::Solved | SolveStatus::Inexact),
            "{r:?}"
        );
        let moved = clearance_to_moved(&s, &c);
        assert!(moved >= s.clearance_margin - 1e-6, "{moved}");
        assert!(r.predicted_clearance <= moved + 1e-12);
    }
    // A plan that takes the circle to stand still runs into it where it will be.
    let s = settings(false, false);
    let mut c = Nmpc::new(s.clone()).unwrap();
    c.step(&x0, &Input::zeros()).unwrap();
    let blind = clearance_to_moved(&s, &c);
    assert!(
        blind < -0.02,
        "the fixed-circle plan clears the moving one: {blind}"
    );
}

/// The plan keeps the margin plus the circle's growth from where it will be: what it covers in
/// the lead time (one `dt`, two with delay compensation) and, along the horizon, in up to
/// `OBSTACLE_TUBE_TIME` more: room for a turn the plan cannot foresee.
#[test]
fn a_moving_circle_is_kept_clear_by_its_growth() {
    let x0 = State::new(FRAC_PI_2 + 0.1, 0.0, FRAC_PI_2 + 0.1, 0.0);
    // slower than `falling`: its plan stays feasible with the grown circle
    let (circle, v) = (falling().0, 0.4 * falling().1);
    let speed = v.norm();
    for (delay, lead) in [(false, 0.1), (true, 0.2)] {
        let mut s = settings(true, false);
        s.obstacle_velocities[1] = v;
        s.delay_compensation = delay;
        assert_eq!(obstacle_lead_time(&s), lead);
        let t_far = 10.0 * s.dt;
        let grown = obstacle_growth(&s, speed, t_far);
        assert!((grown - speed * (lead + OBSTACLE_TUBE_TIME)).abs() < 1e-12);
        assert!((obstacle_growth(&s, speed, 0.0) - speed * lead).abs() < 1e-12);
        let mut c = Nmpc::new(s.clone()).unwrap();
        let r = c.step(&x0, &Input::zeros()).unwrap();
        assert!(
            matches!(r.status, SolveStatus::Solved | SolveStatus::Inexact),
            "{r:?}"
        );
        // every node keeps the margin from the grown circle, and the plan's reported clearance
        // is to the grown one
        let (mut spare, mut lowest) = (f64::INFINITY, f64::INFINITY);
        for (i, x) in c.plan().xs[1..].iter().enumerate() {
            let t = (i + 1) as f64 * s.dt;
            let h = clearance(&s.arm, x, &[circle.translated(&(v * t))]);
            let fixed = clearance(&s.arm, x, &s.obstacles[..1]);
            spare = spare.min(h - s.clearance_margin - obstacle_growth(&s, speed, t));
            lowest = lowest.min(fixed).min(h - obstacle_growth(&s, speed, t));
        }
        assert!(spare >= -1e-6, "{delay}: {spare}");
        assert!(
            (r.predicted_clearance - lowest).abs() < 1e-9,
            "{delay}: {r:?} {lowest}"
        );
    }
    // A circle at rest is not grown.
    let mut s = settings(false, false);
    s.delay_compensation = true;
    let mut c = Nmpc::new(s.clone()).unwrap();
    let r = c.step(&x0, &Input::zeros()).unwrap();
    assert!(r.predicted_clearance >= s.clearance_margin - 1e-6);
    assert!(r.predicted_clearance < s.clearance_margin + 0.01, "{r:?}");
}

#[test]
fn obstacle_velocities_are_validated() {
    let mut s = settings(true, false);
    s.obstacle_velocities[1][1] = f64::NAN;
    let e = s.validated().unwrap_err();
    assert_eq!(e.to_string(), "obstacle2_vy must be finite, was NaN");
    let mut s = settings(true, false);
    s.obstacle_velocities.push(Vector2::zeros());
    assert!(s.validated().is_err());
}

/// The Rust closed loop (swept rows on: node rows alone miss the link passing the circle between
/// nodes): the plant's dense clearance is to the moving circle and the controller is told where it
/// is at every step; predicting its motion keeps the plant clear, predicting it fixed does not.
#[test]
fn a_circle_moving_into_the_swing_is_avoided_in_closed_loop() {
    let x0 = State::new(FRAC_PI_2 + 0.1, 0.0, FRAC_PI_2 + 0.1, 0.0);
    let (_, v) = falling();
    let mut outcome = Vec::new();
    for predict in [true, false] {
        let s = settings(predict, true);
        let mut config = arm_nmpc::closed_loop::ClosedLoopConfig::matching(&s, 3.0);
        config.obstacle_velocities = vec![Vector2::zeros(), v];
        let mut c = Nmpc::new(s).unwrap();
        let run = arm_nmpc::closed_loop::run_with(&mut c, x0, &config).unwrap();
        outcome.push(run.min_plant_clearance());
    }
    assert!(
        outcome[0] >= 0.0,
        "predicted: plant clearance {}",
        outcome[0]
    );
    assert!(outcome[1] < 0.0, "fixed: plant clearance {}", outcome[1]);
}
