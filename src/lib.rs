//! arm_nmpc: nonlinear model-predictive control of a two-link arm (paper approaches A and B), solved by
//! SQP over Clarabel, and its FMI 2.0 Co-Simulation binding.
#![forbid(unsafe_code)]

pub mod guess;
