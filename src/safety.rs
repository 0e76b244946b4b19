//! The safe answer of a step whose solve does not return a safe plan (SQP mode).
//!
//! A plan is safe when its inputs, rolled out with the prediction model from the state the step
//! plans from, predict no contact and no speed beyond the limits: every node keeps `d - r >= 0`
//! (the node rows' `clearance_margin` may be used up), every swept row holds likewise, every
//! speed row within `slack_threshold`; the terminal constraint is a goal, not a safety row. The
//! rollout, not the plan's own states, is judged: a plan the SQP left with dynamics defects can
//! look clear while its inputs lead into an obstacle.
//!
//! Each step: a safe plan is kept (and applied, also where a hopeless run would have braked).
//! Otherwise, in this order:
//! 1. The kept plan, shifted by one stage (its new last input brakes at its old terminal state)
//!    and rolled out from this step's state, if the stages that were checked when it was solved
//!    for are still safe: its first input is applied. A plan that follows the model stays
//!    feasible while the plant follows it (recursive feasibility of the shifted plan), so the arm
//!    stays on a clear path while later solves look for a way on; it is used up after `horizon`
//!    steps, and dropped as soon as its check fails.
//! 2. The safety solve: the same OCP aimed at rest where the arm is, warm-started from the braking
//!    rollout, at most [`SAFETY_ITERATIONS`] SQP iterations. Its rollout safe, it is applied and
//!    kept; else it is applied only when its first unsafe node comes later than the tracking
//!    plan's (more time before contact for the next solves).
//! 3. Otherwise the step's own answer as before.
//!
//! The status stays the solve's own (the report's `fallback` names what was applied). The work
//! is bounded: one rollout and one evaluation of the rows, at most two more rollouts and one
//! safety solve of a fixed iteration count per step, within what is left of the step's
//! interior-point budget (`max_qp_iterations`); deterministic, no clock.

use arm_model::{Input, State};

use crate::model;
use crate::ocp::{ConstraintFamily, Trajectory};
use crate::settings::Settings;

/// SQP iterations of the safety solve (the OCP aimed at rest where the arm is, from the braking
/// rollout), which runs when neither the step's plan nor the shifted safe plan is safe.
pub const SAFETY_ITERATIONS: usize = 10;

/// Whether a row's violation (of [`crate::ocp::Ocp::first_violation`]) makes a plan unsafe:
/// contact (the obstacle rows beyond their margin) or a speed beyond its limit.
pub fn unsafe_row(s: &Settings) -> impl Fn(ConstraintFamily, f64) -> bool {
    let tol = s.solver.slack_threshold;
    let contact = s.clearance_margin + tol;
    move |family, value| match family {
        ConstraintFamily::Obstacle | ConstraintFamily::SweptObstacle => value > contact,
        ConstraintFamily::Speed => value > tol,
        ConstraintFamily::Terminal => false,
    }
}

/// The last safe plan and its shifted candidate (preallocated: a warm step allocates nothing).
#[derive(Debug, Clone)]
pub(crate) struct SafePlan {
    plan: Trajectory,
    candidate: Trajectory,
    valid: bool,
    /// Steps since the plan was solved for.
    age: usize,
}

impl SafePlan {
    pub fn new(horizon: usize) -> SafePlan {
        SafePlan {
            plan: Trajectory::zeros(horizon),
            candidate: Trajectory::zeros(horizon),
            valid: false,
            age: 0,
        }
    }

    /// The kept plan (its first input is the one to apply after [`SafePlan::advance`]).
    pub fn plan(&self) -> &Trajectory {
        &self.plan
    }

    /// Steps since the kept plan was solved for.
    pub fn age(&self) -> usize {
        self.age
    }

    pub fn forget(&mut self) {
        self.valid = false;
        self.age = 0;
    }

    /// The inputs of `traj` (a plan solved this step) rolled out from `x0` with the prediction
    /// model (so that its states are the ones its inputs lead to); None on non-finite numbers.
    pub fn propose(&mut self, s: &Settings, x0: &State, traj: &Trajectory) -> Option<&Trajectory> {
        self.candidate.us.copy_from_slice(&traj.us);
        self.roll_out(s, x0)
    }

    /// The kept plan shifted by one stage, its last input `tail(old terminal state)`, rolled out
    /// from `x0`; None without a kept plan or on non-finite numbers.
    pub fn shifted(
        &mut self,
        s: &Settings,
        x0: &State,
        tail: impl Fn(&State) -> Input,
    ) -> Option<&Trajectory> {
        if !self.valid {
            return None;
        }
        let n = self.plan.horizon();
        self.candidate.us[..n - 1].copy_from_slice(&self.plan.us[1..]);
        self.candidate.us[n - 1] = tail(&self.plan.xs[n]);
        self.roll_out(s, x0)
    }

    /// The braking rollout from `x0`: each input `brake` of the state it starts from.
    pub fn braking(
        &mut self,
        s: &Settings,
        x0: &State,
        brake: impl Fn(&State) -> Input,
    ) -> Option<&Trajectory> {
        let c = &mut self.candidate;
        c.xs[0] = *x0;
        for k in 0..c.us.len() {
            c.us[k] = brake(&c.xs[k]);
            c.xs[k + 1] = model::step(&s.arm, s.integrator, &c.xs[k], &c.us[k], s.dt);
        }
        self.finite_candidate()
    }

    /// The candidate, for a solve to improve in place.
    pub fn candidate_mut(&mut self) -> &mut Trajectory {
        &mut self.candidate
    }

    /// The candidate's own inputs rolled out again from `x0`.
    pub fn reroll(&mut self, s: &Settings, x0: &State) -> Option<&Trajectory> {
        self.roll_out(s, x0)
    }

    fn roll_out(&mut self, s: &Settings, x0: &State) -> Option<&Trajectory> {
        self.candidate.roll_out(s, x0);
        self.finite_candidate()
    }

    /// The candidate, if its states are all finite.
    fn finite_candidate(&self) -> Option<&Trajectory> {
        let c = &self.candidate;
        c.xs.iter()
            .all(|x| x.iter().all(|v| v.is_finite()))
            .then_some(c)
    }

    /// Keep the candidate of [`SafePlan::propose`] (`fresh`) or [`SafePlan::shifted`]; the
    /// kept plan's age.
    pub fn accept(&mut self, fresh: bool) -> usize {
        std::mem::swap(&mut self.plan, &mut self.candidate);
        self.valid = true;
        self.age = if fresh { 0 } else { self.age + 1 };
        self.age
    }

    /// The state for a snapshot: valid, age, the plan.
    pub fn snapshot_into(&self, v: &mut Vec<f64>) {
        v.push(f64::from(u8::from(self.valid)));
        v.push(self.age as f64);
        for x in &self.plan.xs {
            v.extend_from_slice(x.as_slice());
        }
        for u in &self.plan.us {
            v.extend_from_slice(u.as_slice());
        }
    }

    /// Restore what [`SafePlan::snapshot_into`] wrote.
    pub fn restore(&mut self, valid: bool, age: usize, plan: Trajectory) {
        self.valid = valid;
        self.age = age;
        self.plan = plan;
    }
}
