//! SQP for the OCP: QP subproblems (their Hessian as `solver.hessian` says) through
//! [`QpSolver`], globalised by a backtracking line search on the l1 merit function, stopped on KKT
//! residuals or a limit.
//!
//! ```text
//! phi(w) = J(w) + nu |c_eq(w)|_1 + sum_j rho_j max(0, -c_j(w))   (elastic constraints, slacks eliminated)
//! nu     = max(nu, 1.2 |y_eq|_inf)                                 (per solve, never decreases)
//! accept alpha in {1, 1/2, ...} once phi(w + alpha d) <= phi(w) - 1e-4 alpha pred(d)
//!        or (outside elastic mode) once the run's filter of (|c_eq|_1, J + penalties) accepts it
//! pred   = -(grad J' d + 1/2 d' H d) + nu |c_eq|_1 + sum_j rho_j (viol_j(w) - viol_linearised_j(w, d))
//! stop   stationarity |grad J + A' y|_inf <= kkt_tol s,  complementarity <= kkt_tol s,
//!        hard equalities |c_eq|_inf <= feasibility_tol,  s = max(1, |grad J|_inf, |y|_inf)
//! ```
//! `rho_j` (`slack_penalty` for obstacles and speeds, `terminal_penalty` for the terminal cone) is
//! the same in the QP and in the merit, so the elastic QP's step is a descent direction of `phi`
//! (its multipliers are bounded by `rho_j`). With `alpha = 1` the new
//! multipliers are the QP's; they are also taken as-is after a shorter step. Each QP is
//! warm-started from the last QP's multipliers, where the QP solver supports it. The first QP of a
//! controller step starts from those of the previous step, shifted one stage with the plan
//! ([`SqpWorkspace::shift_duals`]): they warm-start its solver and weight its Hessian (the
//! Lagrangian's, as on every later iteration; [`SqpLimits::warm_hessian`]), as IPOPT's
//! `warm_start_init_point` uses shifted duals. After a cold start there are none, and that first
//! QP is Gauss-Newton, as is the real-time iteration's single QP.

use std::time::Instant;

use crate::ocp::{KktResiduals, MeritParts, Ocp, Trajectory};
use crate::qp::{QpSolver, QpStatus};

/// Why an SQP run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// KKT residuals within tolerance.
    Converged,
    /// Within `reduced_factor` times the tolerances (at a limit or after a failed line search), or
    /// the last QP was solved to reduced accuracy only.
    ReducedAccuracy,
    /// Iteration limit.
    IterationLimit,
    /// Wall-time limit.
    TimeLimit,
    /// The step's interior-point iteration budget ([`SqpLimits::max_qp_iterations`]) is spent:
    /// the run returns its last accepted iterate, the best by the merit function.
    WorkBudget,
    /// Every QP of the last `elastic_iterations` iterations needed a positive slack: the OCP is
    /// infeasible as posed, so the run stops with its best plan instead of using up its budget.
    Hopeless,
    /// No step length decreased the merit function enough.
    LineSearch,
    /// The QP solver failed.
    QpFailed,
    /// The model, the constraints or a QP produced a non-finite number.
    NonFinite,
}

impl StopReason {
    /// The plan can be used (possibly inexact).
    pub fn usable(self) -> bool {
        !matches!(self, StopReason::QpFailed | StopReason::NonFinite)
    }
}

/// What one SQP run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpSummary {
    pub stop: StopReason,
    /// QPs solved (accepted steps).
    pub iterations: usize,
    /// Interior-point iterations summed over the QPs.
    pub qp_iterations: u32,
    /// Residuals at the returned trajectory (NaN when no QP was solved).
    pub stationarity: f64,
    pub complementarity: f64,
    pub equality: f64,
    pub scale: f64,
    /// Where the run's time went and which paths it took.
    pub profile: SqpProfile,
}

/// Where one SQP run spent its wall time [s] and which paths it took (diagnostics: they never
/// change what the run computes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SqpProfile {
    /// Linearisations and QP fills (the swept rows' evaluations included).
    pub linearize: f64,
    /// QP solves (the second-order corrections' included).
    pub qp: f64,
    /// Of `qp`: the fallback solver's re-solves ([`QpSolver::fallback_stats`]).
    pub qp_fallback: f64,
    /// Merit evaluations, predicted reductions and trial steps of the line search (the swept
    /// rows' evaluations at trial points included).
    pub line_search: f64,
    /// KKT residuals and the defect-closing rollouts.
    pub kkt: f64,
    /// Swept-clearance row evaluations (cache misses) and their time, wherever they ran.
    pub swept_evaluations: u32,
    pub swept: f64,
    /// QPs solved, of which second-order corrections, and of which re-solved by the fallback.
    pub qp_solves: u32,
    pub soc_solves: u32,
    pub fallbacks: u32,
    /// Halvings of the step length, and iterations in elastic mode (a slack positive at the QP).
    pub backtracks: u32,
    pub elastic_iterations: u32,
    /// Rollouts that closed the defects, each with a linearisation of its own (the plan then
    /// converged, or it was linearised again without them).
    pub defect_closings: u32,
}

/// Buffers of one SQP run, allocated once.
#[derive(Debug, Clone)]
pub struct SqpWorkspace {
    trial: Trajectory,
    d: Vec<f64>,
    y: Vec<f64>,
    tmp: Vec<f64>,
    b_saved: Vec<f64>,
    ad: Vec<f64>,
    filter: Filter,
    /// The last QP's multipliers as the solver returned them (before
    /// [`Ocp::original_duals`]): the next QP's warm start ([`QpSolver::warm_start`]), also across
    /// controller steps.
    qp_y: Vec<f64>,
    /// `y` and `qp_y` belong to the current plan (and are finite): false after a failure or
    /// [`SqpWorkspace::forget_duals`].
    duals_valid: bool,
}

impl SqpWorkspace {
    pub fn new(ocp: &Ocp) -> SqpWorkspace {
        let n = ocp.lay.horizon;
        SqpWorkspace {
            trial: Trajectory::zeros(n),
            d: vec![0.0; ocp.lay.cols],
            y: vec![0.0; ocp.lay.rows],
            tmp: vec![0.0; ocp.lay.cols],
            b_saved: vec![0.0; ocp.lay.rows],
            ad: vec![0.0; ocp.lay.rows],
            filter: Filter::new(),
            qp_y: vec![0.0; ocp.lay.rows],
            duals_valid: false,
        }
    }

    /// The next QP starts cold, with the Gauss-Newton Hessian (a new warm start that the last
    /// multipliers do not belong to).
    pub fn forget_duals(&mut self) {
        self.duals_valid = false;
    }

    /// Shift the last multipliers one stage with the plan ([`Ocp::shift_duals`]; the last stage's
    /// are repeated), for the next controller step.
    pub fn shift_duals(&mut self, ocp: &Ocp) {
        if self.duals_valid {
            ocp.shift_duals(&mut self.y);
            ocp.shift_duals(&mut self.qp_y);
        }
    }

    /// The multipliers the next step starts from, if any: `(y, qp_y)`, those of the original QP
    /// and those its solver returned (both with the QP's row count).
    pub fn duals(&self) -> Option<(&[f64], &[f64])> {
        self.duals_valid
            .then_some((self.y.as_slice(), self.qp_y.as_slice()))
    }

    /// Set (or clear) the multipliers the next step starts from (as [`SqpWorkspace::duals`]).
    pub fn set_duals(&mut self, duals: Option<(&[f64], &[f64])>) {
        if let Some((y, qp_y)) = duals {
            self.y.copy_from_slice(y);
            self.qp_y.copy_from_slice(qp_y);
        }
        self.duals_valid = duals.is_some();
    }

    /// Hand the last QP's multipliers, if any, to `qp` for its next solve.
    fn warm_start(&self, qp: &mut dyn QpSolver) {
        if self.duals_valid {
            qp.warm_start(&self.qp_y);
        }
    }

    /// Multipliers of the last QP.
    pub fn multipliers(&self) -> &[f64] {
        &self.y
    }
}

/// The filter of one SQP run (Fletcher and Leyffer; the acceptance rules are those of Waechter
/// and Biegler's line-search filter, IPOPT's): pairs `(theta, f)` of the hard-equality violation
/// `theta = |c_eq|_1` and the elastic objective `f = J + sum_j rho_j max(0, -c_j)` that a trial
/// point must improve on in one of the two.
#[derive(Debug, Clone)]
struct Filter {
    /// The first `len` entries of a fixed-length buffer (a clone keeps the room).
    entries: Vec<(f64, f64)>,
    len: usize,
    /// Trial points with `theta` above this are rejected.
    theta_max: f64,
    /// Below this `theta`, a step along which the model decreases `f` must decrease it enough.
    theta_min: f64,
}

/// Entries kept (allocated once); beyond it the oldest is dropped.
const FILTER_CAPACITY: usize = 256;
/// Margins of the filter entries and of the sufficient-decrease test (IPOPT's defaults).
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_F: f64 = 1e-8;
/// Exponents of the switching condition `alpha pred_f^S_F > theta^S_THETA` (IPOPT's defaults).
const S_THETA: f64 = 1.1;
const S_F: f64 = 2.3;

impl Filter {
    fn new() -> Filter {
        Filter {
            entries: vec![(0.0, 0.0); FILTER_CAPACITY],
            len: 0,
            theta_max: f64::INFINITY,
            theta_min: 0.0,
        }
    }

    /// Empty, with the bounds from the first iterate's violation.
    fn reset(&mut self, theta0: f64) {
        self.len = 0;
        self.theta_max = 1e4 * theta0.max(1.0);
        self.theta_min = 1e-4 * theta0.max(1.0);
    }

    /// Remember the current iterate `(theta, f)` (with the margins) as one to improve on.
    fn add(&mut self, theta: f64, f: f64) {
        let (t, g) = ((1.0 - GAMMA_THETA) * theta, f - GAMMA_F * theta);
        // Drop the entries the new one dominates, then the oldest if full.
        let mut kept = 0;
        for i in 0..self.len {
            let (et, ef) = self.entries[i];
            if et < t || ef < g {
                self.entries[kept] = (et, ef);
                kept += 1;
            }
        }
        if kept == FILTER_CAPACITY {
            self.entries.copy_within(1..kept, 0);
            kept -= 1;
        }
        self.entries[kept] = (t, g);
        self.len = kept + 1;
    }

    /// Whether the trial `(theta_t, f_t)` at step length `alpha` from `(theta, f)`, along which
    /// the QP model predicts the decrease `pred_f` of `f`, is accepted, and whether the filter is
    /// to remember `(theta, f)` (not after an `f`-type step, as in IPOPT).
    fn accepts(
        &self,
        theta: f64,
        f: f64,
        pred_f: f64,
        alpha: f64,
        trial: (f64, f64),
    ) -> Option<bool> {
        let (theta_t, f_t) = trial;
        if theta_t.is_nan()
            || theta_t > self.theta_max
            || self.entries[..self.len]
                .iter()
                .any(|&(et, ef)| theta_t >= et && f_t >= ef)
        {
            return None;
        }
        let switching = pred_f > 0.0 && alpha * pred_f.powf(S_F) > theta.powf(S_THETA);
        if theta <= self.theta_min && switching {
            // f-type: Armijo on f.
            (f_t <= f - ARMIJO * alpha * pred_f).then_some(false)
        } else {
            (theta_t <= (1.0 - GAMMA_THETA) * theta || f_t <= f - GAMMA_F * theta).then_some(true)
        }
    }
}

/// Limits of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SqpLimits {
    pub max_iterations: usize,
    /// Take full steps without a line search (real-time iteration).
    pub full_step: bool,
    /// The first QP's Hessian is the Lagrangian's at the warm-start multipliers, where there are
    /// any (else Gauss-Newton, as after a cold start).
    pub warm_hessian: bool,
    /// Consecutive iterations in elastic mode (a slack positive at the QP) after which the run
    /// stops ([`StopReason::Hopeless`]).
    pub elastic_iterations: usize,
    /// Interior-point iterations, summed over the run's QPs (second-order corrections included),
    /// after which no further QP is started ([`StopReason::WorkBudget`]; 0: no budget). A
    /// deterministic bound on a step's work: the run ends within this plus one QP's own limit.
    pub max_qp_iterations: u32,
    /// Start of the time budget and its length [s] (0: no wall-time limit).
    pub start: Instant,
    pub time_limit: f64,
}

impl SqpLimits {
    /// The interior-point iterations `spent` so far leave no room for another QP.
    fn budget_spent(&self, spent: u32) -> bool {
        self.max_qp_iterations > 0 && spent >= self.max_qp_iterations
    }
}

const ARMIJO: f64 = 1e-4;
const MIN_STEP: f64 = 1.0 / 65536.0;
/// Largest defect (`|x_0 - x_meas|`, `|F(x_k, u_k) - x_(k+1)|`, max norm) that an accepted step's
/// rollout closes ([`Ocp::close_defects`]); above it the rollout could drift (1e-4 and 1e-2 broke
/// convergence on the paper's closed loops).
const CLOSE_DEFECTS: f64 = 1e-6;

fn converged(k: &KktResiduals, tol: f64, feas_tol: f64) -> bool {
    k.stationarity <= tol * k.scale && k.complementarity <= tol * k.scale && k.equality <= feas_tol
}

/// The stop of a run whose residuals are within tolerance: `ReducedAccuracy` when its last QP was
/// solved to reduced accuracy only.
fn converged_stop(last_qp_reduced: bool) -> StopReason {
    if last_qp_reduced {
        StopReason::ReducedAccuracy
    } else {
        StopReason::Converged
    }
}

/// Run the SQP from `traj` (overwritten by the result). The OCP's measurement and target must be
/// set. Allocates nothing.
pub fn solve(
    ocp: &mut Ocp,
    qp: &mut dyn QpSolver,
    ws: &mut SqpWorkspace,
    traj: &mut Trajectory,
    limits: &SqpLimits,
) -> SqpSummary {
    let (fallbacks0, fallback_time0) = qp.fallback_stats();
    let (swept_evals0, swept_time0) = ocp.swept_stats();
    let mut summary = run(ocp, qp, ws, traj, limits);
    let (fallbacks, fallback_time) = qp.fallback_stats();
    let (swept_evals, swept_time) = ocp.swept_stats();
    let p = &mut summary.profile;
    p.fallbacks = (fallbacks - fallbacks0) as u32;
    p.qp_fallback = fallback_time - fallback_time0;
    p.swept_evaluations = (swept_evals - swept_evals0) as u32;
    p.swept = swept_time - swept_time0;
    summary
}

/// [`solve`] without the counters kept outside the run.
fn run(
    ocp: &mut Ocp,
    qp: &mut dyn QpSolver,
    ws: &mut SqpWorkspace,
    traj: &mut Trajectory,
    limits: &SqpLimits,
) -> SqpSummary {
    let opts = ocp.s.solver;
    let tol = opts.kkt_tol;
    let feas = opts.feasibility_tol;
    let n_eq = ocp.flat.layout.n_eq;
    let n_w = ocp.lay.n_w();
    let n = ocp.lay.horizon;
    let mut summary = SqpSummary {
        stop: StopReason::IterationLimit,
        iterations: 0,
        qp_iterations: 0,
        stationarity: f64::NAN,
        complementarity: f64::NAN,
        equality: f64::NAN,
        scale: f64::NAN,
        profile: SqpProfile::default(),
    };
    let mut clock = Instant::now();
    // Charge the time since the last lap to one of the profile's fields.
    let mut lap = |field: &mut f64| {
        let now = Instant::now();
        *field += (now - clock).as_secs_f64();
        clock = now;
    };
    let record = |s: &mut SqpSummary, k: &KktResiduals| {
        s.stationarity = k.stationarity;
        s.complementarity = k.complementarity;
        s.equality = k.equality;
        s.scale = k.scale;
    };
    // After a cold start the elastic QPs stay Gauss-Newton: from the planner's path it reaches
    // the feasible plans, where the cone's curvature can stop at an infeasible local solution.
    ocp.elastic_cone = ws.duals_valid;
    if !ocp.linearize(traj) {
        summary.stop = StopReason::NonFinite;
        return summary;
    }
    // The previous step's multipliers, shifted, or Gauss-Newton after a cold start: the
    // Lagrangian's Hessian keeps the first QP near the previous plan's optimum, where Gauss-Newton
    // can lead to a worse local optimum.
    ocp.fill_qp(
        traj,
        (limits.warm_hessian && ws.duals_valid).then_some(ws.y.as_slice()),
    );
    lap(&mut summary.profile.linearize);
    let mut nu = 0.0f64;
    let mut here_cache: Option<MeritParts> = None;
    let mut last_qp_reduced = false;
    let mut elastic_run = 0usize;
    let filter_on = opts.filter_line_search;
    loop {
        if summary.iterations > 0 {
            let k = ocp.kkt(traj, &ws.y, &mut ws.tmp);
            lap(&mut summary.profile.kkt);
            record(&mut summary, &k);
            if converged(&k, tol, feas) {
                summary.stop = converged_stop(last_qp_reduced);
                return summary;
            }
            // A limit that ends the run within the reduced tolerances ends it at reduced accuracy.
            let at_limit = |reason| {
                if converged(&k, tol * opts.reduced_factor, feas * opts.reduced_factor) {
                    StopReason::ReducedAccuracy
                } else {
                    reason
                }
            };
            if summary.iterations >= limits.max_iterations {
                summary.stop = at_limit(StopReason::IterationLimit);
                return summary;
            }
            if limits.elastic_iterations > 0 && elastic_run >= limits.elastic_iterations {
                summary.stop = StopReason::Hopeless;
                return summary;
            }
            if limits.budget_spent(summary.qp_iterations) {
                summary.stop = at_limit(StopReason::WorkBudget);
                return summary;
            }
        }
        if limits.time_limit > 0.0 && limits.start.elapsed().as_secs_f64() > limits.time_limit {
            summary.stop = StopReason::TimeLimit;
            return summary;
        }
        ws.warm_start(qp);
        let outcome = qp.solve(ocp.qp());
        lap(&mut summary.profile.qp);
        summary.profile.qp_solves += 1;
        summary.qp_iterations += outcome.iterations;
        if outcome.status == QpStatus::Failed {
            ws.duals_valid = false;
            summary.stop = StopReason::QpFailed;
            return summary;
        }
        last_qp_reduced = outcome.status == QpStatus::ReducedAccuracy;
        ws.d.copy_from_slice(qp.primal());
        ws.y.copy_from_slice(qp.dual());
        ws.qp_y.copy_from_slice(qp.dual());
        ocp.original_duals(&ws.d, &mut ws.y);
        ws.duals_valid = ws.qp_y.iter().chain(ws.y.iter()).all(|v| v.is_finite());
        if !ws.duals_valid || !ws.d.iter().all(|v| v.is_finite()) {
            summary.stop = StopReason::NonFinite;
            return summary;
        }
        let y_eq = ws.y[..n_eq].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        nu = nu.max(1.2 * y_eq);
        // Elastic mode: a slack positive at this QP.
        let elastic = ocp.slack_was_positive(&ws.y);
        summary.profile.elastic_iterations += u32::from(elastic);
        elastic_run = if elastic { elastic_run + 1 } else { 0 };

        let mut alpha = 1.0;
        if limits.full_step {
            step_to(&mut ws.trial, traj, &ws.d, alpha, n_w, n);
        } else {
            // The merit at `traj` is the last accepted trial's when `traj` is that trial.
            let here = match here_cache.take() {
                Some(parts) => parts,
                None => ocp.merit_parts(traj),
            };
            let phi0 = here.merit(nu);
            // The model's decrease of f, and of the l1 merit function.
            let pred_f = ocp.predicted_reduction(traj, &ws.d, here.penalty);
            let pred = (pred_f + nu * here.eq_l1).max(0.0);
            let mut corrected = false;
            let (theta0, f0) = (here.eq_l1, here.cost + here.penalty);
            if summary.iterations == 0 {
                ws.filter.reset(theta0);
            }
            // The filter is not used in elastic mode, where its steps can keep the plan out of
            // the terminal region that the merit test alone reaches.
            let accepted = loop {
                step_to(&mut ws.trial, traj, &ws.d, alpha, n_w, n);
                let p = ocp.merit_parts(&ws.trial);
                if p.finite && p.merit(nu) <= phi0 - ARMIJO * alpha * pred {
                    if filter_on {
                        ws.filter.add(theta0, f0);
                    }
                    break p;
                }
                if filter_on && !elastic && p.finite {
                    let trial = (p.eq_l1, p.cost + p.penalty);
                    if let Some(remember) = ws.filter.accepts(theta0, f0, pred_f, alpha, trial) {
                        if remember {
                            ws.filter.add(theta0, f0);
                        }
                        break p;
                    }
                }
                if alpha == 1.0
                    && !corrected
                    && opts.second_order_correction
                    && !limits.budget_spent(summary.qp_iterations)
                {
                    // Second-order correction: the full step is re-solved with the constraint
                    // values at the trial point, which bends it back onto curved constraints.
                    corrected = true;
                    ocp.second_order_rhs(&ws.trial, &ws.d, &mut ws.b_saved, &mut ws.ad);
                    ws.warm_start(qp);
                    lap(&mut summary.profile.line_search);
                    let out = qp.solve(ocp.qp());
                    lap(&mut summary.profile.qp);
                    summary.profile.qp_solves += 1;
                    summary.profile.soc_solves += 1;
                    ocp.flat.qp.b.copy_from_slice(&ws.b_saved);
                    summary.qp_iterations += out.iterations;
                    if out.status != QpStatus::Failed {
                        step_to(&mut ws.trial, traj, qp.primal(), 1.0, n_w, n);
                        let p = ocp.merit_parts(&ws.trial);
                        if p.finite && p.merit(nu) <= phi0 - ARMIJO * pred {
                            break p;
                        }
                    }
                }
                alpha *= 0.5;
                summary.profile.backtracks += 1;
                if alpha < MIN_STEP {
                    // No acceptable step: judge the current point with the new multipliers.
                    let k = ocp.kkt(traj, &ws.y, &mut ws.tmp);
                    record(&mut summary, &k);
                    summary.iterations += 1;
                    summary.stop = if converged(&k, tol, feas) {
                        StopReason::Converged
                    } else if converged(&k, tol * opts.reduced_factor, feas * opts.reduced_factor) {
                        StopReason::ReducedAccuracy
                    } else {
                        StopReason::LineSearch
                    };
                    return summary;
                }
            };
            here_cache = Some(accepted);
        }
        traj.copy_from(&ws.trial);
        lap(&mut summary.profile.line_search);
        summary.iterations += 1;
        // Near convergence the step leaves defects of the order of the linearisation error, just
        // above the feasibility tolerance: the model's rollout closes them without another QP. It is
        // kept only if the rolled-out plan is converged: where the multipliers are large (approach
        // B's first OCP) the states' move costs more stationarity than the QP step gained. Not in
        // elastic mode (a slack positive at the last QP): there a rolled-out plan that passes can
        // lead the next steps astray.
        let closed = !elastic && ocp.close_defects(traj, CLOSE_DEFECTS);
        lap(&mut summary.profile.kkt);
        if closed {
            summary.profile.defect_closings += 1;
            if ocp.linearize(traj) {
                ocp.fill_qp(traj, Some(&ws.y));
                lap(&mut summary.profile.linearize);
                let k = ocp.kkt(traj, &ws.y, &mut ws.tmp);
                lap(&mut summary.profile.kkt);
                if converged(&k, tol, feas) {
                    record(&mut summary, &k);
                    summary.stop = converged_stop(last_qp_reduced);
                    return summary;
                }
            }
            traj.copy_from(&ws.trial);
        }
        if !ocp.linearize(traj) {
            summary.stop = StopReason::NonFinite;
            return summary;
        }
        ocp.fill_qp(traj, Some(&ws.y));
        lap(&mut summary.profile.linearize);
    }
}

/// `out = traj + alpha d` on the trajectory columns (x first, then u).
fn step_to(out: &mut Trajectory, traj: &Trajectory, d: &[f64], alpha: f64, n_w: usize, n: usize) {
    debug_assert_eq!(n_w, 4 * (n + 1) + 2 * n);
    for k in 0..=n {
        for i in 0..4 {
            out.xs[k][i] = traj.xs[k][i] + alpha * d[4 * k + i];
        }
    }
    let c_u = 4 * (n + 1);
    for k in 0..n {
        for j in 0..2 {
            out.us[k][j] = traj.us[k][j] + alpha * d[c_u + 2 * k + j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_rejects_dominated_trials_and_takes_improvements() {
        let mut f = Filter::new();
        f.reset(1.0);
        f.add(1.0, 10.0);
        // Worse in both than a remembered point: rejected.
        assert_eq!(f.accepts(1.0, 10.0, 0.0, 1.0, (1.0, 10.0)), None);
        // Less violation, more cost: an h-type step, remembered.
        assert_eq!(f.accepts(1.0, 10.0, 0.0, 1.0, (0.5, 12.0)), Some(true));
        // Less cost, more violation (within theta_max): accepted too.
        assert_eq!(f.accepts(1.0, 10.0, 0.0, 1.0, (1.5, 9.0)), Some(true));
        // Above theta_max: rejected whatever the cost.
        assert_eq!(f.accepts(1.0, 10.0, 0.0, 1.0, (2e4, -1e9)), None);
        assert_eq!(f.accepts(1.0, 10.0, 0.0, 1.0, (f64::NAN, 0.0)), None);
    }

    #[test]
    fn nearly_feasible_descent_steps_need_armijo_on_the_cost() {
        let mut f = Filter::new();
        f.reset(1.0);
        // theta = 0 <= theta_min and the model predicts a decrease of 1: f-type.
        assert_eq!(f.accepts(0.0, 10.0, 1.0, 1.0, (0.0, 9.5)), Some(false));
        // Less violation would not do: the cost must fall by 1e-4 alpha pred_f.
        assert_eq!(f.accepts(0.0, 10.0, 1.0, 1.0, (0.0, 10.0)), None);
        assert_eq!(f.accepts(1e-5, 10.0, 1.0, 0.5, (0.0, 10.0 - 1e-5)), None);
    }

    #[test]
    fn filter_keeps_only_non_dominated_entries_within_its_capacity() {
        let mut f = Filter::new();
        f.reset(1.0);
        f.add(2.0, 5.0);
        f.add(1.0, 4.0); // dominates the first
        assert_eq!(f.len, 1);
        for i in 0..2 * FILTER_CAPACITY {
            f.add(1.0 / (i as f64 + 2.0), 4.0 + i as f64);
        }
        assert_eq!(f.len, FILTER_CAPACITY);
        assert_eq!(f.entries.len(), FILTER_CAPACITY);
        // The oldest went: the newest is last, the first is the (FILTER_CAPACITY + 1)-th added.
        let last = 2 * FILTER_CAPACITY - 1;
        assert_eq!(
            f.entries[FILTER_CAPACITY - 1].1,
            4.0 + last as f64 - GAMMA_F / (last as f64 + 2.0)
        );
        let clone = f.clone();
        assert_eq!(clone.entries.len(), FILTER_CAPACITY);
    }
}
