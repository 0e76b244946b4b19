//! The stage recursion of each Newton system: the condensed stage Hessians (barrier weights,
//! private slacks eliminated), the backward Riccati factorisation, the backward and forward
//! vector passes, and one step of iterative refinement.

use super::cone::{arrow_solve, mat_vec};
use super::*;

/// `h[..nxd, ..nxd] += G' P G` (h with leading dimension `nz`; G: nx1 x nxd, P: nx1 x nx1,
/// column-major; `pg` scratch for P G). Plain loops: nalgebra's gemm packs its operands, which
/// costs more than these 4 x 6 products themselves; inlined so that a constant `nx1` unrolls.
#[inline(always)]
pub(super) fn add_gpg(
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

/// [`add_gpg`] for sizes known at compile time: P G in registers, the same sums in the same
/// order (so the same numbers).
#[inline(always)]
pub(super) fn add_gpg_fixed<const NX1: usize, const NXD: usize>(
    nz: usize,
    pm: &[f64],
    g: &[f64],
    h: &mut [f64],
) {
    let pm = &pm[..NX1 * NX1];
    let g = &g[..NX1 * NXD];
    let mut pg = [[0.0f64; NX1]; NXD];
    for (pgc, gc) in pg.iter_mut().zip(g.chunks_exact(NX1)) {
        for (pmc, &gt) in pm.chunks_exact(NX1).zip(gc) {
            for (o, &pv) in pgc.iter_mut().zip(pmc) {
                *o += pv * gt;
            }
        }
    }
    for (b, pgc) in pg.iter().enumerate() {
        for a in 0..=b {
            let gc = &g[a * NX1..(a + 1) * NX1];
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
pub(super) fn factor_tail(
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
pub(super) fn backward_stage(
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
pub(super) fn forward_stage(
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

impl RiccatiQp {
    /// Build the condensed stage Hessians for W = lambda / s (`unit = Some(c)`: W = I and P
    /// scaled by c) and run the matrix part of the
    /// backward recursion. False on a non-positive pivot or a non-finite number.
    pub(super) fn factor(&mut self, qp: &QpData, unit: Option<f64>) -> bool {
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
                if (st.nx1, nxd) == (4, 6) {
                    // The arm's stages: the constant sizes let the products unroll.
                    add_gpg_fixed::<4, 6>(
                        nz,
                        next.pm.as_slice(),
                        st.g.as_slice(),
                        st.h.as_mut_slice(),
                    );
                } else if st.nx1 == 4 {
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
    pub(super) fn direction(&mut self) {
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
    pub(super) fn refine(&mut self, qp: &QpData) {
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
}
