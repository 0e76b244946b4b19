//! A structure-exploiting primal-dual interior-point backend of [`QpSolver`] for the stage-wise
//! QP ([`StageQp`]): Mehrotra predictor-corrector, each Newton system solved by a Riccati
//! recursion over the stages, so a solve costs O(N). It iterates on the QP's flat form
//! ([`FlatQp`], the layout of the SQP's steps and multipliers), whose blocks it knows stage by
//! stage from the [`StageQp`] it is built from.
//!
//! ```text
//! stage k:  z_k = (x_k, v_k, s_k)   states, inputs (u_k first, then the terminal slack),
//!                                   the soft rows' slacks
//! Zero rows:    x_0 = x0,  x_(k+1) - A_k x_k - B_k u_k = c_k
//! Nonneg rows:  input boxes, the families' rows, the slacks' bounds (each on one stage)
//! P:            block diagonal by stage
//! Newton step:  H_k = P_k + G_k' W G_k (inequality rows condensed, W = lambda / s), private
//!               slacks eliminated from H_k (D = P_ss + sum W c^2, cancellation-free form), then
//!               M_k = H_k + [A B]' P_(k+1) [A B],  L L' = M_vv,  Y = L^-1 M_vx,  P_k = M_xx - Y'Y
//! ```
//! A soft row's slack is private to its rows (Nonneg rows only, no Hessian entry but its
//! diagonal, one per row): eliminating it before the recursion keeps the input block at the true
//! inputs and, with a positive slack whose rows' W spans 1e20, avoids the cancellation in
//! `M_xx - Y'Y` that would otherwise lose the dual residual.
//!
//! The start is Mehrotra's (the Newton system with W = I and a scaled objective, shifted into the
//! orthant), or, when the caller passes the multipliers of the previous QP of the same pattern
//! ([`QpSolver::warm_start`]: the SQP's last iteration), z = 0 with those multipliers and the
//! slacks `b` floored at 1e-8 (a warm run that fails is repeated from Mehrotra's start); late
//! iterations refine each direction once; the end game relaxes the fraction to the boundary; and
//! an iterate within 100 times the gap tolerance is kept, so that a nearly degenerate QP whose
//! factorisation breaks down before the full tolerance still returns it.
//! Everything is allocated by [`RiccatiQp::new`], which returns an error for a [`StageQp`] that
//! fails [`StageQp::check`] (the caller then uses Clarabel). The step's
//! equality residuals are part of the Newton system (infeasible start), the multipliers of the
//! Zero rows come out of the recursion as minus the cost-to-go gradients.

use nalgebra::{DMatrix, DVector};

use super::flat::FlatQp;
use super::stage::StageQp;
use super::{Cone, Csc, QpData, QpOutcome, QpSolver, QpStatus};
use crate::error::NmpcError;

mod cone;
mod fallback;
mod iteration;
mod recursion;
mod structure;
#[cfg(test)]
mod tests;

use cone::SocBlock;
pub use fallback::RiccatiWithFallback;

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
    /// Exponent e of the start problem's objective scale c = max(1, |q|_inf, |P|_inf)^-e, which
    /// balances the start between the cost's and the constraints' scales.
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
    /// Iterations of one solve (its warm run and Mehrotra's repeat together) after which it stops,
    /// for a caller that re-solves every QP needing more (None: only `max_iter` per run).
    iteration_budget: Option<u32>,
    /// Multipliers for the next solve's warm start, and whether it is requested.
    warm_y: Vec<f64>,
    warm: bool,
    /// The second-order cones, and the cones' degree (Nonneg rows + cones).
    socs: Vec<SocBlock>,
    degree: usize,
}

/// Default of [`RiccatiOptions::warm_start_floor`]: small enough to keep the previous QP's active
/// set, large enough to stay clear of the barrier's breakdown.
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

/// The largest `|r_i| / (1 + scale_i)`, NaN as `f64::max` and a NaN test on each quotient
/// leave it (a NaN quotient makes it NaN, a later number replaces that). The division is
/// skipped where the quotient is certainly below the running maximum.
pub(super) fn max_scaled(r: &[f64], scale: &[f64]) -> f64 {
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

pub(super) fn setup(msg: String) -> NmpcError {
    NmpcError::Setup(format!("Riccati QP: {msg}"))
}
