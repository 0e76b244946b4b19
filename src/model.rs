//! The prediction model `x_{k+1} = F(x_k, u_k)` over one `dt` (forward Euler, the paper's, or one
//! classical RK4 step) and its exact Jacobians, by the chain rule from the analytic continuous ones.
//!
//! ```text
//! Euler:  F = x + h f(x, u)                       F_x = I + h f_x          F_u = h f_u
//! RK4:    k1 = f(x),  k2 = f(x + h/2 k1),  k3 = f(x + h/2 k2),  k4 = f(x + h k3)
//!         dk2/dx = f_x(x2) (I + h/2 dk1/dx)       dk2/du = f_x(x2) h/2 dk1/du + f_u(x2)   (same for k3, k4)
//!         F = x + h/6 (k1 + 2 k2 + 2 k3 + k4),  F_x, F_u by the same weights
//! ```

use arm_model::{ArmParams, Input, State};
use nalgebra::{Matrix4, Matrix4x2};

use crate::settings::Integrator;

/// `F(x, u)` only (line search, rollouts).
pub fn step(arm: &ArmParams, integrator: Integrator, x: &State, u: &Input, h: f64) -> State {
    match integrator {
        Integrator::Euler => x + arm.dynamics(x, u) * h,
        Integrator::Rk4 => {
            let k1 = arm.dynamics(x, u);
            let k2 = arm.dynamics(&(x + k1 * (0.5 * h)), u);
            let k3 = arm.dynamics(&(x + k2 * (0.5 * h)), u);
            let k4 = arm.dynamics(&(x + k3 * h), u);
            x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
        }
    }
}

/// `(F, dF/dx, dF/du)`.
pub fn step_jacobian(
    arm: &ArmParams,
    integrator: Integrator,
    x: &State,
    u: &Input,
    h: f64,
) -> (State, Matrix4<f64>, Matrix4x2<f64>) {
    let eye = Matrix4::<f64>::identity();
    match integrator {
        Integrator::Euler => {
            let (f, fx, fu) = arm.dynamics_jacobian(x, u);
            (x + f * h, eye + fx * h, fu * h)
        }
        Integrator::Rk4 => {
            let (k1, a1, b1) = arm.dynamics_jacobian(x, u);
            let (k2, a2, b2) = arm.dynamics_jacobian(&(x + k1 * (0.5 * h)), u);
            let k2x = a2 * (eye + a1 * (0.5 * h));
            let k2u = a2 * b1 * (0.5 * h) + b2;
            let (k3, a3, b3) = arm.dynamics_jacobian(&(x + k2 * (0.5 * h)), u);
            let k3x = a3 * (eye + k2x * (0.5 * h));
            let k3u = a3 * k2u * (0.5 * h) + b3;
            let (k4, a4, b4) = arm.dynamics_jacobian(&(x + k3 * h), u);
            let k4x = a4 * (eye + k3x * h);
            let k4u = a4 * k3u * h + b4;
            let w = h / 6.0;
            (
                x + (k1 + (k2 + k3) * 2.0 + k4) * w,
                eye + (a1 + (k2x + k3x) * 2.0 + k4x) * w,
                (b1 + (k2u + k3u) * 2.0 + k4u) * w,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::paper_arm;
    use arm_model::Convention;

    fn check_jacobian(arm: &ArmParams, integrator: Integrator) {
        let x = State::new(0.7, -1.3, 2.1, 0.8);
        let u = Input::new(3.0, -2.0);
        let h = 0.1;
        let (f, fx, fu) = step_jacobian(arm, integrator, &x, &u, h);
        assert!((f - step(arm, integrator, &x, &u, h)).norm() < 1e-14);
        let e = 1e-6;
        for j in 0..4 {
            let mut xp = x;
            let mut xm = x;
            xp[j] += e;
            xm[j] -= e;
            let col =
                (step(arm, integrator, &xp, &u, h) - step(arm, integrator, &xm, &u, h)) / (2.0 * e);
            assert!((col - fx.column(j)).norm() < 1e-7, "dF/dx col {j}");
        }
        for j in 0..2 {
            let mut up = u;
            let mut um = u;
            up[j] += e;
            um[j] -= e;
            let col =
                (step(arm, integrator, &x, &up, h) - step(arm, integrator, &x, &um, h)) / (2.0 * e);
            assert!((col - fu.column(j)).norm() < 1e-7, "dF/du col {j}");
        }
    }

    #[test]
    fn jacobians_match_central_differences() {
        let mut arm = paper_arm();
        for integrator in [Integrator::Euler, Integrator::Rk4] {
            check_jacobian(&arm, integrator);
        }
        arm.convention = Convention::Relative;
        arm.damping1 = 0.3;
        arm.l2 = 0.7;
        for integrator in [Integrator::Euler, Integrator::Rk4] {
            check_jacobian(&arm, integrator);
        }
    }

    #[test]
    fn rk4_agrees_with_the_plant_step() {
        let arm = paper_arm();
        let x = State::new(0.7, -1.3, 2.1, 0.8);
        let u = Input::new(3.0, -2.0);
        let a = step(&arm, Integrator::Rk4, &x, &u, 0.1);
        let b = arm_model::rk4_step(&arm, &x, &u, 0.1);
        assert!((a - b).norm() < 1e-13);
    }
}
