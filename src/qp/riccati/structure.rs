//! The stage-wise structure of a QP read from its sparsity pattern and [`StageColumn`]s, and
//! the allocation of every buffer a solve needs.

use super::*;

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
}
