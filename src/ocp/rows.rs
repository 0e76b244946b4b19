//! The constraint rows per family: the obstacle (node) rows, the swept-clearance rows, the
//! speed and input bounds and the terminal cone in the QP's A, their linearisation, and the
//! second-order correction's right-hand side.

use super::*;

/// The obstacle constraints of one node in the optimiser's form `h = d - r - margin >= 0` [m], each
/// (link, obstacle) pair with its gradient, into `out` (cleared first; link 1 first, as arm_model),
/// at node `k`: each obstacle where its velocity takes it by then, a moving one's circle grown by
/// [`crate::controller::obstacle_growth`].
pub(super) fn obstacle_rows(s: &Settings, k: usize, x: &State, out: &mut Vec<ClearanceConstraint>) {
    let (v, t) = (&s.obstacle_velocities, k as f64 * s.dt);
    clearance_constraints_at(&s.arm, x, &s.obstacles, v, t, s.clearance_margin, out);
    for c in out.iter_mut() {
        if let Some(vi) = v.get(c.obstacle) {
            let grown = crate::controller::obstacle_growth(s, vi.norm(), t);
            c.value -= grown;
            c.clearance -= grown;
        }
    }
}

/// The margin ramp (m(0), m(1)) of interval k's swept rows ([`crate::swept`]): on the applied
/// interval (k = 0) from 0 at the measurement to `clearance_margin` at its end, against the path
/// model's error (which grows like tau^3); 0 on the predicted ones, whose nodes carry the margin
/// (a margin there too would duplicate the node rows at tau = 0: dependent rows, multipliers
/// without a unique split), or `predicted` times `clearance_margin`: below the nodes' margin, so
/// that at a node only one of the two rows can be active.
pub(super) fn swept_margin(s: &Settings, k: usize, predicted: f64) -> [f64; 2] {
    if k == 0 {
        [0.0, s.clearance_margin]
    } else {
        let m = predicted * s.clearance_margin;
        [m, m]
    }
}

impl Ocp {
    /// Evaluate `F` with Jacobians and the clearance constraints with gradients along `traj`.
    /// Returns false if anything is not finite.
    pub fn linearize(&mut self, traj: &Trajectory) -> bool {
        let n = self.lay.horizon;
        let mut finite = true;
        for k in 0..n {
            let (f, fx, fu) = model::step_jacobian(
                &self.s.arm,
                self.s.integrator,
                &traj.xs[k],
                &traj.us[k],
                self.s.dt,
            );
            finite &= f
                .iter()
                .chain(fx.iter())
                .chain(fu.iter())
                .all(|v| v.is_finite());
            self.f[k] = f;
            self.fx[k] = fx;
            self.fu[k] = fu;
        }
        if self.lay.sc {
            let n_ob = self.lay.n_ob;
            for k in 1..=n {
                obstacle_rows(&self.s, k, &traj.xs[k], &mut self.scratch);
                for (j, c) in self.scratch.iter().enumerate() {
                    finite &= c.value.is_finite() && c.gradient.iter().all(|v| v.is_finite());
                    self.obs[(k - 1) * n_ob + j] = *c;
                }
            }
            let n_sw = self.lay.n_sw;
            if n_sw > 0 {
                for k in 0..n {
                    self.swept_scratch(traj, k);
                    let rows = &mut self.sw[k * n_sw..(k + 1) * n_sw];
                    rows.copy_from_slice(&self.sw_scratch);
                    finite &= rows.iter().all(|o| {
                        o.value.is_finite()
                            && o.gx.iter().all(|v| v.is_finite())
                            && o.gu.iter().all(|v| v.is_finite())
                    });
                }
            }
        }
        finite
    }

    /// Replace `b` by the right-hand side of the second-order correction of step `d` (trajectory
    /// part), whose trial point is `trial = traj + d`: on the nonlinear rows (dynamics, obstacles)
    /// `b = A_w d - g(trial)`, i.e. the linearisation keeps its slope but takes the constraint value
    /// at the trial point; linear rows keep their `b`. The old `b` is saved in `saved`; `ad` is
    /// scratch of length `rows`.
    pub(crate) fn second_order_rhs(
        &mut self,
        trial: &Trajectory,
        d: &[f64],
        saved: &mut [f64],
        ad: &mut [f64],
    ) {
        let l = self.lay;
        let n = l.horizon;
        saved.copy_from_slice(&self.flat.qp.b);
        ad.fill(0.0);
        let a = &self.flat.qp.a;
        for j in 0..l.n_w() {
            for p in a.colptr[j]..a.colptr[j + 1] {
                ad[a.rowval[p]] += a.nzval[p] * d[j];
            }
        }
        let s = &self.s;
        for k in 0..n {
            let f = model::step(&s.arm, s.integrator, &trial.xs[k], &trial.us[k], s.dt);
            for i in 0..4 {
                let r = self.flat.layout.dyn_row(k, i);
                self.flat.qp.b[r] = ad[r] + f[i] - trial.xs[k + 1][i];
            }
        }
        if l.sc {
            for k in 1..=n {
                obstacle_rows(s, k, &trial.xs[k], &mut self.scratch);
                for (j, c) in self.scratch.iter().enumerate() {
                    let r = self.flat.layout.fam_row(OBSTACLE, k, j);
                    self.flat.qp.b[r] = ad[r] + c.value;
                }
            }
            if l.n_sw > 0 {
                for k in 0..n {
                    self.swept_scratch(trial, k);
                    for (j, o) in self.sw_scratch.iter().enumerate() {
                        let r = self.flat.layout.fam_row(SWEPT, k, j);
                        self.flat.qp.b[r] = ad[r] + o.value;
                    }
                }
            }
        }
    }

    /// Move the swept rows' cache one interval down, as the plan is shifted: interval k of the
    /// shifted plan is interval k + 1 of the last one (the key still decides what is reused).
    /// The swept rows of the predicted intervals ask `d - r >= fraction * clearance_margin`
    /// (`0 <= fraction < 1`; 0 by default).
    pub(crate) fn set_predicted_swept_margin(&mut self, fraction: f64) {
        self.predicted_swept_margin = fraction.clamp(0.0, 0.99);
        self.sw_key.fill(None);
    }

    pub(crate) fn shift_swept_cache(&mut self) {
        let (n, n_sw) = (self.lay.horizon, self.lay.n_sw);
        if n_sw == 0 || n < 2 || !self.s.obstacle_velocities.is_empty() {
            self.sw_key.fill(None);
            return;
        }
        self.sw_cache.copy_within(n_sw.., 0);
        self.sw_key.copy_within(1.., 0);
        self.sw_key[n - 1] = None;
    }

    /// The swept-clearance rows of interval `k` of `traj` into `sw_scratch`, from `sw_cache` when
    /// they were last computed for the same `(x_k, u_k)` (bit for bit; NaN never matches).
    pub(super) fn swept_scratch(&mut self, traj: &Trajectory, k: usize) {
        let key = (traj.xs[k], traj.us[k]);
        let n_sw = self.lay.n_sw;
        let cached = &mut self.sw_cache[k * n_sw..(k + 1) * n_sw];
        if self.sw_key[k] == Some(key) {
            self.sw_scratch.copy_from_slice(cached);
            return;
        }
        let start = std::time::Instant::now();
        swept_clearances(
            &self.s.arm,
            (
                &self.s.obstacles,
                &self.s.obstacle_velocities,
                k as f64 * self.s.dt,
            ),
            &traj.xs[k],
            &traj.us[k],
            self.s.dt,
            swept_margin(&self.s, k, self.predicted_swept_margin),
            &mut self.scratch,
            &mut self.sw_scratch,
        );
        cached.copy_from_slice(&self.sw_scratch);
        self.sw_key[k] = Some(key);
        self.sw_evaluations += 1;
        self.sw_seconds += start.elapsed().as_secs_f64();
    }

    /// Minimum predicted clearance `d - r` [m] over nodes 1..N and, with `swept_clearance`, over
    /// the predicted path between the nodes (+inf without obstacles).
    pub fn predicted_clearance(&mut self, traj: &Trajectory) -> f64 {
        let mut m = f64::INFINITY;
        for (k, x) in traj.xs.iter().enumerate().skip(1) {
            obstacle_rows(&self.s, k, x, &mut self.scratch);
            m = self.scratch.iter().map(|c| c.clearance).fold(m, f64::min);
        }
        if self.lay.n_sw > 0 {
            for k in 0..self.lay.horizon {
                self.swept_scratch(traj, k);
                m = self
                    .sw_scratch
                    .iter()
                    .map(|o| o.clearance)
                    .fold(m, f64::min);
            }
        }
        m
    }
}
