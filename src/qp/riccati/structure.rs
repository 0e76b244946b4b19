//! The solver's stages read from a [`StageQp`] and the places its flat form
//! ([`FlatQp`]) gives each block, and the allocation of every buffer a solve needs.

use super::*;

impl RiccatiQp {
    /// Read the stages of `sqp` (which must pass [`StageQp::check`]) and allocate everything
    /// for its flat form ([`FlatQp`], the layout every solve reads and writes).
    pub fn new(sqp: &StageQp) -> Result<RiccatiQp, NmpcError> {
        RiccatiQp::with_options(sqp, RiccatiOptions::default())
    }

    pub fn with_options(sqp: &StageQp, options: RiccatiOptions) -> Result<RiccatiQp, NmpcError> {
        sqp.check().map_err(setup)?;
        let flat = FlatQp::new(sqp);
        let (qp, l) = (flat.qp(), &flat.layout);
        let n = qp.n();
        let m = qp.m();
        let n_stages = sqp.n_stages();
        let last = n_stages - 1;
        // The stage of every column: x_k and u_k on stage k, a soft row's slack on its row's
        // stage (a private slack: it appears in that row's Nonneg rows and its own bound only),
        // the terminal slack on the last stage.
        let mut col_stage = vec![last; n];
        let mut is_state = vec![false; n];
        let mut private = vec![false; n];
        for (k, st) in sqp.stages.iter().enumerate() {
            for j in l.col_x[k]..l.col_x[k] + st.nx {
                col_stage[j] = k;
                is_state[j] = true;
            }
            col_stage[l.col_u[k]..l.col_u[k] + st.nu].fill(k);
            for (f, fam) in sqp.families.iter().enumerate() {
                if fam.soft {
                    let c = l.col_s[f][k];
                    col_stage[c..c + st.rows[f].rows()].fill(k);
                    private[c..c + st.rows[f].rows()].fill(true);
                }
            }
        }
        // Rows: the Zero rows (initial state, then each stage's dynamics), the Nonneg rows with
        // their stage, the terminal cone.
        let soc_lo = l.row_soc.unwrap_or(m);
        let mut is_ineq = vec![false; m];
        is_ineq[l.n_eq..soc_lo].fill(true);
        let mut dyn_block: Vec<Option<usize>> = vec![None; m];
        let mut ineq_stage = vec![0usize; m];
        for (k, st) in sqp.stages.iter().enumerate() {
            dyn_block[l.row_dyn[k]..l.row_dyn[k] + st.nx1()].fill(Some(k));
            ineq_stage[l.row_box[k]..l.row_box[k] + 2 * st.nu].fill(k);
            for f in 0..sqp.families.len() {
                let r = &st.rows[f];
                let rows: usize = r
                    .sides
                    .iter()
                    .map(|s| usize::from(s.lower()) + usize::from(s.upper()))
                    .sum();
                ineq_stage[l.row_fam[f][k]..l.row_fam[f][k] + rows].fill(k);
            }
        }
        for c in l.n_w..l.cols {
            ineq_stage[l.row_sl + (c - l.n_w)] = col_stage[c];
        }
        let soc_rows: Vec<(usize, usize)> = sqp
            .terminal
            .as_ref()
            .map(|t| (soc_lo, 1 + t.offset.len()))
            .into_iter()
            .collect();
        // Row-wise entries of the flat A: (col, nzval index).
        let a = &qp.a;
        let pm = &qp.p;
        let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); m];
        for j in 0..n {
            for p in a.colptr[j]..a.colptr[j + 1] {
                rows[a.rowval[p]].push((j, p));
            }
        }

        // Local orderings.
        let mut local = vec![0usize; n];
        let mut stages = Vec::with_capacity(n_stages);
        let mut unit_entries = Vec::new();
        for k in 0..n_stages {
            // States in order; the inputs in the dynamics (u_k, k < N) first, then the other
            // inputs (the terminal slack), then the private slacks.
            let st = &sqp.stages[k];
            let dynamic = |j: usize| k < last && (l.col_u[k]..l.col_u[k] + st.nu).contains(&j);
            let inputs: Vec<usize> = (0..n)
                .filter(|&j| col_stage[j] == k && !is_state[j])
                .collect();
            let mut cols: Vec<usize> = (l.col_x[k]..l.col_x[k] + st.nx).collect();
            let nx = cols.len();
            cols.extend(inputs.iter().filter(|&&j| dynamic(j)));
            let nd = cols.len() - nx;
            cols.extend(inputs.iter().filter(|&&j| !dynamic(j) && !private[j]));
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
        for r in 0..sqp.x0.len() {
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
                            if col_stage[j] == k + 1 {
                                dyn_rows[local[j]] = r;
                                unit_entries.push(p);
                            }
                        }
                    }
                }
                let mut entries = Vec::new();
                for (i, &r) in dyn_rows.iter().enumerate() {
                    for &(j, p) in &rows[r] {
                        if col_stage[j] == k {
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
            }
        }
        for j in 0..n {
            for p in pm.colptr[j]..pm.colptr[j + 1] {
                let i = pm.rowval[p];
                let st = &mut stages[col_stage[j]];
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
        // The terminal cone: on the last stage's states and the terminal slack.
        let mut socs = Vec::with_capacity(soc_rows.len());
        for &(lo, dim) in &soc_rows {
            let mut ptr = vec![0usize];
            let mut ent = Vec::new();
            for r in lo..lo + dim {
                for &(j, p) in &rows[r] {
                    ent.push((j, local[j], p));
                }
                ptr.push(ent.len());
            }
            socs.push(SocBlock {
                lo,
                dim,
                stage: last,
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
            iteration_budget: None,
            warm_y: vec![0.0; m],
            warm: false,
            socs,
            degree,
        })
    }
}
