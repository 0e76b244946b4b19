//! The Clarabel adapter of the stage-wise QP: [`StageQp`] flattened into the conic form of
//! [`QpData`] (one global CSC, one offset per block). The offsets live here and only here.
//!
//! ```text
//! columns: x_0..x_N, u_0..u_(N-1), slacks (soft families in order, stage by stage), t
//! rows:    Zero    x_0 = x0; x_(k+1) - A_k x_k - B_k u_k = c_k
//!          Nonneg  input boxes (per stage and input: u <= ubu, -u <= -lbu);
//!                  families in order (per stage and row: upper side, then lower side, each
//!                  with -s on soft rows); the slacks' bounds -s <= 0 (in column order)
//!          SOC     (radius + t, x_N + offset)
//! ```
//! P holds each stage's upper triangle, zeros included, and an explicit zero on each slack's
//! diagonal; A holds every entry of A_k and B_k, zeros included.

use std::ops::Range;

use super::stage::{Sides, StageQp};
use super::{Cone, Csc, QpData};

/// Where each block of a [`StageQp`] sits in the flat QP.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatLayout {
    /// First column of each stage's states and of its inputs.
    pub col_x: Vec<usize>,
    pub col_u: Vec<usize>,
    /// First slack column of family f on stage k: `col_s[f][k]`.
    pub col_s: Vec<Vec<usize>>,
    /// The terminal slack's column.
    pub col_t: Option<usize>,
    pub cols: usize,
    /// First dynamics row of stage k (k = 0..N-1) and first input-box row of stage k.
    pub row_dyn: Vec<usize>,
    pub row_box: Vec<usize>,
    /// First row of family f on stage k (`row_fam[f][k]`), each stage row taking one flat row
    /// per side.
    pub row_fam: Vec<Vec<usize>>,
    /// First slack-bound row (one per slack column, in column order) and the cone's first row.
    pub row_sl: usize,
    pub row_soc: Option<usize>,
    pub rows: usize,
    /// Columns of the trajectory (states and inputs), before the slacks.
    pub n_w: usize,
    /// Rows of the Zero cone (initial state and dynamics).
    pub n_eq: usize,
}

impl FlatLayout {
    pub fn new(sqp: &StageQp) -> FlatLayout {
        let n = sqp.n_stages();
        let mut col = 0;
        let mut col_x = Vec::with_capacity(n);
        for st in &sqp.stages {
            col_x.push(col);
            col += st.nx;
        }
        let mut col_u = Vec::with_capacity(n);
        for st in &sqp.stages {
            col_u.push(col);
            col += st.nu;
        }
        let n_w = col;
        let mut col_s = Vec::with_capacity(sqp.families.len());
        for (f, fam) in sqp.families.iter().enumerate() {
            let mut v = Vec::with_capacity(n);
            for st in &sqp.stages {
                v.push(col);
                if fam.soft {
                    col += st.rows[f].rows();
                }
            }
            col_s.push(v);
        }
        let col_t = sqp.terminal.as_ref().map(|_| {
            col += 1;
            col - 1
        });
        let cols = col;
        let mut row = sqp.stages[0].nx;
        let mut row_dyn = Vec::with_capacity(n);
        for st in &sqp.stages {
            row_dyn.push(row);
            row += st.nx1();
        }
        let n_eq = row;
        let mut row_box = Vec::with_capacity(n);
        for st in &sqp.stages {
            row_box.push(row);
            row += 2 * st.nu;
        }
        let mut row_fam = Vec::with_capacity(sqp.families.len());
        for f in 0..sqp.families.len() {
            let mut v = Vec::with_capacity(n);
            for st in &sqp.stages {
                v.push(row);
                let r = &st.rows[f];
                row += r
                    .sides
                    .iter()
                    .map(|s| usize::from(s.lower()) + usize::from(s.upper()))
                    .sum::<usize>();
            }
            row_fam.push(v);
        }
        let row_sl = row;
        row += cols - n_w;
        let row_soc = sqp.terminal.as_ref().map(|_| row);
        if sqp.terminal.is_some() {
            row += 1 + sqp.stages[n - 1].nx;
        }
        FlatLayout {
            col_x,
            col_u,
            col_s,
            col_t,
            cols,
            row_dyn,
            row_box,
            row_fam,
            row_sl,
            row_soc,
            rows: row,
            n_w,
            n_eq,
        }
    }
}

impl FlatLayout {
    /// The flat row of state i of x_(k+1) in stage k's dynamics (k < N).
    pub fn dyn_row(&self, k: usize, i: usize) -> usize {
        self.row_dyn[k] + i
    }

    /// The flat rows of the dynamics of every stage.
    pub fn dyn_rows(&self) -> Range<usize> {
        self.row_dyn[0]..self.n_eq
    }

    /// The flat rows of the upper and the lower bound of input j on stage k.
    pub fn box_rows(&self, k: usize, j: usize) -> (usize, usize) {
        let r = self.row_box[k] + 2 * j;
        (r, r + 1)
    }

    /// The flat rows of the input boxes of every stage.
    pub fn all_box_rows(&self) -> Range<usize> {
        self.n_eq..self.row_fam.first().map_or(self.row_sl, |f| f[0])
    }

    /// The flat row of row i of family f on stage k, for a family of one-sided rows.
    pub fn fam_row(&self, f: usize, k: usize, i: usize) -> usize {
        self.row_fam[f][k] + i
    }

    /// The flat rows of the upper and the lower side of two-sided row i of family f on stage k.
    pub fn fam_rows_both(&self, f: usize, k: usize, i: usize) -> (usize, usize) {
        let r = self.row_fam[f][k] + 2 * i;
        (r, r + 1)
    }

    /// The flat rows of family f over every stage.
    pub fn family_rows(&self, f: usize) -> Range<usize> {
        let end = self.row_fam.get(f + 1).map_or(self.row_sl, |g| g[0]);
        self.row_fam[f][0]..end
    }

    /// The bound row (`-s <= 0`) of the slack of row i of family f on stage k.
    pub fn slack_bound_row(&self, f: usize, k: usize, i: usize) -> usize {
        self.row_sl + (self.col_s[f][k] + i - self.n_w)
    }

    /// The bound rows of the slacks of family f over every stage.
    pub fn slack_bound_rows(&self, f: usize) -> Range<usize> {
        let end = self
            .col_s
            .get(f + 1)
            .map_or(self.col_t.unwrap_or(self.cols), |g| g[0]);
        self.row_sl + (self.col_s[f][0] - self.n_w)..self.row_sl + (end - self.n_w)
    }

    /// The bound row of the terminal cone's slack.
    pub fn terminal_slack_bound_row(&self) -> Option<usize> {
        self.col_t.map(|c| self.row_sl + (c - self.n_w))
    }

    /// The bound rows of every slack, in the order of their columns.
    pub fn all_slack_bound_rows(&self) -> Range<usize> {
        self.row_sl..self.row_sl + (self.cols - self.n_w)
    }
}

/// Receives the entries of the flat A in one fixed order (pattern, then values).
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

/// A [`StageQp`] flattened into [`QpData`]: the pattern is built once by [`FlatQp::new`],
/// [`FlatQp::fill`] writes the values without allocating.
#[derive(Debug, Clone)]
pub struct FlatQp {
    pub layout: FlatLayout,
    pub(crate) qp: QpData,
    p_slot: Vec<usize>,
    a_slot: Vec<usize>,
}

impl FlatQp {
    /// The pattern of `sqp` (which must pass [`StageQp::check`]), then its values.
    pub fn new(sqp: &StageQp) -> FlatQp {
        let l = FlatLayout::new(sqp);
        let mut p_entries = Vec::new();
        for (k, st) in sqp.stages.iter().enumerate() {
            let cols = stage_cols(&l, k, st.nx, st.nu);
            for a in 0..cols.len() {
                for b in a..cols.len() {
                    p_entries.push((cols[a], cols[b]));
                }
            }
        }
        for c in l.n_w..l.cols {
            p_entries.push((c, c));
        }
        let (p, p_slot) = Csc::from_pattern(l.cols, l.cols, &p_entries);
        let mut sink = PatternSink(Vec::new());
        visit_a(&l, sqp, &mut sink);
        let (a, a_slot) = Csc::from_pattern(l.rows, l.cols, &sink.0);
        let mut cones = vec![
            Cone::Zero(l.n_eq),
            Cone::Nonneg(l.row_sl + (l.cols - l.n_w) - l.n_eq),
        ];
        if let Some(t) = &sqp.terminal {
            cones.push(Cone::Soc(1 + t.offset.len()));
        }
        let mut flat = FlatQp {
            qp: QpData {
                p,
                q: vec![0.0; l.cols],
                a,
                b: vec![0.0; l.rows],
                cones,
            },
            layout: l,
            p_slot,
            a_slot,
        };
        flat.fill(sqp);
        flat
    }

    pub fn qp(&self) -> &QpData {
        &self.qp
    }

    /// Write the values of `sqp` (same pattern as at [`FlatQp::new`]) into the flat QP.
    pub fn fill(&mut self, sqp: &StageQp) {
        let l = &self.layout;
        let (q, b) = (&mut self.qp.q, &mut self.qp.b);
        let mut next = 0;
        for (k, st) in sqp.stages.iter().enumerate() {
            let nz = st.nx + st.nu;
            for a in 0..nz {
                for bb in a..nz {
                    self.qp.p.nzval[self.p_slot[next]] = st.hess[(a, bb)];
                    next += 1;
                }
            }
            for i in 0..st.nx {
                q[l.col_x[k] + i] = st.grad[i];
            }
            for j in 0..st.nu {
                q[l.col_u[k] + j] = st.grad[st.nx + j];
            }
        }
        for _ in l.n_w..l.cols {
            self.qp.p.nzval[self.p_slot[next]] = 0.0;
            next += 1;
        }
        for (f, fam) in sqp.families.iter().enumerate() {
            if fam.soft {
                for (k, st) in sqp.stages.iter().enumerate() {
                    let c = l.col_s[f][k];
                    q[c..c + st.rows[f].rows()].fill(fam.penalty);
                }
            }
        }
        b[..sqp.x0.len()].copy_from_slice(sqp.x0.as_slice());
        for (k, st) in sqp.stages.iter().enumerate() {
            let r = l.row_dyn[k];
            b[r..r + st.nx1()].copy_from_slice(st.c.as_slice());
            for j in 0..st.nu {
                let r = l.row_box[k] + 2 * j;
                b[r] = st.ubu[j];
                b[r + 1] = -st.lbu[j];
            }
            for f in 0..sqp.families.len() {
                let rows = &st.rows[f];
                let mut r = l.row_fam[f][k];
                for i in 0..rows.rows() {
                    if rows.sides[i].upper() {
                        b[r] = rows.hi[i];
                        r += 1;
                    }
                    if rows.sides[i].lower() {
                        b[r] = -rows.lo[i];
                        r += 1;
                    }
                }
            }
        }
        b[l.row_sl..l.row_sl + (l.cols - l.n_w)].fill(0.0);
        if let (Some(t), Some(r)) = (&sqp.terminal, l.row_soc) {
            q[l.col_t.unwrap_or(0)] = t.penalty;
            b[r] = t.radius;
            b[r + 1..r + 1 + t.offset.len()].copy_from_slice(t.offset.as_slice());
        }
        let mut sink = ValueSink {
            nzval: &mut self.qp.a.nzval,
            slot: &self.a_slot,
            next: 0,
        };
        visit_a(l, sqp, &mut sink);
        debug_assert_eq!(sink.next, self.a_slot.len());
    }
}

/// Flat columns of stage k's (x_k, u_k).
fn stage_cols(l: &FlatLayout, k: usize, nx: usize, nu: usize) -> Vec<usize> {
    (0..nx)
        .map(|i| l.col_x[k] + i)
        .chain((0..nu).map(|j| l.col_u[k] + j))
        .collect()
}

/// Flat column of stage k's local column `c` (`x_k[c]` for `c < nx`, else `u_k[c - nx]`).
fn local_col(l: &FlatLayout, k: usize, nx: usize, c: usize) -> usize {
    if c < nx {
        l.col_x[k] + c
    } else {
        l.col_u[k] + c - nx
    }
}

fn visit_a<S: Sink>(l: &FlatLayout, sqp: &StageQp, s: &mut S) {
    let n = sqp.n_stages();
    for i in 0..sqp.stages[0].nx {
        s.put(i, l.col_x[0] + i, 1.0);
    }
    for (k, st) in sqp.stages.iter().enumerate().take(n - 1) {
        let row = l.row_dyn[k];
        for i in 0..st.nx1() {
            s.put(row + i, l.col_x[k + 1] + i, 1.0);
            for j in 0..st.nx {
                s.put(row + i, l.col_x[k] + j, -st.a[(i, j)]);
            }
            for j in 0..st.nu {
                s.put(row + i, l.col_u[k] + j, -st.b[(i, j)]);
            }
        }
    }
    for (k, st) in sqp.stages.iter().enumerate() {
        for j in 0..st.nu {
            let row = l.row_box[k] + 2 * j;
            s.put(row, l.col_u[k] + j, 1.0);
            s.put(row + 1, l.col_u[k] + j, -1.0);
        }
    }
    for (f, fam) in sqp.families.iter().enumerate() {
        for (k, st) in sqp.stages.iter().enumerate() {
            let rows = &st.rows[f];
            let mut row = l.row_fam[f][k];
            for i in 0..rows.rows() {
                let slack = fam.soft.then(|| l.col_s[f][k] + i);
                for (side, sign) in [(Sides::Upper, 1.0), (Sides::Lower, -1.0)] {
                    let on = if side == Sides::Upper {
                        rows.sides[i].upper()
                    } else {
                        rows.sides[i].lower()
                    };
                    if !on {
                        continue;
                    }
                    for (c, v) in rows.row(i) {
                        s.put(row, local_col(l, k, st.nx, c), sign * v);
                    }
                    if let Some(c) = slack {
                        s.put(row, c, -1.0);
                    }
                    row += 1;
                }
            }
        }
    }
    for c in l.n_w..l.cols {
        s.put(l.row_sl + (c - l.n_w), c, -1.0);
    }
    if let (Some(t), Some(r), Some(ct)) = (&sqp.terminal, l.row_soc, l.col_t) {
        s.put(r, ct, -1.0);
        for i in 0..t.offset.len() {
            s.put(r + 1 + i, l.col_x[n - 1] + i, -1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector};

    use super::*;
    use crate::qp::stage::{Family, QpStage, StageRows, TerminalCone};

    fn dense(m: &Csc) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; m.ncols]; m.nrows];
        for j in 0..m.ncols {
            for p in m.colptr[j]..m.colptr[j + 1] {
                d[m.rowval[p]][j] = m.nzval[p];
            }
        }
        d
    }

    /// Two stages (one state, one input), a hard upper row, a soft lower row and the terminal
    /// cone, flattened by hand: columns (x0, x1, u0, s, t).
    #[test]
    fn a_small_stage_qp_flattens_to_the_conic_form() {
        let mut hard = StageRows::new(&[Sides::Upper], &[&[0, 1]]);
        hard.val.copy_from_slice(&[1.0, 2.0]);
        hard.hi[0] = 3.0;
        let mut soft = StageRows::new(&[Sides::Lower], &[&[0]]);
        soft.val[0] = 1.0;
        soft.lo[0] = -1.0;
        let mut s0 = QpStage::zeros(1, 1, 1, vec![hard, StageRows::empty()]);
        s0.a[(0, 0)] = 0.9;
        s0.b[(0, 0)] = 0.1;
        s0.c[0] = 0.05;
        s0.hess = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
        s0.grad = DVector::from_row_slice(&[0.1, -0.2]);
        s0.lbu[0] = -1.0;
        s0.ubu[0] = 2.0;
        let mut s1 = QpStage::zeros(1, 0, 0, vec![StageRows::empty(), soft]);
        s1.hess[(0, 0)] = 3.0;
        s1.grad[0] = 0.4;
        let sqp = StageQp {
            stages: vec![s0, s1],
            x0: DVector::from_row_slice(&[0.3]),
            families: vec![
                Family {
                    soft: false,
                    penalty: 0.0,
                },
                Family {
                    soft: true,
                    penalty: 5.0,
                },
            ],
            terminal: Some(TerminalCone {
                radius: 0.2,
                offset: DVector::from_row_slice(&[0.5]),
                penalty: 7.0,
            }),
        };
        assert!(sqp.check().is_ok());
        let flat = FlatQp::new(&sqp);
        let qp = flat.qp();
        assert!(qp.check_dimensions().is_ok());
        assert_eq!(qp.cones, vec![Cone::Zero(2), Cone::Nonneg(6), Cone::Soc(2)]);
        assert_eq!(qp.q, vec![0.1, 0.4, -0.2, 5.0, 7.0]);
        assert_eq!(
            qp.b,
            vec![0.3, 0.05, 2.0, 1.0, 3.0, 1.0, 0.0, 0.0, 0.2, 0.5]
        );
        // Upper triangle, the slacks' zero diagonal kept in the pattern.
        assert_eq!(qp.p.nnz(), 6);
        assert_eq!(
            dense(&qp.p),
            vec![
                vec![2.0, 0.0, 0.5, 0.0, 0.0],
                vec![0.0, 3.0, 0.0, 0.0, 0.0],
                vec![0.0, 0.0, 1.0, 0.0, 0.0],
                vec![0.0; 5],
                vec![0.0; 5],
            ]
        );
        assert_eq!(
            dense(&qp.a),
            vec![
                vec![1.0, 0.0, 0.0, 0.0, 0.0],
                vec![-0.9, 1.0, -0.1, 0.0, 0.0],
                vec![0.0, 0.0, 1.0, 0.0, 0.0],
                vec![0.0, 0.0, -1.0, 0.0, 0.0],
                vec![1.0, 0.0, 2.0, 0.0, 0.0],
                vec![0.0, -1.0, 0.0, -1.0, 0.0],
                vec![0.0, 0.0, 0.0, -1.0, 0.0],
                vec![0.0, 0.0, 0.0, 0.0, -1.0],
                vec![0.0, 0.0, 0.0, 0.0, -1.0],
                vec![0.0, -1.0, 0.0, 0.0, 0.0],
            ]
        );
        // The layout's accessors name the same rows.
        let l = &flat.layout;
        assert_eq!((l.dyn_rows(), l.dyn_row(0, 0)), (1..2, 1));
        assert_eq!((l.all_box_rows(), l.box_rows(0, 0)), (2..4, (2, 3)));
        assert_eq!((l.family_rows(0), l.fam_row(0, 0, 0)), (4..5, 4));
        assert_eq!((l.family_rows(1), l.fam_row(1, 1, 0)), (5..6, 5));
        assert_eq!(
            (l.slack_bound_rows(1), l.slack_bound_row(1, 1, 0)),
            (6..7, 6)
        );
        assert_eq!(l.slack_bound_rows(0), 6..6);
        assert_eq!(l.terminal_slack_bound_row(), Some(7));
        assert_eq!(l.all_slack_bound_rows(), 6..8);
        // A row pattern outside its stage is refused.
        let mut bad = sqp.clone();
        bad.stages[1].rows[1].col[0] = 1;
        assert!(bad.check().is_err());
    }
}
