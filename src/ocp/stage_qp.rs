//! The OCP's QP stage by stage ([`StageQp`]): which rows each stage has, and their values at a
//! linearisation (the constraint families: speeds, obstacles at the nodes, swept rows of the
//! intervals, the terminal cone).

use nalgebra::DVector;

use super::*;
use crate::qp::stage::{Family, QpStage, Sides, StageQp, StageRows, TerminalCone};

/// The row families of the OCP, in the QP's order (indices into [`StageQp::families`]).
pub const SPEED: usize = 0;
pub const OBSTACLE: usize = 1;
pub const SWEPT: usize = 2;

/// The stage-wise QP of `lay`: states (theta1, omega1, theta2, omega2) and inputs on every
/// stage but the last; speeds and obstacles on the nodes 1..N, swept rows on the intervals
/// 0..N-1; values zero but the speed rows' unit entries.
pub(super) fn stage_qp_pattern(s: &Settings, lay: &Layout) -> StageQp {
    let n = lay.horizon;
    let mut stages = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let (nu, nx1) = if k < n { (2, 4) } else { (0, 0) };
        let mut speed = if lay.sc && k >= 1 {
            StageRows::new(&[Sides::Both; 2], &[&[1], &[3]])
        } else {
            StageRows::empty()
        };
        speed.val.fill(1.0);
        let obstacle = if k >= 1 {
            let cols: Vec<&[usize]> = vec![&[0, 2]; lay.n_ob];
            StageRows::new(&vec![Sides::Lower; lay.n_ob], &cols)
        } else {
            StageRows::empty()
        };
        let swept = if k < n {
            let cols: Vec<&[usize]> = vec![&[0, 1, 2, 3, 4, 5]; lay.n_sw];
            StageRows::new(&vec![Sides::Lower; lay.n_sw], &cols)
        } else {
            StageRows::empty()
        };
        stages.push(QpStage::zeros(4, nu, nx1, vec![speed, obstacle, swept]));
    }
    let soft = Family {
        soft: true,
        penalty: s.solver.slack_penalty,
    };
    StageQp {
        stages,
        x0: DVector::zeros(4),
        families: vec![soft.clone(), soft.clone(), soft],
        terminal: lay.terminal.then(|| TerminalCone {
            radius: 0.0,
            offset: DVector::zeros(4),
            penalty: s.solver.terminal_penalty,
        }),
    }
}

impl Ocp {
    /// The gradient, the constraints' values and Jacobians of the stage-wise QP at `traj`
    /// (after [`Ocp::linearize`] at `traj`); the Hessian blocks are [`Ocp::fill_qp`]'s.
    pub(super) fn fill_stage_rows(&mut self, traj: &Trajectory) {
        let l = self.lay;
        let n = l.horizon;
        let s = &self.s;
        let q = &mut self.sqp;
        q.families[SPEED].penalty = s.solver.slack_penalty;
        q.families[OBSTACLE].penalty = s.solver.slack_penalty;
        q.families[SWEPT].penalty = s.solver.slack_penalty;
        for i in 0..4 {
            q.x0[i] = self.x_meas[i] - traj.xs[0][i];
        }
        for (k, st) in q.stages.iter_mut().enumerate() {
            for i in 0..4 {
                st.grad[i] = self.grad[l.cx(k, i)];
            }
            if k < n {
                for j in 0..2 {
                    st.grad[4 + j] = self.grad[l.cu(k, j)];
                    st.ubu[j] = s.u_max[j] - traj.us[k][j];
                    st.lbu[j] = -(s.u_max[j] + traj.us[k][j]);
                }
                st.a.copy_from(&self.fx[k]);
                st.b.copy_from(&self.fu[k]);
                for i in 0..4 {
                    st.c[i] = self.f[k][i] - traj.xs[k + 1][i];
                }
            }
            if l.sc && k >= 1 {
                let sp = &mut st.rows[SPEED];
                for i in 0..2 {
                    let w = traj.xs[k][2 * i + 1];
                    sp.hi[i] = s.omega_max[i] - w;
                    sp.lo[i] = -(s.omega_max[i] + w);
                }
                let ob = &mut st.rows[OBSTACLE];
                for j in 0..l.n_ob {
                    let o = &self.obs[(k - 1) * l.n_ob + j];
                    ob.val[2 * j] = o.gradient[0];
                    ob.val[2 * j + 1] = o.gradient[2];
                    ob.lo[j] = -o.value;
                }
            }
            if k < n {
                let sw = &mut st.rows[SWEPT];
                for j in 0..l.n_sw {
                    let o = &self.sw[k * l.n_sw + j];
                    sw.val[6 * j..6 * j + 4].copy_from_slice(o.gx.as_slice());
                    sw.val[6 * j + 4..6 * j + 6].copy_from_slice(o.gu.as_slice());
                    sw.lo[j] = -o.value;
                }
            }
        }
        if let Some(t) = &mut q.terminal {
            t.penalty = s.solver.terminal_penalty;
            t.radius = self.sqrt_eps;
            let e = traj.xs[n] - self.x_target;
            for i in 0..4 {
                t.offset[i] = e[i];
            }
        }
    }

    /// Stage k's Hessian block (what P holds) into the stage-wise QP.
    pub(super) fn fill_stage_hessian(&mut self) {
        let n = self.lay.horizon;
        for k in 0..=n {
            let m = if k < n { 6 } else { 4 };
            let h = if self.curvature.convexified() {
                &self.cblocks[k]
            } else {
                &self.blocks[k]
            };
            self.sqp.stages[k].hess.copy_from(&h.view((0, 0), (m, m)));
        }
    }
}
