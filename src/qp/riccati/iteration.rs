//! The interior-point iteration: residuals, the starting points, the step to the boundary,
//! Mehrotra's predictor-corrector loop, and the [`QpSolver`] interface.

use super::cone::{jordan, mat_vec, soc_min_eig, soc_step};
use super::*;

impl RiccatiQp {
    /// Residuals `r_d`, `r_p` at (z, y, s). With `scaled`, returns the largest of each relative
    /// to the magnitude of the terms making it up (per column / row); otherwise +inf for both
    /// (NaN if anything is not finite). Third: 1/2 z'Pz, the scale of the duality gap (the whole
    /// objective is dominated by the slack penalties (1e6 per unit) when a slack is positive,
    /// and a gap relative to it would leave the trajectory inexact).
    pub(super) fn residuals(&mut self, qp: &QpData, scaled: bool) -> (f64, f64, f64) {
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

    /// The QP has second-order cones (approach B).
    pub(super) fn has_cones(&self) -> bool {
        !self.socs.is_empty()
    }

    /// `s + alpha ds` and `y + alpha dy`, evaluated as the update will, strictly inside cone `c`.
    pub(super) fn cone_step_inside(&self, c: &SocBlock, alpha: f64) -> bool {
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
    pub(super) fn max_step(&self, ds: &[f64], dy: &[f64]) -> f64 {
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
    pub(super) fn load_blocks(&mut self, qp: &QpData) {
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

    pub(super) fn load_ok(&self, qp: &QpData) -> bool {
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
    pub(super) fn start(&mut self, qp: &QpData) -> bool {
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
    pub(super) fn warm_point(&mut self, qp: &QpData) -> bool {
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

    /// One run of at most `max_iter` iterations, from the warm start or from Mehrotra's.
    pub(super) fn run(&mut self, qp: &QpData, warm: bool, max_iter: u32) -> QpOutcome {
        let opts = RiccatiOptions {
            max_iter,
            ..self.options
        };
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
    pub(super) fn restore(&mut self, iterations: u32) -> QpOutcome {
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
        let budget = self.iteration_budget.unwrap_or(u32::MAX);
        let max_iter = self.options.max_iter;
        if warm {
            let first = self.run(qp, true, max_iter.min(budget));
            if first.status != QpStatus::Failed || first.iterations >= budget {
                return first;
            }
            let second = self.run(qp, false, max_iter.min(budget - first.iterations));
            return QpOutcome {
                status: second.status,
                iterations: first.iterations + second.iterations,
            };
        }
        self.run(qp, false, max_iter.min(budget))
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
