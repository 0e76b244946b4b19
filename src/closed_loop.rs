//! Closed loop in Rust (no FMI): the controller against the accurate plant
//! (`arm_model::integrate_interval`, RK4 substeps of 1 ms, zero-order hold, dense clearance), and the
//! convergence test used by tests, benches and scripts.
//!
//! Step k: the controller gets the plant state at `t_k = k dt` and returns `u_k`; the plant holds
//! `u_k` over `[t_k, t_k + dt]` (Gauss-Seidel, the paper's zero-delay MPC). With `jacobi` the plant
//! holds the previous command instead (the command reaches it one step late, as with fmpy's SSP
//! runner); the controller is then told that command as the one in flight.

use arm_model::{ArmParams, Circle, Input, Obstacle, State, integrate_interval_moving};
use nalgebra::Vector2;

use crate::controller::{Nmpc, StepProfile, StepReport, wrapped_error};
use crate::error::NmpcError;
use crate::settings::Settings;

/// Plant substep [s].
pub const PLANT_SUBSTEP: f64 = 1e-3;
/// Convergence tolerance on |x - x_target| (angles wrapped, rates included).
pub const CONVERGENCE_TOL: f64 = 0.05;

/// How to run the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopConfig {
    /// Simulated time [s] (steps = round(duration / dt)).
    pub duration: f64,
    /// Plant parameters (the controller's model by default).
    pub plant: ArmParams,
    /// Obstacles the plant's clearance is measured against, where they are at t = 0.
    pub obstacles: Vec<Circle>,
    /// Their velocities [m/s] (none past the end: at rest); with any, the controller is told the
    /// obstacles' positions at every step (its settings' velocities are its prediction).
    pub obstacle_velocities: Vec<Vector2<f64>>,
    /// The command reaches the plant one step late (Jacobi master).
    pub jacobi: bool,
}

impl ClosedLoopConfig {
    /// The controller's own model and obstacles, Gauss-Seidel.
    pub fn matching(settings: &Settings, duration: f64) -> ClosedLoopConfig {
        ClosedLoopConfig {
            duration,
            plant: settings.arm,
            obstacles: settings.obstacles.clone(),
            obstacle_velocities: settings.obstacle_velocities.clone(),
            jacobi: false,
        }
    }
}

/// One controller step and the plant interval that follows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Time of the measurement [s].
    pub t: f64,
    /// Measured plant state at `t`.
    pub x: State,
    /// Input the plant held over `[t, t + dt]`.
    pub u: Input,
    /// The controller's report of this step.
    pub report: StepReport,
    /// Where its time went.
    pub profile: StepProfile,
    /// Minimum plant clearance over `[t, t + dt]`, dense in time [m].
    pub plant_min_clearance: f64,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    pub records: Vec<StepRecord>,
    /// Plant state at the end, `t = steps * dt`.
    pub final_state: State,
    pub final_time: f64,
    /// Target angles of the controller (any representative).
    pub target: [f64; 2],
}

impl ClosedLoopRun {
    /// Time from which |x - x_target| < `tol` (angles wrapped) holds at every sample until the end,
    /// the final state included; None if the end itself is not converged.
    pub fn converged_since(&self, tol: f64) -> Option<f64> {
        if wrapped_error(&self.final_state, self.target) >= tol {
            return None;
        }
        let mut since = self.final_time;
        for r in self.records.iter().rev() {
            if wrapped_error(&r.x, self.target) < tol {
                since = r.t;
            } else {
                break;
            }
        }
        Some(since)
    }

    /// Minimum plant clearance over the whole run [m].
    pub fn min_plant_clearance(&self) -> f64 {
        self.records
            .iter()
            .map(|r| r.plant_min_clearance)
            .fold(f64::INFINITY, f64::min)
    }

    /// Some step applied a fallback input.
    pub fn any_fallback(&self) -> bool {
        self.records.iter().any(|r| r.report.fallback.is_some())
    }

    /// Sum over the steps of the stage cost `e' Q e + u' R u` (angles wrapped) actually incurred.
    pub fn closed_loop_cost(&self, q: &[f64; 4], r: &[f64; 2]) -> f64 {
        self.records
            .iter()
            .map(|s| {
                let e = [
                    arm_model::wrap_angle(s.x[0] - self.target[0]),
                    s.x[1],
                    arm_model::wrap_angle(s.x[2] - self.target[1]),
                    s.x[3],
                ];
                (0..4).map(|i| q[i] * e[i] * e[i]).sum::<f64>()
                    + r[0] * s.u[0] * s.u[0]
                    + r[1] * s.u[1] * s.u[1]
            })
            .sum()
    }
}

/// `obstacles` where `velocities` take them by time `t`.
fn moved(obstacles: &[Circle], velocities: &[Vector2<f64>], t: f64) -> Vec<Circle> {
    let at = |(i, c): (usize, &Circle)| match velocities.get(i) {
        Some(v) => c.translated(&(v * t)),
        None => *c,
    };
    obstacles.iter().enumerate().map(at).collect()
}

/// Run a fresh controller with `settings` from `x0`.
pub fn run(settings: &Settings, x0: State, duration: f64) -> Result<ClosedLoopRun, NmpcError> {
    let mut nmpc = Nmpc::new(settings.clone())?;
    run_with(
        &mut nmpc,
        x0,
        &ClosedLoopConfig::matching(settings, duration),
    )
}

/// Run `nmpc` (in whatever state it is) from `x0`.
pub fn run_with(
    nmpc: &mut Nmpc,
    x0: State,
    config: &ClosedLoopConfig,
) -> Result<ClosedLoopRun, NmpcError> {
    let dt = nmpc.settings().dt;
    let steps = (config.duration / dt).round() as usize;
    let mut records = Vec::with_capacity(steps);
    let mut x = x0;
    let mut in_flight = Input::zeros();
    for k in 0..steps {
        let t = k as f64 * dt;
        let now: Vec<Circle> = moved(&config.obstacles, &config.obstacle_velocities, t);
        if !config.obstacle_velocities.is_empty() {
            let mut s = nmpc.settings().clone();
            s.obstacles.clone_from(&now);
            nmpc.update_settings(s)?;
        }
        let report = nmpc.step(&x, &in_flight)?;
        let applied = if config.jacobi { in_flight } else { report.u };
        let interval = integrate_interval_moving(
            &config.plant,
            &x,
            &applied,
            dt,
            &now,
            &config.obstacle_velocities,
            PLANT_SUBSTEP,
        );
        records.push(StepRecord {
            t,
            x,
            u: applied,
            report,
            profile: *nmpc.last_profile(),
            plant_min_clearance: interval.min_clearance,
        });
        in_flight = if config.jacobi { report.u } else { applied };
        x = interval.x;
    }
    Ok(ClosedLoopRun {
        records,
        final_state: x,
        final_time: steps as f64 * dt,
        target: nmpc.settings().target,
    })
}
