//! [`RiccatiQp`] with Clarabel behind it for the QPs it fails on or is slow on.

use super::*;

/// Riccati interior-point iterations beyond which [`RiccatiWithFallback`] repeats a QP with a
/// second-order cone with Clarabel: the elastic QPs of approach B (slacks at 1e5-1e6 per unit)
/// are the ones the recursion solves only slowly and inexactly (approach A falls back on
/// failure only).
const FALLBACK_ITERATIONS: u32 = 50;

/// [`RiccatiQp`] first, Clarabel for the QPs it fails on or (with a cone) takes more than
/// [`FALLBACK_ITERATIONS`] for (the Auto backend): a positive slack makes its rows' barrier
/// weights span ~1e20, where the recursion can lose the dual residual.
#[derive(Debug)]
pub struct RiccatiWithFallback {
    riccati: RiccatiQp,
    clarabel: crate::qp::ClarabelQp,
    /// The last solve was Clarabel's.
    fell_back: bool,
    /// Solves that fell back and their wall time [s] (diagnostics).
    pub fallbacks: u64,
    pub fallback_seconds: f64,
}

impl RiccatiWithFallback {
    /// Both solvers for `sqp` (Clarabel on its flat form).
    pub fn new(sqp: &StageQp) -> Result<RiccatiWithFallback, NmpcError> {
        let mut riccati = RiccatiQp::new(sqp)?;
        if riccati.has_cones() {
            // A cone QP that needs more iterations is re-solved by Clarabel whatever the Riccati
            // solver's result: stop it as soon as it is known to need more.
            riccati.iteration_budget = Some(FALLBACK_ITERATIONS + 1);
        }
        Ok(RiccatiWithFallback {
            riccati,
            clarabel: crate::qp::ClarabelQp::for_stage_qp(sqp)?,
            fell_back: false,
            fallbacks: 0,
            fallback_seconds: 0.0,
        })
    }
}

impl QpSolver for RiccatiWithFallback {
    /// The Riccati solver's; Clarabel, the fallback for QPs Riccati fails on, keeps its own.
    fn set_accuracy(&mut self, tol: f64) {
        self.riccati.set_accuracy(tol);
    }

    /// The Riccati solver's (Clarabel starts cold).
    fn warm_start(&mut self, y: &[f64]) {
        self.riccati.warm_start(y);
    }

    fn solve(&mut self, qp: &QpData) -> QpOutcome {
        let first = self.riccati.solve(qp);
        self.fell_back = first.status == QpStatus::Failed
            || (self.riccati.has_cones() && first.iterations > FALLBACK_ITERATIONS);
        if !self.fell_back {
            return first;
        }
        self.fallbacks += 1;
        let start = std::time::Instant::now();
        let second = self.clarabel.solve(qp);
        self.fallback_seconds += start.elapsed().as_secs_f64();
        QpOutcome {
            status: second.status,
            iterations: first.iterations + second.iterations,
        }
    }

    fn fallback_stats(&self) -> (u64, f64) {
        (self.fallbacks, self.fallback_seconds)
    }

    fn primal(&self) -> &[f64] {
        if self.fell_back {
            self.clarabel.primal()
        } else {
            self.riccati.primal()
        }
    }

    fn dual(&self) -> &[f64] {
        if self.fell_back {
            self.clarabel.dual()
        } else {
            self.riccati.dual()
        }
    }
}
