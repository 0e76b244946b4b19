//! Hessian strategies of the step's QP: Gauss-Newton, the exact Lagrangian Hessian projected on
//! the PSD cone per stage, or convexified by a Riccati sweep (with curvature along active rows
//! and mirrored input blocks), and the original QP's multipliers from the convexified one's.

use arm_model::{Link, Obstacle, circle_clearance_hessian};

use super::*;

/// Floor of the Riccati input block's eigenvalues in the convexification, relative to 2 min(r).
pub(super) const RICCATI_FLOOR: f64 = 1e-2;

/// A QP multiplier above this marks its row active for [`Ocp::augment_active`].
pub(super) const ACTIVE_DUAL: f64 = 1e-6;
/// Curvature [`Ocp::augment_active`] adds along an active row, per unit of the row's value
/// squared: stiff enough to hold the active set, soft enough not to slow the SQP's steps.
pub(super) const ACTIVE_CURVATURE: f64 = 1e4;
/// The most negative input-block eigenvalue the Riccati convexification mirrors, relative to
/// 2 max(r); beyond it (far from feasibility, with huge multipliers) Gauss-Newton is safer.
pub(super) const MIRROR_LIMIT: f64 = 1e2;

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
    /// As `ActiveRows`, plus the terminal cone's curvature ([`Ocp::add_cone_curvature`]).
    TerminalCone,
    /// As `Mirrored`, plus the terminal cone's curvature.
    MirroredCone,
}

impl Curvature {
    /// The QP's P and q carry the Riccati convexification: its multipliers need
    /// [`Ocp::original_duals`].
    pub(crate) fn convexified(self) -> bool {
        matches!(
            self,
            Curvature::Exact
                | Curvature::ActiveRows
                | Curvature::Mirrored
                | Curvature::TerminalCone
                | Curvature::MirroredCone
        )
    }
}

/// Fractions of the terminal cone's curvature tried in turn ([`Ocp::add_cone_curvature`]).
pub(super) const CONE_FRACTIONS: [f64; 5] = [0.125, 0.5, 1.0, 4.0, 16.0];

/// Smallest eigenvalue of a symmetric 2 x 2 matrix.
pub(super) fn min_eigenvalue(m: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
    0.5 * (a + d) - (0.25 * (a - d) * (a - d) + b * b).sqrt()
}

/// Relative step of the central differences of the analytic first derivatives (the obstacle
/// rows' curvature).
pub(super) const FD_STEP: f64 = 1e-5;

/// Nearest positive semi-definite matrix (eigenvalues clipped at 0) of the leading m x m block.
pub(super) fn project_psd(h: &Matrix6<f64>, m: usize) -> Matrix6<f64> {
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

impl Ocp {
    /// Second derivatives of the constraint terms of the Lagrangian `J + y' g(w)` in stage k's
    /// block (x_k, u_k): `-sum_i y_i d2 F_i` of the dynamics row block k ([`model::step_hessian`])
    /// and `-mu_j d2 c_j` of the obstacle rows at node k ([`circle_clearance_hessian`]), analytic
    /// (central differences of the rows' gradients where a link touches a core).
    pub(super) fn lagrangian_curvature(
        &mut self,
        traj: &Trajectory,
        y: &[f64],
        k: usize,
    ) -> Matrix6<f64> {
        let l = self.lay;
        let n = l.horizon;
        let s = &self.s;
        let mut h = Matrix6::<f64>::zeros();
        let x = traj.xs[k];
        if k < n {
            let r = self.flat.layout.dyn_row(k, 0);
            let yk = nalgebra::Vector4::from_column_slice(&y[r..r + 4]);
            if yk.iter().any(|v| *v != 0.0) {
                // g = x_(k+1) - F: the dynamics enter with a minus sign.
                h -= model::step_hessian(&s.arm, s.integrator, &x, &traj.us[k], s.dt, &yk);
            }
        }
        if l.sc && k >= 1 && l.n_ob > 0 {
            let base = self.flat.layout.fam_row(OBSTACLE, k, 0);
            // Row j's clearance Hessian in (theta1, theta2): link 1 to each circle, then link 2,
            // the circles where they are at node k.
            let t = k as f64 * s.dt;
            let nc = s.obstacles.len();
            let pair_hessian = |j: usize| {
                let (i, link) = if j < nc {
                    (j, Link::Link1)
                } else {
                    (j - nc, Link::Link2)
                };
                let c = &s.obstacles[i];
                let moved = s.obstacle_velocities.get(i).map(|v| c.translated(&(v * t)));
                circle_clearance_hessian(&s.arm, &x, moved.as_ref().unwrap_or(c), link)
            };
            let mut kinked = false;
            for j in 0..l.n_ob {
                let mu = y[base + j];
                if mu == 0.0 {
                    continue;
                }
                // g = -c - s: the rows enter with -mu.
                match pair_hessian(j) {
                    Some(hc) => {
                        for (a, ia) in [0usize, 2].into_iter().enumerate() {
                            for (b, ib) in [0usize, 2].into_iter().enumerate() {
                                h[(ia, ib)] -= mu * hc[(a, b)];
                            }
                        }
                    }
                    None => kinked = true,
                }
            }
            // A link through a core (the gradient's kink): central differences of the analytic
            // gradients for those rows.
            if kinked {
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
                        if pair_hessian(j).is_some() {
                            continue;
                        }
                        // Column ia of d2 c_j (rows theta1, theta2).
                        let mu = y[base + j];
                        h[(0, ia)] -= mu * (gp[0] - c.gradient[0]) / (2.0 * step);
                        h[(2, ia)] -= mu * (gp[1] - c.gradient[2]) / (2.0 * step);
                    }
                }
            }
        }
        (h + h.transpose()) * 0.5
    }

    /// A slack was positive at the last QP: the multiplier of its bound row (`rho - y` of its
    /// constraint's) is below half the slack's penalty.
    pub(crate) fn slack_was_positive(&self, y: &[f64]) -> bool {
        let fl = &self.flat.layout;
        let terminal = fl.terminal_slack_bound_row();
        fl.all_slack_bound_rows().any(|r| {
            let rho = if Some(r) == terminal {
                self.s.solver.terminal_penalty
            } else {
                self.s.solver.slack_penalty
            };
            y[r] < 0.5 * rho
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
    pub(super) fn augment_active(&mut self, y: &[f64]) -> bool {
        let l = self.lay;
        let n = l.horizon;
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
        let fl = &self.flat.layout;
        for k in 0..n {
            for j in 0..2 {
                let (hi, lo) = fl.box_rows(k, j);
                let mut e = Vector6::zeros();
                e[4 + j] = 1.0;
                if y[hi] > ACTIVE_DUAL {
                    add(aug, rows, hi, k, e);
                }
                if y[lo] > ACTIVE_DUAL {
                    add(aug, rows, lo, k, -e);
                }
            }
        }
        if l.sc {
            let rho_half = 0.5 * s.solver.slack_penalty;
            let active = |v: f64| v > ACTIVE_DUAL && v < rho_half;
            for k in 1..=n {
                for i in 0..2 {
                    let (hi, lo) = fl.fam_rows_both(SPEED, k, i);
                    let mut e = Vector6::zeros();
                    e[2 * i + 1] = 1.0;
                    if active(y[hi]) {
                        add(aug, rows, hi, k, e);
                    }
                    if active(y[lo]) {
                        add(aug, rows, lo, k, -e);
                    }
                }
                for j in 0..l.n_ob {
                    let o = &self.obs[(k - 1) * l.n_ob + j];
                    let row = fl.fam_row(OBSTACLE, k, j);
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
                    let row = fl.fam_row(SWEPT, k, j);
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
    /// 3. plus the terminal cone's curvature ([`Ocp::sweep_with_cone`],
    ///    [`Curvature::TerminalCone`]), which approach B's plans pressed against their terminal
    ///    region need;
    /// 4. without it, but where an input block is still indefinite by less than `MIRROR_LIMIT`
    ///    times the input weight, that block with its eigenvalues mirrored (`|lambda|`, at least
    ///    the floor: [`Curvature::Mirrored`]), a change of this stage's model only, as in acados'
    ///    `MIRROR` regularisation applied to the reduced Hessian; then mirrored with the cone's
    ///    curvature ([`Curvature::MirroredCone`]);
    /// 5. else [`Curvature::GaussNewton`] for this QP (the caller then replaces the blocks).
    ///
    /// In elastic mode (a slack positive at the last QP) only 1 and, where `elastic_cone`, 3
    /// (with the active rows' curvature) are tried: there the multipliers sit at the penalties
    /// and the active set moves from one QP to the next, where the active rows' curvature alone
    /// and the mirrored blocks mislead the SQP.
    ///
    /// On success `qp.q` gains the convexification's linear terms. The active rows' and the
    /// cone's proximal curvature stays out of `blocks`, the model of the predicted reduction: on
    /// a row that stays active it is constant.
    pub(super) fn convexify(&mut self, traj: &Trajectory, y: &[f64]) -> Curvature {
        let n = self.lay.horizon;
        let floor = RICCATI_FLOOR * (2.0 * self.s.r[0]).min(2.0 * self.s.r[1]);
        let mirror_limit = MIRROR_LIMIT * (2.0 * self.s.r[0]).max(2.0 * self.s.r[1]);
        self.aug.iter_mut().for_each(|a| *a = Matrix6::zeros());
        let curvature = if self.riccati_sweep(floor, None) {
            Curvature::Exact
        } else {
            let active = self.augment_active(y);
            let elastic = self.slack_was_positive(y);
            if !elastic && active && self.riccati_sweep(floor, None) {
                Curvature::ActiveRows
            } else if (!elastic || self.elastic_cone) && self.sweep_with_cone(traj, y, floor, None)
            {
                Curvature::TerminalCone
            } else if elastic {
                return Curvature::GaussNewton;
            } else if self.riccati_sweep(floor, Some(mirror_limit)) {
                Curvature::Mirrored
            } else if self.sweep_with_cone(traj, y, floor, Some(mirror_limit)) {
                Curvature::MirroredCone
            } else {
                return Curvature::GaussNewton;
            }
        };
        for k in 0..n {
            let mut g = Matrix4x6::<f64>::zeros();
            g.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.fx[k]);
            g.fixed_view_mut::<4, 2>(0, 4).copy_from(&self.fu[k]);
            let c = self.f[k] - traj.xs[k + 1];
            let gq = g.transpose() * (self.ric[k + 1] * c);
            for i in 0..4 {
                self.sqp.stages[k].grad[i] += gq[i];
            }
            for j in 0..2 {
                self.sqp.stages[k].grad[4 + j] += gq[4 + j];
            }
        }
        curvature
    }

    /// The stage blocks as [`Ocp::fill_qp`] first wrote them (exact, regularised).
    fn restore_exact_blocks(&mut self) {
        let n = self.lay.horizon;
        let reg = self.s.solver.regularization;
        for k in 0..=n {
            let m = if k < n { 6 } else { 4 };
            let mut h = self.exact_blocks[k];
            for a in 0..m {
                h[(a, a)] += reg;
            }
            self.blocks[k] = h;
        }
    }

    /// Add the terminal cone's curvature `mu / |e_N| (I - n n')` (`n = e_N / |e_N|`, `mu` its
    /// multiplier at the last QP) to the terminal stage's proximal block `aug[N]`: the cone is
    /// kept exactly in the QP, but where the dynamics' curvature (weighted by the large
    /// multipliers of a plan pressed against the terminal region) makes the reduced Hessian
    /// indefinite, the cone's convexity is what makes the Lagrangian's positive along it. The
    /// term vanishes with the step, so the SQP's fixed points stay the OCP's KKT points. Returns
    /// whether there was any.
    pub(super) fn add_cone_curvature(
        &mut self,
        traj: &Trajectory,
        y: &[f64],
        fraction: f64,
    ) -> bool {
        let n = self.lay.horizon;
        let Some(soc) = self.flat.layout.row_soc else {
            return false;
        };
        let mu = y[soc];
        let e = traj.xs[n] - self.x_target;
        let r = e.norm();
        if !(mu > 0.0 && r > 0.0 && mu.is_finite()) {
            return false;
        }
        let dir = e / r;
        let c = (Matrix4::<f64>::identity() - dir * dir.transpose()) * (fraction * mu / r);
        let mut block = self.aug[n].fixed_view_mut::<4, 4>(0, 0);
        block += c;
        true
    }

    /// [`Ocp::riccati_sweep`] with the terminal cone's curvature added to `aug[N]`, by the first
    /// of [`CONE_FRACTIONS`] that succeeds (a smaller fraction converges faster: the QP holds the
    /// cone exactly, so its curvature in the Hessian is counted twice). Each try starts from the
    /// exact blocks (a failed sweep may have mirrored some); on failure `aug[N]` is as before.
    fn sweep_with_cone(
        &mut self,
        traj: &Trajectory,
        y: &[f64],
        floor: f64,
        mirror: Option<f64>,
    ) -> bool {
        let n = self.lay.horizon;
        if self.flat.layout.row_soc.is_none() || !self.cone_curvature {
            return false;
        }
        let aug_n = self.aug[n];
        for fraction in CONE_FRACTIONS {
            self.restore_exact_blocks();
            self.aug[n] = aug_n;
            if !self.add_cone_curvature(traj, y, fraction) {
                return false;
            }
            if self.riccati_sweep(floor, mirror) {
                return true;
            }
        }
        self.restore_exact_blocks();
        self.aug[n] = aug_n;
        false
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
    pub(super) fn riccati_sweep(&mut self, floor: f64, mirror: Option<f64>) -> bool {
        let n = self.lay.horizon;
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

    /// Turn the multipliers `y` of a convexified QP, whose step was `d`, into those of the
    /// original QP (no-op otherwise): `y_x0 -= P_0 d_x0`, `y_dyn(k) -= P_(k+1) d_x(k+1)`, and on each
    /// row of [`Ocp::augment_active`] `y_row += gamma a' d`.
    pub(crate) fn original_duals(&self, d: &[f64], y: &mut [f64]) {
        if !self.curvature.convexified() {
            return;
        }
        let l = &self.lay;
        if matches!(
            self.curvature,
            Curvature::ActiveRows
                | Curvature::Mirrored
                | Curvature::TerminalCone
                | Curvature::MirroredCone
        ) {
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
        for k in 0..=l.horizon {
            let dx = State::from_column_slice(&d[l.cx(k, 0)..l.cx(k, 0) + 4]);
            let shift = self.ric[k] * dx;
            let row = if k == 0 {
                0
            } else {
                self.flat.layout.dyn_row(k - 1, 0)
            };
            for i in 0..4 {
                y[row + i] -= shift[i];
            }
        }
    }
}
