//! The Clarabel backend of [`QpSolver`]: one `DefaultSolver` built once per sparsity pattern, its
//! data overwritten in place for every solve.
//!
//! Clarabel cannot warm start (it re-centres every solve), so only the data is reused. In-place
//! updates need `presolve_enable = false` and `input_sparse_dropzeros = false`.
//!
//! Iterative refinement of the KKT solves costs ~40 % of a solve on the OCP's QPs (the profile's
//! `_csc_symv` and the extra LDL solves) and the QPs of approach A do not need it (same closed
//! loops to the last digit without it); those of approach B (the terminal cone) stall without it.
//! So it is on for QPs with a second-order cone, off otherwise, and a solve that does not reach
//! full accuracy without it is repeated with it. Clarabel's
//! equilibration is computed once, from the data given to [`ClarabelQp::new`], and reused for every
//! later solve: callers that need bit-for-bit reproducible solves (controller snapshots) build the
//! solver from data that depends only on their settings.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use super::flat::FlatQp;
use super::stage::StageQp;
use super::{Cone, Csc, QpData, QpOutcome, QpSolver, QpStatus};
use crate::error::NmpcError;

/// Clarabel options this backend exposes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClarabelOptions {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Ruiz equilibration, computed at construction.
    pub equilibrate: bool,
    /// Iterative refinement of each KKT solve (more accurate, slower).
    pub iterative_refinement: bool,
    /// Repeat, with iterative refinement, a solve that did not reach full accuracy without it.
    pub refine_on_failure: bool,
    /// Clarabel's absolute and relative gap and feasibility tolerances (its default 1e-8).
    pub tolerance: f64,
}

impl Default for ClarabelOptions {
    fn default() -> Self {
        ClarabelOptions {
            max_iter: 200,
            equilibrate: true,
            iterative_refinement: true,
            refine_on_failure: true,
            tolerance: 1e-8,
        }
    }
}

impl ClarabelOptions {
    /// The defaults for `qp`: iterative refinement only if it has a second-order cone.
    pub fn for_qp(qp: &QpData) -> ClarabelOptions {
        ClarabelOptions {
            iterative_refinement: qp.cones.iter().any(|c| matches!(c, Cone::Soc(_))),
            ..ClarabelOptions::default()
        }
    }
}

/// [`QpSolver`] over Clarabel.
pub struct ClarabelQp {
    solver: DefaultSolver<f64>,
    /// The settings with iterative refinement, for repeating a failed solve (None: no repeat).
    refined: Option<DefaultSettings<f64>>,
    p_pattern: Csc,
    a_pattern: Csc,
    cones: Vec<Cone>,
}

impl std::fmt::Debug for ClarabelQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelQp")
            .field("n", &self.p_pattern.ncols)
            .field("m", &self.a_pattern.nrows)
            .field("nnz_p", &self.p_pattern.nnz())
            .field("nnz_a", &self.a_pattern.nnz())
            .field("cones", &self.cones)
            .finish()
    }
}

fn to_clarabel(m: &Csc) -> CscMatrix<f64> {
    CscMatrix::new(
        m.nrows,
        m.ncols,
        m.colptr.clone(),
        m.rowval.clone(),
        m.nzval.clone(),
    )
}

fn settings(options: &ClarabelOptions) -> Result<DefaultSettings<f64>, NmpcError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(options.max_iter)
        .equilibrate_enable(options.equilibrate)
        .iterative_refinement_enable(options.iterative_refinement)
        .tol_gap_abs(options.tolerance)
        .tol_gap_rel(options.tolerance)
        .tol_feas(options.tolerance)
        .build()
        .map_err(|e| NmpcError::Setup(e.to_string()))
}

impl ClarabelQp {
    /// Build the solver for `qp`'s pattern and cones (allocates everything Clarabel needs; the
    /// equilibration is computed from `qp`'s values).
    pub fn new(qp: &QpData) -> Result<ClarabelQp, NmpcError> {
        ClarabelQp::with_options(qp, ClarabelOptions::for_qp(qp))
    }

    /// The solver of the flat form of `sqp` ([`FlatQp`], the layout of every solve).
    pub fn for_stage_qp(sqp: &StageQp) -> Result<ClarabelQp, NmpcError> {
        sqp.check()
            .map_err(|e| NmpcError::Setup(format!("stage-wise QP: {e}")))?;
        ClarabelQp::new(FlatQp::new(sqp).qp())
    }

    pub fn with_options(qp: &QpData, options: ClarabelOptions) -> Result<ClarabelQp, NmpcError> {
        qp.check_dimensions().map_err(NmpcError::Setup)?;
        let cones: Vec<SupportedConeT<f64>> = qp
            .cones
            .iter()
            .map(|c| match *c {
                Cone::Zero(m) => SupportedConeT::ZeroConeT(m),
                Cone::Nonneg(m) => SupportedConeT::NonnegativeConeT(m),
                Cone::Soc(m) => SupportedConeT::SecondOrderConeT(m),
            })
            .collect();
        let solver = DefaultSolver::new(
            &to_clarabel(&qp.p),
            &qp.q,
            &to_clarabel(&qp.a),
            &qp.b,
            &cones,
            settings(&options)?,
        )
        .map_err(|e| NmpcError::Setup(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(NmpcError::Setup(
                "Clarabel refuses in-place data updates".into(),
            ));
        }
        let refined = if options.refine_on_failure && !options.iterative_refinement {
            Some(settings(&ClarabelOptions {
                iterative_refinement: true,
                ..options
            })?)
        } else {
            None
        };
        Ok(ClarabelQp {
            solver,
            refined,
            p_pattern: qp.p.clone(),
            a_pattern: qp.a.clone(),
            cones: qp.cones.clone(),
        })
    }

    fn outcome(&self) -> QpOutcome {
        let sol = &self.solver.solution;
        let finite = sol.x.iter().chain(sol.z.iter()).all(|v| v.is_finite());
        let status = match sol.status {
            SolverStatus::Solved if finite => QpStatus::Solved,
            SolverStatus::AlmostSolved if finite => QpStatus::ReducedAccuracy,
            _ => QpStatus::Failed,
        };
        QpOutcome {
            status,
            iterations: sol.iterations,
        }
    }

    fn load(&mut self, qp: &QpData) -> bool {
        if !(qp.p.same_pattern(&self.p_pattern)
            && qp.a.same_pattern(&self.a_pattern)
            && qp.cones == self.cones
            && qp.q.len() == self.p_pattern.ncols
            && qp.b.len() == self.a_pattern.nrows)
        {
            return false;
        }
        self.solver.update_P(&qp.p.nzval).is_ok()
            && self.solver.update_A(&qp.a.nzval).is_ok()
            && self.solver.update_q(&qp.q).is_ok()
            && self.solver.update_b(&qp.b).is_ok()
    }
}

impl QpSolver for ClarabelQp {
    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        if !self.load(qp) {
            return QpOutcome {
                status: QpStatus::Failed,
                iterations: 0,
            };
        }
        self.solver.solve();
        let mut outcome = self.outcome();
        if outcome.status != QpStatus::Solved
            && let Some(refined) = &self.refined
        {
            // Rare: the settings are swapped by value (one small allocation each way).
            let plain = self.solver.settings().clone();
            if self.solver.update_settings(refined.clone()).is_ok() {
                self.solver.solve();
                let again = self.outcome();
                let _ = self.solver.update_settings(plain);
                outcome = QpOutcome {
                    status: again.status,
                    iterations: outcome.iterations + again.iterations,
                };
            }
        }
        outcome
    }

    fn primal(&self) -> &[f64] {
        &self.solver.solution.x
    }

    fn dual(&self) -> &[f64] {
        &self.solver.solution.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    /// min 1/2 (x^2 + y^2) - x - y  s.t.  x + y <= 1: solution (1/2, 1/2), multiplier 1/2.
    fn inequality_qp() -> QpData {
        QpData {
            p: Csc::upper_from_dense(&[&[1.0, 0.0], &[0.0, 1.0]]),
            q: vec![-1.0, -1.0],
            a: Csc::from_dense(&[&[1.0, 1.0]]),
            b: vec![1.0],
            cones: vec![Cone::Nonneg(1)],
        }
    }

    #[test]
    fn qp_inequality_active_solution_and_multiplier() {
        let qp = inequality_qp();
        let mut s = ClarabelQp::new(&qp).unwrap();
        let out = s.solve(&qp);
        assert_eq!(out.status, QpStatus::Solved);
        close(s.primal()[0], 0.5, 1e-7);
        close(s.primal()[1], 0.5, 1e-7);
        close(s.dual()[0], 0.5, 1e-7);
    }

    #[test]
    fn qp_equality_and_bounds_after_in_place_update() {
        // min (x - 3)^2 + (y + 1)^2  s.t.  x - y = 1, -2 <= x <= 2 (y is free).
        // Unconstrained along x - y = 1: x = 3 - t, ... solution x = 1.5, y = 0.5 without bounds;
        // with x <= 1 (after the update) x = 1, y = 0.
        let mut qp = QpData {
            p: Csc::upper_from_dense(&[&[2.0, 0.0], &[0.0, 2.0]]),
            q: vec![-6.0, 2.0],
            a: Csc::from_dense(&[&[1.0, -1.0], &[1.0, 0.0], &[-1.0, 0.0]]),
            b: vec![1.0, 2.0, 2.0],
            cones: vec![Cone::Zero(1), Cone::Nonneg(2)],
        };
        let mut s = ClarabelQp::new(&qp).unwrap();
        let out = s.solve(&qp);
        assert_eq!(out.status, QpStatus::Solved);
        close(s.primal()[0], 1.5, 1e-7);
        close(s.primal()[1], 0.5, 1e-7);
        qp.b[1] = 1.0;
        let out = s.solve(&qp);
        assert_eq!(out.status, QpStatus::Solved);
        close(s.primal()[0], 1.0, 1e-7);
        close(s.primal()[1], 0.0, 1e-7);
        // Stationarity P z + q + A' y = 0.
        let z = s.primal().to_vec();
        let y = s.dual().to_vec();
        let mut r = qp.q.clone();
        for i in 0..2 {
            r[i] += 2.0 * z[i];
        }
        qp.a.add_transpose_times(&y, &mut r);
        assert!(r.iter().all(|v| v.abs() < 1e-7), "{r:?}");
    }

    #[test]
    fn socp_projection_onto_a_ball() {
        // min |z - (3, 4)|^2 s.t. |z| <= 1: z = (0.6, 0.8).
        let qp = QpData {
            p: Csc::upper_from_dense(&[&[2.0, 0.0], &[0.0, 2.0]]),
            q: vec![-6.0, -8.0],
            a: Csc::from_dense(&[&[0.0, 0.0], &[-1.0, 0.0], &[0.0, -1.0]]),
            b: vec![1.0, 0.0, 0.0],
            cones: vec![Cone::Soc(3)],
        };
        let mut s = ClarabelQp::new(&qp).unwrap();
        let out = s.solve(&qp);
        assert_eq!(out.status, QpStatus::Solved);
        close(s.primal()[0], 0.6, 1e-6);
        close(s.primal()[1], 0.8, 1e-6);
    }

    #[test]
    fn iterative_refinement_only_for_second_order_cones() {
        assert!(!ClarabelOptions::for_qp(&inequality_qp()).iterative_refinement);
        let ball = QpData {
            p: Csc::upper_from_dense(&[&[2.0, 0.0], &[0.0, 2.0]]),
            q: vec![-6.0, -8.0],
            a: Csc::from_dense(&[&[0.0, 0.0], &[-1.0, 0.0], &[0.0, -1.0]]),
            b: vec![1.0, 0.0, 0.0],
            cones: vec![Cone::Soc(3)],
        };
        assert!(ClarabelOptions::for_qp(&ball).iterative_refinement);
        // Without refinement (and with the repeat) the small QPs still solve exactly.
        let qp = inequality_qp();
        let mut s = ClarabelQp::new(&qp).unwrap();
        assert!(s.refined.is_some());
        assert_eq!(s.solve(&qp).status, QpStatus::Solved);
        close(s.primal()[0], 0.5, 1e-7);
    }

    #[test]
    fn pattern_mismatch_fails_instead_of_panicking() {
        let qp = inequality_qp();
        let mut s = ClarabelQp::new(&qp).unwrap();
        let mut other = qp.clone();
        other.a = Csc::from_dense(&[&[1.0, 1.0], &[1.0, 0.0]]);
        other.b = vec![1.0, 1.0];
        other.cones = vec![Cone::Nonneg(2)];
        assert_eq!(s.solve(&other).status, QpStatus::Failed);
    }

    #[test]
    fn reused_solver_is_bit_identical_to_a_fresh_one() {
        let template = inequality_qp();
        let mut reused = ClarabelQp::new(&template).unwrap();
        let mut other = template.clone();
        other.q = vec![3.0, -7.0];
        other.b = vec![0.25];
        reused.solve(&other);
        reused.solve(&template);
        reused.solve(&other);
        let mut fresh = ClarabelQp::new(&template).unwrap();
        fresh.solve(&other);
        assert_eq!(reused.primal(), fresh.primal());
        assert_eq!(reused.dual(), fresh.dual());
    }
}
