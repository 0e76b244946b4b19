//! Approach 2, minimum time: the horizon as a decision. Each step solves approach B's
//! terminal-region OCP (`|e_N|^2 <= epsilon`, clear of every obstacle, within the limits) for
//! the shortest horizon N <= `horizon` it finds feasible, applies that plan's first input, and
//! inside the terminal region holds the target with a linear regulator around the steady-state
//! input.
//!
//! The search, spread over the steps so that each step's work stays bounded:
//! - Without a plan (first step, after a failure, after leaving the regulator's region): the bound
//!   `horizon`, from the initial-guess planner, with at most [`COLD_ITERATIONS`] SQP iterations.
//! - With a plan of N_prev stages: first one bisection candidate between `lo` (every shorter
//!   horizon was found infeasible; one stage less each step, as time passes) and the shifted
//!   horizon N_prev - 1, warm-started by the shifted plan compressed in time, with at most
//!   [`SEARCH_ITERATIONS`] SQP iterations; if it reaches the region it is taken. Otherwise the
//!   shifted plan itself (shrinking horizon: when the plant follows the plan it is still feasible),
//!   and where that fails (model error, a disturbance) the horizon grows one stage at a time, the
//!   plan extended by holding at its end, for at most [`WARM_PROBES`] candidates. All candidates
//!   of such a step share [`STEP_ITERATIONS`] SQP iterations.
//!
//! Feasibility is monotone in N (a plan that ends at rest in the region can hold there one stage
//! more), which is what makes the bisection valid. A candidate is feasible when its SQP returns a
//! plan with no slack above `slack_threshold` (status 0 or 1). Every step's work is bounded by
//! iteration counts, never a clock. A step where no candidate
//! is feasible reports status 2 (infeasible) with the plan of the longest candidate, which the
//! next step starts from; one with no usable plan at all, status 3 and the fallback input.
//!
//! One preallocated solver per horizon 1..=`horizon` (an approach-B [`Nmpc`] without measurement
//! check or delay compensation, which the outer controller does once).
//!
//! The regulator: the infinite-horizon LQR of the prediction model linearised at the target with
//! the holding input, weights Q + [`REGULATOR_Q_FLOOR`] I and R, `u = u_ss - K e` (angles
//! wrapped), clipped to the limits. It takes over once `|e| <= 1.5 sqrt(epsilon)` and hands back
//! to the search when `|e| > 2 sqrt(epsilon)`.

use arm_model::{Input, State, nearest_equivalent, wrap_angle};
use nalgebra::{Matrix2, Matrix2x4, Matrix4};

use crate::controller::{Nmpc, SolveStatus, StepReport, wrapped_error};
use crate::error::NmpcError;
use crate::guess::ConfigGrid;
use crate::model;
use crate::settings::{Approach, Settings};
use crate::sqp::StopReason;

/// Candidates of a warm step: N_prev - 1, N_prev, N_prev + 1.
pub const WARM_PROBES: usize = 3;
/// SQP iteration limit of a bisection candidate shorter than the shifted plan: one that has not
/// reached the region within it counts as infeasible (a longer plan is kept: safe, only slower).
pub const SEARCH_ITERATIONS: usize = 10;
/// SQP iterations of all candidates of a step with a plan together (and at most
/// `max_iterations`): the bound on a step's work that keeps it within the sampling time.
pub const STEP_ITERATIONS: usize = 20;
/// SQP iterations of the bound's solve on a step without a plan (and at most `max_iterations`):
/// the first step too stays within the sampling time, its plan (feasible or not) continued by
/// the steps that follow.
pub const COLD_ITERATIONS: usize = 20;
/// The regulator takes over within this many times the region's radius `sqrt(epsilon)`: the
/// plant lands a little off the plan's terminal state, and the region's edge would otherwise be
/// chased by one-stage plans.
pub const REGULATOR_ENTRY_FACTOR: f64 = 1.5;
/// Added to the diagonal of Q for the regulator: a stabilising solution whatever Q is (Q may
/// weigh no speed), and gains that damp the swing within the region before the free
/// oscillation turns its angle error into speed.
pub const REGULATOR_Q_FLOOR: f64 = 1000.0;
/// The regulator hands back to the search beyond this many times the region's radius.
pub const REGULATOR_EXIT_FACTOR: f64 = 2.0;
/// Margin of the candidates' swept rows between the predicted nodes, a fraction of
/// `clearance_margin`: a shortest plan rides those rows, and without a margin there any error of
/// the one-step prediction (a Jacobi master's delay) puts the plant inside a circle.
pub const PREDICTED_SWEPT_MARGIN: f64 = 0.5;
/// Riccati iterations of the regulator's gain (converged long before on the arm's models).
const RICCATI_ITERATIONS: usize = 2000;

/// What the last step decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decision {
    /// Horizon of the applied plan (0: the regulator).
    pub horizon: usize,
    /// Candidate OCPs solved this step.
    pub probes: usize,
    /// A feasible candidate was found (always true for the regulator).
    pub feasible: bool,
    /// The step searched from scratch (bisection).
    pub cold: bool,
}

/// The minimum-time controller (owned by [`Nmpc`] for `approach = MinTime`).
pub struct MinTime {
    settings: Settings,
    /// solvers[k] has horizon k + 1
    solvers: Vec<Nmpc>,
    /// The plan applied last (its first `n_plan` stages); `n_plan = 0`: none.
    xs: Vec<State>,
    us: Vec<Input>,
    n_plan: usize,
    /// Seed buffers (the shifted plan, resized to a candidate's horizon).
    seed_xs: Vec<State>,
    seed_us: Vec<Input>,
    regulating: bool,
    /// Every horizon below `lo` was found infeasible (from the state of its step).
    lo: usize,
    gain: Matrix2x4<f64>,
    cost_to_go: Matrix4<f64>,
    u_ss: Input,
    last: Decision,
}

impl std::fmt::Debug for MinTime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MinTime")
            .field("n_plan", &self.n_plan)
            .field("regulating", &self.regulating)
            .field("last", &self.last)
            .finish_non_exhaustive()
    }
}

/// Fraction of `omega_max` the candidates' speed rows keep free.
const SPEED_MARGIN: f64 = 0.005;

/// The settings of the candidate solver of horizon `n`.
fn candidate_settings(s: &Settings, n: usize) -> Settings {
    let mut c = s.clone();
    c.approach = Approach::B;
    c.horizon = n;
    c.measurement_check = false;
    c.delay_compensation = false;
    // A candidate's infeasibility is the search's answer, found within the step's iteration cap.
    c.solver.elastic_iterations = 0;
    // A shortest plan rides the speed limit at its nodes; the margin keeps the plant, whose speed
    // peaks between them, within it.
    c.omega_max = s.omega_max.map(|w| w * (1.0 - SPEED_MARGIN));
    c
}

fn clip(u: &Input, u_max: &[f64; 2]) -> Input {
    Input::new(
        u[0].clamp(-u_max[0], u_max[0]),
        u[1].clamp(-u_max[1], u_max[1]),
    )
}

/// The LQR gain K and cost-to-go P of `x_{k+1} - x_t = A e + B (u - u_ss)` at the target.
fn regulator(s: &Settings) -> Result<(Matrix2x4<f64>, Matrix4<f64>, Input), NmpcError> {
    let xt = State::new(s.target[0], 0.0, s.target[1], 0.0);
    let u_ss = clip(&s.arm.holding_input(&xt), &s.u_max);
    let (_, a, b) = model::step_jacobian(&s.arm, s.integrator, &xt, &u_ss, s.dt);
    let q = Matrix4::from_diagonal(&nalgebra::Vector4::from(s.q))
        + Matrix4::identity() * REGULATOR_Q_FLOOR;
    let r = Matrix2::from_diagonal(&nalgebra::Vector2::from(s.r));
    let mut p = q;
    let mut k = Matrix2x4::zeros();
    for _ in 0..RICCATI_ITERATIONS {
        let s_uu = r + b.transpose() * p * b;
        let Some(inv) = s_uu.try_inverse() else {
            return Err(NmpcError::Setup("minimum time: singular regulator".into()));
        };
        k = inv * b.transpose() * p * a;
        let next = q + a.transpose() * p * (a - b * k);
        p = (next + next.transpose()) * 0.5;
    }
    if !(p.iter().all(|v| v.is_finite()) && k.iter().all(|v| v.is_finite())) {
        return Err(NmpcError::Setup(
            "minimum time: the regulator's Riccati equation diverged".into(),
        ));
    }
    Ok((k, p, u_ss))
}

/// Whether a candidate's plan counts as reaching the region (no slack above the threshold).
fn feasible(r: &StepReport) -> bool {
    matches!(r.status, SolveStatus::Solved | SolveStatus::Inexact)
}

impl MinTime {
    /// One candidate solver per horizon 1..=`settings.horizon` (sharing `grid`), the regulator,
    /// and the plan buffers.
    pub fn new(settings: &Settings, grid: &ConfigGrid) -> Result<MinTime, NmpcError> {
        let n_max = settings.horizon;
        let solvers = (1..=n_max)
            .map(|n| {
                let mut c = Nmpc::with_grid(candidate_settings(settings, n), grid.clone())?;
                c.set_predicted_swept_margin(PREDICTED_SWEPT_MARGIN);
                // The cone's curvature reshapes the capped candidate solves' iterates, which can
                // then end the cap with a slack where the search needs a feasible answer.
                c.set_cone_curvature(false);
                c.set_safe_answer(false);
                Ok(c)
            })
            .collect::<Result<Vec<_>, NmpcError>>()?;
        let (gain, cost_to_go, u_ss) = regulator(settings)?;
        Ok(MinTime {
            settings: settings.clone(),
            solvers,
            xs: vec![State::zeros(); n_max + 1],
            us: vec![Input::zeros(); n_max],
            n_plan: 0,
            seed_xs: vec![State::zeros(); n_max + 1],
            seed_us: vec![Input::zeros(); n_max],
            regulating: false,
            lo: 1,
            gain,
            cost_to_go,
            u_ss,
            last: Decision {
                horizon: 0,
                probes: 0,
                feasible: false,
                cold: false,
            },
        })
    }

    /// What the last step decided.
    pub fn decision(&self) -> Decision {
        self.last
    }

    /// The plan applied last (empty when regulating or without a plan).
    pub fn plan(&self) -> (&[State], &[Input]) {
        if self.n_plan == 0 {
            (&[], &[])
        } else {
            (&self.xs[..=self.n_plan], &self.us[..self.n_plan])
        }
    }

    /// Forget the plan and the regulator's phase.
    pub fn reset(&mut self) {
        self.n_plan = 0;
        self.regulating = false;
        for s in &mut self.solvers {
            s.reset();
        }
    }

    /// New tunable settings (already validated and checked for the same structure).
    pub fn update_settings(&mut self, settings: &Settings) -> Result<(), NmpcError> {
        let reg = regulator(settings)?;
        for (k, s) in self.solvers.iter_mut().enumerate() {
            s.update_settings(candidate_settings(settings, k + 1))?;
        }
        (self.gain, self.cost_to_go, self.u_ss) = reg;
        self.settings = settings.clone();
        Ok(())
    }

    /// One step from `x` (the state to plan from). The report's `solve_time`, `planned_from`
    /// and `rejected` are the caller's to fill.
    pub fn step(&mut self, x: &State) -> StepReport {
        let s = &self.settings;
        let radius = s.epsilon.sqrt();
        let error = wrapped_error(x, s.target);
        let exit = REGULATOR_EXIT_FACTOR * radius;
        if error <= REGULATOR_ENTRY_FACTOR * radius || (self.regulating && error <= exit) {
            return self.regulate(x, error);
        }
        self.regulating = false;
        if self.n_plan > 0 {
            self.warm_search(x)
        } else {
            self.cold_search(x)
        }
    }

    fn regulate(&mut self, x: &State, error: f64) -> StepReport {
        let s = &self.settings;
        self.regulating = true;
        self.n_plan = 0;
        let e = State::new(
            wrap_angle(x[0] - s.target[0]),
            x[1],
            wrap_angle(x[2] - s.target[1]),
            x[3],
        );
        let u = clip(&(self.u_ss - self.gain * e), &s.u_max);
        let target = [
            nearest_equivalent(s.target[0], x[0]),
            nearest_equivalent(s.target[1], x[2]),
        ];
        self.last = Decision {
            horizon: 0,
            probes: 0,
            feasible: true,
            cold: false,
        };
        let obstacles: &[arm_model::Circle] = if s.state_constraints {
            &s.obstacles
        } else {
            &[]
        };
        StepReport {
            u,
            status: SolveStatus::Solved,
            stop: StopReason::Converged,
            cost: (e.transpose() * self.cost_to_go * e)[0],
            iterations: 0,
            qp_iterations: 0,
            kkt_residual: 0.0,
            kkt_scale: 1.0,
            equality_residual: 0.0,
            constraint_violation: 0.0,
            predicted_clearance: arm_model::clearance(&s.arm, x, obstacles),
            terminal_error: error,
            solve_time: 0.0,
            slack: None,
            fallback: None,
            cold_start: false,
            target,
            planned_from: *x,
            rejected: None,
            target_check: None,
            horizon: 0,
        }
    }

    /// The last plan shifted by one stage, resized to `n` stages (extended by holding at its
    /// end), from `x`, into the seed buffers.
    fn fill_seed(&mut self, x: &State, n: usize) {
        let s = &self.settings;
        let shifted = self.n_plan - 1;
        let keep = shifted.min(n);
        self.seed_xs[..=keep].copy_from_slice(&self.xs[1..=keep + 1]);
        self.seed_us[..keep].copy_from_slice(&self.us[1..=keep]);
        for k in keep..n {
            let end = self.seed_xs[k];
            let hold = clip(&s.arm.holding_input(&end), &s.u_max);
            let next = model::step(&s.arm, s.integrator, &end, &hold, s.dt);
            self.seed_us[k] = hold;
            self.seed_xs[k + 1] = if next.iter().all(|v| v.is_finite()) {
                next
            } else {
                end
            };
        }
        self.seed_xs[0] = *x;
    }

    /// The last plan shifted by one stage and compressed in time to `n` stages (states and
    /// inputs interpolated, speeds scaled by the compression), from `x`, into the seed buffers.
    fn fill_compressed(&mut self, x: &State, n: usize) {
        let shifted = self.n_plan - 1;
        let ratio = shifted as f64 / n as f64;
        let src = &self.xs[1..=self.n_plan];
        let src_u = &self.us[1..self.n_plan];
        for k in 0..=n {
            let tau = k as f64 * ratio;
            let i = (tau.floor() as usize).min(shifted.saturating_sub(1));
            let f = (tau - i as f64).clamp(0.0, 1.0);
            let j = (i + 1).min(shifted);
            let mut xk = src[i] * (1.0 - f) + src[j] * f;
            xk[1] *= ratio;
            xk[3] *= ratio;
            self.seed_xs[k] = xk;
            if k < n {
                let ui = i.min(src_u.len().saturating_sub(1));
                let uj = (ui + 1).min(src_u.len().saturating_sub(1));
                self.seed_us[k] = if src_u.is_empty() {
                    Input::zeros()
                } else {
                    src_u[ui] * (1.0 - f) + src_u[uj] * f
                };
            }
        }
        self.seed_xs[0] = *x;
    }

    /// Solve the candidate of horizon `n` (warm from the seed buffers, or cold).
    fn probe(&mut self, x: &State, n: usize, warm: bool) -> Result<StepReport, NmpcError> {
        let solver = &mut self.solvers[n - 1];
        if warm {
            let end = self.seed_xs[n];
            let t = &self.settings.target;
            let lift = [
                nearest_equivalent(t[0], end[0]),
                nearest_equivalent(t[1], end[2]),
            ];
            solver.seed_plan(&self.seed_xs[..=n], &self.seed_us[..n], lift);
        } else {
            solver.reset();
        }
        solver.step(x, &Input::zeros())
    }

    /// Keep candidate `n`'s plan as the applied one.
    fn adopt(&mut self, n: usize) {
        let plan = self.solvers[n - 1].plan();
        self.xs[..=n].copy_from_slice(&plan.xs);
        self.us[..n].copy_from_slice(&plan.us);
        self.n_plan = n;
    }

    /// A step with a plan: one capped bisection candidate between `lo` and the shifted
    /// plan's horizon, then the shifted plan itself (growing while infeasible).
    fn warm_search(&mut self, x: &State) -> StepReport {
        let n_max = self.settings.horizon;
        let shifted = (self.n_plan - 1).max(1);
        // A horizon infeasible from the last state is, one step later, one stage shorter.
        self.lo = self.lo.saturating_sub(1).max(1);
        let mut totals = (0, 0);
        let mut probes = 0;
        let budget = self.settings.solver.max_iterations.min(STEP_ITERATIONS);
        if self.lo < shifted {
            let mid = self.lo + (shifted - self.lo) / 2;
            probes += 1;
            self.fill_compressed(x, mid);
            let cap = SEARCH_ITERATIONS.min(budget);
            if let Some(r) = self.probe_counted(x, mid, true, cap, &mut totals)
                && feasible(&r)
            {
                return self.finish(x, Some((mid, r)), totals, probes, false);
            }
            self.lo = mid + 1;
        }
        let first = shifted.max(self.lo).min(n_max);
        let last = (first + WARM_PROBES - 1).min(n_max);
        let mut outcome: Option<(usize, StepReport)> = None;
        for n in first..=last {
            if totals.0 >= budget {
                break;
            }
            self.fill_seed(x, n);
            probes += 1;
            let cap = budget - totals.0;
            let Some(r) = self.probe_counted(x, n, true, cap, &mut totals) else {
                continue;
            };
            let ok = feasible(&r);
            if r.status != SolveStatus::Failed {
                outcome = Some((n, r));
            }
            if ok {
                break;
            }
            self.lo = self.lo.max(n + 1);
        }
        self.finish(x, outcome, totals, probes, false)
    }

    /// A step without a plan: the bound `horizon`, from the planner's guess (the shorter
    /// horizons are left to the bisection of the steps that follow).
    fn cold_search(&mut self, x: &State) -> StepReport {
        let n_max = self.settings.horizon;
        self.lo = 1;
        let mut totals = (0, 0);
        let limit = self.settings.solver.max_iterations.min(COLD_ITERATIONS);
        let outcome = self
            .probe_counted(x, n_max, false, limit, &mut totals)
            .filter(|r| r.status != SolveStatus::Failed)
            .map(|r| (n_max, r));
        self.finish(x, outcome, totals, 1, true)
    }

    /// [`MinTime::probe`] with an iteration limit, adding its iterations to `totals`.
    fn probe_counted(
        &mut self,
        x: &State,
        n: usize,
        warm: bool,
        limit: usize,
        totals: &mut (usize, u32),
    ) -> Option<StepReport> {
        self.solvers[n - 1].set_iteration_limit(limit);
        let r = self.probe(x, n, warm).ok()?;
        totals.0 += r.iterations;
        totals.1 += r.qp_iterations;
        Some(r)
    }

    fn finish(
        &mut self,
        x: &State,
        outcome: Option<(usize, StepReport)>,
        totals: (usize, u32),
        probes: usize,
        cold: bool,
    ) -> StepReport {
        let s = &self.settings;
        match outcome {
            Some((n, mut r)) if r.status != SolveStatus::Failed => {
                // Each horizon is solved at most once per step: its solver still holds that plan.
                self.adopt(n);
                r.iterations = totals.0;
                r.qp_iterations = totals.1;
                r.horizon = n;
                r.cold_start = cold;
                self.last = Decision {
                    horizon: n,
                    probes,
                    feasible: feasible(&r),
                    cold,
                };
                r
            }
            other => {
                // No usable plan: the next input of the last plan, else braking.
                let u = if self.n_plan > 1 {
                    clip(&self.us[1], &s.u_max)
                } else {
                    let hold = s.arm.holding_input(x);
                    clip(
                        &(hold - Input::new(x[1], x[3]) * crate::controller::BRAKING_GAIN),
                        &s.u_max,
                    )
                };
                self.n_plan = 0;
                self.last = Decision {
                    horizon: 0,
                    probes,
                    feasible: false,
                    cold,
                };
                let mut r = other.map(|(_, r)| r).unwrap_or_else(|| failed_report(x));
                r.u = u;
                r.status = SolveStatus::Failed;
                r.iterations = totals.0;
                r.qp_iterations = totals.1;
                r.horizon = 0;
                r.cold_start = cold;
                r
            }
        }
    }

    /// The state this controller's snapshot holds beyond the outer one's.
    pub(crate) fn snapshot_into(&self, v: &mut Vec<f64>) {
        v.push(self.n_plan as f64);
        v.push(f64::from(u8::from(self.regulating)));
        for x in &self.xs {
            v.extend_from_slice(x.as_slice());
        }
        for u in &self.us {
            v.extend_from_slice(u.as_slice());
        }
    }

    /// Restore what [`MinTime::snapshot_into`] wrote (`take` yields the next value).
    pub(crate) fn restore_from(
        &mut self,
        mut take: impl FnMut() -> Result<f64, NmpcError>,
    ) -> Result<(), NmpcError> {
        let n = take()?;
        if !(n.is_finite() && n >= 0.0 && n.fract() == 0.0 && n <= self.us.len() as f64) {
            return Err(NmpcError::Snapshot(format!(
                "minimum-time plan length {n} is not in 0..={}",
                self.us.len()
            )));
        }
        let regulating = take()? != 0.0;
        let mut xs = self.xs.clone();
        let mut us = self.us.clone();
        for x in xs.iter_mut() {
            for v in x.iter_mut() {
                *v = take()?;
            }
        }
        for u in us.iter_mut() {
            for v in u.iter_mut() {
                *v = take()?;
            }
        }
        self.n_plan = n as usize;
        self.regulating = regulating;
        self.xs = xs;
        self.us = us;
        for s in &mut self.solvers {
            s.reset();
        }
        Ok(())
    }
}

/// A report for a step where no candidate returned anything.
fn failed_report(x: &State) -> StepReport {
    StepReport {
        u: Input::zeros(),
        status: SolveStatus::Failed,
        stop: StopReason::QpFailed,
        cost: f64::NAN,
        iterations: 0,
        qp_iterations: 0,
        kkt_residual: f64::NAN,
        kkt_scale: 1.0,
        equality_residual: f64::NAN,
        constraint_violation: f64::NAN,
        predicted_clearance: f64::NAN,
        terminal_error: f64::NAN,
        solve_time: 0.0,
        slack: None,
        fallback: None,
        cold_start: true,
        target: [x[0], x[2]],
        planned_from: *x,
        rejected: None,
        target_check: None,
        horizon: 0,
    }
}
