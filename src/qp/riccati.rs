//! A structure-exploiting primal-dual interior-point backend of [`QpSolver`] for stage-wise QPs
//! with Zero and Nonneg cones (the OCP's QPs of approach A): Mehrotra predictor-corrector, each
//! Newton system solved by a Riccati recursion over the stages, so a solve costs O(N).
//!
//! ```text
//! stage k:  z_k = (x_k, v_k, s_k)   states, inputs (those in the dynamics first), private slacks
//! Zero rows:    x_0 = b (one unit entry per state of stage 0),
//!               x_(k+1),i + (entries on stage k) = b   (one unit entry on a state of stage k + 1)
//! Nonneg rows:  entries on the columns of one stage only
//! P:            block diagonal by stage
//! Newton step:  H_k = P_k + G_k' W G_k (inequality rows condensed, W = lambda / s), private
//!               slacks eliminated from H_k (D = P_ss + sum W c^2, cancellation-free form), then
//!               M_k = H_k + [A B]' P_(k+1) [A B],  L L' = M_vv,  Y = L^-1 M_vx,  P_k = M_xx - Y'Y
//! ```
//! A private slack is an input outside the dynamics, in Nonneg rows only, with no Hessian entry
//! but its diagonal, never two in one row (the OCP's obstacle and speed slacks): eliminating it
//! before the recursion keeps the input block at the true inputs and, with a positive slack whose
//! rows' W spans 1e20, avoids the cancellation in `M_xx - Y'Y` that would otherwise lose the dual
//! residual.
//!
//! The start is Mehrotra's (the Newton system with W = I and a scaled objective, shifted into the
//! orthant), or, when the caller passes the multipliers of the previous QP of the same pattern
//! ([`QpSolver::warm_start`]: the SQP's last iteration), z = 0 with those multipliers and the
//! slacks `b` floored at 1e-8 (about half the iterations along the closed loops; a warm run that
//! fails is repeated from Mehrotra's start); late iterations refine each direction once; the end
//! game relaxes the fraction to the boundary; and an iterate within 100 times the gap tolerance is kept, so that a nearly
//! degenerate QP whose factorisation breaks down before the full tolerance still returns it.
//! Everything is allocated by [`RiccatiQp::new`], which validates the structure and returns an
//! error for anything that is not stage-wise (the caller then uses Clarabel). The step's
//! equality residuals are part of the Newton system (infeasible start), the multipliers of the
//! Zero rows come out of the recursion as minus the cost-to-go gradients.

use nalgebra::{DMatrix, DVector};

use super::{Cone, Csc, QpData, QpOutcome, QpSolver, QpStatus};
use crate::error::NmpcError;

/// Where a QP column sits in the stage-wise structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageColumn {
    /// Stage 0..=N.
    pub stage: usize,
    /// A state of the stage (x_k); otherwise an input or slack (v_k).
    pub state: bool,
}

/// Options of the interior-point method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiOptions {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Relative tolerance of the primal and dual residuals (per row / column, relative to the
    /// magnitude of the terms that make it up).
    pub tol_feas: f64,
    /// Tolerance of the duality gap `s'lambda` relative to `max(1, 1/2 z'Pz)`, and of each
    /// row's `s_i lambda_i / max(1, lambda_i)` (so that the multipliers of nearly active rows are
    /// accurate too).
    pub tol_gap: f64,
    /// Tolerance of each row's complementarity `s_i lambda_i / max(1, lambda_i)`, for accurate
    /// multipliers of nearly active rows.
    pub tol_comp: f64,
    /// Both tolerances for `ReducedAccuracy` at the iteration limit.
    pub reduced_tol: f64,
    /// Fraction of the step to the boundary of the positive orthant.
    pub step_fraction: f64,
    /// The same once the centring parameter sigma is below 1e-6.
    pub final_step_fraction: f64,
    /// Added to the diagonal of each input block before its Cholesky factorisation.
    pub regularization: f64,
    /// Floor of the slacks and inequality multipliers of a warm start ([`QpSolver::warm_start`]):
    /// `s = max(b - A 0, floor)`, `lambda = max(lambda_warm, floor)`, z = 0 (the step of the
    /// previous SQP iteration's solution is not a point of this QP), the Zero rows' multipliers
    /// as given. 0 turns warm starts off.
    pub warm_start_floor: f64,
    /// Exponent e of the start problem's objective scale c = max(1, |q|_inf, |P|_inf)^-e (0.75:
    /// 1-3 fewer iterations than 1 or 0.5 on the OCP's QPs).
    pub start_exponent: f64,
}

impl Default for RiccatiOptions {
    fn default() -> Self {
        RiccatiOptions {
            max_iter: 100,
            // The dual residual's floor is ~1e-9 near the end (the slack penalty is 1e6).
            tol_feas: 1e-8,
            tol_gap: 1e-9,
            tol_comp: 1e-9,
            reduced_tol: 1e-6,
            step_fraction: 0.995,
            final_step_fraction: 0.9999,
            regularization: 1e-12,
            start_exponent: 0.75,
            warm_start_floor: WARM_START_FLOOR,
        }
    }
}

/// One stage's data and the Riccati factors of the current Newton system.
#[derive(Debug, Clone)]
struct Stage {
    nx: usize,
    nv: usize,
    /// Inputs with dynamics entries (the first `nd` of v).
    nd: usize,
    /// States of the next stage (0 for the last stage).
    nx1: usize,
    /// Global column of each local index (states, then inputs).
    cols: Vec<usize>,
    /// P entries on this stage: (nzval index, local row, local col).
    p_entries: Vec<(usize, usize, usize)>,
    /// Dynamics rows of this stage (global), in the order of the next stage's states.
    dyn_rows: Vec<usize>,
    /// Dynamics entries on this stage: (nzval index, local dynamics row, local col < nx + nd).
    dyn_entries: Vec<(usize, usize, usize)>,
    /// Nonneg rows of this stage without a private slack (global) and their entries (nzval
    /// index, local col < nx + nv).
    ineq_rows: Vec<usize>,
    ineq_ptr: Vec<usize>,
    ineq_entries: Vec<(usize, usize)>,
    /// Private slacks (local indices nx + nv ..): inputs in Nonneg rows only, with at most a
    /// diagonal Hessian entry, never two in one row. Eliminated before the recursion (their
    /// rows' weights combine in a cancellation-free form), recovered after it.
    /// Per slack: P diagonal nzval index, its rows `priv_ptr[i]..priv_ptr[i + 1]` of
    /// `priv_rows` (global row, nzval index of the slack's coefficient).
    priv_p: Vec<Option<usize>>,
    priv_ptr: Vec<usize>,
    priv_rows: Vec<(usize, usize)>,
    /// Other entries of each of those rows (nzval index, local col < nx + nv).
    prow_ptr: Vec<usize>,
    prow_entries: Vec<(usize, usize)>,
    /// Each slack's eliminated diagonal D = P_ss + sum W c^2, and its coupling to the rest,
    /// h = sum_t W_t c_t a_t (dense, nx + nv per slack).
    priv_d: Vec<f64>,
    priv_h: Vec<f64>,
    /// W c^2 and W of each row of `priv_rows` (scratch of the elimination).
    priv_wc2: Vec<f64>,
    priv_w: Vec<f64>,
    /// Values loaded once per solve: each slack row's coefficient of its slack (by row of
    /// `priv_rows`) and of its other entries (by entry of `prow_entries`).
    priv_c: Vec<f64>,
    /// Each slack's h by entry: per slack its groups `hs_grp_ptr[i]..[i + 1]` of `hs_grp`
    /// (local index, end of its terms), each term `(row t of priv_rows, a)` adding W_t c_t a;
    /// nzval indices of a in `hs_term_nz`. Entries outside the groups stay 0.
    hs_grp_ptr: Vec<usize>,
    hs_grp: Vec<(usize, usize)>,
    hs_term: Vec<(usize, f64)>,
    hs_term_nz: Vec<usize>,
    /// The elimination's and the other Nonneg rows' rank-one updates of H: the coefficient
    /// blocks (per slack `pblk_ptr[i]..[i + 1]` of `pblk`, rows t, u of `priv_rows`; then one
    /// per row of `ineq_rows`) with their coefficients `blk_coef` (scratch), and the terms by
    /// entry of H: groups `(index into h, end of its terms)`, terms `(block, a, b)` adding
    /// `coef a b`, in the order of a row-by-row elimination; nzval indices in `hterm_nz`.
    pblk_ptr: Vec<usize>,
    pblk: Vec<(usize, usize)>,
    blk_coef: Vec<f64>,
    hgrp: Vec<(usize, usize)>,
    hterm: Vec<(usize, f64, f64)>,
    hterm_nz: Vec<(usize, usize)>,
    /// Condensed Hessian (nz x nz), then M of the recursion.
    h: DMatrix<f64>,
    /// The stage's P block (nz x nz, both triangles), loaded once per solve.
    hp: DMatrix<f64>,
    /// [A B_d] of the dynamics (nx1 x (nx + nd)), loaded once per solve.
    g: DMatrix<f64>,
    /// P_(k+1) [A B_d] (scratch).
    pg: DMatrix<f64>,
    /// Cost-to-go Hessian P_k and gradient p_k.
    pm: DMatrix<f64>,
    pv: DVector<f64>,
    /// Cholesky factor of M_vv (lower), Y = L^-1 M_vx, y = L^-1 r~.
    l: DMatrix<f64>,
    y: DMatrix<f64>,
    yv: DVector<f64>,
    /// Gradient of the Newton system's stage (nz), dynamics offset c (nx1), scratch (nx1).
    gv: DVector<f64>,
    c: DVector<f64>,
    w: DVector<f64>,
    /// Solution of the Newton system on this stage.
    x: DVector<f64>,
    v: DVector<f64>,
}

/// [`QpSolver`] by a Riccati-recursion interior-point method.
#[derive(Debug, Clone)]
pub struct RiccatiQp {
    options: RiccatiOptions,
    p_pattern: Csc,
    a_pattern: Csc,
    cones: Vec<Cone>,
    stages: Vec<Stage>,
    /// Rows fixing the states of stage 0, in the order of its local states.
    x0_rows: Vec<usize>,
    /// nzval indices of the unit entries of the initial-state and dynamics rows.
    unit_entries: Vec<usize>,
    /// Every Nonneg row, and the same as ranges `lo..hi` (one per Nonneg cone).
    ineq: Vec<usize>,
    ineq_ranges: Vec<(usize, usize)>,
    /// The rows with a slack s as ranges: `ineq_ranges`, then each second-order cone's rows (for
    /// the passes that treat every such row alike).
    slack_ranges: Vec<(usize, usize)>,
    is_ineq: Vec<bool>,
    /// Barrier weights lambda / s of the current Newton system and 1 / s (m; Nonneg rows).
    wt: Vec<f64>,
    inv_s: Vec<f64>,
    /// The entries of A on Nonneg rows by row (in the order of `ineq`): `(column, nzval index)`
    /// of row `ineq[i]` at `ineq_row_ptr[i]..ineq_row_ptr[i + 1]`, their values (loaded once
    /// per solve); and the same by column (`(row, nzval index)`, rows increasing), so that
    /// both products with A_i accumulate in registers in the order of a row-wise pass.
    ineq_row_ptr: Vec<usize>,
    ineq_row_ent: Vec<(usize, usize)>,
    ineq_row_val: Vec<f64>,
    ineq_col_ptr: Vec<usize>,
    ineq_col_ent: Vec<(usize, usize)>,
    ineq_col_val: Vec<f64>,
    z: Vec<f64>,
    y: Vec<f64>,
    s: Vec<f64>,
    dz: Vec<f64>,
    dy: Vec<f64>,
    ds: Vec<f64>,
    /// Dual residual (n) and its scale; `rd_current`: rd and rp were carried along the last step
    /// (rather than recomputed).
    rd: Vec<f64>,
    rd_current: bool,
    rd_scale: Vec<f64>,
    /// Primal residual `A z + s - b` (m; s = 0 on Zero rows) and its scale.
    rp: Vec<f64>,
    rp_scale: Vec<f64>,
    /// Complementarity right-hand side (m) and scratch vectors.
    rc: Vec<f64>,
    tn: Vec<f64>,
    tm: Vec<f64>,
    /// The last iterate within the tolerances on the total gap.
    z_saved: Vec<f64>,
    y_saved: Vec<f64>,
    /// Iterative refinement: residuals of the Newton system (n, m), the direction before the
    /// correction (n, m, m), zeros (m).
    e_n: Vec<f64>,
    e_m: Vec<f64>,
    d_n: Vec<f64>,
    d_m: Vec<f64>,
    d_s: Vec<f64>,
    zeros: Vec<f64>,
    /// Multipliers for the next solve's warm start, and whether it is requested.
    warm_y: Vec<f64>,
    warm: bool,
    /// The second-order cones, and the cones' degree (Nonneg rows + cones).
    socs: Vec<SocBlock>,
    degree: usize,
}

/// Default of [`RiccatiOptions::warm_start_floor`]: see its measurement in the README (A N = 20 /
/// N = 30 Q15 closed loops, interior-point iterations against the floor).
const WARM_START_FLOOR: f64 = 1e-8;

/// Largest barrier weight lambda / s condensed into a stage Hessian (an s that underflowed to 0
/// must not make it inf).
const MAX_WEIGHT: f64 = 1e30;

/// Halvings of a step whose rounding would leave a second-order cone.
const CONE_BACKTRACKS: usize = 8;

/// Below this relative gap the scaled residuals (the convergence test) are evaluated.
const SCALED_CHECK_GAP: f64 = 1e-5;

/// Below this relative gap each corrector direction gets one step of iterative refinement.
const REFINE_GAP: f64 = 1e-7;

/// A second-order cone of the QP, `{(u_0, u_1): |u_1| <= u_0}` on rows `lo..lo + dim`, whose
/// entries all lie on one stage's columns (approach B's terminal region), with the Nesterov-Todd
/// scaling of the current iterate: `W s = W^-1 lambda_dual = lam`, W symmetric.
#[derive(Debug, Clone)]
struct SocBlock {
    lo: usize,
    dim: usize,
    stage: usize,
    /// The entries of row `lo + i` at `ptr[i]..ptr[i + 1]`: (global column, local column of the
    /// stage, nzval index), and their values (loaded once per solve).
    ptr: Vec<usize>,
    ent: Vec<(usize, usize, usize)>,
    val: Vec<f64>,
    /// W, W^-1 and W^2 (dim x dim, row-major), lam = W s, and scratch: d = lam \ r_c and two
    /// vectors.
    w: Vec<f64>,
    winv: Vec<f64>,
    w2: Vec<f64>,
    lam: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
}

/// `u_0^2 - |u_1|^2` (positive inside the cone).
fn soc_residual(u: &[f64]) -> f64 {
    u[0] * u[0] - u[1..].iter().map(|x| x * x).sum::<f64>()
}

/// `u_0 - |u_1|`: the smaller eigenvalue of u in the cone's Jordan algebra.
fn soc_min_eig(u: &[f64]) -> f64 {
    u[0] - u[1..].iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The largest alpha >= 0 (infinity if none) with `u + alpha du` in the cone, u inside it.
fn soc_step(u: &[f64], du: &[f64]) -> f64 {
    let a = soc_residual(du);
    let b = 2.0 * (u[0] * du[0] - u[1..].iter().zip(&du[1..]).map(|(x, y)| x * y).sum::<f64>());
    let c = soc_residual(u).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        return f64::INFINITY;
    }
    if a == 0.0 {
        return if b < 0.0 { -c / b } else { f64::INFINITY };
    }
    let t = -0.5 * (b + b.signum() * disc.sqrt());
    let mut best = f64::INFINITY;
    for r in [t / a, if t != 0.0 { c / t } else { f64::INFINITY }] {
        if r >= 0.0 && r < best {
            best = r;
        }
    }
    best
}

/// The Jordan product `u o v = (u'v, u_0 v_1 + v_0 u_1)`.
fn jordan(u: &[f64], v: &[f64], out: &mut [f64]) {
    out[0] = u.iter().zip(v).map(|(x, y)| x * y).sum();
    for i in 1..u.len() {
        out[i] = u[0] * v[i] + v[0] * u[i];
    }
}

/// `x = lam \ r`, the solution of `lam o x = r` (lam inside the cone).
fn arrow_solve(lam: &[f64], r: &[f64], x: &mut [f64]) {
    let dot: f64 = lam[1..].iter().zip(&r[1..]).map(|(a, b)| a * b).sum();
    x[0] = (lam[0] * r[0] - dot) / soc_residual(lam);
    for i in 1..lam.len() {
        x[i] = (r[i] - x[0] * lam[i]) / lam[0];
    }
}

/// `out = M x` for a dim x dim row-major M.
fn mat_vec(m: &[f64], x: &[f64], out: &mut [f64]) {
    let dim = x.len();
    for (i, o) in out.iter_mut().enumerate() {
        *o = m[i * dim..(i + 1) * dim]
            .iter()
            .zip(x)
            .map(|(a, b)| a * b)
            .sum();
    }
}

impl SocBlock {
    /// The cone's rows.
    fn rows(&self) -> std::ops::Range<usize> {
        self.lo..self.lo + self.dim
    }

    /// The Nesterov-Todd scaling at (s, y), both inside the cone (false otherwise), or the
    /// identity with lam = e (`unit`: the start problem).
    fn scale(&mut self, s: &[f64], y: &[f64], unit: bool) -> bool {
        let dim = self.dim;
        if unit {
            for i in 0..dim {
                for j in 0..dim {
                    let e = f64::from(u8::from(i == j));
                    self.w[i * dim + j] = e;
                    self.winv[i * dim + j] = e;
                    self.w2[i * dim + j] = e;
                }
                self.lam[i] = f64::from(u8::from(i == 0));
            }
            return true;
        }
        let (sr, yr) = (soc_residual(s), soc_residual(y));
        if !(sr > 0.0 && yr > 0.0 && s[0] > 0.0 && y[0] > 0.0) {
            return false;
        }
        let (sn, yn) = (sr.sqrt(), yr.sqrt());
        let dot: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum::<f64>() / (sn * yn);
        let gamma = (0.5 * (1.0 + dot)).sqrt();
        // w = (y / yn + J s / sn) / (2 gamma), eta = (yr / sr)^(1/4).
        let u = &mut self.u;
        u[0] = (y[0] / yn + s[0] / sn) / (2.0 * gamma);
        for i in 1..dim {
            u[i] = (y[i] / yn - s[i] / sn) / (2.0 * gamma);
        }
        let eta = (yn / sn).sqrt();
        let w0 = u[0];
        for i in 0..dim {
            for j in 0..dim {
                // W_bar = [[w0, w1'], [w1, I + w1 w1' / (1 + w0)]]
                let wb = if i == 0 && j == 0 {
                    w0
                } else if i == 0 {
                    u[j]
                } else if j == 0 {
                    u[i]
                } else {
                    f64::from(u8::from(i == j)) + u[i] * u[j] / (1.0 + w0)
                };
                // W^-1 = J W_bar J / eta
                let sign = if (i == 0) != (j == 0) { -1.0 } else { 1.0 };
                self.w[i * dim + j] = eta * wb;
                self.winv[i * dim + j] = sign * wb / eta;
            }
        }
        for i in 0..dim {
            for j in 0..dim {
                self.w2[i * dim + j] = (0..dim)
                    .map(|t| self.w[i * dim + t] * self.w[t * dim + j])
                    .sum();
            }
        }
        mat_vec(&self.w, s, &mut self.lam);
        self.w
            .iter()
            .chain(&self.winv)
            .chain(&self.w2)
            .chain(&self.lam)
            .all(|v| v.is_finite())
    }
}

/// `h[..nxd, ..nxd] += G' P G` (h with leading dimension `nz`; G: nx1 x nxd, P: nx1 x nx1,
/// column-major; `pg` scratch for P G). Plain loops: nalgebra's gemm packs its operands, which
/// costs more than these 4 x 6 products themselves; inlined so that a constant `nx1` unrolls.
#[inline(always)]
fn add_gpg(
    nx1: usize,
    nxd: usize,
    nz: usize,
    pm: &[f64],
    g: &[f64],
    pg: &mut [f64],
    h: &mut [f64],
) {
    let pm = &pm[..nx1 * nx1];
    let g = &g[..nx1 * nxd];
    let pg = &mut pg[..nx1 * nxd];
    for (pgc, gc) in pg.chunks_exact_mut(nx1).zip(g.chunks_exact(nx1)) {
        pgc.fill(0.0);
        for (pmc, &gt) in pm.chunks_exact(nx1).zip(gc) {
            for (o, &pv) in pgc.iter_mut().zip(pmc) {
                *o += pv * gt;
            }
        }
    }
    for b in 0..nxd {
        let pgc = &pg[b * nx1..(b + 1) * nx1];
        for a in 0..=b {
            let gc = &g[a * nx1..(a + 1) * nx1];
            let mut acc = 0.0;
            for (&x, &y) in gc.iter().zip(pgc) {
                acc += x * y;
            }
            h[a + b * nz] += acc;
            if a != b {
                h[b + a * nz] += acc;
            }
        }
    }
}

/// Cholesky of M_vv (in `h`, nz = nx + nv) into `l` (lower), then Y = L^-1 M_vx and
/// P_k = M_xx - Y'Y; false on a non-finite number. Inlined so that constant sizes unroll.
#[inline(always)]
fn factor_tail(
    nx: usize,
    nv: usize,
    reg: f64,
    h: &DMatrix<f64>,
    l: &mut DMatrix<f64>,
    y: &mut DMatrix<f64>,
    pm: &mut DMatrix<f64>,
) -> bool {
    // Cholesky of M_vv into l (lower), then Y = L^-1 M_vx and P_k = M_xx - Y'Y, on the
    // column-major slices.
    let nz = nx + nv;
    let h = &h.as_slice()[..nz * nz];
    let l = &mut l.as_mut_slice()[..nv * nv];
    for j in 0..nv {
        for i in j..nv {
            let mut acc = h[(nx + i) + (nx + j) * nz];
            for t in 0..j {
                acc -= l[i + t * nv] * l[j + t * nv];
            }
            if i == j {
                if !acc.is_finite() {
                    return false;
                }
                // A tiny or negative pivot (cancellation once W spans 1e20) is replaced:
                // the step is then inexact, which the exact residuals of the next
                // iteration correct.
                let floor = reg * (1.0 + h[(nx + i) + (nx + i) * nz].abs());
                l[i + i * nv] = (acc + reg).max(floor).sqrt();
            } else {
                l[i + j * nv] = acc / l[j + j * nv];
            }
        }
    }
    let y = &mut y.as_mut_slice()[..nv * nx];
    for c in 0..nx {
        for i in 0..nv {
            let mut acc = h[(nx + i) + c * nz];
            for t in 0..i {
                acc -= l[i + t * nv] * y[t + c * nv];
            }
            y[i + c * nv] = acc / l[i + i * nv];
        }
    }
    let pm = &mut pm.as_mut_slice()[..nx * nx];
    for j in 0..nx {
        for i in j..nx {
            let mut acc = 0.5 * (h[i + j * nz] + h[j + i * nz]);
            for t in 0..nv {
                acc -= y[t + i * nv] * y[t + j * nv];
            }
            if !acc.is_finite() {
                return false;
            }
            pm[i + j * nx] = acc;
            pm[j + i * nx] = acc;
        }
    }
    true
}

/// The backward vector pass of the Newton system on one stage (sizes passed in so that the
/// call with constants unrolls): gather its gradient from `tn`, eliminate the private slacks,
/// add the cost-to-go of `next` through the dynamics, then y = L^-1 r~, p_k = q~ - Y' y.
#[inline(always)]
fn backward_stage(
    st: &mut Stage,
    next: Option<&Stage>,
    nx: usize,
    nv: usize,
    nd: usize,
    nx1: usize,
    tn: &[f64],
    rp: &[f64],
) {
    let nz = nx + nv;
    let gv = st.gv.as_mut_slice();
    for (o, &j) in gv.iter_mut().zip(&st.cols) {
        *o = tn[j];
    }
    // The private slacks' gradients into the rest: g -= h g_s / D.
    for (si, hs) in st.priv_h.chunks_exact(nz).enumerate() {
        let gs = gv[nz + si] / st.priv_d[si];
        for (o, &hv) in gv[..nz].iter_mut().zip(hs) {
            *o -= hv * gs;
        }
    }
    if let Some(next) = next {
        let c = &mut st.c.as_mut_slice()[..nx1];
        for (o, &r) in c.iter_mut().zip(&st.dyn_rows) {
            *o = -rp[r];
        }
        // w = P c + p;  g += G' w
        let pm = &next.pm.as_slice()[..nx1 * nx1];
        let w = &mut st.w.as_mut_slice()[..nx1];
        w.copy_from_slice(&next.pv.as_slice()[..nx1]);
        for (pmc, &ct) in pm.chunks_exact(nx1).zip(c.iter()) {
            for (o, &pv) in w.iter_mut().zip(pmc) {
                *o += pv * ct;
            }
        }
        let g = &st.g.as_slice()[..nx1 * (nx + nd)];
        for (o, gc) in gv[..nx + nd].iter_mut().zip(g.chunks_exact(nx1)) {
            let mut acc = 0.0;
            for (&gi, &wi) in gc.iter().zip(w.iter()) {
                acc += gi * wi;
            }
            *o += acc;
        }
    }
    // y = L^-1 r~,  p_k = q~ - Y' y.
    let l = &st.l.as_slice()[..nv * nv];
    let y = &st.y.as_slice()[..nv * nx];
    let yv = &mut st.yv.as_mut_slice()[..nv];
    for i in 0..nv {
        let mut acc = gv[nx + i];
        for t in 0..i {
            acc -= l[i + t * nv] * yv[t];
        }
        yv[i] = acc / l[i + i * nv];
    }
    let pv = &mut st.pv.as_mut_slice()[..nx];
    if nv == 0 {
        pv.copy_from_slice(&gv[..nx]);
        return;
    }
    for ((o, yc), &gi) in pv.iter_mut().zip(y.chunks_exact(nv)).zip(gv.iter()) {
        let mut acc = gi;
        for (&yt, &vt) in yc.iter().zip(yv.iter()) {
            acc -= yt * vt;
        }
        *o = acc;
    }
}

/// The forward pass on one stage: its inputs from its states, the private slacks, the next
/// stage's states and the multipliers of the dynamics rows (sizes as in [`backward_stage`]).
#[inline(always)]
fn forward_stage(
    st: &mut Stage,
    next: Option<&mut Stage>,
    nx: usize,
    nv: usize,
    nd: usize,
    nx1: usize,
    dz: &mut [f64],
    dy: &mut [f64],
) {
    // v = -L^-T (Y x + y)
    let l = &st.l.as_slice()[..nv * nv];
    let y = &st.y.as_slice()[..nv * nx];
    let x = &st.x.as_slice()[..nx];
    let v = &mut st.v.as_mut_slice()[..nv];
    v.copy_from_slice(&st.yv.as_slice()[..nv]);
    if nv > 0 {
        for (yc, &xc) in y.chunks_exact(nv).zip(x) {
            for (o, &yi) in v.iter_mut().zip(yc) {
                *o += yi * xc;
            }
        }
    }
    for i in (0..nv).rev() {
        let mut acc = -v[i];
        for t in i + 1..nv {
            acc -= l[t + i * nv] * v[t];
        }
        v[i] = acc / l[i + i * nv];
    }
    for (&j, &xv) in st.cols.iter().zip(x) {
        dz[j] = xv;
    }
    for (&j, &vv) in st.cols[nx..].iter().zip(v.iter()) {
        dz[j] = vv;
    }
    // The private slacks: d_s = -(g_s + h' d_rest) / D.
    let nz = nx + nv;
    for (si, hs) in st.priv_h.chunks_exact(nz).enumerate() {
        let mut acc = st.gv[nz + si];
        for (&hv, &xv) in hs.iter().zip(x) {
            acc += hv * xv;
        }
        for (&hv, &vv) in hs[nx..].iter().zip(v.iter()) {
            acc += hv * vv;
        }
        dz[st.cols[nz + si]] = -acc / st.priv_d[si];
    }
    if let Some(next) = next {
        let g = &st.g.as_slice()[..nx1 * (nx + nd)];
        // x_(k+1) = [A B_d] (x, v_d) + c
        let xn = &mut next.x.as_mut_slice()[..nx1];
        xn.copy_from_slice(&st.c.as_slice()[..nx1]);
        for (gc, &xv) in g.chunks_exact(nx1).zip(x.iter().chain(&v[..nd])) {
            for (o, &gi) in xn.iter_mut().zip(gc) {
                *o += gi * xv;
            }
        }
        // Multipliers of the dynamics rows: -(P x + p) at stage k + 1.
        let pm = &next.pm.as_slice()[..nx1 * nx1];
        let acc = &mut st.w.as_mut_slice()[..nx1];
        acc.copy_from_slice(&next.pv.as_slice()[..nx1]);
        for (pmc, &xv) in pm.chunks_exact(nx1).zip(xn.iter()) {
            for (o, &pv) in acc.iter_mut().zip(pmc) {
                *o += pv * xv;
            }
        }
        for (&r, &a) in st.dyn_rows.iter().zip(acc.iter()) {
            dy[r] = -a;
        }
    }
}

/// The largest `|r_i| / (1 + scale_i)`, NaN as `f64::max` and a NaN test on each quotient
/// leave it (a NaN quotient makes it NaN, a later number replaces that). The division is
/// skipped where the quotient is certainly below the running maximum.
fn max_scaled(r: &[f64], scale: &[f64]) -> f64 {
    let mut m = 0.0f64;
    for (&ri, &sc) in r.iter().zip(scale) {
        let (num, den) = (ri.abs(), 1.0 + sc);
        // Also false for NaN operands, which then take the full path.
        if num < m * den * (1.0 - 1e-12) {
            continue;
        }
        let e = num / den;
        m = if e.is_nan() { f64::NAN } else { m.max(e) };
    }
    m
}

fn setup(msg: String) -> NmpcError {
    NmpcError::Setup(format!("Riccati QP: {msg}"))
}

impl RiccatiQp {
    /// Validate that `qp` is stage-wise under `columns` (one entry per column) and allocate
    /// everything; an error says what is not stage-wise.
    pub fn new(qp: &QpData, columns: &[StageColumn]) -> Result<RiccatiQp, NmpcError> {
        RiccatiQp::with_options(qp, columns, RiccatiOptions::default())
    }

    pub fn with_options(
        qp: &QpData,
        columns: &[StageColumn],
        options: RiccatiOptions,
    ) -> Result<RiccatiQp, NmpcError> {
        qp.check_dimensions().map_err(setup)?;
        let n = qp.n();
        let m = qp.m();
        if columns.len() != n {
            return Err(setup(format!(
                "stage map has {} columns, the QP {n}",
                columns.len()
            )));
        }
        let n_stages = columns.iter().map(|c| c.stage + 1).max().unwrap_or(0);
        if n_stages == 0 {
            return Err(setup("no columns".into()));
        }
        let mut is_ineq = vec![false; m];
        let mut is_soc = vec![false; m];
        let mut soc_rows: Vec<(usize, usize)> = Vec::new();
        let mut row = 0;
        for c in &qp.cones {
            match *c {
                Cone::Nonneg(k) => is_ineq[row..row + k].fill(true),
                Cone::Soc(k) => {
                    is_soc[row..row + k].fill(true);
                    soc_rows.push((row, k));
                }
                Cone::Zero(_) => {}
            }
            row += c.rows();
        }
        // Row-wise entries: (col, nzval index).
        let a = &qp.a;
        let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); m];
        for j in 0..n {
            for p in a.colptr[j]..a.colptr[j + 1] {
                rows[a.rowval[p]].push((j, p));
            }
        }
        // Zero rows: initial-state rows and dynamics rows.
        // cover[col] = (row, nzval index) of the unit entry that defines state `col`.
        let mut cover: Vec<Option<(usize, usize)>> = vec![None; n];
        let mut dyn_block: Vec<Option<usize>> = vec![None; m];
        let mut x0_rows_unordered = Vec::new();
        for r in 0..m {
            if is_ineq[r] || is_soc[r] {
                continue;
            }
            let e = &rows[r];
            let hi = e.iter().map(|&(j, _)| columns[j].stage).max();
            let Some(hi) = hi else {
                return Err(setup(format!("equality row {r} has no entries")));
            };
            let top: Vec<&(usize, usize)> =
                e.iter().filter(|&&(j, _)| columns[j].stage == hi).collect();
            let lower_ok = e
                .iter()
                .all(|&(j, _)| columns[j].stage == hi || (hi > 0 && columns[j].stage == hi - 1));
            let unit = if top.len() == 1 && columns[top[0].0].state && lower_ok {
                Some(*top[0])
            } else {
                None
            };
            let Some((col, p)) = unit else {
                return Err(setup(format!(
                    "equality row {r} is neither an initial-state row nor a dynamics row"
                )));
            };
            if hi == 0 && e.len() != 1 {
                return Err(setup(format!(
                    "equality row {r} on stage 0 has {} entries, expected one",
                    e.len()
                )));
            }
            if a.nzval[p] != 1.0 {
                return Err(setup(format!(
                    "equality row {r}: coefficient of its state is {}, expected 1",
                    a.nzval[p]
                )));
            }
            if cover[col].is_some() {
                return Err(setup(format!("state column {col} is defined by two rows")));
            }
            cover[col] = Some((r, p));
            if hi == 0 {
                x0_rows_unordered.push(r);
            } else {
                dyn_block[r] = Some(hi - 1);
            }
        }
        for j in 0..n {
            if columns[j].state && cover[j].is_none() {
                return Err(setup(format!(
                    "state column {j} (stage {}) has no initial-state or dynamics row",
                    columns[j].stage
                )));
            }
        }
        // P block diagonal by stage.
        let pm = &qp.p;
        for j in 0..n {
            for p in pm.colptr[j]..pm.colptr[j + 1] {
                let i = pm.rowval[p];
                if columns[i].stage != columns[j].stage {
                    return Err(setup(format!(
                        "P couples columns {i} and {j} of stages {} and {}",
                        columns[i].stage, columns[j].stage
                    )));
                }
            }
        }
        // Nonneg rows on one stage.
        let mut ineq_stage = vec![0usize; m];
        for r in 0..m {
            if !is_ineq[r] {
                continue;
            }
            let mut st = None;
            for &(j, _) in &rows[r] {
                match st {
                    None => st = Some(columns[j].stage),
                    Some(s) if s != columns[j].stage => {
                        return Err(setup(format!(
                            "inequality row {r} touches stages {s} and {}",
                            columns[j].stage
                        )));
                    }
                    _ => {}
                }
            }
            ineq_stage[r] = st.unwrap_or(0);
        }

        // Private slacks: inputs outside the dynamics, in Nonneg rows only, with no Hessian entry
        // but their diagonal, and never two in one row.
        let mut private = vec![false; n];
        for j in 0..n {
            if columns[j].state {
                continue;
            }
            let in_eq = (a.colptr[j]..a.colptr[j + 1]).any(|p| !is_ineq[a.rowval[p]]);
            let p_off = (pm.colptr[j]..pm.colptr[j + 1]).any(|p| pm.rowval[p] != j);
            private[j] = !in_eq && !p_off && a.colptr[j + 1] > a.colptr[j];
        }
        for j in 0..n {
            for p in pm.colptr[j]..pm.colptr[j + 1] {
                let i = pm.rowval[p];
                if i != j {
                    private[i] = false;
                }
            }
        }
        for r in 0..m {
            let count = rows[r].iter().filter(|&&(j, _)| private[j]).count();
            if count > 1 {
                for &(j, _) in &rows[r] {
                    private[j] = false;
                }
            }
        }

        // Local orderings.
        let mut local = vec![0usize; n];
        let mut stages = Vec::with_capacity(n_stages);
        let mut unit_entries = Vec::new();
        for k in 0..n_stages {
            // States: in the order of the rows defining them.
            let mut states: Vec<(usize, usize)> = (0..n)
                .filter(|&j| columns[j].stage == k && columns[j].state)
                .map(|j| (cover[j].unwrap().0, j))
                .collect();
            states.sort();
            // Inputs: those in the dynamics rows of this stage first.
            let mut dynamic = vec![false; n];
            for r in 0..m {
                if dyn_block[r] == Some(k) {
                    for &(j, _) in &rows[r] {
                        if columns[j].stage == k && !columns[j].state {
                            dynamic[j] = true;
                        }
                    }
                }
            }
            let inputs: Vec<usize> = (0..n)
                .filter(|&j| columns[j].stage == k && !columns[j].state)
                .collect();
            let mut cols: Vec<usize> = states.iter().map(|&(_, j)| j).collect();
            let nx = cols.len();
            cols.extend(inputs.iter().filter(|&&j| dynamic[j]));
            let nd = cols.len() - nx;
            cols.extend(inputs.iter().filter(|&&j| !dynamic[j] && !private[j]));
            let nv = cols.len() - nx;
            cols.extend(inputs.iter().filter(|&&j| private[j]));
            for (i, &j) in cols.iter().enumerate() {
                local[j] = i;
            }
            let n_priv = cols.len() - nx - nv;
            let n_loc = cols.len();
            stages.push(Stage {
                nx,
                nv,
                nd,
                nx1: 0,
                cols,
                p_entries: Vec::new(),
                dyn_rows: Vec::new(),
                dyn_entries: Vec::new(),
                ineq_rows: Vec::new(),
                ineq_ptr: vec![0],
                ineq_entries: Vec::new(),
                priv_p: vec![None; n_priv],
                priv_ptr: vec![0],
                priv_rows: Vec::new(),
                prow_ptr: vec![0],
                prow_entries: Vec::new(),
                priv_d: vec![0.0; n_priv],
                priv_h: vec![0.0; n_priv * (nx + nv)],
                priv_wc2: Vec::new(),
                priv_w: Vec::new(),
                priv_c: Vec::new(),
                hs_grp_ptr: vec![0],
                hs_grp: Vec::new(),
                hs_term: Vec::new(),
                hs_term_nz: Vec::new(),
                pblk_ptr: vec![0],
                pblk: Vec::new(),
                blk_coef: Vec::new(),
                hgrp: Vec::new(),
                hterm: Vec::new(),
                hterm_nz: Vec::new(),
                h: DMatrix::zeros(0, 0),
                hp: DMatrix::zeros(0, 0),
                g: DMatrix::zeros(0, 0),
                pg: DMatrix::zeros(0, 0),
                pm: DMatrix::zeros(nx, nx),
                pv: DVector::zeros(nx),
                l: DMatrix::zeros(nv, nv),
                y: DMatrix::zeros(nv, nx),
                yv: DVector::zeros(nv),
                gv: DVector::zeros(n_loc),
                c: DVector::zeros(0),
                w: DVector::zeros(0),
                x: DVector::zeros(nx),
                v: DVector::zeros(nv),
            });
        }
        let mut x0_rows = vec![0usize; stages[0].nx];
        for &r in &x0_rows_unordered {
            let (j, _) = rows[r][0];
            x0_rows[local[j]] = r;
            unit_entries.push(rows[r][0].1);
        }
        for k in 0..n_stages {
            if k + 1 < n_stages {
                let nx1 = stages[k + 1].nx;
                let mut dyn_rows = vec![0usize; nx1];
                for r in 0..m {
                    if dyn_block[r] == Some(k) {
                        for &(j, p) in &rows[r] {
                            if columns[j].stage == k + 1 {
                                dyn_rows[local[j]] = r;
                                unit_entries.push(p);
                            }
                        }
                    }
                }
                let mut entries = Vec::new();
                for (i, &r) in dyn_rows.iter().enumerate() {
                    for &(j, p) in &rows[r] {
                        if columns[j].stage == k {
                            entries.push((p, i, local[j]));
                        }
                    }
                }
                let st = &mut stages[k];
                let nxd = st.nx + st.nd;
                st.nx1 = nx1;
                st.dyn_rows = dyn_rows;
                st.dyn_entries = entries;
                st.g = DMatrix::zeros(nx1, nxd);
                st.pg = DMatrix::zeros(nx1, nxd);
                st.c = DVector::zeros(nx1);
                st.w = DVector::zeros(nx1);
            } else if (0..m).any(|r| dyn_block[r] == Some(k)) {
                return Err(setup(format!("dynamics rows out of the last stage {k}")));
            }
        }
        for j in 0..n {
            for p in pm.colptr[j]..pm.colptr[j + 1] {
                let i = pm.rowval[p];
                let st = &mut stages[columns[j].stage];
                if private[j] {
                    st.priv_p[local[j] - st.nx - st.nv] = Some(p);
                } else {
                    st.p_entries.push((p, local[i], local[j]));
                }
            }
        }
        for k in 0..n_stages {
            let (nx, nv) = (stages[k].nx, stages[k].nv);
            let slack_cols: Vec<usize> = stages[k].cols[nx + nv..].to_vec();
            let st = &mut stages[k];
            for &j in &slack_cols {
                for p in a.colptr[j]..a.colptr[j + 1] {
                    let r = a.rowval[p];
                    st.priv_rows.push((r, p));
                    for &(jj, pp) in &rows[r] {
                        if jj != j {
                            st.prow_entries.push((pp, local[jj]));
                        }
                    }
                    st.prow_ptr.push(st.prow_entries.len());
                }
                st.priv_ptr.push(st.priv_rows.len());
            }
        }
        for r in 0..m {
            if !is_ineq[r] || rows[r].iter().any(|&(j, _)| private[j]) {
                continue;
            }
            let st = &mut stages[ineq_stage[r]];
            st.ineq_rows.push(r);
            for &(j, p) in &rows[r] {
                st.ineq_entries.push((p, local[j]));
            }
            st.ineq_ptr.push(st.ineq_entries.len());
        }
        for st in &mut stages {
            let nz = st.nx + st.nv;
            st.h = DMatrix::zeros(nz, nz);
            st.hp = DMatrix::zeros(nz, nz);
            st.priv_wc2 = vec![0.0; st.priv_rows.len()];
            st.priv_w = vec![0.0; st.priv_rows.len()];
            st.priv_c = vec![0.0; st.priv_rows.len()];
            // The terms of H in the order of a row-by-row elimination (see `factor`):
            // (index into h, block, nzval of a, nzval of b).
            let mut terms: Vec<(usize, usize, usize, usize)> = Vec::new();
            for si in 0..st.priv_d.len() {
                let rows = st.priv_ptr[si]..st.priv_ptr[si + 1];
                let mut hs_terms: Vec<(usize, usize, usize)> = Vec::new();
                for t in rows.clone() {
                    for &(pa, la) in &st.prow_entries[st.prow_ptr[t]..st.prow_ptr[t + 1]] {
                        hs_terms.push((la, t, pa));
                    }
                }
                // Stable: each entry's terms stay in row order.
                hs_terms.sort_by_key(|e| e.0);
                for (i, &(la, t, pa)) in hs_terms.iter().enumerate() {
                    st.hs_term.push((t, 0.0));
                    st.hs_term_nz.push(pa);
                    if hs_terms.get(i + 1).is_none_or(|e| e.0 != la) {
                        st.hs_grp.push((la, st.hs_term.len()));
                    }
                }
                st.hs_grp_ptr.push(st.hs_grp.len());
                for t in rows.clone() {
                    let e = &st.prow_entries[st.prow_ptr[t]..st.prow_ptr[t + 1]];
                    if e.is_empty() {
                        continue;
                    }
                    let others = rows.clone().filter(|&u| u != t);
                    for u in std::iter::once(t).chain(others) {
                        let e2 = &st.prow_entries[st.prow_ptr[u]..st.prow_ptr[u + 1]];
                        if e2.is_empty() {
                            continue;
                        }
                        let b = st.pblk.len();
                        for &(pa, la) in e {
                            for &(pb, lb) in e2 {
                                terms.push((la + lb * nz, b, pa, pb));
                            }
                        }
                        st.pblk.push((t, u));
                    }
                }
                st.pblk_ptr.push(st.pblk.len());
            }
            for ri in 0..st.ineq_rows.len() {
                let b = st.pblk.len() + ri;
                let e = &st.ineq_entries[st.ineq_ptr[ri]..st.ineq_ptr[ri + 1]];
                for &(pa, la) in e {
                    for &(pb, lb) in e {
                        terms.push((la + lb * nz, b, pa, pb));
                    }
                }
            }
            st.blk_coef = vec![0.0; st.pblk.len() + st.ineq_rows.len()];
            // Stable: each entry's terms stay in elimination order.
            terms.sort_by_key(|e| e.0);
            for (i, &(idx, b, pa, pb)) in terms.iter().enumerate() {
                st.hterm.push((b, 0.0, 0.0));
                st.hterm_nz.push((pa, pb));
                if terms.get(i + 1).is_none_or(|e| e.0 != idx) {
                    st.hgrp.push((idx, st.hterm.len()));
                }
            }
        }
        // Second-order cones: every entry of a cone on one stage's columns.
        let mut socs = Vec::with_capacity(soc_rows.len());
        for &(lo, dim) in &soc_rows {
            let mut stage = None;
            let mut ptr = vec![0usize];
            let mut ent = Vec::new();
            for r in lo..lo + dim {
                for &(j, p) in &rows[r] {
                    let k = columns[j].stage;
                    match stage {
                        None => stage = Some(k),
                        Some(s) if s != k => {
                            return Err(setup(format!(
                                "second-order cone at row {lo} touches stages {s} and {k}"
                            )));
                        }
                        _ => {}
                    }
                    ent.push((j, local[j], p));
                }
                ptr.push(ent.len());
            }
            let Some(stage) = stage else {
                return Err(setup(format!(
                    "second-order cone at row {lo} has no entries"
                )));
            };
            let nv_ok = ent
                .iter()
                .all(|&(_, lj, _)| lj < stages[stage].nx + stages[stage].nv);
            if !nv_ok {
                return Err(setup(format!(
                    "second-order cone at row {lo} touches an eliminated slack"
                )));
            }
            socs.push(SocBlock {
                lo,
                dim,
                stage,
                ptr,
                val: vec![0.0; ent.len()],
                ent,
                w: vec![0.0; dim * dim],
                winv: vec![0.0; dim * dim],
                w2: vec![0.0; dim * dim],
                lam: vec![0.0; dim],
                d: vec![0.0; dim],
                u: vec![0.0; dim],
                v: vec![0.0; dim],
            });
        }
        let ineq: Vec<usize> = (0..m).filter(|&r| is_ineq[r]).collect();
        let degree = ineq.len() + socs.len();
        let mut ineq_ranges: Vec<(usize, usize)> = Vec::new();
        for &r in &ineq {
            match ineq_ranges.last_mut() {
                Some(last) if last.1 == r => last.1 = r + 1,
                _ => ineq_ranges.push((r, r + 1)),
            }
        }
        let mut ineq_row_ptr = vec![0usize];
        let mut ineq_row_ent = Vec::new();
        let mut by_col: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        for &r in &ineq {
            for &(c, p) in &rows[r] {
                ineq_row_ent.push((c, p));
                by_col[c].push((r, p));
            }
            ineq_row_ptr.push(ineq_row_ent.len());
        }
        let mut ineq_col_ptr = vec![0usize];
        let mut ineq_col_ent = Vec::new();
        for col in &by_col {
            ineq_col_ent.extend_from_slice(col);
            ineq_col_ptr.push(ineq_col_ent.len());
        }
        let ineq_row_val = vec![0.0; ineq_row_ent.len()];
        let ineq_col_val = vec![0.0; ineq_col_ent.len()];
        Ok(RiccatiQp {
            options,
            p_pattern: qp.p.clone(),
            a_pattern: qp.a.clone(),
            cones: qp.cones.clone(),
            stages,
            x0_rows,
            unit_entries,
            ineq,
            slack_ranges: ineq_ranges
                .iter()
                .copied()
                .chain(socs.iter().map(|c| (c.lo, c.lo + c.dim)))
                .collect(),
            ineq_ranges,
            is_ineq,
            wt: vec![0.0; m],
            inv_s: vec![0.0; m],
            ineq_row_ptr,
            ineq_row_ent,
            ineq_row_val,
            ineq_col_ptr,
            ineq_col_ent,
            ineq_col_val,
            z: vec![0.0; n],
            y: vec![0.0; m],
            s: vec![0.0; m],
            dz: vec![0.0; n],
            dy: vec![0.0; m],
            ds: vec![0.0; m],
            rd: vec![0.0; n],
            rd_current: false,
            rd_scale: vec![0.0; n],
            rp: vec![0.0; m],
            rp_scale: vec![0.0; m],
            rc: vec![0.0; m],
            tn: vec![0.0; n],
            tm: vec![0.0; m],
            z_saved: vec![0.0; n],
            y_saved: vec![0.0; m],
            e_n: vec![0.0; n],
            e_m: vec![0.0; m],
            d_n: vec![0.0; n],
            d_m: vec![0.0; m],
            d_s: vec![0.0; m],
            zeros: vec![0.0; m],
            warm_y: vec![0.0; m],
            warm: false,
            socs,
            degree,
        })
    }

    /// Residuals `r_d`, `r_p` at (z, y, s). With `scaled`, returns the largest of each relative
    /// to the magnitude of the terms making it up (per column / row); otherwise +inf for both
    /// (NaN if anything is not finite). Third: 1/2 z'Pz, the scale of the duality gap (the whole
    /// objective is dominated by the slack penalties (1e6 per unit) when a slack is positive,
    /// and a gap relative to it would leave the trajectory inexact).
    fn residuals(&mut self, qp: &QpData, scaled: bool) -> (f64, f64, f64) {
        let n = qp.n();
        let p = &qp.p;
        let a = &qp.a;
        let z = &self.z[..n];
        let y = &self.y[..];
        let rd = &mut self.rd[..n];
        let rp = &mut self.rp[..];
        let mut zpz = 0.0;
        rd.copy_from_slice(&qp.q);
        for ((o, &s), &b) in rp.iter_mut().zip(&self.s).zip(&qp.b) {
            *o = s - b;
        }
        if !scaled {
            for j in 0..n {
                let zj = z[j];
                let span = p.colptr[j]..p.colptr[j + 1];
                for (&i, &v) in p.rowval[span.clone()].iter().zip(&p.nzval[span]) {
                    rd[i] += v * zj;
                    if i != j {
                        rd[j] += v * z[i];
                        zpz += 2.0 * v * z[i] * zj;
                    } else {
                        zpz += v * zj * zj;
                    }
                }
            }
            for j in 0..n {
                let zj = z[j];
                let mut acc = 0.0;
                let span = a.colptr[j]..a.colptr[j + 1];
                for (&r, &v) in a.rowval[span.clone()].iter().zip(&a.nzval[span]) {
                    acc += v * y[r];
                    rp[r] += v * zj;
                }
                rd[j] += acc;
            }
            let finite = rd.iter().chain(rp.iter()).all(|v| v.is_finite());
            let e = if finite { f64::INFINITY } else { f64::NAN };
            return (e, e, 0.5 * zpz);
        }
        // The residuals and their scales in one pass (each sum in the order of separate ones).
        let rd_scale = &mut self.rd_scale[..n];
        let rp_scale = &mut self.rp_scale[..];
        for (o, &q) in rd_scale.iter_mut().zip(&qp.q) {
            *o = q.abs();
        }
        for ((o, &s), &b) in rp_scale.iter_mut().zip(&self.s).zip(&qp.b) {
            *o = s.abs() + b.abs();
        }
        for j in 0..n {
            let zj = z[j];
            let span = p.colptr[j]..p.colptr[j + 1];
            for (&i, &v) in p.rowval[span.clone()].iter().zip(&p.nzval[span]) {
                rd[i] += v * zj;
                rd_scale[i] += (v * zj).abs();
                if i != j {
                    let zi = z[i];
                    rd[j] += v * zi;
                    zpz += 2.0 * v * zi * zj;
                    rd_scale[j] += (v * zi).abs();
                } else {
                    zpz += v * zj * zj;
                }
            }
        }
        for j in 0..n {
            let zj = z[j];
            let mut acc = 0.0;
            let mut acc_abs = 0.0;
            let span = a.colptr[j]..a.colptr[j + 1];
            for (&r, &v) in a.rowval[span.clone()].iter().zip(&a.nzval[span]) {
                let vy = v * y[r];
                let vz = v * zj;
                acc += vy;
                acc_abs += vy.abs();
                rp[r] += vz;
                rp_scale[r] += vz.abs();
            }
            rd[j] += acc;
            rd_scale[j] += acc_abs;
        }
        (
            max_scaled(rp, rp_scale),
            max_scaled(rd, rd_scale),
            0.5 * zpz,
        )
    }

    /// Build the condensed stage Hessians for W = lambda / s (`unit = Some(c)`: W = I and P
    /// scaled by c) and run the matrix part of the
    /// backward recursion. False on a non-positive pivot or a non-finite number.
    fn factor(&mut self, qp: &QpData, unit: Option<f64>) -> bool {
        let reg = self.options.regularization;
        let n_stages = self.stages.len();
        for &(lo, hi) in &self.ineq_ranges {
            let rows = lo..hi;
            for (((is, wt), &s), &y) in self.inv_s[rows.clone()]
                .iter_mut()
                .zip(&mut self.wt[rows.clone()])
                .zip(&self.s[rows.clone()])
                .zip(&self.y[rows])
            {
                let inv = 1.0 / s;
                *is = inv;
                let w = y * inv;
                *wt = if unit.is_some() {
                    1.0
                } else if w > MAX_WEIGHT {
                    MAX_WEIGHT
                } else {
                    w
                };
            }
        }
        for c in self.socs.iter_mut() {
            let rows = c.rows();
            if !c.scale(&self.s[rows.clone()], &self.y[rows], unit.is_some()) {
                return false;
            }
        }
        let p_scale = unit.unwrap_or(1.0);
        for k in (0..n_stages).rev() {
            let (head, tail) = self.stages.split_at_mut(k + 1);
            let st = &mut head[k];
            let nx = st.nx;
            let nv = st.nv;
            // H starts from P (P_k scaled by c for the start problem).
            {
                let h = st.h.as_mut_slice();
                let hp = st.hp.as_slice();
                match unit {
                    None => h.copy_from_slice(hp),
                    Some(c) => {
                        for (hv, &pv) in h.iter_mut().zip(hp) {
                            *hv = c * pv;
                        }
                    }
                }
            }
            // The private slacks, eliminated: D = P_ss + sum_t W_t c_t^2 and, into the rest,
            // sum_t W_t (D - W_t c_t^2) / D a_t a_t' - sum_(t != u) W_t W_u c_t c_u / D a_t a_u',
            // with D - W_t c_t^2 summed without row t (no cancellation when W_t dominates).
            {
                let nz = nx + nv;
                let h = st.h.as_mut_slice();
                let wc2 = st.priv_wc2.as_mut_slice();
                let wr = st.priv_w.as_mut_slice();
                let cr = st.priv_c.as_slice();
                let mut q_hs = 0;
                for si in 0..st.priv_d.len() {
                    let p_ss = st.priv_p[si].map_or(0.0, |p| p_scale * qp.p.nzval[p]) + reg;
                    let rows = st.priv_ptr[si]..st.priv_ptr[si + 1];
                    let mut d = p_ss;
                    for t in rows.clone() {
                        let w = self.wt[st.priv_rows[t].0];
                        let c = cr[t];
                        let v = w * c * c;
                        wr[t] = w;
                        wc2[t] = v;
                        d += v;
                    }
                    st.priv_d[si] = d;
                    let hs = &mut st.priv_h[si * nz..(si + 1) * nz];
                    for &(la, end) in &st.hs_grp[st.hs_grp_ptr[si]..st.hs_grp_ptr[si + 1]] {
                        let mut acc = 0.0;
                        for &(t, a) in &st.hs_term[q_hs..end] {
                            acc += wr[t] * cr[t] * a;
                        }
                        hs[la] = acc;
                        q_hs = end;
                    }
                    for b in st.pblk_ptr[si]..st.pblk_ptr[si + 1] {
                        let (t, u) = st.pblk[b];
                        st.blk_coef[b] = if t == u {
                            let mut excl = p_ss;
                            for u2 in rows.clone() {
                                if u2 != t {
                                    excl += wc2[u2];
                                }
                            }
                            wr[t] * excl / d
                        } else {
                            -wr[t] * wr[u] * cr[t] * cr[u] / d
                        };
                    }
                }
                let nb = st.pblk.len();
                for (o, &r) in st.blk_coef[nb..].iter_mut().zip(&st.ineq_rows) {
                    *o = self.wt[r];
                }
                let coef = st.blk_coef.as_slice();
                let mut q = 0;
                for &(idx, end) in &st.hgrp {
                    let mut acc = h[idx];
                    for &(b, a, bb) in &st.hterm[q..end] {
                        acc += coef[b] * a * bb;
                    }
                    h[idx] = acc;
                    q = end;
                }
                // The second-order cones on this stage: A_c' W^2 A_c.
                for c in self.socs.iter().filter(|c| c.stage == k) {
                    let dim = c.dim;
                    for ra in 0..dim {
                        for ea in c.ptr[ra]..c.ptr[ra + 1] {
                            let (la, va) = (c.ent[ea].1, c.val[ea]);
                            for rb in 0..dim {
                                let wv = c.w2[ra * dim + rb] * va;
                                for eb in c.ptr[rb]..c.ptr[rb + 1] {
                                    h[la + c.ent[eb].1 * nz] += wv * c.val[eb];
                                }
                            }
                        }
                    }
                }
            }
            if k + 1 < n_stages {
                // M = H + G' P_(k+1) G on the leading (nx + nd) block.
                let next = &tail[0];
                let nxd = nx + st.nd;
                let nz = nx + nv;
                if st.nx1 == 4 {
                    // The arm's stages: the constant size lets the products unroll.
                    add_gpg(
                        4,
                        nxd,
                        nz,
                        next.pm.as_slice(),
                        st.g.as_slice(),
                        st.pg.as_mut_slice(),
                        st.h.as_mut_slice(),
                    );
                } else {
                    add_gpg(
                        st.nx1,
                        nxd,
                        nz,
                        next.pm.as_slice(),
                        st.g.as_slice(),
                        st.pg.as_mut_slice(),
                        st.h.as_mut_slice(),
                    );
                }
            }
            let ok = if (nx, nv) == (4, 2) {
                // The arm's stages: the constant sizes let the small loops unroll.
                factor_tail(4, 2, reg, &st.h, &mut st.l, &mut st.y, &mut st.pm)
            } else {
                factor_tail(nx, nv, reg, &st.h, &mut st.l, &mut st.y, &mut st.pm)
            };
            if !ok {
                return false;
            }
        }
        true
    }

    /// Solve the Newton system for the complementarity right-hand side `rc` (m, Nonneg rows):
    /// writes dz, dy, ds. Uses rd, rp and the factors of [`RiccatiQp::factor`].
    fn direction(&mut self) {
        // t = (lambda r_i - r_c) / s on Nonneg rows; g = r_d + A_i' t (the Nonneg rows' entries
        // only: the dynamics rows hold half of A).
        for &(lo, hi) in &self.ineq_ranges {
            let rows = lo..hi;
            for ((((t, &y), &rp), &rc), &is) in self.tm[rows.clone()]
                .iter_mut()
                .zip(&self.y[rows.clone()])
                .zip(&self.rp[rows.clone()])
                .zip(&self.rc[rows.clone()])
                .zip(&self.inv_s[rows])
            {
                *t = (y * rp - rc) * is;
            }
        }
        for (j, (o, &rd)) in self.tn.iter_mut().zip(&self.rd).enumerate() {
            let span = self.ineq_col_ptr[j]..self.ineq_col_ptr[j + 1];
            let mut acc = rd;
            for (&(r, _), &v) in self.ineq_col_ent[span.clone()]
                .iter()
                .zip(&self.ineq_col_val[span])
            {
                acc += v * self.tm[r];
            }
            *o = acc;
        }
        // The cones: d = lam \ r_c, t = W^2 r_p - W d, g += A_c' t.
        for c in self.socs.iter_mut() {
            let rows = c.rows();
            arrow_solve(&c.lam, &self.rc[rows.clone()], &mut c.d);
            mat_vec(&c.w2, &self.rp[rows.clone()], &mut c.u);
            mat_vec(&c.w, &c.d, &mut c.v);
            for i in 0..c.dim {
                let t = c.u[i] - c.v[i];
                for e in c.ptr[i]..c.ptr[i + 1] {
                    self.tn[c.ent[e].0] += c.val[e] * t;
                }
            }
        }
        let n_stages = self.stages.len();
        // Backward vector pass.
        for k in (0..n_stages).rev() {
            let (head, tail) = self.stages.split_at_mut(k + 1);
            let st = &mut head[k];
            let next = tail.first();
            if (st.nx, st.nv, st.nd, st.nx1) == (4, 2, 2, 4) {
                // The arm's stages: the constant sizes let the small loops unroll.
                backward_stage(st, next, 4, 2, 2, 4, &self.tn, &self.rp);
            } else {
                let (nx, nv, nd, nx1) = (st.nx, st.nv, st.nd, st.nx1);
                backward_stage(st, next, nx, nv, nd, nx1, &self.tn, &self.rp);
            }
        }
        // Forward pass.
        for (i, &r) in self.x0_rows.iter().enumerate() {
            self.stages[0].x[i] = -self.rp[r];
        }
        for k in 0..n_stages {
            let (head, tail) = self.stages.split_at_mut(k + 1);
            let st = &mut head[k];
            let next = tail.first_mut();
            if (st.nx, st.nv, st.nd, st.nx1) == (4, 2, 2, 4) {
                forward_stage(st, next, 4, 2, 2, 4, &mut self.dz, &mut self.dy);
            } else {
                let (nx, nv, nd, nx1) = (st.nx, st.nv, st.nd, st.nx1);
                forward_stage(st, next, nx, nv, nd, nx1, &mut self.dz, &mut self.dy);
            }
        }
        {
            let st = &self.stages[0];
            for (i, &r) in self.x0_rows.iter().enumerate() {
                let mut acc = st.pv[i];
                for c in 0..st.nx {
                    acc += st.pm[(i, c)] * st.x[c];
                }
                self.dy[r] = -acc;
            }
        }
        // ds = -r_i - A_i dz,  dlambda = (-r_c - lambda ds) / s
        for (i, &r) in self.ineq.iter().enumerate() {
            let span = self.ineq_row_ptr[i]..self.ineq_row_ptr[i + 1];
            let mut acc = 0.0;
            for (&(c, _), &v) in self.ineq_row_ent[span.clone()]
                .iter()
                .zip(&self.ineq_row_val[span])
            {
                acc += v * self.dz[c];
            }
            self.tm[r] = acc;
        }
        for &(lo, hi) in &self.ineq_ranges {
            let rows = lo..hi;
            for (((((ds, dy), &t), &rp), &rc), (&y, &is)) in self.ds[rows.clone()]
                .iter_mut()
                .zip(&mut self.dy[rows.clone()])
                .zip(&self.tm[rows.clone()])
                .zip(&self.rp[rows.clone()])
                .zip(&self.rc[rows.clone()])
                .zip(self.y[rows.clone()].iter().zip(&self.inv_s[rows]))
            {
                *ds = -rp - t;
                *dy = (-rc - y * *ds) * is;
            }
        }
        // The cones: ds = -r_p - A_c dz, dy = -W^2 ds - W d.
        for c in self.socs.iter_mut() {
            let rows = c.rows();
            for (i, r) in rows.clone().enumerate() {
                let mut acc = 0.0;
                for e in c.ptr[i]..c.ptr[i + 1] {
                    acc += c.val[e] * self.dz[c.ent[e].0];
                }
                self.ds[r] = -self.rp[r] - acc;
            }
            mat_vec(&c.w2, &self.ds[rows.clone()], &mut c.u);
            mat_vec(&c.w, &c.d, &mut c.v);
            for (i, r) in rows.enumerate() {
                self.dy[r] = -c.u[i] - c.v[i];
            }
        }
    }

    /// One step of iterative refinement of the last direction: the residuals of the Newton
    /// equations `P dz + A' dy + r_d` and `A_e dz + r_e` (the Nonneg ones hold by construction)
    /// are solved for with the same factors and the correction added. Late in a solve the
    /// factors lose digits to W's range (P_k = M_xx - Y'Y cancels), and this recovers them.
    fn refine(&mut self, qp: &QpData) {
        let n = qp.n();
        let p = &qp.p;
        self.e_n.copy_from_slice(&self.rd);
        for j in 0..n {
            for k in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[k];
                self.e_n[i] += p.nzval[k] * self.dz[j];
                if i != j {
                    self.e_n[j] += p.nzval[k] * self.dz[i];
                }
            }
        }
        qp.a.add_transpose_times(&self.dy, &mut self.e_n);
        self.e_m.fill(0.0);
        qp.a.add_times(&self.dz, &mut self.e_m);
        for r in 0..self.e_m.len() {
            self.e_m[r] = if self.is_ineq[r] {
                0.0
            } else {
                self.e_m[r] + self.rp[r]
            };
        }
        for c in &self.socs {
            self.e_m[c.rows()].fill(0.0);
        }
        self.d_n.copy_from_slice(&self.dz);
        self.d_m.copy_from_slice(&self.dy);
        self.d_s.copy_from_slice(&self.ds);
        std::mem::swap(&mut self.rd, &mut self.e_n);
        std::mem::swap(&mut self.rp, &mut self.e_m);
        std::mem::swap(&mut self.rc, &mut self.zeros);
        self.direction();
        std::mem::swap(&mut self.rd, &mut self.e_n);
        std::mem::swap(&mut self.rp, &mut self.e_m);
        std::mem::swap(&mut self.rc, &mut self.zeros);
        for (d, c) in self.dz.iter_mut().zip(&self.d_n) {
            *d += c;
        }
        for (d, c) in self.dy.iter_mut().zip(&self.d_m) {
            *d += c;
        }
        for (d, c) in self.ds.iter_mut().zip(&self.d_s) {
            *d += c;
        }
    }

    /// The QP has second-order cones (approach B).
    fn has_cones(&self) -> bool {
        !self.socs.is_empty()
    }

    /// `s + alpha ds` and `y + alpha dy`, evaluated as the update will, strictly inside cone `c`.
    fn cone_step_inside(&self, c: &SocBlock, alpha: f64) -> bool {
        let rows = c.rows();
        [(&self.s, &self.ds), (&self.y, &self.dy)]
            .iter()
            .all(|(u, du)| {
                let head = u[c.lo] + alpha * du[c.lo];
                let norm2: f64 = rows
                    .clone()
                    .skip(1)
                    .map(|r| (u[r] + alpha * du[r]).powi(2))
                    .sum();
                head > 0.0 && head * head > norm2
            })
    }

    /// Largest step in (0, 1] keeping s and lambda nonnegative (before the fraction).
    fn max_step(&self, ds: &[f64], dy: &[f64]) -> f64 {
        // A division only where the step so far would leave the orthant.
        let mut alpha = 1.0f64;
        for &(lo, hi) in &self.ineq_ranges {
            let rows = lo..hi;
            for (((&s, &dsr), &y), &dyr) in self.s[rows.clone()]
                .iter()
                .zip(&ds[rows.clone()])
                .zip(&self.y[rows.clone()])
                .zip(&dy[rows])
            {
                if s + alpha * dsr < 0.0 {
                    alpha = -s / dsr;
                }
                if y + alpha * dyr < 0.0 {
                    alpha = -y / dyr;
                }
            }
        }
        for c in &self.socs {
            let rows = c.rows();
            alpha = alpha
                .min(soc_step(&self.s[rows.clone()], &ds[rows.clone()]))
                .min(soc_step(&self.y[rows.clone()], &dy[rows]));
        }
        alpha
    }

    /// The stage blocks that stay fixed during a solve: each stage's P block and its dynamics
    /// block G = [A B_d] (minus the entries of the dynamics rows).
    fn load_blocks(&mut self, qp: &QpData) {
        for st in &mut self.stages {
            st.hp.fill(0.0);
            for &(p, i, j) in &st.p_entries {
                let v = qp.p.nzval[p];
                st.hp[(i, j)] += v;
                if i != j {
                    st.hp[(j, i)] += v;
                }
            }
            st.g.fill(0.0);
            for &(p, i, j) in &st.dyn_entries {
                st.g[(i, j)] = -qp.a.nzval[p];
            }
            let av = &qp.a.nzval;
            for (c, &(_, pc)) in st.priv_c.iter_mut().zip(&st.priv_rows) {
                *c = av[pc];
            }
            for (q, &pa) in st.hs_term.iter_mut().zip(&st.hs_term_nz) {
                q.1 = av[pa];
            }
            for (q, &(pa, pb)) in st.hterm.iter_mut().zip(&st.hterm_nz) {
                (q.1, q.2) = (av[pa], av[pb]);
            }
        }
        for (v, &(_, p)) in self.ineq_row_val.iter_mut().zip(&self.ineq_row_ent) {
            *v = qp.a.nzval[p];
        }
        for (v, &(_, p)) in self.ineq_col_val.iter_mut().zip(&self.ineq_col_ent) {
            *v = qp.a.nzval[p];
        }
        for c in &mut self.socs {
            for (v, &(_, _, p)) in c.val.iter_mut().zip(&c.ent) {
                *v = qp.a.nzval[p];
            }
        }
    }

    fn load_ok(&self, qp: &QpData) -> bool {
        qp.p.same_pattern(&self.p_pattern)
            && qp.a.same_pattern(&self.a_pattern)
            && qp.cones == self.cones
            && qp.q.len() == self.p_pattern.ncols
            && qp.b.len() == self.a_pattern.nrows
            && self.unit_entries.iter().all(|&p| qp.a.nzval[p] == 1.0)
            && qp
                .p
                .nzval
                .iter()
                .chain(&qp.a.nzval)
                .chain(&qp.q)
                .chain(&qp.b)
                .all(|v| v.is_finite())
    }

    /// Starting point (Mehrotra's): z and the Zero-row multipliers from
    /// `min 1/2 z'Pz + q'z + 1/2 |A_i z - b_i|^2  s.t. A_e z = b_e` (the Newton system with W = I),
    /// s = b_i - A_i z and lambda = -s shifted into the positive orthant.
    fn start(&mut self, qp: &QpData) -> bool {
        // The objective of the start problem is scaled by c = max(1, |q|_inf, |P|_inf)^-e, much
        // as Clarabel's equilibration scales the cost: with the slack penalties (1e6) unscaled
        // the start's slacks would be ~ -1e6 and mu ~ 1e12.
        let big =
            qp.q.iter()
                .chain(&qp.p.nzval)
                .fold(1.0f64, |m, v| m.max(v.abs()));
        let c = big.powf(-self.options.start_exponent);
        self.z.fill(0.0);
        self.y.fill(0.0);
        self.s.fill(0.0);
        for &r in &self.ineq {
            self.s[r] = 1.0;
        }
        self.residuals(qp, false);
        for v in self.rd.iter_mut() {
            *v *= c;
        }
        // With lambda = 0, s = 1: t = -r_c = -b on the Nonneg rows, r_e = -b_e; on a cone's rows
        // (s = 0, W = I, r_c = 0) t = r_p = -b too.
        for &r in &self.ineq {
            self.rc[r] = qp.b[r];
        }
        for c in &self.socs {
            self.rc[c.rows()].fill(0.0);
        }
        if !self.factor(qp, Some(c)) {
            return false;
        }
        self.direction();
        self.z.copy_from_slice(&self.dz);
        for r in 0..self.y.len() {
            if !self.is_ineq[r] {
                self.y[r] = self.dy[r] / c;
            }
        }
        self.tm.fill(0.0);
        qp.a.add_times(&self.z, &mut self.tm);
        let mut min_s = f64::INFINITY;
        for &r in &self.ineq {
            self.s[r] = qp.b[r] - self.tm[r];
            self.y[r] = -self.s[r];
            min_s = min_s.min(self.s[r]).min(self.y[r]);
        }
        for c in &self.socs {
            let rows = c.rows();
            for r in rows.clone() {
                self.s[r] = qp.b[r] - self.tm[r];
                self.y[r] = -self.s[r];
            }
            min_s = min_s
                .min(soc_min_eig(&self.s[rows.clone()]))
                .min(soc_min_eig(&self.y[rows]));
        }
        if self.degree == 0 {
            return true;
        }
        // s and -s: one of them is <= 0 on every row, so min_s <= 0. Both shifted into the
        // orthant to at least 1 (as Clarabel does: Mehrotra's 1.5 |min| and his balancing step
        // each took more iterations here), then the multipliers unscaled.
        let shift = (-min_s).max(0.0) + 1.0;
        for &r in &self.ineq {
            self.s[r] += shift;
            self.y[r] = (self.y[r] + shift) / c;
        }
        for cone in &self.socs {
            self.s[cone.lo] += shift;
            self.y[cone.lo] += shift;
            for r in cone.rows() {
                self.y[r] /= c;
            }
        }
        self.z
            .iter()
            .chain(&self.y)
            .chain(&self.s)
            .all(|v| v.is_finite())
    }

    /// Warm starting point from `warm_y` (see [`RiccatiOptions::warm_start_floor`]).
    fn warm_point(&mut self, qp: &QpData) -> bool {
        let floor = self.options.warm_start_floor;
        self.z.fill(0.0);
        self.y.copy_from_slice(&self.warm_y);
        self.s.fill(0.0);
        for &r in &self.ineq {
            self.s[r] = qp.b[r].max(floor);
            self.y[r] = self.y[r].max(floor);
        }
        // A cone's s and multipliers: the first component raised to |u_1| + floor if below it.
        for c in &self.socs {
            let rows = c.rows();
            self.s[rows.clone()].copy_from_slice(&qp.b[rows.clone()]);
            for u in [&mut self.s[rows.clone()], &mut self.y[rows.clone()]] {
                let norm = u[1..].iter().map(|x| x * x).sum::<f64>().sqrt();
                u[0] = u[0].max(norm + floor);
            }
        }
        self.s.iter().chain(&self.y).all(|v| v.is_finite())
    }

    fn run(&mut self, qp: &QpData, warm: bool) -> QpOutcome {
        let opts = self.options;
        let n_ineq = self.degree;
        let outcome = |status, iterations| QpOutcome { status, iterations };
        let started = if warm {
            self.warm_point(qp)
        } else {
            self.start(qp)
        };
        if !started {
            return outcome(QpStatus::Failed, 0);
        }
        // The last iterate within the tolerances on the total gap (saved while the per-row
        // test asks for more iterations, which can break down numerically once W ~ 1e25).
        let mut saved = false;
        let mut iter = 0u32;
        let mut prev_gap_bound = f64::INFINITY;
        let mut last_obj = 0.0;
        let mut primal_dual;
        self.rd_current = false;
        loop {
            let mut gap = 0.0;
            let mut comp = 0.0f64;
            for &(lo, hi) in &self.ineq_ranges {
                for (&sr, &yr) in self.s[lo..hi].iter().zip(&self.y[lo..hi]) {
                    let sy = sr * yr;
                    gap += sy;
                    // s lambda / max(1, lambda)
                    let c = if yr > 1.0 { sr } else { sy };
                    if c > comp {
                        comp = c;
                    }
                }
            }
            for c in &self.socs {
                let rows = c.rows();
                let sy: f64 = self.s[rows.clone()]
                    .iter()
                    .zip(&self.y[rows.clone()])
                    .map(|(a, b)| a * b)
                    .sum();
                gap += sy;
                let y0 = self.y[c.lo];
                let cc = if y0 > 1.0 { sy / y0 } else { sy };
                if cc > comp {
                    comp = cc;
                }
            }
            // The residuals are recomputed (and scaled for the convergence test) only near the
            // end and at the limit; before, a step of length alpha scales them by 1 - alpha
            // (the Newton equations they enter are linear).
            let near = gap <= prev_gap_bound || iter >= opts.max_iter;
            let (primal, dual, obj) = if near || !self.rd_current {
                self.residuals(qp, near)
            } else {
                (f64::INFINITY, f64::INFINITY, last_obj)
            };
            last_obj = obj;
            let gap_rel = gap / obj.abs().max(1.0);
            prev_gap_bound = SCALED_CHECK_GAP * obj.abs().max(1.0);
            if !near && gap_rel <= SCALED_CHECK_GAP {
                // Just crossed: check this iterate too.
                let (p2, d2, _) = self.residuals(qp, true);
                primal_dual = (p2, d2);
            } else {
                primal_dual = (primal, dual);
            }
            let (primal, dual) = primal_dual;
            let finite = !primal.is_nan() && !dual.is_nan() && gap_rel.is_finite();
            // Acceptable: within 100 times the total gap's tolerance. Kept while iterating on to the
            // full ones, which a nearly degenerate QP may not reach before W's range (1e25)
            // breaks the factorisation down.
            let acceptable = finite
                && primal <= opts.tol_feas
                && dual <= opts.tol_feas
                && gap_rel <= 1e2 * opts.tol_gap;
            if acceptable && gap_rel <= opts.tol_gap && comp <= opts.tol_comp {
                return outcome(QpStatus::Solved, iter);
            }
            if !acceptable && saved {
                return self.restore(iter);
            }
            if !finite {
                return outcome(QpStatus::Failed, iter);
            }
            if acceptable {
                self.z_saved.copy_from_slice(&self.z);
                self.y_saved.copy_from_slice(&self.y);
                saved = true;
            }
            if iter >= opts.max_iter {
                let status = if acceptable {
                    QpStatus::Solved
                } else if primal.max(dual).max(gap_rel) <= opts.reduced_tol {
                    QpStatus::ReducedAccuracy
                } else {
                    QpStatus::Failed
                };
                return outcome(status, iter);
            }
            if !self.factor(qp, None) {
                // An active cone's s and multipliers both approach its boundary, and the
                // rounding of the last step may have put one of them on it (no scaling there):
                // the iterate stands if it is within the reduced accuracy.
                return if saved {
                    self.restore(iter)
                } else if self.has_cones()
                    && finite
                    && primal.max(dual).max(gap_rel) <= opts.reduced_tol
                {
                    outcome(QpStatus::ReducedAccuracy, iter)
                } else {
                    outcome(QpStatus::Failed, iter)
                };
            }
            let mu = if n_ineq > 0 { gap / n_ineq as f64 } else { 0.0 };
            // Predictor.
            for &(lo, hi) in &self.ineq_ranges {
                for ((rc, &sr), &yr) in self.rc[lo..hi]
                    .iter_mut()
                    .zip(&self.s[lo..hi])
                    .zip(&self.y[lo..hi])
                {
                    *rc = sr * yr;
                }
            }
            for c in &mut self.socs {
                jordan(&c.lam, &c.lam, &mut self.rc[c.rows()]);
            }
            self.direction();
            let alpha_aff = self.max_step(&self.ds, &self.dy);
            let mut gap_aff = 0.0;
            for &(lo, hi) in &self.slack_ranges {
                for (((&sr, &dsr), &yr), &dyr) in self.s[lo..hi]
                    .iter()
                    .zip(&self.ds[lo..hi])
                    .zip(&self.y[lo..hi])
                    .zip(&self.dy[lo..hi])
                {
                    gap_aff += (sr + alpha_aff * dsr) * (yr + alpha_aff * dyr);
                }
            }
            let sigma = if n_ineq > 0 && mu > 0.0 {
                (gap_aff / n_ineq as f64 / mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector.
            for &(lo, hi) in &self.ineq_ranges {
                for ((((rc, &sr), &yr), &dsr), &dyr) in self.rc[lo..hi]
                    .iter_mut()
                    .zip(&self.s[lo..hi])
                    .zip(&self.y[lo..hi])
                    .zip(&self.ds[lo..hi])
                    .zip(&self.dy[lo..hi])
                {
                    *rc = sr * yr + dsr * dyr - sigma * mu;
                }
            }
            // The cones: lam o lam + (W ds) o (W^-1 dy) - sigma mu e.
            for c in &mut self.socs {
                let rows = c.rows();
                mat_vec(&c.w, &self.ds[rows.clone()], &mut c.u);
                mat_vec(&c.winv, &self.dy[rows.clone()], &mut c.v);
                let rc = &mut self.rc[rows];
                jordan(&c.u, &c.v, rc);
                jordan(&c.lam, &c.lam, &mut c.d);
                for (o, &l) in rc.iter_mut().zip(&c.d) {
                    *o += l;
                }
                rc[0] -= sigma * mu;
            }
            self.direction();
            if gap_rel < REFINE_GAP {
                self.refine(qp);
            }
            // Once the predictor is nearly a full step (sigma ~ 0: the end game), the fraction
            // to the boundary is relaxed so that mu falls by 1e4 per iteration rather than 1e2.
            let tau = if sigma < 1e-6 {
                opts.final_step_fraction
            } else {
                opts.step_fraction
            };
            let mut alpha = (tau * self.max_step(&self.ds, &self.dy)).min(1.0);
            // Near an active cone's boundary the rounding of `u + alpha du` can leave the cone
            // (s and the multipliers both approach it): shorter steps until both stay inside.
            for _ in 0..CONE_BACKTRACKS {
                if self.socs.iter().all(|c| self.cone_step_inside(c, alpha)) {
                    break;
                }
                alpha *= 0.5;
            }
            if !(alpha.is_finite() && alpha > 0.0 && self.dz.iter().all(|v| v.is_finite())) {
                return if saved {
                    self.restore(iter)
                } else {
                    outcome(QpStatus::Failed, iter)
                };
            }
            for (zj, dj) in self.z.iter_mut().zip(&self.dz) {
                *zj += alpha * dj;
            }
            let keep = 1.0 - alpha;
            for v in self.rd.iter_mut() {
                *v *= keep;
            }
            for v in self.rp.iter_mut() {
                *v *= keep;
            }
            self.rd_current = true;
            for (yr, &dyr) in self.y.iter_mut().zip(&self.dy) {
                *yr += alpha * dyr;
            }
            for &(lo, hi) in &self.slack_ranges {
                for (sr, &dsr) in self.s[lo..hi].iter_mut().zip(&self.ds[lo..hi]) {
                    *sr += alpha * dsr;
                }
            }
            iter += 1;
        }
    }

    /// Back to the saved iterate (within the tolerances): Solved.
    fn restore(&mut self, iterations: u32) -> QpOutcome {
        self.z.copy_from_slice(&self.z_saved);
        self.y.copy_from_slice(&self.y_saved);
        QpOutcome {
            status: QpStatus::Solved,
            iterations,
        }
    }
}

impl QpSolver for RiccatiQp {
    /// Feasibility, gap and complementarity tolerances `tol`, but never looser than the reduced
    /// accuracy (`reduced_tol`) nor tighter than the defaults.
    fn set_accuracy(&mut self, tol: f64) {
        let d = RiccatiOptions::default();
        let t = tol.min(self.options.reduced_tol);
        self.options.tol_feas = t.max(d.tol_feas);
        self.options.tol_gap = t.max(d.tol_gap);
        self.options.tol_comp = t.max(d.tol_comp);
    }

    /// From the warm start if one was given (and the floor is positive); if that run fails, once
    /// more from Mehrotra's start (the iterations of both counted).
    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        let warm = std::mem::take(&mut self.warm) && self.options.warm_start_floor > 0.0;
        if !self.load_ok(qp) {
            return QpOutcome {
                status: QpStatus::Failed,
                iterations: 0,
            };
        }
        self.load_blocks(qp);
        if warm {
            let first = self.run(qp, true);
            if first.status != QpStatus::Failed {
                return first;
            }
            let second = self.run(qp, false);
            return QpOutcome {
                status: second.status,
                iterations: first.iterations + second.iterations,
            };
        }
        self.run(qp, false)
    }

    fn warm_start(&mut self, y: &[f64]) {
        self.warm = y.len() == self.warm_y.len() && y.iter().all(|v| v.is_finite());
        if self.warm {
            self.warm_y.copy_from_slice(y);
        }
    }

    fn primal(&self) -> &[f64] {
        &self.z
    }

    fn dual(&self) -> &[f64] {
        &self.y
    }
}

/// Riccati interior-point iterations beyond which [`RiccatiWithFallback`] repeats a QP with a
/// second-order cone with Clarabel: the elastic QPs of approach B (terminal and obstacle slacks
/// at 1e5-1e6 per unit) that the recursion solves only slowly and inexactly. Measured on `nmpc_loop --scenario
/// B10eps001Q1` (the paper's infeasible start): with fallback on failure only, the loop never
/// converges (300 infeasible steps); at 50, it converges at 4.9 s with 31 (Clarabel alone: 76,
/// 9.4 s); at 35 it never converges again, so the loop is sensitive to which solver takes
/// which QP, not only to their accuracy. (Approach A keeps the fallback on failure only.)
const FALLBACK_ITERATIONS: u32 = 50;

/// [`RiccatiQp`] first, Clarabel for the QPs it fails on or (with a cone) takes more than
/// [`FALLBACK_ITERATIONS`] for (the Auto backend): a positive slack makes its rows' barrier
/// weights span ~1e20, where the recursion can lose the dual residual.
#[derive(Debug)]
pub struct RiccatiWithFallback {
    riccati: RiccatiQp,
    clarabel: super::ClarabelQp,
    /// The last solve was Clarabel's.
    fell_back: bool,
    /// Solves that fell back (diagnostics).
    pub fallbacks: u64,
}

impl RiccatiWithFallback {
    /// Both solvers for `qp` (an error if it is not stage-wise under `columns`).
    pub fn new(qp: &QpData, columns: &[StageColumn]) -> Result<RiccatiWithFallback, NmpcError> {
        Ok(RiccatiWithFallback {
            riccati: RiccatiQp::new(qp, columns)?,
            clarabel: super::ClarabelQp::new(qp)?,
            fell_back: false,
            fallbacks: 0,
        })
    }
}

impl QpSolver for RiccatiWithFallback {
    /// The Riccati solver's; Clarabel, the fallback for QPs Riccati fails on, keeps its own.
    fn set_accuracy(&mut self, tol: f64) {
        self.riccati.set_accuracy(tol);
    }

    /// The Riccati solver's (Clarabel starts cold).
    fn warm_start(&mut self, y: &[f64]) {
        self.riccati.warm_start(y);
    }

    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        let first = self.riccati.solve(qp);
        self.fell_back = first.status == QpStatus::Failed
            || (self.riccati.has_cones() && first.iterations > FALLBACK_ITERATIONS);
        if !self.fell_back {
            return first;
        }
        self.fallbacks += 1;
        let second = self.clarabel.solve(qp);
        QpOutcome {
            status: second.status,
            iterations: first.iterations + second.iterations,
        }
    }

    fn primal(&self) -> &[f64] {
        if self.fell_back {
            self.clarabel.primal()
        } else {
            self.riccati.primal()
        }
    }

    fn dual(&self) -> &[f64] {
        if self.fell_back {
            self.clarabel.dual()
        } else {
            self.riccati.dual()
        }
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use super::*;
    use crate::closed_loop;
    use crate::controller::Nmpc;
    use crate::ocp::Ocp;
    use crate::qp::ClarabelQp;
    use crate::settings::{Approach, Integrator, Settings};
    use arm_model::{Convention, State};

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    /// A matrix with the nonzeros of `rows` only in its pattern.
    fn sparse(rows: &[&[f64]]) -> Csc {
        let mut entries = Vec::new();
        let mut values = Vec::new();
        for (i, row) in rows.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    entries.push((i, j));
                    values.push(v);
                }
            }
        }
        let (mut m, slot) = Csc::from_pattern(rows.len(), rows[0].len(), &entries);
        for (k, &v) in values.iter().enumerate() {
            m.nzval[slot[k]] = v;
        }
        m
    }

    /// Columns all on one stage, as inputs (no dynamics): any QP with Nonneg rows only is
    /// stage-wise under it.
    fn one_stage(n: usize) -> Vec<StageColumn> {
        vec![
            StageColumn {
                stage: 0,
                state: false
            };
            n
        ]
    }

    #[test]
    fn inequality_qp_solution_and_multiplier() {
        // min 1/2 (x^2 + y^2) - x - y  s.t.  x + y <= 1: (1/2, 1/2), multiplier 1/2.
        let qp = QpData {
            p: Csc::upper_from_dense(&[&[1.0, 0.0], &[0.0, 1.0]]),
            q: vec![-1.0, -1.0],
            a: Csc::from_dense(&[&[1.0, 1.0]]),
            b: vec![1.0],
            cones: vec![Cone::Nonneg(1)],
        };
        let mut s = RiccatiQp::new(&qp, &one_stage(2)).unwrap();
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        close(s.primal()[0], 0.5, 1e-9);
        close(s.primal()[1], 0.5, 1e-9);
        close(s.dual()[0], 0.5, 1e-9);
    }

    #[test]
    fn box_projection_duals_on_the_active_side() {
        // min 1/2 |z - c|^2, -1 <= z <= 1: z = clamp(c), dual |c| - 1 on the active bound.
        let c = [3.0, -0.25, -2.0];
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for i in 0..3 {
            let mut r = vec![0.0; 3];
            r[i] = 1.0;
            rows.push(r.clone());
            r[i] = -1.0;
            rows.push(r);
        }
        let rows_ref: Vec<&[f64]> = rows.iter().map(|r| r.as_slice()).collect();
        let qp = QpData {
            p: Csc::upper_from_dense(&[&[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]]),
            q: c.iter().map(|v| -v).collect(),
            a: Csc::from_dense(&rows_ref),
            b: vec![1.0; 6],
            cones: vec![Cone::Nonneg(6)],
        };
        let mut s = RiccatiQp::new(&qp, &one_stage(3)).unwrap();
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        for (z, want) in s.primal().iter().zip([1.0, -0.25, -1.0]) {
            close(*z, want, 1e-9);
        }
        let want_y = [2.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        for (y, want) in s.dual().iter().zip(want_y) {
            close(*y, want, 1e-8);
        }
    }

    /// A two-stage LQ problem with a known solution: x0 = 1 (fixed), x1 = x0 + u0, cost
    /// 1/2 (x0^2 + u0^2 + x1^2), u0 <= -0.2 not binding, then binding at u0 <= -0.8.
    fn two_stage(bound: f64) -> (QpData, Vec<StageColumn>) {
        // columns: x0, u0, x1
        let qp = QpData {
            p: sparse(&[&[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]]),
            q: vec![0.0; 3],
            // rows: x0 = 1; x1 - x0 - u0 = 0; u0 <= bound
            a: sparse(&[&[1.0, 0.0, 0.0], &[-1.0, -1.0, 1.0], &[0.0, 1.0, 0.0]]),
            b: vec![1.0, 0.0, bound],
            cones: vec![Cone::Zero(2), Cone::Nonneg(1)],
        };
        let cols = vec![
            StageColumn {
                stage: 0,
                state: true,
            },
            StageColumn {
                stage: 0,
                state: false,
            },
            StageColumn {
                stage: 1,
                state: true,
            },
        ];
        (qp, cols)
    }

    #[test]
    fn two_stage_lq_with_and_without_an_active_bound() {
        // Unconstrained: min u^2 + (1 + u)^2 -> u = -1/2, x1 = 1/2; the dynamics multiplier is
        // -x1 (stationarity in x1: x1 + y_dyn = 0), the initial one -(x0 - y_dyn) = -(1 + 1/2).
        let (mut qp, cols) = two_stage(0.0);
        let mut s = RiccatiQp::new(&qp, &cols).unwrap();
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        let z = s.primal().to_vec();
        close(z[0], 1.0, 1e-9);
        close(z[1], -0.5, 1e-9);
        close(z[2], 0.5, 1e-9);
        let y = s.dual().to_vec();
        close(y[1], -0.5, 1e-8);
        close(y[0], -1.5, 1e-8);
        close(y[2], 0.0, 1e-8);
        // u0 <= -0.8: u = -0.8, x1 = 0.2, bound multiplier from u + y_dyn * (-1) + y_b = 0:
        // y_dyn = -0.2, y_b = 0.8 - 0.2 = 0.6.
        qp.b[2] = -0.8;
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        let z = s.primal();
        close(z[1], -0.8, 1e-7);
        close(z[2], 0.2, 1e-7);
        close(s.dual()[2], 0.6, 1e-7);
    }

    #[test]
    fn structures_that_are_not_stage_wise_are_refused() {
        let (qp, cols) = two_stage(0.0);
        // An inequality coupling two stages.
        let mut coupled = qp.clone();
        coupled.a = sparse(&[&[1.0, 0.0, 0.0], &[-1.0, -1.0, 1.0], &[0.0, 1.0, 1.0]]);
        let e = RiccatiQp::new(&coupled, &cols).unwrap_err().to_string();
        assert!(e.contains("inequality row 2 touches stages 0 and 1"), "{e}");
        // An equality that is no dynamics row (x0 + x1 = 0 has no unit entry on stage 1 alone
        // when it also has a coefficient 2).
        let mut eq = qp.clone();
        eq.a = sparse(&[&[1.0, 0.0, 0.0], &[-1.0, -1.0, 2.0], &[0.0, 1.0, 0.0]]);
        let e = RiccatiQp::new(&eq, &cols).unwrap_err().to_string();
        assert!(e.contains("coefficient of its state is 2"), "{e}");
        // A Hessian coupling stages.
        let mut hp = qp.clone();
        hp.p = sparse(&[&[1.0, 0.0, 0.5], &[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0]]);
        let e = RiccatiQp::new(&hp, &cols).unwrap_err().to_string();
        assert!(e.contains("P couples columns 0 and 2"), "{e}");
        // A second-order cone whose rows touch two stages.
        let mut soc = qp.clone();
        soc.a = sparse(&[
            &[1.0, 0.0, 0.0],
            &[-1.0, -1.0, 1.0],
            &[1.0, 0.0, 0.0],
            &[0.0, 0.0, 1.0],
        ]);
        soc.b = vec![0.0; 4];
        soc.cones = vec![Cone::Zero(2), Cone::Soc(2)];
        let e = RiccatiQp::new(&soc, &cols).unwrap_err().to_string();
        assert!(
            e.contains("second-order cone at row 2 touches stages"),
            "{e}"
        );
        // A state without a defining row.
        let mut free = qp.clone();
        free.cones = vec![Cone::Zero(1), Cone::Nonneg(2)];
        let e = RiccatiQp::new(&free, &cols).unwrap_err().to_string();
        assert!(e.contains("state column 2"), "{e}");
        // Approach B's OCP (its terminal cone on the last stage) is accepted.
        let s = Settings {
            approach: Approach::B,
            ..Settings::default()
        };
        let mut ocp = Ocp::new(&s);
        let traj = crate::ocp::Trajectory::zeros(ocp.settings().horizon);
        ocp.linearize(&traj);
        ocp.fill_qp(&traj, None);
        if let Err(e) = RiccatiQp::new(ocp.qp(), &ocp.column_stages()) {
            panic!("approach B refused: {e}");
        }
        // Approach A's is accepted.
        let mut ocp = Ocp::new(&Settings::default());
        let traj = crate::ocp::Trajectory::zeros(ocp.settings().horizon);
        ocp.linearize(&traj);
        ocp.fill_qp(&traj, None);
        if let Err(e) = RiccatiQp::new(ocp.qp(), &ocp.column_stages()) {
            panic!("approach A refused: {e}");
        }
    }

    #[test]
    fn non_finite_data_fails_without_panicking() {
        let (mut qp, cols) = two_stage(0.0);
        let mut s = RiccatiQp::new(&qp, &cols).unwrap();
        qp.q[1] = f64::NAN;
        assert_eq!(s.solve(&qp).status, QpStatus::Failed);
        qp.q[1] = 0.0;
        qp.p.nzval[0] = f64::INFINITY;
        assert_eq!(s.solve(&qp).status, QpStatus::Failed);
        qp.p.nzval[0] = 1.0;
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        // A changed unit coefficient is no longer the structure the solver was built for.
        qp.a.nzval[qp.a.colptr[2]] = 2.0;
        assert_eq!(s.solve(&qp).status, QpStatus::Failed);
    }

    /// Largest disagreements of Riccati with Clarabel over the QPs of a closed loop.
    #[derive(Debug, Default, Clone)]
    struct Agreement {
        qps: usize,
        status_mismatch: usize,
        /// Status mismatches where the Riccati solver did not fail.
        status_mismatch_solved: usize,
        primal: f64,
        dual: f64,
        /// QPs with a multiplier off by more than 1e-5 (relative to max(1, |y_i|)).
        dual_over: usize,
        /// QPs with a primal off by more than 1e-6 (relative to max(1, |z|_inf)).
        primal_over: usize,
        objective: f64,
        /// QPs whose (Clarabel) solution has an active input bound, speed and obstacle row, and
        /// a positive slack.
        active: [usize; 4],
        riccati_iterations: u64,
        clarabel_iterations: u64,
        riccati_failed: usize,
    }

    thread_local! {
        static AGREEMENT: RefCell<Agreement> = RefCell::new(Agreement::default());
        static LAYOUT: RefCell<Option<crate::ocp::Layout>> = const { RefCell::new(None) };
    }

    fn objective(qp: &QpData, z: &[f64]) -> f64 {
        let p = &qp.p;
        let mut f = 0.0;
        for j in 0..qp.n() {
            f += qp.q[j] * z[j];
            for k in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[k];
                let w = if i == j { 0.5 } else { 1.0 };
                f += w * p.nzval[k] * z[i] * z[j];
            }
        }
        f
    }

    /// Solves with both, compares, hands on Clarabel's solution (the loop follows Clarabel).
    struct Both {
        c: ClarabelQp,
        r: RiccatiQp,
    }

    impl QpSolver for Both {
        fn solve(&mut self, qp: &QpData) -> QpOutcome {
            let oc = self.c.solve(qp);
            let or = self.r.solve(qp);
            let l = LAYOUT.with(|l| l.borrow().unwrap());
            AGREEMENT.with(|a| {
                let mut a = a.borrow_mut();
                a.qps += 1;
                a.clarabel_iterations += u64::from(oc.iterations);
                a.riccati_iterations += u64::from(or.iterations);
                if oc.status != or.status {
                    a.status_mismatch += 1;
                    if or.status != QpStatus::Failed {
                        a.status_mismatch_solved += 1;
                    }
                }
                if or.status == QpStatus::Failed {
                    a.riccati_failed += 1;
                }
                if oc.status == QpStatus::Failed || or.status == QpStatus::Failed {
                    return;
                }
                let (zc, zr) = (self.c.primal(), self.r.primal());
                let (yc, yr) = (self.c.dual(), self.r.dual());
                let zs = zc.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let e = zc
                    .iter()
                    .zip(zr)
                    .fold(0.0f64, |m, (c, r)| m.max((c - r).abs()));
                a.primal = a.primal.max(e / zs);
                if e / zs > 1e-6 {
                    a.primal_over += 1;
                }
                // Each multiplier relative to its own size (the slack bounds' are ~1e6).
                let e = yc
                    .iter()
                    .zip(yr)
                    .fold(0.0f64, |m, (c, r)| m.max((c - r).abs() / c.abs().max(1.0)));
                a.dual = a.dual.max(e);
                if e > 1e-5 {
                    a.dual_over += 1;
                }
                let (fc, fr) = (objective(qp, zc), objective(qp, zr));
                let eo = (fc - fr).abs() / fc.abs().max(1.0);
                a.objective = a.objective.max(eo);
                let act = |r0: usize, r1: usize| yc[r0..r1].iter().any(|v| *v > 1e-6);
                if act(l.r_in, l.r_sp) {
                    a.active[0] += 1;
                }
                if act(l.r_sp, l.r_ob) {
                    a.active[1] += 1;
                }
                if act(l.r_ob, l.r_sl) {
                    a.active[2] += 1;
                }
                if zc[l.c_sob..l.cols].iter().any(|v| *v > 1e-6) {
                    a.active[3] += 1;
                }
            });
            oc
        }
        fn primal(&self) -> &[f64] {
            self.c.primal()
        }
        fn dual(&self) -> &[f64] {
            self.c.dual()
        }
    }

    fn both(qp: &QpData, columns: &[StageColumn]) -> Result<Box<dyn QpSolver + Send>, NmpcError> {
        Ok(Box::new(Both {
            // The reference at its most accurate.
            c: ClarabelQp::with_options(
                qp,
                crate::qp::clarabel_qp::ClarabelOptions {
                    iterative_refinement: true,
                    tolerance: 1e-11,
                    ..crate::qp::clarabel_qp::ClarabelOptions::default()
                },
            )?,
            r: RiccatiQp::new(qp, columns)?,
        }))
    }

    fn compare_closed_loop(s: &Settings, x0: State, duration: f64) -> Agreement {
        AGREEMENT.with(|a| *a.borrow_mut() = Agreement::default());
        LAYOUT.with(|l| *l.borrow_mut() = Some(Ocp::new(s).lay));
        let mut nmpc = Nmpc::with_qp_factory(s.clone(), both).unwrap();
        let config = closed_loop::ClosedLoopConfig::matching(s, duration);
        closed_loop::run_with(&mut nmpc, x0, &config).unwrap();
        AGREEMENT.with(|a| a.borrow().clone())
    }

    /// The paper's start: both links straight up, at rest.
    fn top() -> State {
        use std::f64::consts::FRAC_PI_2;
        State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
    }

    fn paper_a(horizon: usize, integrator: Integrator, convention: Convention) -> Settings {
        let mut s = Settings {
            horizon,
            integrator,
            q: [15.0, 0.0, 15.0, 0.0],
            ..Settings::default()
        };
        s.arm.convention = convention;
        s.solver.time_limit = 1e6;
        s
    }

    fn check(name: &str, a: &Agreement, slack_active: bool) {
        eprintln!("{name}: {a:?}");
        assert!(a.qps > 20, "{name}: {a:?}");
        if slack_active {
            // With a positive slack the multipliers of its rows are rho = 1e6 and W = lambda / s
            // spans 1e20 early: the recursion loses the dual residual before the gap closes on
            // a few QPs (Failed; the Auto backend repeats those with Clarabel), and Clarabel's own
            // complementarity is only ~1e-5 there, so only the objective is compared.
            assert!(a.status_mismatch * 100 <= a.qps, "{name}: {a:?}");
            assert!(a.objective <= 1e-8, "{name}: {a:?}");
            return;
        }
        // The same status on every QP, but for rare failures of the recursion, which the Auto
        // backend repeats with Clarabel (1 of the 368 QPs of the N = 30 RK4 relative loop, one
        // of the first QPs of a step, with the shifted multipliers in its Hessian).
        assert_eq!(a.status_mismatch_solved, 0, "{name}: {a:?}");
        assert!(a.riccati_failed * 100 <= a.qps, "{name}: {a:?}");
        // A few QPs are nearly degenerate: the convexified Hessian is flat up to the 1e-6
        // regularisation along some directions, so an objective within 1e-8 leaves the primal
        // (and the multipliers) free to ~1e-5. Since the first QP of each step has the
        // Lagrangian's Hessian at the shifted multipliers there are more of them: the relative
        // loop below parks near the top (the plan postpones its swing), each step takes 10 SQP
        // iterations instead of 4, and 24 of its 557 QPs part by more than 1e-6 (at most 5.1e-5).
        assert!(a.primal <= 1e-4, "{name}: {a:?}");
        assert!(a.primal_over * 20 <= a.qps, "{name}: {a:?}");
        // The swept row of interval k at tau = 1 and the node row of k + 1 are nearly dependent
        // (with Euler they differ by the margin and the 1/2 dt^2 qdd term): where both are active
        // the split of their multipliers is ill-determined (2.4e-3 relative on 2 of 821 QPs).
        // The active rows' proximal curvature (1e4 per unit row, `Ocp::augment_active`) makes the
        // augmented blocks stiffer: 5 of 257 QPs part by more than 1e-5 (at most 3.1e-4) on the
        // first closed loop below; with the shifted multipliers in the first QPs' Hessians, 46 of
        // the parked relative loop's 557 (at most 1.6e-3).
        assert!(a.dual <= 1e-2, "{name}: {a:?}");
        assert!(a.dual_over * 10 <= a.qps, "{name}: {a:?}");
        // Primal feasibility is asked to 1e-8 and multipliers reach 1e3 here: the objectives may
        // part by ~1e-5 absolute (measured 1.2e-8 relative with the swept-clearance rows, N = 20).
        assert!(a.objective <= 1e-7, "{name}: {a:?}");
    }

    /// `set_accuracy` loosens the tolerances within [defaults, reduced_tol]; on the paper's first
    /// QP the looser solve takes no more iterations and lands within its tolerance of the tight one.
    #[test]
    fn set_accuracy_loosens_within_bounds_and_keeps_the_solution() {
        let s = paper_a(20, Integrator::Euler, Convention::Absolute);
        let mut ocp = Ocp::new(&s);
        let top = top();
        let xt = State::new(
            1.5 * std::f64::consts::PI,
            0.0,
            1.5 * std::f64::consts::PI,
            0.0,
        );
        ocp.set_problem(top, xt);
        let traj = crate::ocp::Trajectory {
            xs: vec![top; 21],
            us: vec![arm_model::Input::new(1.0, -0.5); 20],
        };
        assert!(ocp.linearize(&traj));
        ocp.fill_qp(&traj, None);
        let columns = ocp.column_stages();
        let mut tight = RiccatiQp::new(ocp.qp(), &columns).unwrap();
        let mut loose = RiccatiQp::new(ocp.qp(), &columns).unwrap();
        loose.set_accuracy(1e-7);
        assert_eq!(loose.options.tol_gap, 1e-7);
        assert_eq!(loose.options.tol_feas, 1e-7);
        let a = tight.solve(ocp.qp());
        let b = loose.solve(ocp.qp());
        assert_eq!(a.status, QpStatus::Solved);
        assert_eq!(b.status, QpStatus::Solved);
        assert!(
            b.iterations <= a.iterations,
            "{} vs {}",
            b.iterations,
            a.iterations
        );
        let size = tight.primal().iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let gap = tight
            .primal()
            .iter()
            .zip(loose.primal())
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(gap <= 1e-4 * size, "{gap} (size {size})");
        // Clamped: never looser than the reduced accuracy, never tighter than the defaults.
        loose.set_accuracy(1.0);
        assert_eq!(loose.options.tol_gap, loose.options.reduced_tol);
        loose.set_accuracy(1e-15);
        let d = RiccatiOptions::default();
        assert_eq!(
            (
                loose.options.tol_feas,
                loose.options.tol_gap,
                loose.options.tol_comp
            ),
            (d.tol_feas, d.tol_gap, d.tol_comp)
        );
    }

    /// A warm start from the previous SQP iteration's multipliers reaches the cold start's solution
    /// of the next QP; the same QP warm-started from its own multipliers takes at most half the
    /// cold start's iterations; a warm start is used once; multipliers that belong to nothing (1e12 everywhere) still end at the solution.
    #[test]
    fn warm_start_from_the_last_multipliers_saves_iterations_and_keeps_the_solution() {
        let s = paper_a(20, Integrator::Euler, Convention::Absolute);
        let mut ocp = Ocp::new(&s);
        let xt = State::new(
            1.5 * std::f64::consts::PI,
            0.0,
            1.5 * std::f64::consts::PI,
            0.0,
        );
        ocp.set_problem(top(), xt);
        let mut traj = crate::ocp::Trajectory {
            xs: vec![top(); 21],
            us: vec![arm_model::Input::new(1.0, -0.5); 20],
        };
        assert!(ocp.linearize(&traj));
        ocp.fill_qp(&traj, None);
        let columns = ocp.column_stages();
        let mut solver = RiccatiQp::new(ocp.qp(), &columns).unwrap();
        let first = solver.solve(ocp.qp());
        assert_eq!(first.status, QpStatus::Solved);
        let (d, y) = (solver.primal().to_vec(), solver.dual().to_vec());
        // Again from its own multipliers (and z = 0, not its solution).
        solver.warm_start(&y);
        let again = solver.solve(ocp.qp());
        assert_eq!(again.status, QpStatus::Solved);
        assert!(
            2 * again.iterations <= first.iterations,
            "{} iterations, {} cold",
            again.iterations,
            first.iterations
        );
        // The next SQP iterate (full step) and its QP with the exact Hessian at y: the same
        // solution as a cold start. (Far from the optimum, as here, a warm start can take more
        // iterations than a cold one; along the closed loops it takes about half:
        // tests/nmpc_solver.rs.)
        for k in 0..=20 {
            for i in 0..4 {
                traj.xs[k][i] += d[4 * k + i];
            }
        }
        for k in 0..20 {
            for j in 0..2 {
                traj.us[k][j] += d[4 * 21 + 2 * k + j];
            }
        }
        assert!(ocp.linearize(&traj));
        ocp.fill_qp(&traj, Some(&y));
        let mut cold = RiccatiQp::new(ocp.qp(), &columns).unwrap();
        let c = cold.solve(ocp.qp());
        solver.warm_start(&y);
        let w = solver.solve(ocp.qp());
        assert_eq!((c.status, w.status), (QpStatus::Solved, QpStatus::Solved));
        let gap = |a: &[f64], b: &[f64]| {
            let size = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / size
        };
        assert!(gap(cold.primal(), solver.primal()) <= 1e-6);
        // The warm start is used once: the next solve is cold again (the same iterations).
        assert_eq!(solver.solve(ocp.qp()).iterations, c.iterations);
        // Nonsense multipliers: still the solution (from the warm start or the cold retry).
        solver.warm_start(&vec![1e12; y.len()]);
        assert_eq!(solver.solve(ocp.qp()).status, QpStatus::Solved);
        assert!(gap(cold.primal(), solver.primal()) <= 1e-6);
        // A floor of 0 turns warm starts off.
        let mut off = RiccatiQp::with_options(
            ocp.qp(),
            &columns,
            RiccatiOptions {
                warm_start_floor: 0.0,
                ..RiccatiOptions::default()
            },
        )
        .unwrap();
        off.warm_start(&y);
        assert_eq!(off.solve(ocp.qp()).iterations, c.iterations);
    }

    /// The SQP's QPs along closed loops of approach A (6 s each): Riccati against Clarabel at
    /// tolerance 1e-11 with iterative refinement.
    #[test]
    fn agrees_with_clarabel_on_the_papers_first_ocp() {
        let top = top();
        // Faster than omega_max = 5 at the start: the speed slack of node 1 is active.
        let spinning = State::new(
            std::f64::consts::FRAC_PI_2,
            6.5,
            std::f64::consts::FRAC_PI_2,
            0.0,
        );
        let mut active = [0usize; 4];
        for (n, integrator, convention, x0) in [
            (10, Integrator::Euler, Convention::Absolute, top),
            (20, Integrator::Euler, Convention::Absolute, top),
            (30, Integrator::Euler, Convention::Absolute, top),
            (20, Integrator::Rk4, Convention::Absolute, top),
            (20, Integrator::Euler, Convention::Relative, top),
            (30, Integrator::Rk4, Convention::Relative, top),
            (20, Integrator::Euler, Convention::Absolute, spinning),
        ] {
            let s = paper_a(n, integrator, convention);
            let a = compare_closed_loop(&s, x0, 6.0);
            let name = format!(
                "N {n} {integrator:?} {convention:?} from {:?}",
                x0.as_slice()
            );
            check(&name, &a, x0 == spinning);
            for i in 0..4 {
                active[i] += a.active[i];
            }
        }
        // Input bounds, speeds, obstacles and slacks were all active in some QPs.
        assert!(active.iter().all(|&k| k > 0), "{active:?}");
    }

    /// Approach B's QPs (the terminal region a second-order cone) along closed loops (6 s each,
    /// the loop following Clarabel): Riccati against Clarabel at 1e-11. Clarabel reports reduced
    /// accuracy on most of them at that tolerance, so the statuses are not compared; the
    /// objectives are. B's elastic QPs have slacks at 1e6 per unit: as in approach A, the
    /// recursion loses the dual residual on some of those (Failed; the Auto backend repeats them
    /// with Clarabel).
    #[test]
    fn agrees_with_clarabel_on_approach_b() {
        // (N, eps, Q, most failed QPs in %, most interior-point iterations relative to
        // Clarabel's in %): the paper-Q loops spend most QPs in elastic mode, where the
        // recursion is slow (the Auto backend hands a QP to Clarabel after 50 iterations).
        for (n, eps, q, most_failed, most_iterations) in [
            (20, 0.01, 15.0, 1, 150),
            (10, 0.01, 1.0, 7, 300),
            (20, 0.1, 1.0, 7, 300),
        ] {
            let mut s = Settings {
                approach: Approach::B,
                horizon: n,
                epsilon: eps,
                q: [q, 0.0, q, 0.0],
                ..Settings::default()
            };
            s.solver.time_limit = 1e6;
            let a = compare_closed_loop(&s, top(), 6.0);
            let name = format!("B N {n} eps {eps} Q {q}");
            eprintln!("{name}: {a:?}");
            assert!(a.qps > 100, "{name}: {a:?}");
            // Within the reduced accuracy (1e-6 of 1/2 z'Pz, where a QP ends with an active cone's
            // iterate on its boundary): measured 5.8e-8, 1.1e-7, 4.0e-6.
            assert!(a.objective <= 1e-5, "{name}: {a:?}");
            assert!(
                a.riccati_failed * 100 <= most_failed * a.qps,
                "{name}: {a:?}"
            );
            assert!(
                a.riccati_iterations * 100 <= most_iterations * a.clarabel_iterations,
                "{name}: {a:?}"
            );
        }
    }

    /// The cone's kernels: the Nesterov-Todd scaling maps s and the multipliers to the same lam,
    /// the arrow solve inverts the Jordan product, and the step to the boundary lands on it.
    #[test]
    fn second_order_cone_kernels() {
        let s = [2.0, 0.3, -1.1, 0.4, 0.2];
        let y = [1.5, -0.9, 0.2, 0.1, -0.6];
        let mut c = SocBlock {
            lo: 0,
            dim: 5,
            stage: 0,
            ptr: vec![0; 6],
            ent: Vec::new(),
            val: Vec::new(),
            w: vec![0.0; 25],
            winv: vec![0.0; 25],
            w2: vec![0.0; 25],
            lam: vec![0.0; 5],
            d: vec![0.0; 5],
            u: vec![0.0; 5],
            v: vec![0.0; 5],
        };
        assert!(c.scale(&s, &y, false));
        let mut wiy = [0.0; 5];
        mat_vec(&c.winv, &y, &mut wiy);
        for i in 0..5 {
            close(wiy[i], c.lam[i], 1e-12);
            for j in 0..5 {
                let wwi: f64 = (0..5).map(|t| c.w[i * 5 + t] * c.winv[t * 5 + j]).sum();
                close(wwi, f64::from(u8::from(i == j)), 1e-12);
            }
        }
        let (mut x, mut back) = ([0.0; 5], [0.0; 5]);
        arrow_solve(&c.lam, &y, &mut x);
        jordan(&c.lam, &x, &mut back);
        for i in 0..5 {
            close(back[i], y[i], 1e-12);
        }
        let ds = [-3.0, 0.5, 0.5, 0.0, 1.0];
        let a = soc_step(&s, &ds);
        let at: Vec<f64> = s.iter().zip(&ds).map(|(u, d)| u + a * d).collect();
        close(soc_min_eig(&at), 0.0, 1e-12);
        assert!(soc_min_eig(&s) > 0.0);
        // A direction into the cone's interior: no boundary.
        assert_eq!(soc_step(&s, &[1.0, 0.0, 0.0, 0.0, 0.0]), f64::INFINITY);
        // Outside the cone: refused.
        assert!(!c.scale(&[1.0, 2.0, 0.0, 0.0, 0.0], &y, false));
    }

    #[test]
    fn newton_direction_solves_the_linearised_kkt() {
        let s = paper_a(3, Integrator::Euler, Convention::Absolute);
        let mut ocp = Ocp::new(&s);
        let x0 = State::new(1.5, 0.1, 1.4, -0.2);
        ocp.set_problem(x0, State::new(4.7, 0.0, 4.7, 0.0));
        let traj = crate::ocp::Trajectory {
            xs: vec![x0; 4],
            us: vec![arm_model::Input::new(0.3, -0.2); 3],
        };
        ocp.linearize(&traj);
        ocp.fill_qp(&traj, None);
        let qp = ocp.qp().clone();
        let mut r = RiccatiQp::new(&qp, &ocp.column_stages()).unwrap();
        // A random-ish interior point.
        for j in 0..qp.n() {
            r.z[j] = 0.1 * ((j * 7 % 5) as f64 - 2.0);
        }
        for i in 0..qp.m() {
            r.y[i] = 0.3 + 0.1 * ((i * 3 % 7) as f64);
            r.s[i] = if r.is_ineq[i] {
                0.5 + 0.1 * ((i * 5 % 3) as f64)
            } else {
                0.0
            };
            r.rc[i] = if r.is_ineq[i] {
                0.2 * (i % 4) as f64
            } else {
                0.0
            };
        }
        r.residuals(&qp, true);
        r.load_blocks(&qp);
        assert!(r.factor(&qp, None));
        r.direction();
        // P dz + A' dy + r_d = 0
        let n = qp.n();
        let mut e = r.rd.clone();
        for j in 0..n {
            for k in qp.p.colptr[j]..qp.p.colptr[j + 1] {
                let i = qp.p.rowval[k];
                e[i] += qp.p.nzval[k] * r.dz[j];
                if i != j {
                    e[j] += qp.p.nzval[k] * r.dz[i];
                }
            }
        }
        qp.a.add_transpose_times(&r.dy, &mut e);
        // Relative to the residual it cancels (the slack columns' holds rho = 1e6).
        let worst = e
            .iter()
            .zip(&r.rd)
            .fold(0.0f64, |m, (v, d)| m.max(v.abs() / (1.0 + d.abs())));
        let mut ad = vec![0.0; qp.m()];
        qp.a.add_times(&r.dz, &mut ad);
        let mut wp = 0.0f64;
        let mut wc = 0.0f64;
        for i in 0..qp.m() {
            if r.is_ineq[i] {
                wp = wp.max((ad[i] + r.ds[i] + r.rp[i]).abs());
                wc = wc.max((r.y[i] * r.ds[i] + r.s[i] * r.dy[i] + r.rc[i]).abs());
            } else {
                wp = wp.max((ad[i] + r.rp[i]).abs());
            }
        }
        assert!(
            worst < 1e-7 && wp < 1e-9 && wc < 1e-9,
            "dual {worst} primal {wp} comp {wc} {e:?}"
        );
    }
}
