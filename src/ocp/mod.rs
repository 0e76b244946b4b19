//! The multiple-shooting OCP of DESIGN.md section 4: the linearisation at a trajectory, the
//! SQP's QP subproblem (fixed sparsity, values filled in place),
//! and the exact evaluation of cost, constraint violations, merit function and KKT residuals.
//!
//! ```text
//! decision  w = (x_0..x_N, u_0..u_{N-1}),  e_k = x_k - x_target (equivalent target)
//! J = sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} (u_k - u_ref)' R (u_k - u_ref)   (u_ref: input_cost)
//! hard:     x_0 = x_meas,  x_{k+1} = F(x_k, u_k),  |u_k| <= u_max
//! elastic:  |omega_k| <= omega_max + s,  d - r - margin + s >= 0 (each link, circle), k = 1..N,
//!           swept (option, default on): min_tau d - r - m(tau) + s >= 0 on the path of interval
//!           k = 0..N-1 (m = margin, ramped from 0 on interval 0)
//!           (crate::swept; a function of (x_k, u_k)),
//!           approach B: |e_N| <= sqrt(eps) + t;  every slack >= 0, penalised by rho_f * slack
//!           (rho_s = `slack_penalty` on obstacles and speeds >> rho_t = `terminal_penalty`)
//! ```
//! The QP is in the step `d` of the trajectory (Gauss-Newton Hessian: the exact cost Hessian, the
//! constraint curvature dropped, plus `regularization * I`), with the slacks as absolute values:
//! ```text
//! min 1/2 d' (2 blkdiag(Q.., R..) + reg I) d + grad J' d + rho_s * sum(s) + rho_t * t
//! s.t. d_x0 = x_meas - x_0
//!      d_x(k+1) - A_k d_xk - B_k d_uk = F(x_k, u_k) - x_(k+1)
//!      -u_max - u_k <= d_uk <= u_max - u_k
//!      -(omega_max + s) <= omega_k + d_omega_k <= omega_max + s,   -grad c' d_xk - s <= c
//!      -grad_x g' d_xk - grad_u g' d_uk - s <= g                    (swept rows)
//!      (sqrt(eps) + t, e_N + d_xN) in SOC_5,   slacks >= 0
//! ```
//! The OCP fills this QP stage by stage as a [`StageQp`] (families: speeds, obstacles, swept
//! rows; the terminal cone), which [`FlatQp`] flattens for the solvers: Zero(4 + 4N) [x_0,
//! dynamics], Nonneg [inputs 4N, speeds 4N, obstacles N n_ob, swept N n_ob, slacks], SOC(5) for
//! approach B (`crate::qp::flat` owns that order). The module's parts: `rows` (the
//! constraint families' values and Jacobians), `stage_qp` (the stage-wise QP), `hessian`
//! (Hessian strategies), `merit` (merit function and KKT residuals).

use arm_model::{ClearanceConstraint, Input, State, clearance_constraints_at};
use nalgebra::{Matrix2, Matrix4, Matrix4x2, Matrix4x6, Matrix6, Vector6};

use crate::model;
use crate::qp::QpData;
use crate::qp::flat::{FlatLayout, FlatQp};
use crate::qp::stage::StageQp;
use crate::settings::{Approach, Hessian, Settings};
use crate::swept::{SweptClearance, swept_clearances};

mod hessian;
mod merit;
mod rows;
mod stage_qp;
#[cfg(test)]
mod tests;

pub(crate) use hessian::Curvature;
use hessian::project_psd;
pub(crate) use merit::{KktResiduals, MeritParts};
use rows::obstacle_rows;
use stage_qp::stage_qp_pattern;
pub use stage_qp::{OBSTACLE, SPEED, SWEPT};

/// How far [`Ocp::close_defects`] may move a state, relative to the largest defect it closes.
const ROLLOUT_MOVE: f64 = 10.0;

/// A state and input trajectory `x_0..x_N`, `u_0..u_{N-1}`.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub xs: Vec<State>,
    pub us: Vec<Input>,
}

impl Trajectory {
    /// `N + 1` zero states and `N` zero inputs.
    pub fn zeros(horizon: usize) -> Trajectory {
        Trajectory {
            xs: vec![State::zeros(); horizon + 1],
            us: vec![Input::zeros(); horizon],
        }
    }

    pub fn horizon(&self) -> usize {
        self.us.len()
    }

    /// Copy `other` into `self` without allocating (same horizon).
    pub fn copy_from(&mut self, other: &Trajectory) {
        self.xs.copy_from_slice(&other.xs);
        self.us.copy_from_slice(&other.us);
    }

    /// Replace the states by the prediction model's rollout of the inputs from `x0`.
    pub fn roll_out(&mut self, s: &Settings, x0: &State) {
        self.xs[0] = *x0;
        for k in 0..self.us.len() {
            self.xs[k + 1] = model::step(&s.arm, s.integrator, &self.xs[k], &self.us[k], s.dt);
        }
    }
}

/// Which family of elastic constraints a slack belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConstraintFamily {
    /// `d - r >= clearance_margin` at a node
    Obstacle,
    /// `d - r >= 0` along the predicted path of an interval (node = its first node)
    SweptObstacle,
    Speed,
    Terminal,
}

/// The largest elastic violation (slack) of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlackInfo {
    pub family: ConstraintFamily,
    /// Slack value: m for obstacles (of d - r), rad/s for speeds, state norm for the
    /// terminal cone.
    pub value: f64,
    /// Node k (1..N) the slack sits at (N for the terminal cone).
    pub node: usize,
}

/// The OCP's row and column counts, and the trajectory's columns in the flat form, read from the
/// Clarabel adapter's [`FlatLayout`] (which alone computes them and gives every other block's
/// rows and columns, per stage and family).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Layout {
    /// Intervals N of the horizon (the stage-wise QP has N + 1 stages).
    pub horizon: usize,
    /// constraints per node and family: 2 * circles (link 1 first), 0 without state constraints
    pub n_ob: usize,
    /// swept-clearance rows per interval (0..N-1): `n_ob`, or 0 when off
    pub n_sw: usize,
    pub sc: bool,
    pub terminal: bool,
    pub c_u: usize,
    /// first slack column: the speed slacks, then the obstacles', the swept rows', the terminal
    pub c_sl: usize,
    pub cols: usize,
    pub rows: usize,
}

impl Layout {
    /// The counts of `s` (offsets zero).
    fn counts(s: &Settings) -> Layout {
        let sc = s.state_constraints;
        let n_ob = if sc { 2 * s.obstacles.len() } else { 0 };
        Layout {
            horizon: s.horizon,
            n_ob,
            n_sw: if s.swept_clearance { n_ob } else { 0 },
            sc,
            terminal: s.approach == Approach::B,
            c_u: 0,
            c_sl: 0,
            cols: 0,
            rows: 0,
        }
    }

    /// The counts of `s` with the offsets of `f`, the flat layout of its stage-wise QP.
    fn with_offsets(s: &Settings, f: &FlatLayout) -> Layout {
        Layout {
            c_u: f.col_u[0],
            c_sl: f.n_w,
            cols: f.cols,
            rows: f.rows,
            ..Layout::counts(s)
        }
    }

    #[cfg(test)]
    fn new(s: &Settings) -> Layout {
        let sqp = stage_qp_pattern(s, &Layout::counts(s));
        Layout::with_offsets(s, &FlatLayout::new(&sqp))
    }

    fn cx(&self, k: usize, i: usize) -> usize {
        4 * k + i
    }
    fn cu(&self, k: usize, j: usize) -> usize {
        self.c_u + 2 * k + j
    }
    /// Number of trajectory (non-slack) columns.
    pub fn n_w(&self) -> usize {
        self.c_sl
    }
    /// Columns of stage k's Hessian block: (x_k, u_k) for k < N, x_N alone for k = N.
    fn block_cols(&self, k: usize) -> ([usize; 6], usize) {
        let mut c = [0; 6];
        for i in 0..4 {
            c[i] = self.cx(k, i);
        }
        if k < self.horizon {
            c[4] = self.cu(k, 0);
            c[5] = self.cu(k, 1);
            (c, 6)
        } else {
            (c, 4)
        }
    }
}

/// The OCP for one settings instance: layout, QP buffers, linearisation caches.
#[derive(Debug, Clone)]
pub struct Ocp {
    pub(crate) s: Settings,
    pub(crate) lay: Layout,
    /// The QP stage by stage, and flattened for the solvers.
    pub(crate) sqp: StageQp,
    pub(crate) flat: FlatQp,
    /// `F(x_k, u_k)`, `dF/dx`, `dF/du`, k = 0..N-1
    f: Vec<State>,
    fx: Vec<Matrix4<f64>>,
    fu: Vec<Matrix4x2<f64>>,
    /// clearance constraints of nodes 1..N, `n_ob` each
    obs: Vec<ClearanceConstraint>,
    /// swept-clearance rows of intervals 0..N-1, `n_sw` each
    sw: Vec<SweptClearance>,
    sw_scratch: Vec<SweptClearance>,
    /// The rows of interval k last computed, for the `(x_k, u_k)` in `sw_key[k]`: the merit
    /// evaluation of the accepted trial and the linearisation at it share them.
    sw_cache: Vec<SweptClearance>,
    sw_key: Vec<Option<(State, Input)>>,
    /// Swept-row evaluations (cache misses) and their wall time [s] (diagnostics).
    sw_evaluations: u64,
    sw_seconds: f64,
    /// Margin of the predicted intervals' swept rows, a fraction of `clearance_margin`.
    predicted_swept_margin: f64,
    scratch: Vec<ClearanceConstraint>,
    grad_scratch: Vec<[f64; 2]>,
    pub(crate) x_meas: State,
    pub(crate) x_target: State,
    /// The input cost's reference at `x_target` ([`Settings::input_reference`]).
    pub(crate) u_ref: Input,
    sqrt_eps: f64,
    /// Gradient of J at the linearisation point (trajectory columns; `qp.q` may be shifted).
    grad: Vec<f64>,
    /// Stage Hessian blocks of the step's model, before any convexification (k = N: 4 x 4).
    blocks: Vec<Matrix6<f64>>,
    /// Riccati matrices P_0..P_N of the convexification (zero unless `ExactRiccati`).
    ric: Vec<Matrix4<f64>>,
    /// The convexified stage blocks (what P holds with `ExactRiccati`).
    cblocks: Vec<Matrix6<f64>>,
    /// The exact stage blocks (cost plus constraint curvature) before any convexification.
    exact_blocks: Vec<Matrix6<f64>>,
    /// Curvature along the rows active at the last QP ([`Ocp::augment_active`]), per stage, and
    /// those rows, (row, stage, gamma, a), in the first `n_aug` entries (a fixed length, so that
    /// a clone keeps the room and stepping never allocates).
    aug: Vec<Matrix6<f64>>,
    aug_rows: Vec<(usize, usize, f64, Vector6<f64>)>,
    n_aug: usize,
    /// How the last [`Ocp::fill_qp`] made the step's Hessian positive definite.
    pub(crate) curvature: Curvature,
    /// Elastic QPs may take the terminal cone's curvature (`Ocp::convexify`); set per SQP run.
    pub(crate) elastic_cone: bool,
    /// Any QP may take it ([`Ocp::set_cone_curvature`]).
    cone_curvature: bool,
}

const EMPTY_CONSTRAINT: ClearanceConstraint = ClearanceConstraint::EMPTY;

/// The cost's Hessian block of one stage, diag(2 Q, 2 R) (the terminal stage has no input).
fn cost_block(q: [f64; 4], r: [f64; 2], with_input: bool) -> Matrix6<f64> {
    let mut h = Matrix6::<f64>::zeros();
    for i in 0..4 {
        h[(i, i)] = 2.0 * q[i];
    }
    if with_input {
        h[(4, 4)] = 2.0 * r[0];
        h[(5, 5)] = 2.0 * r[1];
    }
    h
}

impl Ocp {
    /// Allocates the QP pattern and every buffer a solve needs (nothing is allocated later).
    /// `settings` must be valid.
    pub fn new(settings: &Settings) -> Ocp {
        let sqp = stage_qp_pattern(settings, &Layout::counts(settings));
        let flat = FlatQp::new(&sqp);
        let lay = Layout::with_offsets(settings, &flat.layout);
        let n = lay.horizon;
        Ocp {
            s: settings.clone(),
            lay,
            sqp,
            flat,
            f: vec![State::zeros(); n],
            fx: vec![Matrix4::zeros(); n],
            fu: vec![Matrix4x2::zeros(); n],
            obs: vec![EMPTY_CONSTRAINT; n * lay.n_ob],
            sw: vec![SweptClearance::EMPTY; n * lay.n_sw],
            sw_scratch: vec![SweptClearance::EMPTY; lay.n_sw],
            sw_cache: vec![SweptClearance::EMPTY; n * lay.n_sw],
            sw_key: vec![None; n],
            sw_evaluations: 0,
            sw_seconds: 0.0,
            predicted_swept_margin: 0.0,
            scratch: Vec::with_capacity(2 * settings.obstacles.len()),
            grad_scratch: vec![[0.0; 2]; 2 * settings.obstacles.len()],
            x_meas: State::zeros(),
            x_target: State::zeros(),
            u_ref: Input::zeros(),
            sqrt_eps: settings.epsilon.sqrt(),
            grad: vec![0.0; lay.cols],
            blocks: vec![Matrix6::zeros(); n + 1],
            ric: vec![Matrix4::zeros(); n + 1],
            cblocks: vec![Matrix6::zeros(); n + 1],
            exact_blocks: vec![Matrix6::zeros(); n + 1],
            aug: vec![Matrix6::zeros(); n + 1],
            aug_rows: vec![(0, 0, 0.0, Vector6::zeros()); lay.rows],
            n_aug: 0,
            curvature: Curvature::GaussNewton,
            elastic_cone: true,
            cone_curvature: true,
        }
    }

    /// Replace the tunable settings (same structure, already checked and validated).
    pub(crate) fn set_settings(&mut self, settings: &Settings) {
        self.s.clone_from(settings);
        self.sqrt_eps = settings.epsilon.sqrt();
        self.u_ref = self.s.input_reference([self.x_target[0], self.x_target[2]]);
        // The margin (tunable) shapes the swept rows.
        self.sw_key.fill(None);
    }

    /// Whether the convexification may use the terminal cone's curvature (default true): the
    /// minimum-time search's capped candidate solves keep the iterates they were tuned on.
    pub(crate) fn set_cone_curvature(&mut self, on: bool) {
        self.cone_curvature = on;
    }

    pub fn settings(&self) -> &Settings {
        &self.s
    }

    /// Swept-row evaluations (cache misses) since construction and their wall time [s].
    pub fn swept_stats(&self) -> (u64, f64) {
        (self.sw_evaluations, self.sw_seconds)
    }

    pub fn qp(&self) -> &QpData {
        self.flat.qp()
    }

    /// Where the stage-wise QP's blocks sit in [`Ocp::qp`].
    pub fn flat_layout(&self) -> &FlatLayout {
        &self.flat.layout
    }

    /// The stage-wise QP [`Ocp::fill_qp`] writes, from which the QP solvers are built.
    pub fn stage_qp(&self) -> &StageQp {
        &self.sqp
    }

    /// Set the measurement `x_0` must equal and the (equivalent) target state.
    pub fn set_problem(&mut self, x_meas: State, x_target: State) {
        self.x_meas = x_meas;
        self.x_target = x_target;
        self.u_ref = self.s.input_reference([x_target[0], x_target[2]]);
    }

    /// Fill P, q, A, b of the QP at `traj` (after [`Ocp::linearize`] at the same `traj`). `y` are
    /// the multipliers of the last QP, used by the exact Hessian (`None`: Gauss-Newton).
    pub fn fill_qp(&mut self, traj: &Trajectory, y: Option<&[f64]>) {
        let l = self.lay;
        let n = l.horizon;
        let s = &self.s;
        let reg = s.solver.regularization;
        for k in 0..=n {
            let e = traj.xs[k] - self.x_target;
            for i in 0..4 {
                self.grad[l.cx(k, i)] = 2.0 * s.q[i] * e[i];
            }
        }
        for k in 0..n {
            for j in 0..2 {
                self.grad[l.cu(k, j)] = 2.0 * s.r[j] * (traj.us[k][j] - self.u_ref[j]);
            }
        }
        self.fill_stage_rows(traj);
        let s = &self.s;
        let hessian = s.solver.hessian;
        let (q, r) = (s.q, s.r);
        for k in 0..=n {
            let m = if k < n { 6 } else { 4 };
            let mut h = cost_block(q, r, k < n);
            if let (Hessian::Exact | Hessian::ExactRiccati, Some(y)) = (hessian, y) {
                let curvature = self.lagrangian_curvature(traj, y, k);
                if curvature.iter().any(|v| *v != 0.0) {
                    h += curvature;
                    if hessian == Hessian::Exact {
                        h = project_psd(&h, m);
                    }
                }
            }
            self.exact_blocks[k] = h;
            for a in 0..m {
                h[(a, a)] += reg;
            }
            self.blocks[k] = h;
        }
        self.curvature = match (hessian, y) {
            (Hessian::ExactRiccati, Some(y)) => self.convexify(traj, y),
            (Hessian::Exact, Some(_)) => Curvature::Projected,
            _ => Curvature::GaussNewton,
        };
        if hessian == Hessian::ExactRiccati && !self.curvature.convexified() {
            // The reduced Hessian is far from positive definite here: Gauss-Newton for this step.
            for k in 0..=n {
                let m = if k < n { 6 } else { 4 };
                let mut h = cost_block(q, r, k < n);
                for a in 0..m {
                    h[(a, a)] += reg;
                }
                self.blocks[k] = h;
            }
        }
        self.fill_stage_hessian();
        self.flat.fill(&self.sqp);
    }

    /// The dynamics defect of stage `k`: `F(x_k, u_k) - x_{k+1}`.
    fn defect(&self, traj: &Trajectory, k: usize) -> State {
        let s = &self.s;
        model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt) - traj.xs[k + 1]
    }

    /// Replace the states by the model's rollout of the inputs from the measurement when every
    /// defect (`x_0 - x_meas`, `F(x_k, u_k) - x_(k+1)`, max norm) is at most `max_defect` and
    /// the rollout moves no state by more than `ROLLOUT_MOVE * max_defect` (else `traj` is left
    /// as it was): near convergence the step leaves defects of the order of the linearisation
    /// error, which the rollout closes for free. The move bound keeps it from drifting where
    /// the dynamics amplify the defects.
    pub(crate) fn close_defects(&mut self, traj: &mut Trajectory, max_defect: f64) -> bool {
        let n = self.lay.horizon;
        let mut worst = (traj.xs[0] - self.x_meas).abs().max();
        for k in 0..n {
            worst = worst.max(self.defect(traj, k).abs().max());
        }
        if worst.is_nan() || worst > max_defect || worst == 0.0 {
            return false;
        }
        let s = &self.s;
        let mut x = self.x_meas;
        let mut moved = (x - traj.xs[0]).abs().max();
        for k in 0..n {
            x = model::step(&s.arm, s.integrator, &x, &traj.us[k], s.dt);
            moved = moved.max((x - traj.xs[k + 1]).abs().max());
        }
        if moved.is_nan() || moved > ROLLOUT_MOVE * max_defect {
            return false;
        }
        traj.roll_out(s, &self.x_meas);
        true
    }

    /// Shift multipliers `y` (one per QP row) one stage forward, with the plan: each per-stage
    /// family (dynamics, input bounds, speed and obstacle rows, swept rows, the slacks' bound
    /// rows) takes the next stage's, the last stage keeps its own (repeated); the initial-state
    /// rows, the terminal slack's bound and the terminal cone keep theirs.
    pub(crate) fn shift_duals(&self, y: &mut [f64]) {
        let fl = &self.flat.layout;
        let n = self.lay.horizon;
        // Each family is n equal blocks, one per stage that has rows (empty when absent).
        let shift = |y: &mut [f64], rows: std::ops::Range<usize>| {
            let block = rows.len() / n;
            y.copy_within(rows.start + block..rows.end, rows.start);
        };
        shift(y, fl.dyn_rows());
        shift(y, fl.all_box_rows());
        for f in [SPEED, OBSTACLE, SWEPT] {
            shift(y, fl.family_rows(f));
        }
        for f in [SPEED, OBSTACLE, SWEPT] {
            shift(y, fl.slack_bound_rows(f));
        }
    }
}
