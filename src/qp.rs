//! Convex QP subproblems: the stage-wise QP the OCP fills ([`stage`]), its flat conic form
//! ([`flat`] flattens one into the other), the solver trait the SQP talks to, and a fixed-pattern
//! sparse matrix type. The Clarabel backend lives in [`clarabel_qp`], the stage-wise Riccati
//! interior-point backend in [`riccati`].
//!
//! ```text
//! minimise   1/2 z' P z + q' z
//! subject to b - A z in K,   K = Zero(m0) x Nonneg(m1) x SOC(n1) x SOC(n2) ...
//! ```
//! `P` is stored as its upper triangle. The sparsity patterns of `P` and `A` never change between
//! solves of one problem: only the values (`nzval`), `q` and `b` do. Structural zeros are kept as
//! explicit 0.0 entries so that every entry that can ever be nonzero has a slot.

pub mod clarabel_qp;
pub mod flat;
pub mod riccati;
pub mod stage;

pub use clarabel_qp::ClarabelQp;
pub use riccati::{RiccatiOptions, RiccatiQp, RiccatiWithFallback};

/// Compressed sparse column matrix with a fixed pattern.
#[derive(Debug, Clone, PartialEq)]
pub struct Csc {
    pub nrows: usize,
    pub ncols: usize,
    /// Column `j` holds entries `colptr[j]..colptr[j + 1]`.
    pub colptr: Vec<usize>,
    /// Row index of each entry, increasing within a column.
    pub rowval: Vec<usize>,
    pub nzval: Vec<f64>,
}

impl Csc {
    /// Pattern from (row, col) pairs (no duplicates), values zero. Also returns, for each input pair,
    /// its index into `nzval`, so that values can be written in the order the pairs were listed.
    pub fn from_pattern(
        nrows: usize,
        ncols: usize,
        entries: &[(usize, usize)],
    ) -> (Csc, Vec<usize>) {
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_by_key(|&i| (entries[i].1, entries[i].0));
        let mut colptr = vec![0usize; ncols + 1];
        let mut rowval = Vec::with_capacity(entries.len());
        let mut slot = vec![0usize; entries.len()];
        for (pos, &i) in order.iter().enumerate() {
            let (r, c) = entries[i];
            assert!(
                r < nrows && c < ncols,
                "entry ({r}, {c}) outside {nrows} x {ncols}"
            );
            if pos > 0 {
                let (pr, pc) = entries[order[pos - 1]];
                assert!((pr, pc) != (r, c), "duplicate entry ({r}, {c})");
            }
            colptr[c + 1] += 1;
            rowval.push(r);
            slot[i] = pos;
        }
        for c in 0..ncols {
            colptr[c + 1] += colptr[c];
        }
        let nnz = rowval.len();
        (
            Csc {
                nrows,
                ncols,
                colptr,
                rowval,
                nzval: vec![0.0; nnz],
            },
            slot,
        )
    }

    /// Dense matrix (tests, small problems), every entry kept in the pattern.
    pub fn from_dense(rows: &[&[f64]]) -> Csc {
        let nrows = rows.len();
        let ncols = rows.first().map_or(0, |r| r.len());
        let mut entries = Vec::new();
        let mut values = Vec::new();
        for (i, row) in rows.iter().enumerate() {
            assert_eq!(row.len(), ncols, "ragged dense matrix");
            for (j, &v) in row.iter().enumerate() {
                entries.push((i, j));
                values.push(v);
            }
        }
        let (mut m, slot) = Csc::from_pattern(nrows, ncols, &entries);
        for (k, &v) in values.iter().enumerate() {
            m.nzval[slot[k]] = v;
        }
        m
    }

    /// Upper triangle of a dense symmetric matrix, every upper entry kept in the pattern.
    pub fn upper_from_dense(rows: &[&[f64]]) -> Csc {
        let n = rows.len();
        let mut entries = Vec::new();
        let mut values = Vec::new();
        for (i, row) in rows.iter().enumerate() {
            for (j, &v) in row.iter().enumerate().skip(i) {
                entries.push((i, j));
                values.push(v);
            }
        }
        let (mut m, slot) = Csc::from_pattern(n, n, &entries);
        for (k, &v) in values.iter().enumerate() {
            m.nzval[slot[k]] = v;
        }
        m
    }

    pub fn nnz(&self) -> usize {
        self.nzval.len()
    }

    /// `out += self' * y` (transpose product, no allocation).
    pub fn add_transpose_times(&self, y: &[f64], out: &mut [f64]) {
        for j in 0..self.ncols {
            let mut acc = 0.0;
            for p in self.colptr[j]..self.colptr[j + 1] {
                acc += self.nzval[p] * y[self.rowval[p]];
            }
            out[j] += acc;
        }
    }

    /// `out += self * x` (no allocation).
    pub fn add_times(&self, x: &[f64], out: &mut [f64]) {
        for j in 0..self.ncols {
            for p in self.colptr[j]..self.colptr[j + 1] {
                out[self.rowval[p]] += self.nzval[p] * x[j];
            }
        }
    }

    /// Same dimensions and pattern (values may differ).
    pub fn same_pattern(&self, other: &Csc) -> bool {
        self.nrows == other.nrows
            && self.ncols == other.ncols
            && self.colptr == other.colptr
            && self.rowval == other.rowval
    }
}

/// One block of rows of `b - A z`, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cone {
    /// `b - A z = 0` on this many rows.
    Zero(usize),
    /// `b - A z >= 0` on this many rows.
    Nonneg(usize),
    /// `(b - A z)_0 >= |(b - A z)_{1..}|` on a block of this many rows (>= 2).
    Soc(usize),
}

impl Cone {
    pub fn rows(self) -> usize {
        match self {
            Cone::Zero(m) | Cone::Nonneg(m) | Cone::Soc(m) => m,
        }
    }
}

/// A QP in the form above.
#[derive(Debug, Clone, PartialEq)]
pub struct QpData {
    /// Upper triangle of the (positive semi-definite) Hessian, n x n.
    pub p: Csc,
    pub q: Vec<f64>,
    /// m x n.
    pub a: Csc,
    pub b: Vec<f64>,
    pub cones: Vec<Cone>,
}

impl QpData {
    pub fn n(&self) -> usize {
        self.q.len()
    }
    pub fn m(&self) -> usize {
        self.b.len()
    }
    /// Dimensions consistent (P square n x n, A m x n, cones cover m rows).
    pub fn check_dimensions(&self) -> Result<(), String> {
        let n = self.n();
        let m = self.m();
        if self.p.nrows != n || self.p.ncols != n {
            return Err(format!(
                "P is {} x {}, q has {n} entries",
                self.p.nrows, self.p.ncols
            ));
        }
        if self.a.nrows != m || self.a.ncols != n {
            return Err(format!(
                "A is {} x {}, expected {m} x {n}",
                self.a.nrows, self.a.ncols
            ));
        }
        let rows: usize = self.cones.iter().map(|c| c.rows()).sum();
        if rows != m {
            return Err(format!("cones cover {rows} rows, b has {m}"));
        }
        if self
            .cones
            .iter()
            .any(|c| matches!(c, Cone::Soc(k) if *k < 2))
        {
            return Err("a second-order cone needs >= 2 rows".into());
        }
        Ok(())
    }
}

/// How a QP solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the backend's full tolerances.
    Solved,
    /// Solved to the backend's reduced tolerances.
    ReducedAccuracy,
    /// Iteration/time limit, numerical error, or an infeasibility certificate (which the SQP's QPs
    /// can never legitimately produce: they are feasible by construction).
    Failed,
}

/// Result of one QP solve; the solution itself is read through [`QpSolver::primal`] and
/// [`QpSolver::dual`] so that nothing is allocated per solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QpOutcome {
    pub status: QpStatus,
    /// Backend iterations.
    pub iterations: u32,
}

/// A QP solver bound to one sparsity pattern: built once, then re-solved with new values.
pub trait QpSolver {
    /// Solve `qp`, whose pattern and cones must equal those the solver was built with (otherwise
    /// `Failed`).
    fn solve(&mut self, qp: &QpData) -> QpOutcome;
    /// Primal solution `z` of the last solve (length n).
    fn primal(&self) -> &[f64];
    /// Dual solution `y` of the last solve (length m), in the dual cone, with
    /// `P z + q + A' y = 0` at the optimum.
    fn dual(&self) -> &[f64];
    /// Ask the following solves for relative residuals, gap and complementarity within `tol`
    /// instead of the solver's own (tighter) defaults. A solver may ignore it (the default).
    fn set_accuracy(&mut self, _tol: f64) {}
    /// Start the next solve (that one only) from the multipliers `y` (length m) of a QP of the
    /// same pattern, e.g. the previous SQP iteration's. A solver may ignore it (the default).
    fn warm_start(&mut self, _y: &[f64]) {}
    /// Solves re-done by a fallback solver since construction, and their wall time [s]
    /// (diagnostics; a solver without a fallback has none).
    fn fallback_stats(&self) -> (u64, f64) {
        (0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_slots_follow_listing_order() {
        let entries = [(1, 1), (0, 0), (2, 0), (0, 1)];
        let (mut m, slot) = Csc::from_pattern(3, 2, &entries);
        assert_eq!(m.colptr, vec![0, 2, 4]);
        assert_eq!(m.rowval, vec![0, 2, 0, 1]);
        for (k, &s) in slot.iter().enumerate() {
            m.nzval[s] = k as f64 + 1.0;
        }
        // dense: [[2, 4], [0, 1], [3, 0]]
        let mut y = [0.0; 2];
        m.add_transpose_times(&[1.0, 10.0, 100.0], &mut y);
        assert_eq!(y, [302.0, 14.0]);
        let mut ax = [0.0; 3];
        m.add_times(&[1.0, 1.0], &mut ax);
        assert_eq!(ax, [6.0, 1.0, 3.0]);
    }

    #[test]
    #[should_panic(expected = "duplicate")]
    fn duplicate_entries_are_refused() {
        Csc::from_pattern(2, 2, &[(0, 0), (1, 1), (0, 0)]);
    }
}
