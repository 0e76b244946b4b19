//! The problems of the reliability Monte Carlo: seeded random closed-loop problems (start, goal, one
//! or two obstacles, convention, approach, horizon, weights, integrator) that the initial-guess
//! planner can solve. `tests/reliability_monte_carlo.rs` runs them through the Rust closed loop and
//! emits them (`RELIABILITY_MC_EMIT`) for `scripts/campaign.py`, which runs them through the FMUs:
//! one sampler, one seed, the same problems. It tests the solver over its tunings; the user's task on
//! the FMU's defaults (random holdable targets, moving obstacles) is the campaign
//! `scripts/campaigns/user_task.toml`.

use arm_model::{Circle, Convention, Rng, State, clearance};
use nalgebra::Vector2;

use crate::guess::{self, GuessProblem};
use crate::settings::{Approach, Integrator, Settings};

/// Wall-time limit of one solve in the Rust Monte Carlo [s].
pub const TIME_LIMIT: f64 = 0.5;
/// Clearance required at the start and at the goal [m].
pub const END_CLEARANCE: f64 = 0.05;

/// One problem: the controller's settings (the plant uses the same model) and the start state.
#[derive(Debug, Clone)]
pub struct Problem {
    pub id: usize,
    pub settings: Settings,
    pub x0: State,
}

impl Problem {
    /// One line for failure messages.
    pub fn describe(&self) -> String {
        let s = &self.settings;
        format!(
            "problem {}: {:?} {:?} {:?} N = {} eps = {:.3} q = {:?} x0 = [{:.3}, {:.3}, {:.3}, \
             {:.3}] target = [{:.3}, {:.3}] obstacles = {:?}",
            self.id,
            s.arm.convention,
            s.approach,
            s.integrator,
            s.horizon,
            s.epsilon,
            s.q,
            self.x0[0],
            self.x0[1],
            self.x0[2],
            self.x0[3],
            s.target[0],
            s.target[1],
            s.obstacles
                .iter()
                .map(|c| (c.center[0], c.center[1], c.r))
                .collect::<Vec<_>>()
        )
    }

    /// The problem as a JSON object whose keys are FMU parameter names (`x0` is the plant's start,
    /// `obstacles` the circles `[x, y, r]`); numbers round-trip exactly.
    pub fn to_json(&self) -> String {
        let s = &self.settings;
        let n = |v: f64| format!("{v:?}");
        let list = |v: &[f64]| v.iter().map(|&x| n(x)).collect::<Vec<_>>().join(", ");
        let obstacles = s
            .obstacles
            .iter()
            .map(|c| format!("[{}]", list(&[c.center[0], c.center[1], c.r])))
            .collect::<Vec<_>>()
            .join(", ");
        format!(
            "{{\"id\": {}, \"convention\": {}, \"approach\": {}, \"integrator\": {}, \"horizon\": {}, \
             \"epsilon\": {}, \"q1\": {}, \"q2\": {}, \"q3\": {}, \"q4\": {}, \"time_limit\": {}, \
             \"x0\": [{}], \"target\": [{}], \"obstacles\": [{}]}}",
            self.id,
            s.arm.convention.index(),
            s.approach.index(),
            s.integrator.index(),
            s.horizon,
            n(s.epsilon),
            n(s.q[0]),
            n(s.q[1]),
            n(s.q[2]),
            n(s.q[3]),
            n(s.solver.time_limit),
            list(self.x0.as_slice()),
            list(&s.target),
            obstacles
        )
    }
}

/// A random problem whose goal the planner can reach (rejection sampling, seeded by `id`).
pub fn problem(seed: u64, id: usize) -> Problem {
    let mut rng = Rng::new(seed.wrapping_mul(1_000_003).wrapping_add(id as u64));
    loop {
        let mut s = Settings::default();
        s.arm.convention = if rng.chance(0.5) {
            Convention::Absolute
        } else {
            Convention::Relative
        };
        s.integrator = if rng.chance(0.5) {
            Integrator::Euler
        } else {
            Integrator::Rk4
        };
        if rng.chance(0.5) {
            s.approach = Approach::A;
            s.horizon = 10 + rng.below(21);
            let q = *rng.pick(&[1.0, 5.0, 15.0]);
            s.q = [q, 0.0, q, 0.0];
        } else {
            s.approach = Approach::B;
            s.horizon = 15 + rng.below(16);
            s.epsilon = rng.range(0.01, 0.5);
            s.q = [15.0, 0.0, 15.0, 0.0];
        }
        s.solver.time_limit = TIME_LIMIT;
        let n_obstacles = if rng.chance(0.7) { 1 } else { 2 };
        s.obstacles = (0..n_obstacles)
            .map(|_| {
                let d = rng.range(0.5, 1.8);
                let a = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
                Circle {
                    center: Vector2::new(d * a.cos(), d * a.sin()),
                    r: rng.range(0.1, 0.4),
                }
            })
            .collect();
        let pi = std::f64::consts::PI;
        let x0 = State::new(
            rng.range(-pi, pi),
            rng.range(-1.0, 1.0),
            rng.range(-pi, pi),
            rng.range(-1.0, 1.0),
        );
        s.target = [rng.range(-pi, pi), rng.range(-pi, pi)];
        let goal = State::new(s.target[0], 0.0, s.target[1], 0.0);
        if clearance(&s.arm, &x0, &s.obstacles) < END_CLEARANCE
            || clearance(&s.arm, &goal, &s.obstacles) < END_CLEARANCE
        {
            continue;
        }
        let g = guess::plan(&GuessProblem {
            arm: &s.arm,
            obstacles: &s.obstacles,
            x0,
            target: s.target,
            omega_max: s.omega_max,
            u_max: s.u_max,
            dt: s.dt,
            steps: s.horizon,
        });
        match g {
            Ok(g) if g.path_found && !g.start_in_collision => {
                return Problem {
                    id,
                    settings: s.validated().expect("valid settings"),
                    x0,
                };
            }
            _ => continue,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problems_depend_on_seed_and_id_only_and_are_valid() {
        let a = problem(2024, 3);
        let b = problem(2024, 3);
        assert_eq!(a.to_json(), b.to_json());
        assert_ne!(a.to_json(), problem(2024, 4).to_json());
        assert!(clearance(&a.settings.arm, &a.x0, &a.settings.obstacles) >= END_CLEARANCE);
        assert!(a.to_json().starts_with("{\"id\": 3, "));
    }
}
