//! arm_nmpc: nonlinear model-predictive control of a two-link arm (the paper's approaches A and B, and minimum time), solved by
//! SQP over a Riccati interior-point QP solver (Clarabel for conic QPs), and its FMI 2.0
//! Co-Simulation binding.
//!
//! Layers: [`settings`] (validated parameters), [`model`] (prediction model and Jacobians), [`ocp`]
//! (the multiple-shooting OCP and its QP subproblem), [`swept`] (clearance between the
//! nodes), [`qp`] (QP trait, Clarabel and Riccati
//! backends), [`sqp`] (the SQP), [`controller`] (one NMPC step: warm start, status, fallback, snapshots),
//! [`closed_loop`] (controller + accurate plant), [`guess`] (initial-guess planner), [`monte_carlo`]
//! (the seeded problems of the reliability Monte Carlo).
#![forbid(unsafe_code)]

pub mod closed_loop;
pub mod controller;
pub mod error;
pub mod fmu;
pub mod guess;
pub mod min_time;
pub mod model;
pub mod monte_carlo;
pub mod ocp;
pub mod qp;
pub mod safety;
pub mod settings;
pub mod sqp;
pub mod swept;

pub use arm_model::{Input, State};
pub use controller::{Fallback, Nmpc, SolveStatus, StepProfile, StepReport};
pub use error::NmpcError;
pub use ocp::{ConstraintFamily, SlackInfo, Trajectory};
pub use settings::{Approach, Hessian, Integrator, Mode, QpBackend, Settings, SolverOptions};
pub use sqp::{SqpProfile, StopReason};
