//! The stage-wise QP, the contract between the OCP and its QP solvers (in the spirit of acados'
//! `ocp_qp`): every block belongs to one stage, nothing is addressed by a global offset.
//!
//! ```text
//! minimise  sum_k 1/2 z_k' H_k z_k + g_k' z_k + sum_f rho_f sum(s_f) + rho_t t,   z_k = (x_k, u_k)
//! s.t.      x_0 = x0
//!           x_(k+1) = A_k x_k + B_k u_k + c_k                          k = 0..n_stages-2
//!           lbu_k <= u_k <= ubu_k
//!           lo_k <= C_k x_k + D_k u_k <= hi_k                          rows of a hard family
//!           lo_k - s <= C_k x_k + D_k u_k <= hi_k + s,  s >= 0         rows of a soft family
//!           |x_N + e| <= radius + t,  t >= 0                           terminal cone (optional)
//! ```
//! `H_k = [[Q_k, S_k'], [S_k, R_k]]` (only its upper triangle is read), `g_k = (q_k, r_k)`, each
//! soft row has its own slack, penalised by its family's `rho_f`. The last stage has no inputs
//! and no dynamics. The rows of a family keep a fixed sparsity pattern and a fixed set of sides
//! (lower, upper or both), so that a solver built once is re-solved with new values only.
//! [`super::flat::FlatQp`] flattens it into the conic form of [`super::QpData`].

use nalgebra::{DMatrix, DVector};

/// Which bounds a row has (fixed with the pattern).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sides {
    Lower,
    Upper,
    Both,
}

impl Sides {
    pub fn lower(self) -> bool {
        matches!(self, Sides::Lower | Sides::Both)
    }
    pub fn upper(self) -> bool {
        matches!(self, Sides::Upper | Sides::Both)
    }
}

/// A family of constraint rows across the stages (obstacles, speeds, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    /// Soft rows (each with a slack) or hard ones.
    pub soft: bool,
    /// l1 penalty per unit of slack (soft families).
    pub penalty: f64,
}

/// One stage's rows of one family, `lo <= C x_k + D u_k <= hi`, row-wise sparse with a fixed
/// pattern: row i's entries are `ptr[i]..ptr[i + 1]` of `col` (local column: `x_k[col]` for
/// `col < nx`, else `u_k[col - nx]`) and `val`.
#[derive(Debug, Clone, PartialEq)]
pub struct StageRows {
    pub ptr: Vec<usize>,
    pub col: Vec<usize>,
    pub val: Vec<f64>,
    pub sides: Vec<Sides>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl StageRows {
    /// No rows.
    pub fn empty() -> StageRows {
        StageRows::new(&[], &[])
    }

    /// Rows with the given sides and local columns (values zero).
    pub fn new(sides: &[Sides], cols: &[&[usize]]) -> StageRows {
        assert_eq!(sides.len(), cols.len(), "one column list per row");
        let mut ptr = vec![0];
        let mut col = Vec::new();
        for c in cols {
            col.extend_from_slice(c);
            ptr.push(col.len());
        }
        StageRows {
            ptr,
            val: vec![0.0; col.len()],
            col,
            sides: sides.to_vec(),
            lo: vec![0.0; sides.len()],
            hi: vec![0.0; sides.len()],
        }
    }

    pub fn rows(&self) -> usize {
        self.sides.len()
    }

    /// Entries `(local column, value)` of row `i`.
    pub fn row(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.ptr[i]..self.ptr[i + 1];
        self.col[r.clone()]
            .iter()
            .copied()
            .zip(self.val[r].iter().copied())
    }
}

/// One stage k.
#[derive(Debug, Clone, PartialEq)]
pub struct QpStage {
    pub nx: usize,
    pub nu: usize,
    /// Dynamics to the next stage: A (nx1 x nx), B (nx1 x nu), c (nx1); empty on the last stage.
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DVector<f64>,
    /// Cost Hessian `[[Q, S'], [S, R]]` ((nx + nu) square, upper triangle read) and gradient
    /// `(q, r)`.
    pub hess: DMatrix<f64>,
    pub grad: DVector<f64>,
    /// Box bounds of every input.
    pub lbu: DVector<f64>,
    pub ubu: DVector<f64>,
    /// The stage's rows of each family of [`StageQp::families`], in that order.
    pub rows: Vec<StageRows>,
}

impl QpStage {
    /// A stage with zero data: `nx1` states on the next stage (0 on the last stage).
    pub fn zeros(nx: usize, nu: usize, nx1: usize, rows: Vec<StageRows>) -> QpStage {
        QpStage {
            nx,
            nu,
            a: DMatrix::zeros(nx1, nx),
            b: DMatrix::zeros(nx1, nu),
            c: DVector::zeros(nx1),
            hess: DMatrix::zeros(nx + nu, nx + nu),
            grad: DVector::zeros(nx + nu),
            lbu: DVector::zeros(nu),
            ubu: DVector::zeros(nu),
            rows,
        }
    }

    /// States of the next stage.
    pub fn nx1(&self) -> usize {
        self.c.len()
    }
}

/// The terminal cone `|x_N + offset| <= radius + t`, `t >= 0` penalised by `penalty`.
#[derive(Debug, Clone, PartialEq)]
pub struct TerminalCone {
    pub radius: f64,
    pub offset: DVector<f64>,
    pub penalty: f64,
}

/// The QP: `n_stages` stages (the horizon N has N + 1 of them), the initial state, the
/// families of rows and the optional terminal cone.
#[derive(Debug, Clone, PartialEq)]
pub struct StageQp {
    pub stages: Vec<QpStage>,
    pub x0: DVector<f64>,
    pub families: Vec<Family>,
    pub terminal: Option<TerminalCone>,
}

impl StageQp {
    pub fn n_stages(&self) -> usize {
        self.stages.len()
    }

    /// Consistent sizes: dynamics chain the stages, every stage has one `StageRows` per family,
    /// the last stage has no dynamics, row patterns stay inside their stage.
    pub fn check(&self) -> Result<(), String> {
        let n = self.n_stages();
        if n == 0 {
            return Err("no stages".into());
        }
        if self.x0.len() != self.stages[0].nx {
            return Err(format!(
                "x0 has {} entries, stage 0 {} states",
                self.x0.len(),
                self.stages[0].nx
            ));
        }
        for (k, st) in self.stages.iter().enumerate() {
            let nx1 = if k + 1 < n { self.stages[k + 1].nx } else { 0 };
            let nz = st.nx + st.nu;
            if st.a.shape() != (nx1, st.nx) || st.b.shape() != (nx1, st.nu) || st.nx1() != nx1 {
                return Err(format!("stage {k}: dynamics do not map to the next stage"));
            }
            if st.hess.shape() != (nz, nz) || st.grad.len() != nz {
                return Err(format!("stage {k}: cost blocks are not (nx + nu) square"));
            }
            if st.lbu.len() != st.nu || st.ubu.len() != st.nu {
                return Err(format!("stage {k}: input bounds"));
            }
            if st.rows.len() != self.families.len() {
                return Err(format!("stage {k}: one row block per family"));
            }
            for r in &st.rows {
                let m = r.rows();
                if r.ptr.len() != m + 1
                    || r.lo.len() != m
                    || r.hi.len() != m
                    || r.col.len() != r.val.len()
                    || r.ptr[m] != r.col.len()
                    || r.col.iter().any(|&c| c >= nz)
                {
                    return Err(format!("stage {k}: inconsistent rows"));
                }
            }
        }
        if let Some(t) = &self.terminal
            && t.offset.len() != self.stages[n - 1].nx
        {
            return Err("terminal cone: offset is not the last stage's state size".into());
        }
        Ok(())
    }
}
