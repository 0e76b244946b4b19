//! The prediction model `x_{k+1} = F(x_k, u_k)` over one `dt` (forward Euler, the paper's, or one
//! classical RK4 step), its exact Jacobians, by the chain rule from the analytic continuous ones,
//! and the exact Hessian of `y' F` ([`step_hessian`]).
//!
//! ```text
//! Euler:  F = x + h f(x, u)                       F_x = I + h f_x          F_u = h f_u
//! RK4:    k1 = f(x),  k2 = f(x + h/2 k1),  k3 = f(x + h/2 k2),  k4 = f(x + h k3)
//!         dk2/dx = f_x(x2) (I + h/2 dk1/dx)       dk2/du = f_x(x2) h/2 dk1/du + f_u(x2)   (same for k3, k4)
//!         F = x + h/6 (k1 + 2 k2 + 2 k3 + k4),  F_x, F_u by the same weights
//! ```

use arm_model::{ArmParams, Input, State};
use nalgebra::{Matrix4, Matrix4x2, Matrix6, Vector2, Vector4};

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

/// Hessian of `y' F(x, u)` in `(x, u)` (6 x 6), exact: the analytic Hessians of the dynamics at
/// the integrator's stage points, weighted by the stages' adjoints (second-order adjoint mode).
///
/// ```text
/// Euler:  y' F = y' x + h y' f(x, u)                     H = d2 (h y' f)
/// RK4:    adjoints of k4..k1:  b4 = h/6 y,  b3 = h/3 y + h f_x(X4)' b4,
///         b2 = h/3 y + h/2 f_x(X3)' b3,  b1 = h/6 y + h/2 f_x(X2)' b2
///         H = sum_i J_i' d2 (b_i' f)(X_i, u) J_i,  J_i = d(X_i, u) / d(x, u)
/// ```
pub fn step_hessian(
    arm: &ArmParams,
    integrator: Integrator,
    x: &State,
    u: &Input,
    h: f64,
    y: &Vector4<f64>,
) -> Matrix6<f64> {
    // Only the rates' rows of f are nonlinear: f = (w1, qdd1, w2, qdd2).
    let mu = |b: &Vector4<f64>| Vector2::new(b[1], b[3]);
    match integrator {
        Integrator::Euler => {
            let (f, fx, fu) = arm.dynamics_jacobian(x, u);
            arm.dynamics_hessian(x, &f, &fx, &fu, &(mu(y) * h))
        }
        Integrator::Rk4 => {
            let eye = Matrix4::<f64>::identity();
            let (k1, a1, b1) = arm.dynamics_jacobian(x, u);
            let x2 = x + k1 * (0.5 * h);
            let (k2, a2, b2) = arm.dynamics_jacobian(&x2, u);
            let k2x = a2 * (eye + a1 * (0.5 * h));
            let k2u = a2 * b1 * (0.5 * h) + b2;
            let x3 = x + k2 * (0.5 * h);
            let (k3, a3, b3) = arm.dynamics_jacobian(&x3, u);
            let k3x = a3 * (eye + k2x * (0.5 * h));
            let k3u = a3 * k2u * (0.5 * h) + b3;
            let x4 = x + k3 * h;
            let (k4, a4, b4) = arm.dynamics_jacobian(&x4, u);
            let w = h / 6.0;
            let y4 = y * w;
            let y3 = y * (2.0 * w) + a4.transpose() * y4 * h;
            let y2 = y * (2.0 * w) + a3.transpose() * y3 * (0.5 * h);
            let y1 = y * w + a2.transpose() * y2 * (0.5 * h);
            // J = [[dX/dx, dX/du], [0, I]].
            let jac = |dx: &Matrix4<f64>, du: &Matrix4x2<f64>| {
                let mut j = Matrix6::<f64>::identity();
                j.fixed_view_mut::<4, 4>(0, 0).copy_from(dx);
                j.fixed_view_mut::<4, 2>(0, 4).copy_from(du);
                j
            };
            let j2 = jac(&(eye + a1 * (0.5 * h)), &(b1 * (0.5 * h)));
            let j3 = jac(&(eye + k2x * (0.5 * h)), &(k2u * (0.5 * h)));
            let j4 = jac(&(eye + k3x * h), &(k3u * h));
            let h1 = arm.dynamics_hessian(x, &k1, &a1, &b1, &mu(&y1));
            let h2 = arm.dynamics_hessian(&x2, &k2, &a2, &b2, &mu(&y2));
            let h3 = arm.dynamics_hessian(&x3, &k3, &a3, &b3, &mu(&y3));
            let h4 = arm.dynamics_hessian(&x4, &k4, &a4, &b4, &mu(&y4));
            h1 + j2.transpose() * h2 * j2 + j3.transpose() * h3 * j3 + j4.transpose() * h4 * j4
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

    fn check_hessian(arm: &ArmParams, integrator: Integrator) {
        let x = State::new(0.7, -1.3, 2.1, 0.8);
        let u = Input::new(3.0, -2.0);
        let y = Vector4::new(0.3, -1.1, 0.7, 2.0);
        let h = 0.1;
        let hess = step_hessian(arm, integrator, &x, &u, h, &y);
        // y' [F_x F_u] at z = (x, u).
        let grad = |z: &[f64; 6]| -> [f64; 6] {
            let xs = State::new(z[0], z[1], z[2], z[3]);
            let (_, fx, fu) = step_jacobian(arm, integrator, &xs, &Input::new(z[4], z[5]), h);
            let (gx, gu) = (fx.transpose() * y, fu.transpose() * y);
            [gx[0], gx[1], gx[2], gx[3], gu[0], gu[1]]
        };
        let z = [x[0], x[1], x[2], x[3], u[0], u[1]];
        let e = 1e-6;
        for j in 0..6 {
            let (mut zp, mut zm) = (z, z);
            zp[j] += e;
            zm[j] -= e;
            let (gp, gm) = (grad(&zp), grad(&zm));
            for i in 0..6 {
                let fd = (gp[i] - gm[i]) / (2.0 * e);
                assert!(
                    (hess[(i, j)] - fd).abs() <= 1e-7 * (1.0 + fd.abs()),
                    "{integrator:?} H[{i},{j}]: {} against {fd}",
                    hess[(i, j)]
                );
            }
        }
        assert!((hess - hess.transpose()).norm() <= 1e-12 * (1.0 + hess.norm()));
    }

    #[test]
    fn hessians_match_differences_of_the_jacobians() {
        let mut arm = paper_arm();
        for integrator in [Integrator::Euler, Integrator::Rk4] {
            check_hessian(&arm, integrator);
        }
        arm.convention = Convention::Relative;
        arm.damping1 = 0.3;
        arm.l2 = 0.7;
        for integrator in [Integrator::Euler, Integrator::Rk4] {
            check_hessian(&arm, integrator);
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
