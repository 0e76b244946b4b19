//! The multiple-shooting OCP of DESIGN.md section 4: the layout of variables and rows, the
//! linearisation at a trajectory, the SQP's QP subproblem (fixed sparsity, values filled in place),
//! and the exact evaluation of cost, constraint violations, merit function and KKT residuals.
//!
//! ```text
//! decision  w = (x_0..x_N, u_0..u_{N-1}),  e_k = x_k - x_target (equivalent target)
//! J = sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} u_k' R u_k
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
//! Rows: Zero(4 + 4N) [x_0, dynamics], Nonneg [inputs 4N, speeds 4N, obstacles N n_ob, swept
//! N n_ob, slacks],
//! SOC(5) for approach B. All 4x4 and 4x2 Jacobian blocks are in the pattern, zeros included.

use arm_model::{ClearanceConstraint, Input, State, clearance_constraints_at};
use nalgebra::{Matrix2, Matrix4, Matrix4x2, Matrix4x6, Matrix6, Vector6};

use crate::model;
use crate::qp::{Cone, Csc, QpData, StageColumn};
use crate::settings::{Approach, Hessian, Settings};
use crate::swept::{SweptClearance, swept_clearances};

/// Floor of the Riccati input block's eigenvalues in the convexification, relative to 2 min(r).
const RICCATI_FLOOR: f64 = 1e-2;

/// A QP multiplier above this marks its row active for [`Ocp::augment_active`].
const ACTIVE_DUAL: f64 = 1e-6;
/// Curvature [`Ocp::augment_active`] adds along an active row, per unit of the row's value
/// squared (the closed loops of `nmpc_loop` A N=20/30 Q15 were measured with 1e3, 1e4, 1e5: at
/// most 10/69, 9/25, 17/26 SQP iterations a step).
const ACTIVE_CURVATURE: f64 = 1e4;
/// The most negative input-block eigenvalue the Riccati convexification mirrors, relative to
/// 2 max(r); beyond it (far from feasibility, with huge multipliers) Gauss-Newton is safer.
const MIRROR_LIMIT: f64 = 1e2;

/// How far [`Ocp::close_defects`] may move a state, relative to the largest defect it closes.
const ROLLOUT_MOVE: f64 = 10.0;

/// How [`Ocp::fill_qp`] made the step's Hessian positive definite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Curvature {
    /// The Gauss-Newton Hessian (cost Hessian only).
    GaussNewton,
    /// [`Hessian::Exact`]: each stage block projected on the PSD cone.
    Projected,
    /// The exact Lagrangian Hessian, convexified by the Riccati sweep.
    Exact,
    /// As `Exact`, plus curvature along the last QP's active rows.
    ActiveRows,
    /// As `ActiveRows`, plus mirrored indefinite input blocks.
    Mirrored,
}

impl Curvature {
    /// The QP's P and q carry the Riccati convexification: its multipliers need
    /// [`Ocp::original_duals`].
    pub(crate) fn convexified(self) -> bool {
        matches!(
            self,
            Curvature::Exact | Curvature::ActiveRows | Curvature::Mirrored
        )
    }
}

/// Smallest eigenvalue of a symmetric 2 x 2 matrix.
fn min_eigenvalue(m: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    0.5 * (a + d) - (0.25 * (a - d) * (a - d) + b * b).sqrt()
}

/// Relative step of the central differences of the analytic first derivatives (the obstacle
/// rows' curvature).
const FD_STEP: f64 = 1e-5;

/// Relative step of the forward differences of the dynamics' analytic Jacobians (the dynamics'
/// curvature; near sqrt(machine epsilon) times the derivatives' scale: 1e-6, 1e-7 and 1e-8 gave
/// the same SQP iterations on the A N = 20 / N = 30 Q15 and paper-Q closed loops).
const FD_FORWARD_STEP: f64 = 1e-7;

/// Nearest positive semi-definite matrix (eigenvalues clipped at 0) of the leading m x m block.
fn project_psd(h: &Matrix6<f64>, m: usize) -> Matrix6<f64> {
    if m == 6 {
        let mut e = nalgebra::SymmetricEigen::new(*h);
        if e.eigenvalues.iter().all(|v| *v >= 0.0) {
            return *h;
        }
        for v in e.eigenvalues.iter_mut() {
            *v = v.max(0.0);
        }
        e.recompose()
    } else {
        let sub: Matrix4<f64> = h.fixed_view::<4, 4>(0, 0).into_owned();
        let mut e = nalgebra::SymmetricEigen::new(sub);
        let mut out = Matrix6::zeros();
        if e.eigenvalues.iter().all(|v| *v >= 0.0) {
            out.fixed_view_mut::<4, 4>(0, 0).copy_from(&sub);
            return out;
        }
        for v in e.eigenvalues.iter_mut() {
            *v = v.max(0.0);
        }
        out.fixed_view_mut::<4, 4>(0, 0).copy_from(&e.recompose());
        out
    }
}

/// The obstacle constraints of one node in the optimiser's form `h = d - r - margin >= 0` [m], each
/// (link, circle) pair with its gradient, into `out` (cleared first; link 1 first, as arm_model),
/// at node `k`: each obstacle where its velocity takes it by then.
fn obstacle_rows(s: &Settings, k: usize, x: &State, out: &mut Vec<ClearanceConstraint>) {
    let (v, t) = (&s.obstacle_velocities, k as f64 * s.dt);
    clearance_constraints_at(&s.arm, x, &s.obstacles, v, t, s.clearance_margin, out);
}

/// The margin ramp (m(0), m(1)) of interval k's swept rows ([`crate::swept`]): on the applied
/// interval (k = 0) from 0 at the measurement to `clearance_margin` at its end, against the path
/// model's error (which grows like tau^3); 0 on the predicted ones, whose nodes carry the margin
/// (a margin there too would duplicate the node rows at tau = 0: dependent rows, multipliers
/// without a unique split).
fn swept_margin(s: &Settings, k: usize) -> [f64; 2] {
    if k == 0 {
        [0.0, s.clearance_margin]
    } else {
        [0.0, 0.0]
    }
}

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

/// Column and row offsets of the QP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Layout {
    pub n: usize,
    /// constraints per node and family: 2 * circles (link 1 first), 0 without state constraints
    pub n_ob: usize,
    /// swept-clearance rows per interval (0..N-1): `n_ob`, or 0 when off
    pub n_sw: usize,
    pub sc: bool,
    pub terminal: bool,
    pub c_u: usize,
    pub c_sob: usize,
    pub c_ssp: usize,
    pub c_ssw: usize,
    pub c_t: usize,
    pub cols: usize,
    pub r_dyn: usize,
    pub r_in: usize,
    pub r_sp: usize,
    pub r_ob: usize,
    pub r_sw: usize,
    pub r_sl: usize,
    pub r_soc: usize,
    pub rows: usize,
}

impl Layout {
    fn new(s: &Settings) -> Layout {
        let n = s.horizon;
        let sc = s.state_constraints;
        let n_ob = if sc { 2 * s.obstacles.len() } else { 0 };
        let n_sw = if s.swept_clearance { n_ob } else { 0 };
        let terminal = s.approach == Approach::B;
        let c_u = 4 * (n + 1);
        let c_sob = c_u + 2 * n;
        let c_ssp = c_sob + n * n_ob;
        let c_ssw = c_ssp + if sc { 2 * n } else { 0 };
        let c_t = c_ssw + n * n_sw;
        let cols = c_t + usize::from(terminal);
        let r_dyn = 4;
        let r_in = r_dyn + 4 * n;
        let r_sp = r_in + 4 * n;
        let r_ob = r_sp + if sc { 4 * n } else { 0 };
        let r_sw = r_ob + n * n_ob;
        let r_sl = r_sw + n * n_sw;
        let r_soc = r_sl + (cols - c_sob);
        let rows = r_soc + if terminal { 5 } else { 0 };
        Layout {
            n,
            n_ob,
            n_sw,
            sc,
            terminal,
            c_u,
            c_sob,
            c_ssp,
            c_ssw,
            c_t,
            cols,
            r_dyn,
            r_in,
            r_sp,
            r_ob,
            r_sw,
            r_sl,
            r_soc,
            rows,
        }
    }
    fn cx(&self, k: usize, i: usize) -> usize {
        4 * k + i
    }
    fn cu(&self, k: usize, j: usize) -> usize {
        self.c_u + 2 * k + j
    }
    /// obstacle slack of node k (1..N), constraint j
    fn cso(&self, k: usize, j: usize) -> usize {
        self.c_sob + (k - 1) * self.n_ob + j
    }
    /// speed slack of node k (1..N), joint i
    fn css(&self, k: usize, i: usize) -> usize {
        self.c_ssp + 2 * (k - 1) + i
    }
    /// swept-clearance slack of interval k (0..N-1), pair j
    fn csw(&self, k: usize, j: usize) -> usize {
        self.c_ssw + k * self.n_sw + j
    }
    /// Number of trajectory (non-slack) columns.
    pub fn n_w(&self) -> usize {
        self.c_sob
    }
    /// Columns of stage k's Hessian block: (x_k, u_k) for k < N, x_N alone for k = N.
    fn block_cols(&self, k: usize) -> ([usize; 6], usize) {
        let mut c = [0; 6];
        for i in 0..4 {
            c[i] = self.cx(k, i);
        }
        if k < self.n {
            c[4] = self.cu(k, 0);
            c[5] = self.cu(k, 1);
            (c, 6)
        } else {
            (c, 4)
        }
    }
    /// Upper triangles of the stage blocks, then the slack diagonal, in the order
    /// [`Ocp::fill_qp`] writes them. Block columns increase, so (c[a], c[b]) with a <= b is upper.
    fn hessian_pattern(&self) -> Vec<(usize, usize)> {
        let mut e = Vec::new();
        for k in 0..=self.n {
            let (c, m) = self.block_cols(k);
            for a in 0..m {
                for b in a..m {
                    e.push((c[a], c[b]));
                }
            }
        }
        for c in self.c_sob..self.cols {
            e.push((c, c));
        }
        e
    }
}

/// Receives the entries of A in one fixed order (pattern building, then value filling).
trait Sink {
    fn put(&mut self, row: usize, col: usize, v: f64);
}

struct PatternSink(Vec<(usize, usize)>);
impl Sink for PatternSink {
    fn put(&mut self, row: usize, col: usize, _v: f64) {
        self.0.push((row, col));
    }
}

struct ValueSink<'a> {
    nzval: &'a mut [f64],
    slot: &'a [usize],
    next: usize,
}
impl Sink for ValueSink<'_> {
    fn put(&mut self, _row: usize, _col: usize, v: f64) {
        self.nzval[self.slot[self.next]] = v;
        self.next += 1;
    }
}

/// Parts of the l1 merit function at one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeritParts {
    pub cost: f64,
    /// sum of |hard equality residuals|
    pub eq_l1: f64,
    /// sum over the elastic violations (the optimal slacks) times their family's penalty
    pub penalty: f64,
    /// all finite
    pub finite: bool,
}

impl MeritParts {
    pub fn merit(&self, nu: f64) -> f64 {
        self.cost + nu * self.eq_l1 + self.penalty
    }
}

/// KKT residuals at a trajectory with given QP multipliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct KktResiduals {
    /// |grad J + A' y|_inf over the trajectory columns
    pub stationarity: f64,
    /// max |y_i * margin_i| over inequality rows (and y' margin for the cone)
    pub complementarity: f64,
    /// max |hard equality residual|
    pub equality: f64,
    /// max(1, |grad J|_inf, |y|_inf): the scale of the two relative tests
    pub scale: f64,
}

/// The OCP for one settings instance: layout, QP buffers, linearisation caches.
#[derive(Debug, Clone)]
pub struct Ocp {
    pub(crate) s: Settings,
    pub(crate) lay: Layout,
    pub(crate) qp: QpData,
    a_slot: Vec<usize>,
    p_slot: Vec<usize>,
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
    scratch: Vec<ClearanceConstraint>,
    grad_scratch: Vec<[f64; 2]>,
    pub(crate) x_meas: State,
    pub(crate) x_target: State,
    sqrt_eps: f64,
    /// Gradient of J at the linearisation point (trajectory columns; `qp.q` may be shifted).
    grad: Vec<f64>,
    /// Stage Hessian blocks of the step's model, before any convexification (k = N: 4 x 4).
    blocks: Vec<Matrix6<f64>>,
    /// Riccati matrices P_0..P_N of the convexification (zero unless `ExactRiccati`).
    ric: Vec<Matrix4<f64>>,
    /// The convexified stage blocks (what P holds with `ExactRiccati`).
    cblocks: Vec<Matrix6<f64>>,
    /// Curvature along the rows active at the last QP ([`Ocp::augment_active`]), per stage, and
    /// those rows, (row, stage, gamma, a), in the first `n_aug` entries (a fixed length, so that
    /// a clone keeps the room and stepping never allocates).
    aug: Vec<Matrix6<f64>>,
    aug_rows: Vec<(usize, usize, f64, Vector6<f64>)>,
    n_aug: usize,
    /// How the last [`Ocp::fill_qp`] made the step's Hessian positive definite.
    pub(crate) curvature: Curvature,
}

const EMPTY_CONSTRAINT: ClearanceConstraint = ClearanceConstraint::EMPTY;

impl Ocp {
    /// Allocates the QP pattern and every buffer a solve needs (nothing is allocated later).
    /// `settings` must be valid.
    pub fn new(settings: &Settings) -> Ocp {
        let lay = Layout::new(settings);
        let n = lay.n;
        let mut ocp = Ocp {
            s: settings.clone(),
            lay,
            qp: QpData {
                p: Csc::from_pattern(0, 0, &[]).0,
                q: vec![0.0; lay.cols],
                a: Csc::from_pattern(0, 0, &[]).0,
                b: vec![0.0; lay.rows],
                cones: Vec::new(),
            },
            a_slot: Vec::new(),
            p_slot: Vec::new(),
            f: vec![State::zeros(); n],
            fx: vec![Matrix4::zeros(); n],
            fu: vec![Matrix4x2::zeros(); n],
            obs: vec![EMPTY_CONSTRAINT; n * lay.n_ob],
            sw: vec![SweptClearance::EMPTY; n * lay.n_sw],
            sw_scratch: vec![SweptClearance::EMPTY; lay.n_sw],
            sw_cache: vec![SweptClearance::EMPTY; n * lay.n_sw],
            sw_key: vec![None; n],
            scratch: Vec::with_capacity(2 * settings.obstacles.len()),
            grad_scratch: vec![[0.0; 2]; 2 * settings.obstacles.len()],
            x_meas: State::zeros(),
            x_target: State::zeros(),
            sqrt_eps: settings.epsilon.sqrt(),
            grad: vec![0.0; lay.cols],
            blocks: vec![Matrix6::zeros(); n + 1],
            ric: vec![Matrix4::zeros(); n + 1],
            cblocks: vec![Matrix6::zeros(); n + 1],
            aug: vec![Matrix6::zeros(); n + 1],
            aug_rows: vec![(0, 0, 0.0, Vector6::zeros()); lay.rows],
            n_aug: 0,
            curvature: Curvature::GaussNewton,
        };
        let (p, p_slot) = Csc::from_pattern(lay.cols, lay.cols, &lay.hessian_pattern());
        ocp.qp.p = p;
        ocp.p_slot = p_slot;
        let mut sink = PatternSink(Vec::new());
        ocp.visit_a(&mut sink);
        let (a, slot) = Csc::from_pattern(lay.rows, lay.cols, &sink.0);
        ocp.qp.a = a;
        ocp.a_slot = slot;
        let nonneg = lay.r_soc - lay.r_in;
        ocp.qp.cones.push(Cone::Zero(lay.r_in));
        ocp.qp.cones.push(Cone::Nonneg(nonneg));
        if lay.terminal {
            ocp.qp.cones.push(Cone::Soc(5));
        }
        ocp
    }

    /// Replace the tunable settings (same structure, already checked and validated).
    pub(crate) fn set_settings(&mut self, settings: &Settings) {
        self.s.clone_from(settings);
        self.sqrt_eps = settings.epsilon.sqrt();
        // The margin (tunable) shapes the swept rows.
        self.sw_key.fill(None);
    }

    pub fn settings(&self) -> &Settings {
        &self.s
    }

    pub fn qp(&self) -> &QpData {
        &self.qp
    }

    /// The stage of every QP column, for [`crate::qp::RiccatiQp`]: x_k and u_k from the layout,
    /// each slack column the stage of the trajectory columns of a row it appears in (read from
    /// A's pattern, so new constraint families need nothing here); a slack in no such row (the
    /// terminal cone's) belongs to the last stage.
    pub fn column_stages(&self) -> Vec<StageColumn> {
        let l = &self.lay;
        let a = &self.qp.a;
        let mut out = vec![
            StageColumn {
                stage: l.n,
                state: false
            };
            l.cols
        ];
        for k in 0..=l.n {
            for i in 0..4 {
                out[l.cx(k, i)] = StageColumn {
                    stage: k,
                    state: true,
                };
            }
        }
        for k in 0..l.n {
            for j in 0..2 {
                out[l.cu(k, j)].stage = k;
            }
        }
        // Trajectory stage of each row (the first trajectory column seen in it).
        let mut row_stage: Vec<Option<usize>> = vec![None; l.rows];
        for c in 0..l.n_w() {
            for p in a.colptr[c]..a.colptr[c + 1] {
                row_stage[a.rowval[p]].get_or_insert(out[c].stage);
            }
        }
        for c in l.n_w()..l.cols {
            if let Some(stage) = (a.colptr[c]..a.colptr[c + 1]).find_map(|p| row_stage[a.rowval[p]])
            {
                out[c].stage = stage;
            }
        }
        out
    }

    /// Set the measurement `x_0` must equal and the (equivalent) target state.
    pub fn set_problem(&mut self, x_meas: State, x_target: State) {
        self.x_meas = x_meas;
        self.x_target = x_target;
    }

    fn visit_a<S: Sink>(&self, s: &mut S) {
        let l = &self.lay;
        let n = l.n;
        for i in 0..4 {
            s.put(i, l.cx(0, i), 1.0);
        }
        for k in 0..n {
            let row = l.r_dyn + 4 * k;
            for i in 0..4 {
                s.put(row + i, l.cx(k + 1, i), 1.0);
                for j in 0..4 {
                    s.put(row + i, l.cx(k, j), -self.fx[k][(i, j)]);
                }
                for j in 0..2 {
                    s.put(row + i, l.cu(k, j), -self.fu[k][(i, j)]);
                }
            }
        }
        for k in 0..n {
            for j in 0..2 {
                let row = l.r_in + 4 * k + 2 * j;
                s.put(row, l.cu(k, j), 1.0);
                s.put(row + 1, l.cu(k, j), -1.0);
            }
        }
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let row = l.r_sp + 4 * (k - 1) + 2 * i;
                    let cx = l.cx(k, 2 * i + 1);
                    let cs = l.css(k, i);
                    s.put(row, cx, 1.0);
                    s.put(row, cs, -1.0);
                    s.put(row + 1, cx, -1.0);
                    s.put(row + 1, cs, -1.0);
                }
            }
            for k in 1..=n {
                for j in 0..l.n_ob {
                    let row = l.r_ob + (k - 1) * l.n_ob + j;
                    let g = &self.obs[(k - 1) * l.n_ob + j].gradient;
                    s.put(row, l.cx(k, 0), -g[0]);
                    s.put(row, l.cx(k, 2), -g[2]);
                    s.put(row, l.cso(k, j), -1.0);
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let row = l.r_sw + k * l.n_sw + j;
                    let o = &self.sw[k * l.n_sw + j];
                    for i in 0..4 {
                        s.put(row, l.cx(k, i), -o.gx[i]);
                    }
                    for i in 0..2 {
                        s.put(row, l.cu(k, i), -o.gu[i]);
                    }
                    s.put(row, l.csw(k, j), -1.0);
                }
            }
        }
        for c in l.c_sob..l.cols {
            s.put(l.r_sl + (c - l.c_sob), c, -1.0);
        }
        if l.terminal {
            s.put(l.r_soc, l.c_t, -1.0);
            for i in 0..4 {
                s.put(l.r_soc + 1 + i, l.cx(n, i), -1.0);
            }
        }
    }

    /// Evaluate `F` with Jacobians and the clearance constraints with gradients along `traj`.
    /// Returns false if anything is not finite.
    pub fn linearize(&mut self, traj: &Trajectory) -> bool {
        let n = self.lay.n;
        let mut finite = true;
        for k in 0..n {
            let (f, fx, fu) = model::step_jacobian(
                &self.s.arm,
                self.s.integrator,
                &traj.xs[k],
                &traj.us[k],
                self.s.dt,
            );
            finite &= f
                .iter()
                .chain(fx.iter())
                .chain(fu.iter())
                .all(|v| v.is_finite());
            self.f[k] = f;
            self.fx[k] = fx;
            self.fu[k] = fu;
        }
        if self.lay.sc {
            let n_ob = self.lay.n_ob;
            for k in 1..=n {
                obstacle_rows(&self.s, k, &traj.xs[k], &mut self.scratch);
                for (j, c) in self.scratch.iter().enumerate() {
                    finite &= c.value.is_finite() && c.gradient.iter().all(|v| v.is_finite());
                    self.obs[(k - 1) * n_ob + j] = *c;
                }
            }
            let n_sw = self.lay.n_sw;
            if n_sw > 0 {
                for k in 0..n {
                    self.swept_scratch(traj, k);
                    let rows = &mut self.sw[k * n_sw..(k + 1) * n_sw];
                    rows.copy_from_slice(&self.sw_scratch);
                    finite &= rows.iter().all(|o| {
                        o.value.is_finite()
                            && o.gx.iter().all(|v| v.is_finite())
                            && o.gu.iter().all(|v| v.is_finite())
                    });
                }
            }
        }
        finite
    }

    /// Second derivatives of the constraint terms of the Lagrangian `J + y' g(w)` in stage k's
    /// block (x_k, u_k): `-sum_i y_i d2 F_i` of the dynamics row block k, and `-mu_j d2 c_j` of the
    /// obstacle rows at node k, by forward (dynamics; from the Jacobians `linearize` left at the
    /// same `traj`) and central (obstacle rows) differences of the analytic first derivatives.
    fn lagrangian_curvature(&mut self, traj: &Trajectory, y: &[f64], k: usize) -> Matrix6<f64> {
        let l = self.lay;
        let n = l.n;
        let s = &self.s;
        let mut h = Matrix6::<f64>::zeros();
        let x = traj.xs[k];
        if k < n {
            let yk = nalgebra::Vector4::from_column_slice(&y[l.r_dyn + 4 * k..l.r_dyn + 4 * k + 4]);
            if yk.iter().any(|v| *v != 0.0) {
                let u = traj.us[k];
                // y_k' [F_x F_u], the gradient whose differences give the curvature.
                let lagr = |fx: &Matrix4<f64>, fu: &Matrix4x2<f64>| -> Vector6<f64> {
                    let gx = fx.transpose() * yk;
                    let gu = fu.transpose() * yk;
                    Vector6::new(gx[0], gx[1], gx[2], gx[3], gu[0], gu[1])
                };
                let grad = |x: &State, u: &Input| {
                    let (_, fx, fu) = model::step_jacobian(&s.arm, s.integrator, x, u, s.dt);
                    lagr(&fx, &fu)
                };
                // Forward differences from the Jacobians of `linearize` at the same point (central
                // ones took twice the evaluations for the same SQP iterates on the closed loops).
                let g0 = lagr(&self.fx[k], &self.fu[k]);
                for j in 0..6 {
                    let (mut xp, mut up) = (x, u);
                    let step;
                    if j < 4 {
                        step = FD_FORWARD_STEP * x[j].abs().max(1.0);
                        xp[j] += step;
                    } else {
                        step = FD_FORWARD_STEP * u[j - 4].abs().max(1.0);
                        up[j - 4] += step;
                    }
                    let col = (grad(&xp, &up) - g0) / step;
                    // g = x_(k+1) - F: the dynamics enter with a minus sign.
                    h.set_column(j, &(-col));
                }
            }
        }
        if l.sc && k >= 1 && l.n_ob > 0 {
            let base = l.r_ob + (k - 1) * l.n_ob;
            if y[base..base + l.n_ob].iter().any(|v| *v != 0.0) {
                for ia in [0usize, 2] {
                    let step = FD_STEP * x[ia].abs().max(1.0);
                    let mut xp = x;
                    let mut xm = x;
                    xp[ia] += step;
                    xm[ia] -= step;
                    obstacle_rows(s, k, &xp, &mut self.scratch);
                    for (g, c) in self.grad_scratch.iter_mut().zip(&self.scratch) {
                        *g = [c.gradient[0], c.gradient[2]];
                    }
                    obstacle_rows(s, k, &xm, &mut self.scratch);
                    for (j, (gp, c)) in self.grad_scratch.iter().zip(&self.scratch).enumerate() {
                        // Column ia of d2 c_j (rows theta1, theta2); g = -c - s: enters with -mu.
                        let mu = y[base + j];
                        h[(0, ia)] -= mu * (gp[0] - c.gradient[0]) / (2.0 * step);
                        h[(2, ia)] -= mu * (gp[1] - c.gradient[2]) / (2.0 * step);
                    }
                }
            }
        }
        (h + h.transpose()) * 0.5
    }

    /// Fill P, q, A, b of the QP at `traj` (after [`Ocp::linearize`] at the same `traj`). `y` are
    /// the multipliers of the last QP, used by the exact Hessian (`None`: Gauss-Newton).
    pub fn fill_qp(&mut self, traj: &Trajectory, y: Option<&[f64]>) {
        let l = self.lay;
        let n = l.n;
        let s = &self.s;
        let reg = s.solver.regularization;
        let (rho_s, rho_t) = (s.solver.slack_penalty, s.solver.terminal_penalty);
        for k in 0..=n {
            let e = traj.xs[k] - self.x_target;
            for i in 0..4 {
                self.grad[l.cx(k, i)] = 2.0 * s.q[i] * e[i];
            }
        }
        for k in 0..n {
            for j in 0..2 {
                self.grad[l.cu(k, j)] = 2.0 * s.r[j] * traj.us[k][j];
            }
        }
        self.qp.q[..l.n_w()].copy_from_slice(&self.grad[..l.n_w()]);
        for c in l.c_sob..l.c_t {
            self.qp.q[c] = rho_s;
        }
        if l.terminal {
            self.qp.q[l.c_t] = rho_t;
        }
        let hessian = s.solver.hessian;
        let (q, r) = (s.q, s.r);
        for k in 0..=n {
            let m = if k < n { 6 } else { 4 };
            let mut h = Matrix6::<f64>::zeros();
            for i in 0..4 {
                h[(i, i)] = 2.0 * q[i];
            }
            if k < n {
                h[(4, 4)] = 2.0 * r[0];
                h[(5, 5)] = 2.0 * r[1];
            }
            if let (Hessian::Exact | Hessian::ExactRiccati, Some(y)) = (hessian, y) {
                let curvature = self.lagrangian_curvature(traj, y, k);
                if curvature.iter().any(|v| *v != 0.0) {
                    h += curvature;
                    if hessian == Hessian::Exact {
                        h = project_psd(&h, m);
                    }
                }
            }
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
                let mut h = Matrix6::<f64>::zeros();
                for i in 0..4 {
                    h[(i, i)] = 2.0 * q[i];
                }
                if k < n {
                    h[(4, 4)] = 2.0 * r[0];
                    h[(5, 5)] = 2.0 * r[1];
                }
                for a in 0..m {
                    h[(a, a)] += reg;
                }
                self.blocks[k] = h;
            }
        }
        let mut next = 0;
        for k in 0..=n {
            let m = if k < n { 6 } else { 4 };
            let h = if self.curvature.convexified() {
                self.cblocks[k]
            } else {
                self.blocks[k]
            };
            for a in 0..m {
                for b in a..m {
                    self.qp.p.nzval[self.p_slot[next]] = h[(a, b)];
                    next += 1;
                }
            }
        }
        for _ in l.c_sob..l.cols {
            self.qp.p.nzval[self.p_slot[next]] = 0.0;
            next += 1;
        }

        let s = &self.s;
        let b = &mut self.qp.b;
        for i in 0..4 {
            b[i] = self.x_meas[i] - traj.xs[0][i];
        }
        for k in 0..n {
            for i in 0..4 {
                b[l.r_dyn + 4 * k + i] = self.f[k][i] - traj.xs[k + 1][i];
            }
        }
        for k in 0..n {
            for j in 0..2 {
                let row = l.r_in + 4 * k + 2 * j;
                b[row] = s.u_max[j] - traj.us[k][j];
                b[row + 1] = s.u_max[j] + traj.us[k][j];
            }
        }
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let row = l.r_sp + 4 * (k - 1) + 2 * i;
                    let w = traj.xs[k][2 * i + 1];
                    b[row] = s.omega_max[i] - w;
                    b[row + 1] = s.omega_max[i] + w;
                }
            }
            for r in 0..n * l.n_ob {
                b[l.r_ob + r] = self.obs[r].value;
            }
            for r in 0..n * l.n_sw {
                b[l.r_sw + r] = self.sw[r].value;
            }
        }
        for c in l.c_sob..l.cols {
            b[l.r_sl + (c - l.c_sob)] = 0.0;
        }
        if l.terminal {
            b[l.r_soc] = self.sqrt_eps;
            let e = traj.xs[n] - self.x_target;
            for i in 0..4 {
                b[l.r_soc + 1 + i] = e[i];
            }
        }

        let mut nz = std::mem::take(&mut self.qp.a.nzval);
        {
            let mut sink = ValueSink {
                nzval: &mut nz,
                slot: &self.a_slot,
                next: 0,
            };
            self.visit_a(&mut sink);
            debug_assert_eq!(sink.next, self.a_slot.len());
        }
        self.qp.a.nzval = nz;
    }

    /// A slack was positive at the last QP: the multiplier of its bound row (`rho - y` of its
    /// constraint's) is below half the slack's penalty.
    pub(crate) fn slack_was_positive(&self, y: &[f64]) -> bool {
        let l = &self.lay;
        (l.c_sob..l.cols).any(|c| {
            let rho = if l.terminal && c == l.c_t {
                self.s.solver.terminal_penalty
            } else {
                self.s.solver.slack_penalty
            };
            y[l.r_sl + (c - l.c_sob)] < 0.5 * rho
        })
    }

    /// Curvature along the inequality rows that were active at the last QP (multiplier above
    /// `ACTIVE_DUAL`, and below half the slack penalty on elastic rows, so that their slack was 0):
    /// each such stage-local row `a' d <= b` adds the proximal term `gamma / 2 (a' d)^2` to the
    /// QP's objective (`gamma = ACTIVE_CURVATURE / |a|^2`, into `aug`; the rows into `aug_rows`).
    /// The term vanishes with the step, so the SQP's fixed points are the OCP's KKT points; on a
    /// row that stays active (`a' d = b`) it is constant, so the step is the one without it and
    /// only the row's multiplier moves, by `-gamma b` ([`Ocp::original_duals`] puts it back). The
    /// reduced Hessian gains curvature along the directions those rows block, and a row that
    /// leaves the active set is left slowly. (`gamma / 2 (a' d - b)^2`, the form that keeps the
    /// multipliers, pulls the step onto the row even when the row leaves the active set; with
    /// gamma = 1e4 that made fixed points that are not KKT points: A N=30 Q15 at t = 1 s stalled at
    /// stationarity 0.7 for 26 iterations.) Returns whether any row was active.
    fn augment_active(&mut self, y: &[f64]) -> bool {
        let l = self.lay;
        let n = l.n;
        self.aug.iter_mut().for_each(|a| *a = Matrix6::zeros());
        let mut count = 0;
        let mut add = |aug: &mut [Matrix6<f64>],
                       rows: &mut [(usize, usize, f64, Vector6<f64>)],
                       row: usize,
                       k: usize,
                       a: Vector6<f64>| {
            let a2 = a.norm_squared();
            if a2 > 0.0 {
                let g = ACTIVE_CURVATURE / a2;
                aug[k] += a * a.transpose() * g;
                rows[count] = (row, k, g, a);
                count += 1;
            }
        };
        let (aug, rows) = (&mut self.aug, &mut self.aug_rows);
        let s = &self.s;
        for k in 0..n {
            for j in 0..2 {
                let row = l.r_in + 4 * k + 2 * j;
                let mut e = Vector6::zeros();
                e[4 + j] = 1.0;
                if y[row] > ACTIVE_DUAL {
                    add(aug, rows, row, k, e);
                }
                if y[row + 1] > ACTIVE_DUAL {
                    add(aug, rows, row + 1, k, -e);
                }
            }
        }
        if l.sc {
            let rho_half = 0.5 * s.solver.slack_penalty;
            let active = |v: f64| v > ACTIVE_DUAL && v < rho_half;
            for k in 1..=n {
                for i in 0..2 {
                    let row = l.r_sp + 4 * (k - 1) + 2 * i;
                    let mut e = Vector6::zeros();
                    e[2 * i + 1] = 1.0;
                    if active(y[row]) {
                        add(aug, rows, row, k, e);
                    }
                    if active(y[row + 1]) {
                        add(aug, rows, row + 1, k, -e);
                    }
                }
                for j in 0..l.n_ob {
                    let o = &self.obs[(k - 1) * l.n_ob + j];
                    let row = l.r_ob + (k - 1) * l.n_ob + j;
                    if active(y[row]) {
                        let g = o.gradient;
                        let a = -Vector6::new(g[0], g[1], g[2], g[3], 0.0, 0.0);
                        add(aug, rows, row, k, a);
                    }
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let o = &self.sw[k * l.n_sw + j];
                    let row = l.r_sw + k * l.n_sw + j;
                    if active(y[row]) {
                        let (gx, gu) = (o.gx, o.gu);
                        let a = -Vector6::new(gx[0], gx[1], gx[2], gx[3], gu[0], gu[1]);
                        add(aug, rows, row, k, a);
                    }
                }
            }
        }
        self.n_aug = count;
        count > 0
    }

    /// The Riccati convexification ([`Hessian::ExactRiccati`]) of the exact stage blocks, by the
    /// first of these that makes every input block of the backward sweep
    /// ([`Ocp::riccati_sweep`]) positive definite:
    /// 1. the exact blocks ([`Curvature::Exact`]);
    /// 2. plus the curvature along the last QP's active rows ([`Ocp::augment_active`],
    ///    [`Curvature::ActiveRows`]), which the swing's saturated torques and speed limits need;
    /// 3. plus, where an input block is still indefinite by less than `MIRROR_LIMIT` times the
    ///    input weight, that block with its eigenvalues mirrored (`|lambda|`, at least the floor:
    ///    [`Curvature::Mirrored`]), a change of this stage's model only, as in acados' `MIRROR`
    ///    regularisation applied to the reduced Hessian;
    /// 4. else [`Curvature::GaussNewton`] for this QP (the caller then replaces the blocks).
    ///
    /// On success `qp.q` gains the convexification's linear terms. The active rows' proximal
    /// curvature stays out of `blocks`, the model of the predicted reduction: on a row that stays
    /// active it is constant.
    fn convexify(&mut self, traj: &Trajectory, y: &[f64]) -> Curvature {
        let n = self.lay.n;
        let floor = RICCATI_FLOOR * (2.0 * self.s.r[0]).min(2.0 * self.s.r[1]);
        let mirror_limit = MIRROR_LIMIT * (2.0 * self.s.r[0]).max(2.0 * self.s.r[1]);
        self.aug.iter_mut().for_each(|a| *a = Matrix6::zeros());
        let mut curvature = Curvature::Exact;
        if !self.riccati_sweep(floor, None) {
            if self.slack_was_positive(y) {
                // Elastic mode (a constraint needed slack in the last QP): its multipliers sit at
                // the penalties and the active set moves from one QP to the next, where the
                // active rows' curvature and the mirrored blocks misled the SQP (B, N = 10, paper
                // Q: every step Infeasible at the iteration limit, against 20 with Gauss-Newton).
                return Curvature::GaussNewton;
            }
            curvature = Curvature::ActiveRows;
            if !self.augment_active(y) || !self.riccati_sweep(floor, None) {
                curvature = Curvature::Mirrored;
                if !self.riccati_sweep(floor, Some(mirror_limit)) {
                    return Curvature::GaussNewton;
                }
            }
        }
        let l = self.lay;
        for k in 0..n {
            let mut g = Matrix4x6::<f64>::zeros();
            g.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.fx[k]);
            g.fixed_view_mut::<4, 2>(0, 4).copy_from(&self.fu[k]);
            let c = self.f[k] - traj.xs[k + 1];
            let gq = g.transpose() * (self.ric[k + 1] * c);
            for i in 0..4 {
                self.qp.q[l.cx(k, i)] += gq[i];
            }
            for j in 0..2 {
                self.qp.q[l.cu(k, j)] += gq[4 + j];
            }
        }
        curvature
    }

    /// The backward sweep on the blocks `blocks + aug`:
    /// ```text
    /// P_N = H_N - reg I,   M_k = H_k + G_k' P_(k+1) G_k,   G_k = [F_x F_u]  (k = N-1..0)
    /// needs M_uu >= floor (else false),
    /// P_k = M_xx - M_xu M_uu^-1 M_ux - reg I
    /// stage block k <- M_k - blkdiag(P_k, 0),   q_k <- q_k + G_k' P_(k+1) c_k,   c_k = F_k - x_(k+1)
    /// ```
    /// It adds `T(d) = sum_k 1/2 (G_k d_k + c_k)' P_(k+1) (G_k d_k + c_k) - 1/2 d_x(k+1)' P_(k+1)
    /// d_x(k+1) - 1/2 d_x0' P_0 d_x0` to the QP's objective, which is constant wherever the
    /// linearised dynamics and `x_0` hold: the same QP, with positive semi-definite stage blocks.
    /// Its multipliers of those rows move by `P d` ([`Ocp::original_duals`]).
    /// With `mirror = Some(limit)`, an M_uu whose smallest eigenvalue is in `[-limit, floor)` has
    /// its eigenvalues replaced by `max(|lambda|, floor)`; the change is added to `blocks` (the
    /// stage's model changes; on failure the caller replaces the blocks).
    fn riccati_sweep(&mut self, floor: f64, mirror: Option<f64>) -> bool {
        let n = self.lay.n;
        let reg = self.s.solver.regularization;
        let eye = Matrix4::<f64>::identity();
        let last = self.blocks[n] + self.aug[n];
        let mut p: Matrix4<f64> = last.fixed_view::<4, 4>(0, 0).into_owned() - eye * reg;
        self.ric[n] = p;
        let mut last = Matrix6::zeros();
        last.fixed_view_mut::<4, 4>(0, 0).copy_from(&(eye * reg));
        self.cblocks[n] = last;
        for k in (0..n).rev() {
            let mut g = Matrix4x6::<f64>::zeros();
            g.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.fx[k]);
            g.fixed_view_mut::<4, 2>(0, 4).copy_from(&self.fu[k]);
            let mut m = self.blocks[k] + self.aug[k] + g.transpose() * p * g;
            m = (m + m.transpose()) * 0.5;
            let muu = m.fixed_view::<2, 2>(4, 4).into_owned();
            let eig_min = min_eigenvalue(&muu);
            if eig_min.is_nan() {
                return false;
            }
            if eig_min < floor {
                match mirror {
                    Some(limit) if -eig_min <= limit => {
                        let mut e = nalgebra::SymmetricEigen::new(muu);
                        for v in e.eigenvalues.iter_mut() {
                            *v = v.abs().max(floor);
                        }
                        let mut change = Matrix6::zeros();
                        change
                            .fixed_view_mut::<2, 2>(4, 4)
                            .copy_from(&(e.recompose() - muu));
                        self.blocks[k] += change;
                        m += change;
                    }
                    _ => return false,
                }
            }
            let muu = m.fixed_view::<2, 2>(4, 4).into_owned();
            let inv = muu.try_inverse().unwrap_or_else(Matrix2::zeros);
            let mxu = m.fixed_view::<4, 2>(0, 4).into_owned();
            let mut pk = m.fixed_view::<4, 4>(0, 0) - mxu * inv * mxu.transpose() - eye * reg;
            pk = (pk + pk.transpose()) * 0.5;
            let mut cb = m;
            let shifted = cb.fixed_view::<4, 4>(0, 0) - pk;
            cb.fixed_view_mut::<4, 4>(0, 0).copy_from(&shifted);
            self.cblocks[k] = cb;
            p = pk;
            self.ric[k] = pk;
        }
        p.iter().all(|v| v.is_finite())
    }

    /// Replace the states by the model's rollout of the inputs from the measurement when every
    /// defect (`x_0 - x_meas`, `F(x_k, u_k) - x_(k+1)`, max norm) is at most `max_defect` and
    /// the rollout moves no state by more than `ROLLOUT_MOVE * max_defect` (else `traj` is left
    /// as it was): near convergence the step leaves defects of the order of the linearisation
    /// error, which the rollout closes for free. The move bound keeps it from drifting where
    /// the dynamics amplify the defects.
    pub(crate) fn close_defects(&mut self, traj: &mut Trajectory, max_defect: f64) -> bool {
        let n = self.lay.n;
        let s = &self.s;
        let mut worst = (traj.xs[0] - self.x_meas).abs().max();
        for k in 0..n {
            let f = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt);
            worst = worst.max((f - traj.xs[k + 1]).abs().max());
        }
        if worst.is_nan() || worst > max_defect || worst == 0.0 {
            return false;
        }
        let mut x = self.x_meas;
        let mut moved = (x - traj.xs[0]).abs().max();
        for k in 0..n {
            x = model::step(&s.arm, s.integrator, &x, &traj.us[k], s.dt);
            moved = moved.max((x - traj.xs[k + 1]).abs().max());
        }
        if moved.is_nan() || moved > ROLLOUT_MOVE * max_defect {
            return false;
        }
        traj.xs[0] = self.x_meas;
        for k in 0..n {
            traj.xs[k + 1] = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt);
        }
        true
    }

    /// Shift multipliers `y` (one per QP row) one stage forward, with the plan: each per-stage
    /// family (dynamics, input bounds, speed and obstacle rows, swept rows, the slacks' bound
    /// rows) takes the next stage's, the last stage keeps its own (repeated); the initial-state
    /// rows, the terminal slack's bound and the terminal cone keep theirs.
    pub(crate) fn shift_duals(&self, y: &mut [f64]) {
        let l = &self.lay;
        let n = l.n;
        // Each family is n equal blocks, one per stage, on rows lo..hi (empty when absent).
        let shift = |y: &mut [f64], lo: usize, hi: usize| {
            let block = (hi - lo) / n;
            y.copy_within(lo + block..hi, lo);
        };
        shift(y, l.r_dyn, l.r_in);
        shift(y, l.r_in, l.r_sp);
        shift(y, l.r_sp, l.r_ob);
        shift(y, l.r_ob, l.r_sw);
        shift(y, l.r_sw, l.r_sl);
        // The slacks' bound rows, in the order of their columns.
        let slack_row = |c: usize| l.r_sl + (c - l.c_sob);
        shift(y, slack_row(l.c_sob), slack_row(l.c_ssp));
        shift(y, slack_row(l.c_ssp), slack_row(l.c_ssw));
        shift(y, slack_row(l.c_ssw), slack_row(l.c_t));
    }

    /// Turn the multipliers `y` of a convexified QP, whose step was `d`, into those of the
    /// original QP (no-op otherwise): `y_x0 -= P_0 d_x0`, `y_dyn(k) -= P_(k+1) d_x(k+1)`, and on each
    /// row of [`Ocp::augment_active`] `y_row += gamma a' d`.
    pub(crate) fn original_duals(&self, d: &[f64], y: &mut [f64]) {
        if !self.curvature.convexified() {
            return;
        }
        let l = &self.lay;
        if matches!(self.curvature, Curvature::ActiveRows | Curvature::Mirrored) {
            // The proximal terms' gradients `gamma a (a' d)` back onto their rows, where these are
            // still active (on a row the step left, the original QP's multiplier is 0).
            for &(row, k, g, a) in &self.aug_rows[..self.n_aug] {
                if y[row] > ACTIVE_DUAL {
                    let (cols, m) = l.block_cols(k);
                    let ad: f64 = (0..m).map(|i| a[i] * d[cols[i]]).sum();
                    y[row] += g * ad;
                }
            }
        }
        for k in 0..=l.n {
            let dx = State::from_column_slice(&d[l.cx(k, 0)..l.cx(k, 0) + 4]);
            let shift = self.ric[k] * dx;
            let row = if k == 0 { 0 } else { l.r_dyn + 4 * (k - 1) };
            for i in 0..4 {
                y[row + i] -= shift[i];
            }
        }
    }

    /// Replace `b` by the right-hand side of the second-order correction of step `d` (trajectory
    /// part), whose trial point is `trial = traj + d`: on the nonlinear rows (dynamics, obstacles)
    /// `b = A_w d - g(trial)`, i.e. the linearisation keeps its slope but takes the constraint value
    /// at the trial point; linear rows keep their `b`. The old `b` is saved in `saved`; `ad` is
    /// scratch of length `rows`.
    pub(crate) fn second_order_rhs(
        &mut self,
        trial: &Trajectory,
        d: &[f64],
        saved: &mut [f64],
        ad: &mut [f64],
    ) {
        let l = self.lay;
        let n = l.n;
        saved.copy_from_slice(&self.qp.b);
        ad.fill(0.0);
        let a = &self.qp.a;
        for j in 0..l.n_w() {
            for p in a.colptr[j]..a.colptr[j + 1] {
                ad[a.rowval[p]] += a.nzval[p] * d[j];
            }
        }
        let s = &self.s;
        for k in 0..n {
            let f = model::step(&s.arm, s.integrator, &trial.xs[k], &trial.us[k], s.dt);
            for i in 0..4 {
                let r = l.r_dyn + 4 * k + i;
                self.qp.b[r] = ad[r] + f[i] - trial.xs[k + 1][i];
            }
        }
        if l.sc {
            for k in 1..=n {
                obstacle_rows(s, k, &trial.xs[k], &mut self.scratch);
                for (j, c) in self.scratch.iter().enumerate() {
                    let r = l.r_ob + (k - 1) * l.n_ob + j;
                    self.qp.b[r] = ad[r] + c.value;
                }
            }
            if l.n_sw > 0 {
                for k in 0..n {
                    self.swept_scratch(trial, k);
                    for (j, o) in self.sw_scratch.iter().enumerate() {
                        let r = l.r_sw + k * l.n_sw + j;
                        self.qp.b[r] = ad[r] + o.value;
                    }
                }
            }
        }
    }

    /// Move the swept rows' cache one interval down, as the plan is shifted: interval k of the
    /// shifted plan is interval k + 1 of the last one (the key still decides what is reused).
    pub(crate) fn shift_swept_cache(&mut self) {
        let (n, n_sw) = (self.lay.n, self.lay.n_sw);
        if n_sw == 0 || n < 2 || !self.s.obstacle_velocities.is_empty() {
            self.sw_key.fill(None);
            return;
        }
        self.sw_cache.copy_within(n_sw.., 0);
        self.sw_key.copy_within(1.., 0);
        self.sw_key[n - 1] = None;
    }

    /// The swept-clearance rows of interval `k` of `traj` into `sw_scratch`, from `sw_cache` when
    /// they were last computed for the same `(x_k, u_k)` (bit for bit; NaN never matches).
    fn swept_scratch(&mut self, traj: &Trajectory, k: usize) {
        let key = (traj.xs[k], traj.us[k]);
        let n_sw = self.lay.n_sw;
        let cached = &mut self.sw_cache[k * n_sw..(k + 1) * n_sw];
        if self.sw_key[k] == Some(key) {
            self.sw_scratch.copy_from_slice(cached);
            return;
        }
        swept_clearances(
            &self.s.arm,
            (
                &self.s.obstacles,
                &self.s.obstacle_velocities,
                k as f64 * self.s.dt,
            ),
            &traj.xs[k],
            &traj.us[k],
            self.s.dt,
            swept_margin(&self.s, k),
            &mut self.scratch,
            &mut self.sw_scratch,
        );
        cached.copy_from_slice(&self.sw_scratch);
        self.sw_key[k] = Some(key);
    }

    /// The exact cost J (DESIGN.md section 4) of `traj` against the current target.
    pub fn cost(&self, traj: &Trajectory) -> f64 {
        let s = &self.s;
        let mut j = 0.0;
        for x in &traj.xs {
            let e = x - self.x_target;
            for i in 0..4 {
                j += s.q[i] * e[i] * e[i];
            }
        }
        for u in &traj.us {
            j += s.r[0] * u[0] * u[0] + s.r[1] * u[1] * u[1];
        }
        j
    }

    /// The terms of the merit function that the last stage (`u_(N-1)`, `x_N`) alone changes,
    /// with the dynamics defects left out: the last input's and the terminal state's cost and
    /// the penalised violations at node N, on interval N-1 and of the terminal cone.
    pub(crate) fn tail_score(&mut self, traj: &Trajectory) -> f64 {
        let n = self.lay.n;
        let s = &self.s;
        let e = traj.xs[n] - self.x_target;
        let u = traj.us[n - 1];
        let mut score = s.r[0] * u[0] * u[0] + s.r[1] * u[1] * u[1];
        for i in 0..4 {
            score += s.q[i] * e[i] * e[i];
        }
        score + self.penalty_sum_from(traj, n - 1)
    }

    /// Merit parts at `traj`, evaluating the model (no Jacobians) and the clearances afresh.
    pub(crate) fn merit_parts(&mut self, traj: &Trajectory) -> MeritParts {
        let n = self.lay.n;
        let cost = self.cost(traj);
        let mut eq_l1 = (traj.xs[0] - self.x_meas).abs().sum();
        for k in 0..n {
            let f = model::step(
                &self.s.arm,
                self.s.integrator,
                &traj.xs[k],
                &traj.us[k],
                self.s.dt,
            );
            eq_l1 += (f - traj.xs[k + 1]).abs().sum();
        }
        let penalty = self.penalty_sum(traj);
        MeritParts {
            cost,
            eq_l1,
            penalty,
            finite: cost.is_finite() && eq_l1.is_finite() && penalty.is_finite(),
        }
    }

    /// l1 penalty per unit of slack of a constraint family.
    pub(crate) fn penalty(&self, family: ConstraintFamily) -> f64 {
        match family {
            ConstraintFamily::Obstacle
            | ConstraintFamily::SweptObstacle
            | ConstraintFamily::Speed => self.s.solver.slack_penalty,
            ConstraintFamily::Terminal => self.s.solver.terminal_penalty,
        }
    }

    fn penalty_sum(&mut self, traj: &Trajectory) -> f64 {
        self.penalty_sum_from(traj, 0)
    }

    /// [`Ocp::penalty_sum`] over the violations [`Ocp::for_each_violation_from`] visits.
    fn penalty_sum_from(&mut self, traj: &Trajectory, first: usize) -> f64 {
        let rho_s = self.penalty(ConstraintFamily::Obstacle);
        let rho_t = self.penalty(ConstraintFamily::Terminal);
        let mut v = 0.0;
        self.for_each_violation_from(traj, first, |family, _, x| {
            v += x * if family == ConstraintFamily::Terminal {
                rho_t
            } else {
                rho_s
            };
        });
        v
    }

    /// The largest elastic violation of `traj` (None when every elastic constraint holds).
    pub fn max_violation(&mut self, traj: &Trajectory) -> Option<SlackInfo> {
        let mut best: Option<SlackInfo> = None;
        self.for_each_violation(traj, |family, node, value| {
            if value > 0.0 && best.is_none_or(|b| value > b.value) {
                best = Some(SlackInfo {
                    family,
                    value,
                    node,
                });
            }
        });
        best
    }

    fn for_each_violation(
        &mut self,
        traj: &Trajectory,
        visit: impl FnMut(ConstraintFamily, usize, f64),
    ) {
        self.for_each_violation_from(traj, 0, visit);
    }

    /// [`Ocp::for_each_violation`] restricted to the nodes after stage `first` and the intervals
    /// from `first` on (and the terminal cone).
    fn for_each_violation_from(
        &mut self,
        traj: &Trajectory,
        first: usize,
        mut visit: impl FnMut(ConstraintFamily, usize, f64),
    ) {
        let n = self.lay.n;
        if self.lay.sc {
            for k in first + 1..=n {
                let x = &traj.xs[k];
                for i in 0..2 {
                    let v = (x[2 * i + 1].abs() - self.s.omega_max[i]).max(0.0);
                    visit(ConstraintFamily::Speed, k, v);
                }
                obstacle_rows(&self.s, k, x, &mut self.scratch);
                for c in &self.scratch {
                    visit(ConstraintFamily::Obstacle, k, (-c.value).max(0.0));
                }
            }
            if self.lay.n_sw > 0 {
                for k in first..n {
                    self.swept_scratch(traj, k);
                    for o in &self.sw_scratch {
                        visit(ConstraintFamily::SweptObstacle, k, (-o.value).max(0.0));
                    }
                }
            }
        }
        if self.lay.terminal {
            let e = (traj.xs[n] - self.x_target).norm();
            visit(ConstraintFamily::Terminal, n, (e - self.sqrt_eps).max(0.0));
        }
    }

    /// Largest hard-constraint violation: |x_0 - x_meas|, dynamics defects, input bounds.
    pub fn hard_violation(&self, traj: &Trajectory) -> f64 {
        let mut v = (traj.xs[0] - self.x_meas).amax();
        for k in 0..self.lay.n {
            let f = model::step(
                &self.s.arm,
                self.s.integrator,
                &traj.xs[k],
                &traj.us[k],
                self.s.dt,
            );
            v = v.max((f - traj.xs[k + 1]).amax());
            for j in 0..2 {
                v = v.max(traj.us[k][j].abs() - self.s.u_max[j]);
            }
        }
        v
    }

    /// Predicted decrease of the elastic objective `f = J + penalty` for the step `d` (QP primal,
    /// trajectory part): `-(grad J' d + 1/2 d' H d) + penalty - penalty_linearised(d)`, the
    /// penalty being `sum_f rho_f viol_f` over the elastic families. The l1 merit function's adds
    /// `nu |c_eq|_1` (the linearised equalities hold after the step).
    /// Uses the linearisation and QP data at the current trajectory.
    pub(crate) fn predicted_reduction(&self, traj: &Trajectory, d: &[f64], penalty: f64) -> f64 {
        let l = &self.lay;
        let n = l.n;
        // The model of the original QP (the convexified one differs by a constant on the
        // linearised dynamics, but d satisfies them only to the QP's tolerance).
        let mut model_cost = 0.0;
        for c in 0..l.n_w() {
            model_cost += self.grad[c] * d[c];
        }
        for k in 0..=n {
            let (cols, m) = l.block_cols(k);
            let h = &self.blocks[k];
            for a in 0..m {
                for b in 0..m {
                    model_cost += 0.5 * h[(a, b)] * d[cols[a]] * d[cols[b]];
                }
            }
        }
        let mut lin_viol = 0.0;
        let mut lin_term = 0.0;
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let c = l.cx(k, 2 * i + 1);
                    let w = traj.xs[k][2 * i + 1] + d[c];
                    lin_viol += (w.abs() - self.s.omega_max[i]).max(0.0);
                }
                for j in 0..l.n_ob {
                    let o = &self.obs[(k - 1) * l.n_ob + j];
                    let lin =
                        o.value + o.gradient[0] * d[l.cx(k, 0)] + o.gradient[2] * d[l.cx(k, 2)];
                    lin_viol += (-lin).max(0.0);
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let o = &self.sw[k * l.n_sw + j];
                    let mut lin = o.value;
                    for i in 0..4 {
                        lin += o.gx[i] * d[l.cx(k, i)];
                    }
                    for i in 0..2 {
                        lin += o.gu[i] * d[l.cu(k, i)];
                    }
                    lin_viol += (-lin).max(0.0);
                }
            }
        }
        if l.terminal {
            let mut e2 = 0.0;
            for i in 0..4 {
                let e = traj.xs[n][i] - self.x_target[i] + d[l.cx(n, i)];
                e2 += e * e;
            }
            lin_term = (e2.sqrt() - self.sqrt_eps).max(0.0);
        }
        let lin_penalty = self.penalty(ConstraintFamily::Obstacle) * lin_viol
            + self.penalty(ConstraintFamily::Terminal) * lin_term;
        -model_cost + penalty - lin_penalty
    }

    /// KKT residuals at `traj` (after [`Ocp::linearize`] and [`Ocp::fill_qp`] at `traj`) with the
    /// multipliers `y` of the last QP. `tmp` is scratch of length `cols`.
    pub(crate) fn kkt(&mut self, traj: &Trajectory, y: &[f64], tmp: &mut [f64]) -> KktResiduals {
        let l = self.lay;
        let n = l.n;
        tmp.fill(0.0);
        tmp[..l.n_w()].copy_from_slice(&self.grad[..l.n_w()]);
        self.qp.a.add_transpose_times(y, tmp);
        let stationarity = tmp[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let grad_inf = self.grad[..l.n_w()]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        // The multipliers of the slack bounds are rho minus the constraint's multiplier: they are
        // rho wherever a constraint is inactive and would swamp the scale, so they are left out.
        let y_inf = y[..l.r_sl]
            .iter()
            .chain(&y[l.r_soc..])
            .fold(0.0f64, |m, v| m.max(v.abs()));

        let b = &self.qp.b;
        let mut comp = 0.0f64;
        for r in l.r_in..l.r_sp {
            comp = comp.max((y[r] * b[r]).abs());
        }
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let row = l.r_sp + 4 * (k - 1) + 2 * i;
                    let w = traj.xs[k][2 * i + 1];
                    let slack = (w.abs() - self.s.omega_max[i]).max(0.0);
                    comp = comp.max((y[row] * (b[row] + slack)).abs());
                    comp = comp.max((y[row + 1] * (b[row + 1] + slack)).abs());
                    comp = comp.max((y[l.r_sl + (l.css(k, i) - l.c_sob)] * slack).abs());
                }
                for j in 0..l.n_ob {
                    let row = l.r_ob + (k - 1) * l.n_ob + j;
                    let c = b[row];
                    comp = comp.max((y[row] * c.max(0.0)).abs());
                    comp = comp.max((y[l.r_sl + (l.cso(k, j) - l.c_sob)] * (-c).max(0.0)).abs());
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let row = l.r_sw + k * l.n_sw + j;
                    let c = b[row];
                    comp = comp.max((y[row] * c.max(0.0)).abs());
                    comp = comp.max((y[l.r_sl + (l.csw(k, j) - l.c_sob)] * (-c).max(0.0)).abs());
                }
            }
        }
        if l.terminal {
            let e = traj.xs[n] - self.x_target;
            let t = (e.norm() - self.sqrt_eps).max(0.0);
            let mut dot = y[l.r_soc] * (self.sqrt_eps + t);
            for i in 0..4 {
                dot += y[l.r_soc + 1 + i] * e[i];
            }
            comp = comp.max(dot.abs());
            comp = comp.max((y[l.r_sl + (l.c_t - l.c_sob)] * t).abs());
        }
        let mut equality = 0.0f64;
        for r in 0..l.r_in {
            equality = equality.max(b[r].abs());
        }
        KktResiduals {
            stationarity,
            complementarity: comp,
            equality,
            scale: 1.0f64.max(grad_inf).max(y_inf),
        }
    }

    /// Minimum predicted clearance `d - r` [m] over nodes 1..N and, with `swept_clearance`, over
    /// the predicted path between the nodes (+inf without obstacles).
    pub fn predicted_clearance(&mut self, traj: &Trajectory) -> f64 {
        let mut m = f64::INFINITY;
        for (k, x) in traj.xs.iter().enumerate().skip(1) {
            obstacle_rows(&self.s, k, x, &mut self.scratch);
            m = self.scratch.iter().map(|c| c.clearance).fold(m, f64::min);
        }
        if self.lay.n_sw > 0 {
            for k in 0..self.lay.n {
                self.swept_scratch(traj, k);
                m = self
                    .sw_scratch
                    .iter()
                    .map(|o| o.clearance)
                    .fold(m, f64::min);
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_counts_rows_and_columns() {
        let mut s = Settings {
            horizon: 3,
            ..Settings::default()
        };
        let l = Layout::new(&s);
        // x 16, u 6, obstacle slacks 3*2, speed slacks 3*2, swept slacks 3*2
        assert_eq!(l.cols, 16 + 6 + 6 + 6 + 6);
        // zero 4 + 12, inputs 12, speeds 12, obstacles 6, swept 6, slack rows 18
        assert_eq!(l.rows, 16 + 12 + 12 + 6 + 6 + 18);
        s.swept_clearance = false;
        let l = Layout::new(&s);
        assert_eq!((l.cols, l.rows), (16 + 6 + 6 + 6, 16 + 12 + 12 + 6 + 12));
        s.approach = Approach::B;
        s.state_constraints = false;
        let l = Layout::new(&s);
        assert_eq!(l.cols, 16 + 6 + 1);
        assert_eq!(l.rows, 16 + 12 + 1 + 5);
    }

    /// Every per-stage row family moves one stage with the plan (the last stage repeated); the rows
    /// without a stage (initial state, the terminal slack's bound, the terminal cone) stay, and
    /// those are all the rows.
    #[test]
    fn shifting_the_multipliers_moves_every_stage_family_one_stage() {
        let n = 4;
        let s = Settings {
            horizon: n,
            approach: Approach::B,
            swept_clearance: true,
            obstacles: vec![
                crate::settings::paper_obstacle(),
                arm_model::Circle {
                    center: nalgebra::Vector2::new(-1.0, 1.0),
                    r: 0.2,
                },
            ],
            ..Settings::default()
        };
        s.validate().unwrap();
        let ocp = Ocp::new(&s);
        let l = ocp.lay;
        let old: Vec<f64> = (0..l.rows).map(|i| i as f64).collect();
        let mut y = old.clone();
        ocp.shift_duals(&mut y);
        let slack_rows = l.r_sl;
        // (first row, rows per stage) of each family, stages 0..n.
        let families = [
            (l.r_dyn, 4),
            (l.r_in, 4),
            (l.r_sp, 4),
            (l.r_ob, l.n_ob),
            (l.r_sw, l.n_sw),
            (slack_rows, l.n_ob),
            (slack_rows + n * l.n_ob, 2),
            (slack_rows + n * l.n_ob + 2 * n, l.n_sw),
        ];
        let mut covered = vec![false; l.rows];
        for (start, block) in families {
            assert!(block > 0);
            for k in 0..n {
                let from = (k + 1).min(n - 1);
                for j in 0..block {
                    let row = start + k * block + j;
                    assert!(!covered[row], "row {row} in two families");
                    covered[row] = true;
                    assert_eq!(y[row], old[start + from * block + j], "row {row}");
                }
            }
        }
        let fixed: Vec<usize> = (0..l.rows).filter(|&r| !covered[r]).collect();
        let terminal_slack = l.r_sl + (l.c_t - l.c_sob);
        let expect: Vec<usize> = (0..4)
            .chain([terminal_slack])
            .chain(l.r_soc..l.rows)
            .collect();
        assert_eq!(fixed, expect);
        for r in fixed {
            assert_eq!(y[r], old[r]);
        }
    }

    /// The convexified QP of `ExactRiccati` is the same QP: its step, with the multipliers mapped
    /// back, satisfies the stationarity of the original (indefinite) model.
    #[test]
    fn riccati_convexification_keeps_the_qp() {
        use crate::qp::{ClarabelQp, QpSolver, QpStatus};
        let mut s = Settings {
            horizon: 8,
            q: [15.0, 0.0, 15.0, 0.0],
            ..Settings::default()
        };
        s.solver.hessian = crate::settings::Hessian::ExactRiccati;
        let mut ocp = Ocp::new(&s);
        let x0 = State::new(4.3, 0.5, 4.5, -0.3);
        let xt = State::new(4.712, 0.0, 4.712, 0.0);
        ocp.set_problem(x0, xt);
        // A rollout with a defect at every node, so the shift of q matters.
        let mut traj = Trajectory::zeros(8);
        traj.xs[0] = x0;
        for k in 0..8 {
            traj.us[k] = Input::new(0.5 - 0.1 * k as f64, 0.2);
            traj.xs[k + 1] = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt)
                + State::new(0.01, -0.02, 0.01, 0.03);
        }
        assert!(ocp.linearize(&traj));
        ocp.fill_qp(&traj, None);
        let mut qp = ClarabelQp::new(ocp.qp()).unwrap();
        assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
        let y0 = qp.dual().to_vec();
        ocp.fill_qp(&traj, Some(&y0));
        assert!(
            ocp.curvature.convexified(),
            "the reduced Hessian is positive definite here"
        );
        let curved = ocp
            .blocks
            .iter()
            .any(|b| b[(0, 1)] != 0.0 || b[(0, 2)] != 0.0);
        assert!(curved, "the dynamics' curvature is in the model");
        assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
        let d = qp.primal().to_vec();
        let mut y = qp.dual().to_vec();
        ocp.original_duals(&d, &mut y);
        // |grad + H d + A' y|_inf on the trajectory columns, H the original blocks.
        let l = ocp.lay;
        let stationarity = |y: &[f64]| {
            let mut r = ocp.grad.clone();
            for k in 0..=l.n {
                let (cols, m) = l.block_cols(k);
                for a in 0..m {
                    for b in 0..m {
                        r[cols[a]] += ocp.blocks[k][(a, b)] * d[cols[b]];
                    }
                }
            }
            ocp.qp.a.add_transpose_times(y, &mut r);
            r[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let worst = stationarity(&y);
        let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        assert!(worst < 1e-6 * scale, "stationarity {worst} (scale {scale})");
        // Without the mapping the multipliers of the dynamics rows would be off.
        let off = stationarity(qp.dual());
        assert!(off > 1e3 * worst, "{off} vs {worst}");
    }

    /// The active rows' proximal term (`augment_active`) on the QP of the next iterate, whose
    /// saturated inputs sit 1e-4 inside their bounds: each row's `a` is its row of A on the
    /// stage's columns, the augmented QP keeps the step, and `original_duals` gives back its
    /// multipliers (which the term moved by gamma 1e-4 = 1 on the saturated inputs' rows).
    #[test]
    fn active_rows_term_keeps_the_step_and_gives_back_the_multipliers() {
        use crate::qp::{ClarabelQp, QpSolver, QpStatus};
        let s = Settings {
            horizon: 10,
            q: [15.0, 0.0, 15.0, 0.0],
            u_max: [3.0, 1.0],
            ..Settings::default()
        };
        let mut ocp = Ocp::new(&s);
        // Straight up, at rest, with weak motors: the first inputs saturate.
        let x0 = State::new(
            std::f64::consts::FRAC_PI_2,
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
        );
        let xt = State::new(4.712, 0.0, 4.712, 0.0);
        ocp.set_problem(x0, xt);
        let mut traj = Trajectory::zeros(10);
        traj.xs.fill(x0);
        traj.us.fill(Input::new(0.5, -0.3));
        let solve = |ocp: &mut Ocp, traj: &Trajectory| {
            assert!(ocp.linearize(traj));
            ocp.fill_qp(traj, None);
            let mut qp = ClarabelQp::new(ocp.qp()).unwrap();
            assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
            (qp.primal().to_vec(), qp.dual().to_vec())
        };
        let (d, y) = solve(&mut ocp, &traj);
        let l = ocp.lay;
        // The next iterate, with the saturated inputs 1e-4 inside their bounds.
        for k in 0..l.n {
            for j in 0..2 {
                let u = traj.us[k][j] + d[l.cu(k, j)];
                traj.us[k][j] = u.clamp(-s.u_max[j] + 1e-4, s.u_max[j] - 1e-4);
            }
        }
        for k in 0..=l.n {
            for i in 0..4 {
                traj.xs[k][i] += d[l.cx(k, i)];
            }
        }
        let (d1, y1) = solve(&mut ocp, &traj);
        assert!(ocp.augment_active(&y), "some rows are active");
        let rows = ocp.aug_rows[..ocp.n_aug].to_vec();
        let saturated = rows.iter().filter(|r| r.0 < l.r_sp).count();
        assert!(saturated > 0);
        // Each row's a is its row of A on the stage's columns.
        for &(row, k, _, a) in &rows {
            let (cols, m) = l.block_cols(k);
            for i in 0..m {
                let c = cols[i];
                let mut v = 0.0;
                for p in ocp.qp.a.colptr[c]..ocp.qp.a.colptr[c + 1] {
                    if ocp.qp.a.rowval[p] == row {
                        v = ocp.qp.a.nzval[p];
                    }
                }
                assert_eq!(v, a[i], "row {row} column {c}");
            }
        }
        // The augmented QP: P + aug on the stage blocks (in fill_qp's slot order).
        let mut aug_qp = ocp.qp().clone();
        let mut next = 0;
        for k in 0..=l.n {
            let m = if k < l.n { 6 } else { 4 };
            for a in 0..m {
                for b in a..m {
                    aug_qp.p.nzval[ocp.p_slot[next]] += ocp.aug[k][(a, b)];
                    next += 1;
                }
            }
        }
        let mut qp = ClarabelQp::new(&aug_qp).unwrap();
        assert_eq!(qp.solve(&aug_qp).status, QpStatus::Solved);
        let d2 = qp.primal().to_vec();
        let mut y2 = qp.dual().to_vec();
        let step = d1[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let moved = d1[..l.n_w()]
            .iter()
            .zip(&d2)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            moved <= 1e-5 * step.max(1.0),
            "step moved by {moved} (step {step})"
        );
        // Its multipliers of the active rows are off by -gamma b; original_duals puts that back.
        ocp.curvature = Curvature::ActiveRows;
        ocp.ric.fill(Matrix4::zeros());
        let off = rows
            .iter()
            .fold(0.0f64, |m, r| m.max((y2[r.0] - y1[r.0]).abs()));
        assert!(off > 0.5, "the term moved the multipliers by {off} only");
        ocp.original_duals(&d2, &mut y2);
        let ymax = y1.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let err = y1
            .iter()
            .zip(&y2)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            err <= 1e-5 * ymax,
            "multipliers differ by {err} (max {ymax}, before {off})"
        );
        let err_rows = rows
            .iter()
            .fold(0.0f64, |m, r| m.max((y2[r.0] - y1[r.0]).abs()));
        assert!(
            err_rows <= 1e-3 * off,
            "active rows' multipliers differ by {err_rows} ({off} before)"
        );
    }

    /// Small defects are closed by the rollout, which moves the states by little; larger ones
    /// are left to the next QP.
    #[test]
    fn close_defects_rolls_out_small_defects_only() {
        let s = Settings::default();
        let mut ocp = Ocp::new(&s);
        let x0 = State::new(1.6, 0.3, 1.7, -0.2);
        ocp.set_problem(x0, State::new(4.712, 0.0, 4.712, 0.0));
        let mut exact = Trajectory::zeros(s.horizon);
        exact.xs[0] = x0;
        for k in 0..s.horizon {
            exact.us[k] = Input::new(1.0 - 0.1 * k as f64, -0.5);
            exact.xs[k + 1] = model::step(&s.arm, s.integrator, &exact.xs[k], &exact.us[k], s.dt);
        }
        let parts = |ocp: &mut Ocp, t: &Trajectory| ocp.merit_parts(t).eq_l1;
        for (size, closes) in [(1e-7, true), (1e-4, false)] {
            let mut t = exact.clone();
            for (k, x) in t.xs.iter_mut().enumerate() {
                x[k % 4] += size;
            }
            assert!(parts(&mut ocp, &t) > 0.0);
            assert_eq!(ocp.close_defects(&mut t, 1e-6), closes, "defects of {size}");
            if closes {
                assert!(parts(&mut ocp, &t) < 1e-14);
                let moved = t.xs.iter().zip(&exact.xs).map(|(a, b)| (a - b).abs().max());
                assert!(
                    moved.fold(0.0f64, f64::max) < 1e-12,
                    "back on the exact rollout"
                );
            } else {
                assert!(parts(&mut ocp, &t) > 1e-4);
            }
        }
    }

    /// Two plans that differ in their last stage only differ in the merit's cost and penalty by
    /// the difference of their tail scores.
    #[test]
    fn tail_score_differences_are_merit_differences() {
        let s = Settings {
            approach: Approach::B,
            epsilon: 0.01,
            ..Settings::default()
        };
        let mut ocp = Ocp::new(&s);
        let x0 = State::new(1.6, 0.3, 1.7, -0.2);
        ocp.set_problem(x0, State::new(4.712, 0.0, 4.712, 0.0));
        let n = s.horizon;
        let mut a = Trajectory::zeros(n);
        a.xs[0] = x0;
        for k in 0..n {
            a.us[k] = Input::new(8.0 - 0.5 * k as f64, -6.0);
            a.xs[k + 1] = model::step(&s.arm, s.integrator, &a.xs[k], &a.us[k], s.dt);
        }
        let mut b = a.clone();
        b.us[n - 1] = Input::new(-9.0, 9.0);
        b.xs[n] = model::step(&s.arm, s.integrator, &b.xs[n - 1], &b.us[n - 1], s.dt);
        let (ma, mb) = (ocp.merit_parts(&a), ocp.merit_parts(&b));
        let full = (mb.cost + mb.penalty) - (ma.cost + ma.penalty);
        let tail = ocp.tail_score(&b) - ocp.tail_score(&a);
        assert!(full.abs() > 1.0, "the tails differ: {full}");
        assert!(
            (full - tail).abs() <= 1e-9 * full.abs().max(1.0),
            "{full} vs {tail}"
        );
    }

    /// The swept rows' cache gives the rows a fresh computation gives, and forgets them when the
    /// settings (the margin) change.
    #[test]
    fn swept_cache_matches_a_fresh_computation() {
        let s = Settings::default();
        assert!(s.swept_clearance);
        let x0 = State::new(1.6, 0.3, 1.7, -4.0);
        let mut traj = Trajectory::zeros(s.horizon);
        traj.xs[0] = x0;
        for k in 0..s.horizon {
            traj.us[k] = Input::new(8.0 - 0.5 * k as f64, -6.0);
            traj.xs[k + 1] = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt);
        }
        let xt = State::new(4.712, 0.0, 4.712, 0.0);
        let mut warm = Ocp::new(&s);
        warm.set_problem(x0, xt);
        warm.merit_parts(&traj);
        assert!(
            warm.sw_key.iter().all(|k| k.is_some()),
            "the merit filled the cache"
        );
        assert!(warm.linearize(&traj));
        let mut fresh = Ocp::new(&s);
        fresh.set_problem(x0, xt);
        assert!(fresh.linearize(&traj));
        assert_eq!(warm.sw, fresh.sw);
        let mut wider = s.clone();
        wider.clearance_margin = 0.05;
        warm.set_settings(&wider);
        assert!(warm.linearize(&traj));
        let mut fresh_wider = Ocp::new(&wider);
        fresh_wider.set_problem(x0, xt);
        assert!(fresh_wider.linearize(&traj));
        assert_eq!(warm.sw, fresh_wider.sw);
        assert_ne!(warm.sw, fresh.sw, "the margin moved the rows");
    }

    #[test]
    fn pattern_keeps_every_jacobian_entry() {
        let s = Settings {
            horizon: 2,
            approach: Approach::B,
            ..Settings::default()
        };
        let ocp = Ocp::new(&s);
        // x0 4 + dynamics 2*4*(1+4+2) + inputs 8 + speeds 2*2*4 + obstacles 2*2*3
        // + swept 2*2*(4+2+1) + slacks 13 + soc 5
        assert_eq!(ocp.qp.a.nnz(), 4 + 56 + 8 + 16 + 12 + 28 + 13 + 5);
        assert!(ocp.qp.check_dimensions().is_ok());
    }
}
