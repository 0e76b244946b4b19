//! The exact evaluation at a trajectory: cost, elastic violations, the l1 merit function,
//! the predicted reduction of a step and the KKT residuals.

use super::*;

/// Parts of the l1 merit function at one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeritParts {
    pub cost: f64,
    /// sum of |hard equality residuals|
    pub eq_l1: f64,
    /// sum over the elastic violations (the optimal slacks) times their family's penalty
    pub penalty: f64,
    /// all finite
    pub finite: bool,
}

impl MeritParts {
    pub fn merit(&self, nu: f64) -> f64 {
        self.cost + nu * self.eq_l1 + self.penalty
    }
}

/// KKT residuals at a trajectory with given QP multipliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct KktResiduals {
    /// |grad J + A' y|_inf over the trajectory columns
    pub stationarity: f64,
    /// max |y_i * margin_i| over inequality rows (and y' margin for the cone)
    pub complementarity: f64,
    /// max |hard equality residual|
    pub equality: f64,
    /// max(1, |grad J|_inf, |y|_inf): the scale of the two relative tests
    pub scale: f64,
}

impl Ocp {
    /// The exact cost J (DESIGN.md section 4) of `traj` against the current target.
    pub fn cost(&self, traj: &Trajectory) -> f64 {
        let s = &self.s;
        let mut j = 0.0;
        for x in &traj.xs {
            let e = x - self.x_target;
            for i in 0..4 {
                j += s.q[i] * e[i] * e[i];
            }
        }
        for u in &traj.us {
            let du = u - self.u_ref;
            j += s.r[0] * du[0] * du[0] + s.r[1] * du[1] * du[1];
        }
        j
    }

    /// The terms of the merit function that the last stage (`u_(N-1)`, `x_N`) alone changes,
    /// with the dynamics defects left out: the last input's and the terminal state's cost and
    /// the penalised violations at node N, on interval N-1 and of the terminal cone.
    pub(crate) fn tail_score(&mut self, traj: &Trajectory) -> f64 {
        let n = self.lay.horizon;
        let s = &self.s;
        let e = traj.xs[n] - self.x_target;
        let u = traj.us[n - 1] - self.u_ref;
        let mut score = s.r[0] * u[0] * u[0] + s.r[1] * u[1] * u[1];
        for i in 0..4 {
            score += s.q[i] * e[i] * e[i];
        }
        score + self.penalty_sum_from(traj, n - 1)
    }

    /// Merit parts at `traj`, evaluating the model (no Jacobians) and the clearances afresh.
    pub(crate) fn merit_parts(&mut self, traj: &Trajectory) -> MeritParts {
        let n = self.lay.horizon;
        let cost = self.cost(traj);
        let mut eq_l1 = (traj.xs[0] - self.x_meas).abs().sum();
        for k in 0..n {
            eq_l1 += self.defect(traj, k).abs().sum();
        }
        let penalty = self.penalty_sum(traj);
        MeritParts {
            cost,
            eq_l1,
            penalty,
            finite: cost.is_finite() && eq_l1.is_finite() && penalty.is_finite(),
        }
    }

    /// l1 penalty per unit of slack of a constraint family.
    pub(crate) fn penalty(&self, family: ConstraintFamily) -> f64 {
        match family {
            ConstraintFamily::Obstacle
            | ConstraintFamily::SweptObstacle
            | ConstraintFamily::Speed => self.s.solver.slack_penalty,
            ConstraintFamily::Terminal => self.s.solver.terminal_penalty,
        }
    }

    pub(super) fn penalty_sum(&mut self, traj: &Trajectory) -> f64 {
        self.penalty_sum_from(traj, 0)
    }

    /// [`Ocp::penalty_sum`] over the violations [`Ocp::for_each_violation_from`] visits.
    pub(super) fn penalty_sum_from(&mut self, traj: &Trajectory, first: usize) -> f64 {
        let rho_s = self.penalty(ConstraintFamily::Obstacle);
        let rho_t = self.penalty(ConstraintFamily::Terminal);
        let mut v = 0.0;
        self.for_each_violation_from(traj, first, |family, _, x| {
            v += x * if family == ConstraintFamily::Terminal {
                rho_t
            } else {
                rho_s
            };
        });
        v
    }

    /// The largest elastic violation of `traj` (None when every elastic constraint holds).
    pub fn max_violation(&mut self, traj: &Trajectory) -> Option<SlackInfo> {
        let mut best: Option<SlackInfo> = None;
        self.for_each_violation(traj, |family, node, value| {
            if value > 0.0 && best.is_none_or(|b| value > b.value) {
                best = Some(SlackInfo {
                    family,
                    value,
                    node,
                });
            }
        });
        best
    }

    /// The first node (1..N) at which `exceeds(family, violation)` holds for an elastic row of
    /// `traj` (an interval's swept rows count at its end node, the terminal cone at N).
    pub fn first_violation(
        &mut self,
        traj: &Trajectory,
        exceeds: impl Fn(ConstraintFamily, f64) -> bool,
    ) -> Option<usize> {
        let mut first: Option<usize> = None;
        self.for_each_violation(traj, |family, node, value| {
            let at = if family == ConstraintFamily::SweptObstacle {
                node + 1
            } else {
                node
            };
            if exceeds(family, value) && first.is_none_or(|f| at < f) {
                first = Some(at);
            }
        });
        first
    }

    pub(super) fn for_each_violation(
        &mut self,
        traj: &Trajectory,
        visit: impl FnMut(ConstraintFamily, usize, f64),
    ) {
        self.for_each_violation_from(traj, 0, visit);
    }

    /// [`Ocp::for_each_violation`] restricted to the nodes after stage `first` and the intervals
    /// from `first` on (and the terminal cone).
    pub(super) fn for_each_violation_from(
        &mut self,
        traj: &Trajectory,
        first: usize,
        mut visit: impl FnMut(ConstraintFamily, usize, f64),
    ) {
        let n = self.lay.horizon;
        if self.lay.sc {
            for k in first + 1..=n {
                let x = &traj.xs[k];
                for i in 0..2 {
                    let v = (x[2 * i + 1].abs() - self.s.omega_max[i]).max(0.0);
                    visit(ConstraintFamily::Speed, k, v);
                }
                obstacle_rows(&self.s, k, x, &mut self.scratch);
                for c in &self.scratch {
                    visit(ConstraintFamily::Obstacle, k, (-c.value).max(0.0));
                }
            }
            if self.lay.n_sw > 0 {
                for k in first..n {
                    self.swept_scratch(traj, k);
                    for o in &self.sw_scratch {
                        visit(ConstraintFamily::SweptObstacle, k, (-o.value).max(0.0));
                    }
                }
            }
        }
        if self.lay.terminal {
            let e = (traj.xs[n] - self.x_target).norm();
            visit(ConstraintFamily::Terminal, n, (e - self.sqrt_eps).max(0.0));
        }
    }

    /// Largest hard-constraint violation: |x_0 - x_meas|, dynamics defects, input bounds.
    pub fn hard_violation(&self, traj: &Trajectory) -> f64 {
        let mut v = (traj.xs[0] - self.x_meas).amax();
        for k in 0..self.lay.horizon {
            v = v.max(self.defect(traj, k).amax());
            for j in 0..2 {
                v = v.max(traj.us[k][j].abs() - self.s.u_max[j]);
            }
        }
        v
    }

    /// Predicted decrease of the elastic objective `f = J + penalty` for the step `d` (QP primal,
    /// trajectory part): `-(grad J' d + 1/2 d' H d) + penalty - penalty_linearised(d)`, the
    /// penalty being `sum_f rho_f viol_f` over the elastic families. The l1 merit function's adds
    /// `nu |c_eq|_1` (the linearised equalities hold after the step).
    /// Uses the linearisation and QP data at the current trajectory.
    pub(crate) fn predicted_reduction(&self, traj: &Trajectory, d: &[f64], penalty: f64) -> f64 {
        let l = &self.lay;
        let n = l.horizon;
        // The model of the original QP (the convexified one differs by a constant on the
        // linearised dynamics, but d satisfies them only to the QP's tolerance).
        let mut model_cost = 0.0;
        for c in 0..l.n_w() {
            model_cost += self.grad[c] * d[c];
        }
        for k in 0..=n {
            let (cols, m) = l.block_cols(k);
            let h = &self.blocks[k];
            for a in 0..m {
                for b in 0..m {
                    model_cost += 0.5 * h[(a, b)] * d[cols[a]] * d[cols[b]];
                }
            }
        }
        let mut lin_viol = 0.0;
        let mut lin_term = 0.0;
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let c = l.cx(k, 2 * i + 1);
                    let w = traj.xs[k][2 * i + 1] + d[c];
                    lin_viol += (w.abs() - self.s.omega_max[i]).max(0.0);
                }
                for j in 0..l.n_ob {
                    let o = &self.obs[(k - 1) * l.n_ob + j];
                    let lin =
                        o.value + o.gradient[0] * d[l.cx(k, 0)] + o.gradient[2] * d[l.cx(k, 2)];
                    lin_viol += (-lin).max(0.0);
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let o = &self.sw[k * l.n_sw + j];
                    let mut lin = o.value;
                    for i in 0..4 {
                        lin += o.gx[i] * d[l.cx(k, i)];
                    }
                    for i in 0..2 {
                        lin += o.gu[i] * d[l.cu(k, i)];
                    }
                    lin_viol += (-lin).max(0.0);
                }
            }
        }
        if l.terminal {
            let mut e2 = 0.0;
            for i in 0..4 {
                let e = traj.xs[n][i] - self.x_target[i] + d[l.cx(n, i)];
                e2 += e * e;
            }
            lin_term = (e2.sqrt() - self.sqrt_eps).max(0.0);
        }
        let lin_penalty = self.penalty(ConstraintFamily::Obstacle) * lin_viol
            + self.penalty(ConstraintFamily::Terminal) * lin_term;
        -model_cost + penalty - lin_penalty
    }

    /// KKT residuals at `traj` (after [`Ocp::linearize`] and [`Ocp::fill_qp`] at `traj`) with the
    /// multipliers `y` of the last QP. `tmp` is scratch of length `cols`.
    pub(crate) fn kkt(&mut self, traj: &Trajectory, y: &[f64], tmp: &mut [f64]) -> KktResiduals {
        let l = self.lay;
        let n = l.horizon;
        tmp.fill(0.0);
        tmp[..l.n_w()].copy_from_slice(&self.grad[..l.n_w()]);
        self.flat.qp.a.add_transpose_times(y, tmp);
        let stationarity = tmp[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let grad_inf = self.grad[..l.n_w()]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        // The multipliers of the slack bounds are rho minus the constraint's multiplier: they are
        // rho wherever a constraint is inactive and would swamp the scale, so they are left out.
        let fl = &self.flat.layout;
        let bounds = fl.all_slack_bound_rows();
        let y_inf = y[..bounds.start]
            .iter()
            .chain(&y[bounds.end..])
            .fold(0.0f64, |m, v| m.max(v.abs()));

        let b = &self.flat.qp.b;
        let mut comp = 0.0f64;
        for r in fl.all_box_rows() {
            comp = comp.max((y[r] * b[r]).abs());
        }
        if l.sc {
            for k in 1..=n {
                for i in 0..2 {
                    let (hi, lo) = fl.fam_rows_both(SPEED, k, i);
                    let w = traj.xs[k][2 * i + 1];
                    let slack = (w.abs() - self.s.omega_max[i]).max(0.0);
                    comp = comp.max((y[hi] * (b[hi] + slack)).abs());
                    comp = comp.max((y[lo] * (b[lo] + slack)).abs());
                    comp = comp.max((y[fl.slack_bound_row(SPEED, k, i)] * slack).abs());
                }
                for j in 0..l.n_ob {
                    let row = fl.fam_row(OBSTACLE, k, j);
                    let c = b[row];
                    comp = comp.max((y[row] * c.max(0.0)).abs());
                    let bound = fl.slack_bound_row(OBSTACLE, k, j);
                    comp = comp.max((y[bound] * (-c).max(0.0)).abs());
                }
            }
            for k in 0..n {
                for j in 0..l.n_sw {
                    let row = fl.fam_row(SWEPT, k, j);
                    let c = b[row];
                    comp = comp.max((y[row] * c.max(0.0)).abs());
                    let bound = fl.slack_bound_row(SWEPT, k, j);
                    comp = comp.max((y[bound] * (-c).max(0.0)).abs());
                }
            }
        }
        if let (Some(soc), Some(bound)) = (fl.row_soc, fl.terminal_slack_bound_row()) {
            let e = traj.xs[n] - self.x_target;
            let t = (e.norm() - self.sqrt_eps).max(0.0);
            let mut dot = y[soc] * (self.sqrt_eps + t);
            for i in 0..4 {
                dot += y[soc + 1 + i] * e[i];
            }
            comp = comp.max(dot.abs());
            comp = comp.max((y[bound] * t).abs());
        }
        let mut equality = 0.0f64;
        for r in 0..fl.n_eq {
            equality = equality.max(b[r].abs());
        }
        KktResiduals {
            stationarity,
            complementarity: comp,
            equality,
            scale: 1.0f64.max(grad_inf).max(y_inf),
        }
    }
}
