//! Automatic initial guess for the multiple-shooting NMPC: a collision-free configuration-space
//! path from the measured state to the cheapest lift of the target, timed within speed and
//! acceleration limits, sampled at the OCP's step and completed with inverse-dynamics inputs.
//!
//! Pipeline: [`ConfigGrid`] (occupancy of the torus, certified along grid edges) -> A* with
//! winding tracking and time edge costs `max(|d1|/w1, |d2|/w2)` (`search`) -> shortcut with
//! certified-clear straight segments -> trapezoidal timing along the path ([`TimedPath`]) ->
//! states `x_k` at `k dt` and inputs `u_k = ID(x_k, (omega_{k+1} - omega_k)/dt)` clipped to
//! `u_max`. The planned path keeps the grid's margin along its whole length (not only at the
//! samples); the inputs are plausible, not dynamically exact (the OCP fixes the defects).

mod grid;
mod search;
mod timing;

use std::fmt;

use arm_model::{ArmParams, Circle, Input, State};
use nalgebra::Vector2;

pub use grid::{ConfigGrid, DEFAULT_MARGIN, DEFAULT_RESOLUTION};
pub use timing::TimedPath;

/// One planning request.
#[derive(Debug, Clone, Copy)]
pub struct GuessProblem<'a> {
    pub arm: &'a ArmParams,
    pub obstacles: &'a [Circle],
    /// measured state `[theta1, omega1, theta2, omega2]`, angles unwrapped
    pub x0: State,
    /// target `(theta1, theta2)` \[rad\], any representative
    pub target: [f64; 2],
    /// joint speed limits \[rad/s\], > 0
    pub omega_max: [f64; 2],
    /// input limits \[N m\], > 0
    pub u_max: [f64; 2],
    /// OCP step \[s\], > 0
    pub dt: f64,
    /// horizon N, >= 1
    pub steps: usize,
}

/// The initial trajectory for the OCP.
#[derive(Debug, Clone, PartialEq)]
pub struct Guess {
    /// `x_0..x_N` at `k dt`; `x_0` is the measurement
    pub states: Vec<State>,
    /// `u_0..u_{N-1}`, clipped to `u_max`
    pub inputs: Vec<Input>,
    /// the lift of the target the path ends at (unwrapped)
    pub target: [f64; 2],
    /// false: no collision-free path exists on the grid; the guess is the straight line to the
    /// nearest lift of the target and ignores the obstacles
    pub path_found: bool,
    /// the start violates the margin (or no free node is in straight reach); the path first
    /// moves straight to the nearest free grid node
    pub start_in_collision: bool,
    /// time \[s\] the whole timed path takes to reach rest on the target (may exceed `N dt`)
    pub duration: f64,
    /// the whole timed path, for sampling beyond the horizon
    pub path: TimedPath,
}

/// Bad planning input: which field, and why (with its value).
#[derive(Debug, Clone, PartialEq)]
pub struct GuessError {
    pub field: String,
    pub reason: String,
}

impl GuessError {
    fn new(field: impl Into<String>, reason: impl Into<String>) -> GuessError {
        GuessError {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for GuessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.field, self.reason)
    }
}

impl std::error::Error for GuessError {}

/// Timing limits as fractions of the hard limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSettings {
    /// planned joint speed as a fraction of `omega_max`, in (0, 1]
    pub speed_fraction: f64,
    /// planned joint acceleration as a fraction of the gravity-free estimate from `u_max` and the
    /// largest mass-matrix entries, in (0, 1]; the rest is headroom for gravity and Coriolis
    pub accel_fraction: f64,
}

impl Default for PlanSettings {
    fn default() -> Self {
        PlanSettings {
            speed_fraction: 0.8,
            accel_fraction: 0.5,
        }
    }
}

/// Plan with a grid built on the fly ([`DEFAULT_RESOLUTION`], [`DEFAULT_MARGIN`]).
pub fn plan(p: &GuessProblem) -> Result<Guess, GuessError> {
    validate(p)?;
    let grid = ConfigGrid::new(p.arm, p.obstacles, DEFAULT_RESOLUTION, DEFAULT_MARGIN)?;
    plan_with_grid(&grid, p)
}

/// Plan on a cached grid, which must have been built for the same arm geometry and obstacles.
pub fn plan_with_grid(grid: &ConfigGrid, p: &GuessProblem) -> Result<Guess, GuessError> {
    plan_with_settings(grid, p, &PlanSettings::default())
}

/// [`plan_with_grid`] with explicit timing settings.
pub fn plan_with_settings(
    grid: &ConfigGrid,
    p: &GuessProblem,
    settings: &PlanSettings,
) -> Result<Guess, GuessError> {
    validate(p)?;
    for (name, v) in [
        ("settings.speed_fraction", settings.speed_fraction),
        ("settings.accel_fraction", settings.accel_fraction),
    ] {
        if !(v > 0.0 && v <= 1.0) {
            return Err(GuessError::new(name, format!("must be in (0, 1], was {v}")));
        }
    }
    if !grid.matches(p.arm, p.obstacles) {
        return Err(GuessError::new(
            "grid",
            "was built for a different arm geometry or obstacle set than the problem",
        ));
    }

    let start = [p.x0[0], p.x0[2]];
    let w = [
        p.omega_max[0] * settings.speed_fraction,
        p.omega_max[1] * settings.speed_fraction,
    ];
    let found = search::search(grid, start, p.target, w);
    let vertices = if found.found {
        timing::shortcut(grid, &found.vertices, grid.margin())
    } else {
        found.vertices.clone()
    };
    let alpha = accel_limits(p.arm, p.u_max, settings.accel_fraction);
    let path = TimedPath::new(&vertices, w, alpha, p.dt, [p.x0[1], p.x0[3]]);

    let mut states = Vec::with_capacity(p.steps + 1);
    states.push(p.x0);
    for k in 1..=p.steps {
        states.push(path.state(k as f64 * p.dt));
    }
    let inputs = inputs_from_states(p.arm, &states, p.dt, p.u_max);
    Ok(Guess {
        states,
        inputs,
        target: found.target,
        path_found: found.found,
        start_in_collision: found.start_in_collision,
        duration: path.duration(),
        path,
    })
}

impl Guess {
    /// The same collision-free polyline, travelled at constant path speed so that it arrives at
    /// its end at `arrival` \[s\] (then rests there), sampled at `p.dt` for `p.steps` steps, rates
    /// clipped to `omega_max`, inputs from [`inputs_from_states`]; `x_0` stays the measurement.
    ///
    /// For a terminal constraint the planner's own timing (at a fraction of the limits, ending at
    /// rest) can take longer than the horizon; its truncation then leaves the first OCP far from
    /// the terminal set, where the elastic SQP stopped at infeasible stationary points (slack 2.25
    /// on approach B, N = 20, eps = 0.01), while a guess that arrives in time led to the feasible
    /// optimum (the one CasADi + IPOPT finds).
    pub fn arriving_by(&self, p: &GuessProblem, arrival: f64) -> Guess {
        let v = self.path.vertices();
        let mut cum = Vec::with_capacity(v.len());
        cum.push(0.0);
        for w in v.windows(2) {
            let l = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            cum.push(cum.last().copied().unwrap_or(0.0) + l);
        }
        let total = cum.last().copied().unwrap_or(0.0);
        let arrival = arrival.max(p.dt);
        let speed = total / arrival;
        let mut states = Vec::with_capacity(p.steps + 1);
        states.push(p.x0);
        for k in 1..=p.steps {
            let t = k as f64 * p.dt;
            let s = (speed * t).min(total);
            let i = cum
                .partition_point(|c| *c <= s)
                .clamp(1, v.len().max(2) - 1);
            let (a, b) = if v.len() >= 2 {
                (v[i - 1], v[i])
            } else {
                let end = v.first().copied().unwrap_or([p.x0[0], p.x0[2]]);
                (end, end)
            };
            let seg = cum.get(i).copied().unwrap_or(0.0) - cum.get(i - 1).copied().unwrap_or(0.0);
            let f = if seg > 0.0 {
                ((s - cum[i - 1]) / seg).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let moving = t < arrival && seg > 0.0;
            let rate = |j: usize| {
                if moving {
                    ((b[j] - a[j]) / seg * speed).clamp(-p.omega_max[j], p.omega_max[j])
                } else {
                    0.0
                }
            };
            states.push(State::new(
                a[0] + f * (b[0] - a[0]),
                rate(0),
                a[1] + f * (b[1] - a[1]),
                rate(1),
            ));
        }
        let inputs = inputs_from_states(p.arm, &states, p.dt, p.u_max);
        Guess {
            states,
            inputs,
            duration: arrival.min(self.duration),
            ..self.clone()
        }
    }
}

/// Inputs `u_k = ID(x_k, (omega_{k+1} - omega_k) / dt)` clipped to `+-u_max`, one per interval of
/// `states` (for completing any state trajectory, e.g. a shifted plan, the same way as [`plan`]).
pub fn inputs_from_states(
    arm: &ArmParams,
    states: &[State],
    dt: f64,
    u_max: [f64; 2],
) -> Vec<Input> {
    states
        .windows(2)
        .map(|xs| {
            let qdd = Vector2::new((xs[1][1] - xs[0][1]) / dt, (xs[1][3] - xs[0][3]) / dt);
            let u = arm.inverse_dynamics(&xs[0], &qdd);
            Input::new(
                u[0].clamp(-u_max[0], u_max[0]),
                u[1].clamp(-u_max[1], u_max[1]),
            )
        })
        .collect()
}

/// Joint acceleration limits \[rad/s^2\] that the inputs can produce without gravity: the largest
/// box `alpha` with `sum_k max|M_jk| alpha_k <= u_max_j` shaped like `u_max_j / max M_jj`, scaled
/// by `fraction`. The maxima are taken over a grid of configurations, so any convention works.
fn accel_limits(arm: &ArmParams, u_max: [f64; 2], fraction: f64) -> [f64; 2] {
    let mut mmax = [[0.0f64; 2]; 2];
    let k = 24;
    for a in 0..k {
        for b in 0..k {
            let th = |i: usize| i as f64 * std::f64::consts::TAU / k as f64;
            let m = arm.mass_matrix(&State::new(th(a), 0.0, th(b), 0.0));
            for r in 0..2 {
                for c in 0..2 {
                    mmax[r][c] = mmax[r][c].max(m[(r, c)].abs());
                }
            }
        }
    }
    let shape = [u_max[0] / mmax[0][0], u_max[1] / mmax[1][1]];
    let kappa = (0..2)
        .map(|r| u_max[r] / (mmax[r][0] * shape[0] + mmax[r][1] * shape[1]))
        .fold(f64::INFINITY, f64::min);
    [fraction * kappa * shape[0], fraction * kappa * shape[1]]
}

fn validate(p: &GuessProblem) -> Result<(), GuessError> {
    p.arm.validate().map_err(|e| {
        GuessError::new(
            format!("arm.{}", e.field),
            format!("{}, was {}", e.reason, e.value),
        )
    })?;
    grid::validate_obstacles(p.obstacles)?;
    for (k, name) in ["x0.theta1", "x0.omega1", "x0.theta2", "x0.omega2"]
        .iter()
        .enumerate()
    {
        if !p.x0[k].is_finite() {
            return Err(GuessError::new(
                *name,
                format!("must be finite, was {}", p.x0[k]),
            ));
        }
    }
    for (j, name) in ["target.theta1", "target.theta2"].iter().enumerate() {
        if !p.target[j].is_finite() {
            return Err(GuessError::new(
                *name,
                format!("must be finite, was {}", p.target[j]),
            ));
        }
    }
    for (j, name) in ["omega_max[0]", "omega_max[1]"].iter().enumerate() {
        let v = p.omega_max[j];
        if !(v.is_finite() && v > 0.0) {
            return Err(GuessError::new(
                *name,
                format!("must be finite and > 0, was {v}"),
            ));
        }
    }
    for (j, name) in ["u_max[0]", "u_max[1]"].iter().enumerate() {
        let v = p.u_max[j];
        if !(v.is_finite() && v > 0.0) {
            return Err(GuessError::new(
                *name,
                format!("must be finite and > 0, was {v}"),
            ));
        }
    }
    if !(p.dt.is_finite() && p.dt > 0.0) {
        return Err(GuessError::new(
            "dt",
            format!("must be finite and > 0, was {}", p.dt),
        ));
    }
    if p.steps == 0 {
        return Err(GuessError::new("steps", "must be >= 1, was 0"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arriving_by_reaches_the_end_at_the_arrival_time_and_rests() {
        use std::f64::consts::FRAC_PI_2;
        let arm = ArmParams::default();
        let p = GuessProblem {
            arm: &arm,
            obstacles: &[],
            x0: State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0),
            target: [-FRAC_PI_2, -FRAC_PI_2],
            omega_max: [5.0, 5.0],
            u_max: [10.0, 10.0],
            dt: 0.1,
            steps: 20,
        };
        let g = plan(&p).unwrap();
        assert!(g.duration > 2.0, "{}", g.duration);
        let a = g.arriving_by(&p, 1.6);
        assert_eq!(a.states.len(), 21);
        assert_eq!(a.inputs.len(), 20);
        assert_eq!(a.states[0], p.x0);
        let end = *g.path.vertices().last().unwrap();
        for x in &a.states[16..] {
            assert!((x[0] - end[0]).abs() < 1e-12 && (x[2] - end[1]).abs() < 1e-12);
            assert_eq!((x[1], x[3]), (0.0, 0.0));
        }
        // Constant path speed L / 1.6 s: a step is never longer than L / 16, and equal to it when
        // it stays on one edge of the polyline.
        let v = g.path.vertices();
        let len: f64 = v
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum();
        let steps: Vec<f64> = a.states[1..=16]
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][2] - w[0][2]))
            .collect();
        assert!(
            steps.iter().all(|d| *d <= len / 16.0 * (1.0 + 1e-9)),
            "{steps:?}"
        );
        let full = steps
            .iter()
            .filter(|d| (*d - len / 16.0).abs() < 1e-9)
            .count();
        assert!(full + v.len() >= steps.len(), "{steps:?}");
        assert!(
            a.states
                .iter()
                .all(|x| x[1].abs() <= 5.0 && x[3].abs() <= 5.0)
        );
    }

    #[test]
    fn paper_accel_limits() {
        // M = [[2, c], [c, 1]], u_max = 10: shape (5, 10), rows 20 kappa, 15 kappa <= 10.
        let a = accel_limits(&ArmParams::default(), [10.0, 10.0], 1.0);
        assert!(
            (a[0] - 2.5).abs() < 1e-12 && (a[1] - 5.0).abs() < 1e-12,
            "{a:?}"
        );
    }
}
