//! Two-link planar arm physics shared by both FMUs: parameters, forward and inverse dynamics in two
//! angle conventions, analytic Jacobians, energy, kinematics, exact whole-body clearance to obstacles
//! (one [`Obstacle`] trait, the [`Circle`] and the FMU obstacle variables in [`obstacle`]),
//! equivalent-angle helpers and accurate integrators, and the seeded generator of the tests.
//!
//! State `x = [theta1, omega1, theta2, omega2]`, input `u = [u1, u2]`. Point masses at the link ends
//! (paper eqs 1-7). Equations are derived from the Lagrangian; see DESIGN.md section 2.
//!
//! The crate exports no C symbols and never logs; everything public lives at the root, except the
//! obstacle naming scheme in [`obstacle`].
#![forbid(unsafe_code)]

mod angles;
mod dynamics;
mod geometry;
mod integrate;
pub mod obstacle;
mod params;
mod rng;

use nalgebra::{Vector2, Vector4};

pub use angles::{nearest_equivalent, wrap_angle};
pub use geometry::{
    ClearanceConstraint, Link, circle_clearance_hessian, clearance, clearance_constraints,
    clearance_constraints_at, link_clearance,
};
pub use integrate::{
    IntervalResult, euler_step, integrate_interval, integrate_interval_moving, rk4_step,
};
pub use obstacle::{Circle, Obstacle, ObstacleError, segment_clearance};
pub use params::{ArmParams, Convention, ParamError, limits};
pub use rng::Rng;

/// State `[theta1, omega1, theta2, omega2]` [rad, rad/s].
pub type State = Vector4<f64>;
/// Input `[u1, u2]` [N m].
pub type Input = Vector2<f64>;
