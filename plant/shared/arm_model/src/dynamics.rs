//! Equations of motion of the two point-mass arm in both angle conventions, derived from the
//! Lagrangian (paper eqs 1-7, not its (8)-(9), which have errata), with analytic Jacobians and
//! Hessians, inverse dynamics and energy.
//!
//! ```text
//! M(q) qdd + h(q, qd) = u - D qd          h = Coriolis/centrifugal + gravity, D = diag(damping)
//! a = (M1+M2) L1^2   b = M2 L1 L2   d = M2 L2^2
//! absolute (q2 = phi2):
//!   M = [a, b cos(q1-q2); b cos(q1-q2), d]
//!   h = [ b sin(q1-q2) w2^2 + (M1+M2) g L1 cos q1,  -b sin(q1-q2) w1^2 + M2 g L2 cos q2 ]
//! relative (q2 = phi2 - phi1):
//!   M = [a + d + 2 b cos q2, d + b cos q2; d + b cos q2, d]
//!   h = [ -b sin q2 (2 w1 w2 + w2^2) + (M1+M2) g L1 cos q1 + M2 g L2 cos(q1+q2),
//!          b sin q2 w1^2 + M2 g L2 cos(q1+q2) ]
//! ```

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix4x2, Matrix6, Vector2};

use crate::{ArmParams, Convention, Input, State};

/// Everything the forward dynamics and its Jacobian need at one state.
struct Terms {
    /// mass matrix
    m: Matrix2<f64>,
    /// dM/dq1, dM/dq2
    dm: [Matrix2<f64>; 2],
    /// bias h(q, qd): velocity and gravity terms
    h: Vector2<f64>,
    /// dh/dx, columns in state order [q1, w1, q2, w2]
    dh: Matrix2x4<f64>,
}

impl ArmParams {
    fn coefficients(&self) -> (f64, f64, f64) {
        let a = (self.m1 + self.m2) * self.l1 * self.l1;
        let b = self.m2 * self.l1 * self.l2;
        let d = self.m2 * self.l2 * self.l2;
        (a, b, d)
    }

    fn mass_only(&self, x: &State) -> Matrix2<f64> {
        let (a, b, d) = self.coefficients();
        match self.convention {
            Convention::Absolute => {
                let m12 = b * (x[0] - x[2]).cos();
                Matrix2::new(a, m12, m12, d)
            }
            Convention::Relative => {
                let c2 = x[2].cos();
                let m12 = d + b * c2;
                Matrix2::new(a + d + 2.0 * b * c2, m12, m12, d)
            }
        }
    }

    fn bias(&self, x: &State) -> Vector2<f64> {
        let (_, b, _) = self.coefficients();
        let g1 = (self.m1 + self.m2) * self.g * self.l1;
        let g2 = self.m2 * self.g * self.l2;
        let (q1, w1, q2, w2) = (x[0], x[1], x[2], x[3]);
        match self.convention {
            Convention::Absolute => {
                let s12 = (q1 - q2).sin();
                Vector2::new(
                    b * s12 * w2 * w2 + g1 * q1.cos(),
                    -b * s12 * w1 * w1 + g2 * q2.cos(),
                )
            }
            Convention::Relative => {
                let s2 = q2.sin();
                let c12 = (q1 + q2).cos();
                Vector2::new(
                    -b * s2 * (2.0 * w1 * w2 + w2 * w2) + g1 * q1.cos() + g2 * c12,
                    b * s2 * w1 * w1 + g2 * c12,
                )
            }
        }
    }

    fn terms(&self, x: &State) -> Terms {
        let (_, b, _) = self.coefficients();
        let g1 = (self.m1 + self.m2) * self.g * self.l1;
        let g2 = self.m2 * self.g * self.l2;
        let (q1, w1, q2, w2) = (x[0], x[1], x[2], x[3]);
        let m = self.mass_only(x);
        let h = self.bias(x);
        match self.convention {
            Convention::Absolute => {
                let (s12, c12) = (q1 - q2).sin_cos();
                let dm1 = Matrix2::new(0.0, -b * s12, -b * s12, 0.0);
                let dm2 = -dm1;
                #[rustfmt::skip]
                let dh = Matrix2x4::new(
                    b * c12 * w2 * w2 - g1 * q1.sin(), 0.0, -b * c12 * w2 * w2, 2.0 * b * s12 * w2,
                    -b * c12 * w1 * w1, -2.0 * b * s12 * w1, b * c12 * w1 * w1 - g2 * q2.sin(), 0.0,
                );
                Terms {
                    m,
                    dm: [dm1, dm2],
                    h,
                    dh,
                }
            }
            Convention::Relative => {
                let (s2, c2) = q2.sin_cos();
                let s12 = (q1 + q2).sin();
                let dm2 = Matrix2::new(-2.0 * b * s2, -b * s2, -b * s2, 0.0);
                let v = 2.0 * w1 * w2 + w2 * w2;
                #[rustfmt::skip]
                let dh = Matrix2x4::new(
                    -g1 * q1.sin() - g2 * s12, -2.0 * b * s2 * w2,
                    -b * c2 * v - g2 * s12, -2.0 * b * s2 * (w1 + w2),
                    -g2 * s12, 2.0 * b * s2 * w1,
                    b * c2 * w1 * w1 - g2 * s12, 0.0,
                );
                Terms {
                    m,
                    dm: [Matrix2::zeros(), dm2],
                    h,
                    dh,
                }
            }
        }
    }

    fn damping_force(&self, x: &State) -> Vector2<f64> {
        Vector2::new(self.damping1 * x[1], self.damping2 * x[3])
    }

    /// Mass matrix M(q) of the chosen convention (symmetric positive definite).
    pub fn mass_matrix(&self, x: &State) -> Matrix2<f64> {
        self.mass_only(x)
    }

    /// Joint accelerations [theta1'', theta2''] from M qdd = u - h(q, qd) - D qd.
    pub fn accelerations(&self, x: &State, u: &Input) -> Vector2<f64> {
        let m = self.mass_only(x);
        let rhs = u - self.bias(x) - self.damping_force(x);
        solve2(&m, &rhs)
    }

    /// Continuous dynamics `xdot = f(x, u)`.
    pub fn dynamics(&self, x: &State, u: &Input) -> State {
        let qdd = self.accelerations(x, u);
        State::new(x[1], qdd[0], x[3], qdd[1])
    }

    /// `(f, df/dx, df/du)`, analytic.
    pub fn dynamics_jacobian(&self, x: &State, u: &Input) -> (State, Matrix4<f64>, Matrix4x2<f64>) {
        let t = self.terms(x);
        let m_inv = inverse2(&t.m);
        let qdd = m_inv * (u - t.h - self.damping_force(x));
        // d(M qdd)/dx = d(u - h - D qd)/dx  =>  dqdd/dx = M^-1 (-dh/dx - D dqd/dx - dM/dx qdd)
        let mut rhs = -t.dh;
        rhs[(0, 1)] -= self.damping1;
        rhs[(1, 3)] -= self.damping2;
        let dmq1 = t.dm[0] * qdd;
        let dmq2 = t.dm[1] * qdd;
        for i in 0..2 {
            rhs[(i, 0)] -= dmq1[i];
            rhs[(i, 2)] -= dmq2[i];
        }
        let dqdd_dx = m_inv * rhs;

        let f = State::new(x[1], qdd[0], x[3], qdd[1]);
        let mut a = Matrix4::zeros();
        a[(0, 1)] = 1.0;
        a[(2, 3)] = 1.0;
        for j in 0..4 {
            a[(1, j)] = dqdd_dx[(0, j)];
            a[(3, j)] = dqdd_dx[(1, j)];
        }
        let mut bm = Matrix4x2::zeros();
        for j in 0..2 {
            bm[(1, j)] = m_inv[(0, j)];
            bm[(3, j)] = m_inv[(1, j)];
        }
        (f, a, bm)
    }

    /// Hessian of `mu' qdd(x, u)` in `z = (x, u)` (6 x 6, symmetric), analytic, from the output
    /// `(f, fx, fu)` of [`ArmParams::dynamics_jacobian`] at `x` (qdd and its first derivatives).
    ///
    /// ```text
    /// qdd = M^-1 r,  r = u - h - D qd,  lambda = M^-1 mu:
    /// d2 (mu' qdd) / dz_a dz_b = lambda' (r_ab - M_ab qdd) - lambda' M_a qdd_b - lambda' M_b qdd_a
    /// ```
    /// (`r_ab = -h_ab`: u and the damping enter linearly; M depends on the angles only).
    pub fn dynamics_hessian(
        &self,
        x: &State,
        f: &State,
        fx: &Matrix4<f64>,
        fu: &Matrix4x2<f64>,
        mu: &Vector2<f64>,
    ) -> Matrix6<f64> {
        let (_, b, _) = self.coefficients();
        let g1 = (self.m1 + self.m2) * self.g * self.l1;
        let g2 = self.m2 * self.g * self.l2;
        let (q1, w1, q2, w2) = (x[0], x[1], x[2], x[3]);
        let m = self.mass_only(x);
        let lam = solve2(&m, mu);
        let qdd = Vector2::new(f[1], f[3]);
        // dqdd/dz, columns in z order.
        let mut dq = [Vector2::zeros(); 6];
        for j in 0..4 {
            dq[j] = Vector2::new(fx[(1, j)], fx[(3, j)]);
        }
        for j in 0..2 {
            dq[4 + j] = Vector2::new(fu[(1, j)], fu[(3, j)]);
        }
        // h_ab of both rows (upper triangles of the 4 x 4 state blocks), dM/dq_a and d2M/dq_a dq_b
        // (indices 0 and 2 of z).
        let mut hh = [Matrix4::<f64>::zeros(); 2];
        let dm: [Matrix2<f64>; 2];
        let ddm: [[Matrix2<f64>; 2]; 2];
        match self.convention {
            Convention::Absolute => {
                let (s12, c12) = (q1 - q2).sin_cos();
                let (c1, c2) = (q1.cos(), q2.cos());
                let h1 = &mut hh[0];
                h1[(0, 0)] = -b * s12 * w2 * w2 - g1 * c1;
                h1[(0, 2)] = b * s12 * w2 * w2;
                h1[(2, 2)] = -b * s12 * w2 * w2;
                h1[(0, 3)] = 2.0 * b * c12 * w2;
                h1[(2, 3)] = -2.0 * b * c12 * w2;
                h1[(3, 3)] = 2.0 * b * s12;
                let h2 = &mut hh[1];
                h2[(0, 0)] = b * s12 * w1 * w1;
                h2[(0, 2)] = -b * s12 * w1 * w1;
                h2[(2, 2)] = b * s12 * w1 * w1 - g2 * c2;
                h2[(0, 1)] = -2.0 * b * c12 * w1;
                h2[(1, 2)] = 2.0 * b * c12 * w1;
                h2[(1, 1)] = -2.0 * b * s12;
                let d1 = Matrix2::new(0.0, -b * s12, -b * s12, 0.0);
                let n = Matrix2::new(0.0, -b * c12, -b * c12, 0.0);
                dm = [d1, -d1];
                ddm = [[n, -n], [-n, n]];
            }
            Convention::Relative => {
                let (s2, c2) = q2.sin_cos();
                let c1 = q1.cos();
                let c12 = (q1 + q2).cos();
                let v = 2.0 * w1 * w2 + w2 * w2;
                let h1 = &mut hh[0];
                h1[(0, 0)] = -g1 * c1 - g2 * c12;
                h1[(0, 2)] = -g2 * c12;
                h1[(2, 2)] = b * s2 * v - g2 * c12;
                h1[(1, 2)] = -2.0 * b * c2 * w2;
                h1[(2, 3)] = -2.0 * b * c2 * (w1 + w2);
                h1[(1, 3)] = -2.0 * b * s2;
                h1[(3, 3)] = -2.0 * b * s2;
                let h2 = &mut hh[1];
                h2[(0, 0)] = -g2 * c12;
                h2[(0, 2)] = -g2 * c12;
                h2[(2, 2)] = -b * s2 * w1 * w1 - g2 * c12;
                h2[(1, 2)] = 2.0 * b * c2 * w1;
                h2[(1, 1)] = 2.0 * b * s2;
                let d2 = Matrix2::new(-2.0 * b * s2, -b * s2, -b * s2, 0.0);
                let n = Matrix2::new(-2.0 * b * c2, -b * c2, -b * c2, 0.0);
                dm = [Matrix2::zeros(), d2];
                ddm = [[Matrix2::zeros(), Matrix2::zeros()], [Matrix2::zeros(), n]];
            }
        }
        let mut out = Matrix6::zeros();
        // lambda' r_ab = -lambda' h_ab on the state block.
        for a in 0..4 {
            for c in a..4 {
                let v = -(lam[0] * hh[0][(a, c)] + lam[1] * hh[1][(a, c)]);
                out[(a, c)] = v;
                out[(c, a)] = v;
            }
        }
        // The mass matrix's terms on the angles (z indices 0 and 2).
        let ma = [dm[0] * lam, dm[1] * lam];
        for (ia, &a) in [0usize, 2].iter().enumerate() {
            for (ib, &c) in [0usize, 2].iter().enumerate() {
                out[(a, c)] -= lam.dot(&(ddm[ia][ib] * qdd));
            }
            for c in 0..6 {
                let t = ma[ia].dot(&dq[c]);
                out[(a, c)] -= t;
                out[(c, a)] -= t;
            }
        }
        out
    }

    /// Inverse dynamics: the input that gives accelerations `qdd` at state `x`.
    pub fn inverse_dynamics(&self, x: &State, qdd: &Vector2<f64>) -> Input {
        self.mass_only(x) * qdd + self.bias(x) + self.damping_force(x)
    }

    /// Input that holds the arm still at angles `(x[0], x[2])` (gravity compensation); the rates in
    /// `x` are ignored.
    pub fn holding_input(&self, x: &State) -> Input {
        self.bias(&State::new(x[0], 0.0, x[2], 0.0))
    }

    /// Kinetic + potential energy \[J\] (potential zero at y = 0).
    pub fn energy(&self, x: &State) -> f64 {
        let qd = Vector2::new(x[1], x[3]);
        let kinetic = 0.5 * qd.dot(&(self.mass_only(x) * qd));
        let potential = self.g * (self.m1 * self.elbow(x)[1] + self.m2 * self.tip(x)[1]);
        kinetic + potential
    }
}

/// M^-1 of a 2x2 matrix; M is positive definite for every valid parameter set, so det > 0.
fn inverse2(m: &Matrix2<f64>) -> Matrix2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Matrix2::new(m[(1, 1)], -m[(0, 1)], -m[(1, 0)], m[(0, 0)]) / det
}

fn solve2(m: &Matrix2<f64>, rhs: &Vector2<f64>) -> Vector2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Vector2::new(
        (m[(1, 1)] * rhs[0] - m[(0, 1)] * rhs[1]) / det,
        (m[(0, 0)] * rhs[1] - m[(1, 0)] * rhs[0]) / det,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn params(convention: Convention) -> ArmParams {
        ArmParams {
            l1: 1.3,
            l2: 0.7,
            m1: 0.8,
            m2: 1.9,
            g: 9.81,
            damping1: 0.3,
            damping2: 0.15,
            convention,
        }
    }

    fn states() -> Vec<State> {
        vec![
            State::new(0.0, 0.0, 0.0, 0.0),
            State::new(0.3, -1.2, 2.1, 0.7),
            State::new(-2.5, 3.0, 0.4, -4.0),
            State::new(PI / 2.0, 0.0, PI / 2.0, 0.0),
            State::new(7.1, 0.5, -9.3, 2.2),
            State::new(1.0, 2.0, 1.0 + PI, -1.5),
        ]
    }

    const BOTH: [Convention; 2] = [Convention::Absolute, Convention::Relative];

    #[test]
    fn mass_matrix_symmetric_positive_definite() {
        for conv in BOTH {
            for p in [
                params(conv),
                ArmParams {
                    convention: conv,
                    ..ArmParams::default()
                },
            ] {
                for x in states() {
                    let m = p.mass_matrix(&x);
                    assert_eq!(m[(0, 1)], m[(1, 0)], "{conv:?} {x:?}");
                    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
                    assert!(m[(0, 0)] > 0.0 && det > 1e-6, "{conv:?} {x:?}: {m:?}");
                }
            }
        }
    }

    #[test]
    fn absolute_mass_matrix_matches_design_equation() {
        let p = params(Convention::Absolute);
        let x = State::new(0.4, 0.0, -1.1, 0.0);
        let m = p.mass_matrix(&x);
        let b = p.m2 * p.l1 * p.l2 * (0.4f64 + 1.1).cos();
        assert!((m[(0, 0)] - (p.m1 + p.m2) * p.l1 * p.l1).abs() < 1e-14);
        assert!((m[(0, 1)] - b).abs() < 1e-14);
        assert!((m[(1, 1)] - p.m2 * p.l2 * p.l2).abs() < 1e-14);
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let u = Input::new(1.7, -0.6);
        for conv in BOTH {
            let p = params(conv);
            for x in states() {
                let (f, a, b) = p.dynamics_jacobian(&x, &u);
                assert!((f - p.dynamics(&x, &u)).norm() < 1e-12);
                let eps = 1e-6;
                for j in 0..4 {
                    let mut dx = State::zeros();
                    dx[j] = eps;
                    let fd = (p.dynamics(&(x + dx), &u) - p.dynamics(&(x - dx), &u)) / (2.0 * eps);
                    for i in 0..4 {
                        let err = (a[(i, j)] - fd[i]).abs();
                        assert!(
                            err <= 1e-6 * (1.0 + fd[i].abs()),
                            "{conv:?} x={x:?} df{i}/dx{j}: analytic {} fd {}",
                            a[(i, j)],
                            fd[i]
                        );
                    }
                }
                for j in 0..2 {
                    let mut du = Input::zeros();
                    du[j] = eps;
                    let fd = (p.dynamics(&x, &(u + du)) - p.dynamics(&x, &(u - du))) / (2.0 * eps);
                    for i in 0..4 {
                        let err = (b[(i, j)] - fd[i]).abs();
                        assert!(err <= 1e-6 * (1.0 + fd[i].abs()), "{conv:?} df{i}/du{j}");
                    }
                }
            }
        }
    }

    #[test]
    fn hessian_matches_differences_of_the_jacobian() {
        let u = Input::new(1.7, -0.6);
        let mu = Vector2::new(0.8, -1.3);
        // mu' qdd's gradient in z = (x, u), from the analytic Jacobian.
        let grad = |p: &ArmParams, z: &[f64; 6]| -> [f64; 6] {
            let x = State::new(z[0], z[1], z[2], z[3]);
            let (_, a, b) = p.dynamics_jacobian(&x, &Input::new(z[4], z[5]));
            let mut g = [0.0; 6];
            for j in 0..4 {
                g[j] = mu[0] * a[(1, j)] + mu[1] * a[(3, j)];
            }
            for j in 0..2 {
                g[4 + j] = mu[0] * b[(1, j)] + mu[1] * b[(3, j)];
            }
            g
        };
        for conv in BOTH {
            let p = params(conv);
            for x in states() {
                let (f, a, b) = p.dynamics_jacobian(&x, &u);
                let h = p.dynamics_hessian(&x, &f, &a, &b, &mu);
                let z = [x[0], x[1], x[2], x[3], u[0], u[1]];
                let eps = 1e-6;
                for j in 0..6 {
                    let (mut zp, mut zm) = (z, z);
                    zp[j] += eps;
                    zm[j] -= eps;
                    let (gp, gm) = (grad(&p, &zp), grad(&p, &zm));
                    for i in 0..6 {
                        let fd = (gp[i] - gm[i]) / (2.0 * eps);
                        assert!(
                            (h[(i, j)] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                            "{conv:?} x={x:?} H[{i},{j}]: analytic {} fd {fd}",
                            h[(i, j)]
                        );
                    }
                }
                assert!((h - h.transpose()).norm() <= 1e-12 * (1.0 + h.norm()));
            }
        }
    }

    #[test]
    fn absolute_and_relative_models_agree_after_mapping() {
        let abs = ArmParams {
            damping1: 0.0,
            damping2: 0.0,
            ..params(Convention::Absolute)
        };
        let rel = ArmParams {
            convention: Convention::Relative,
            ..abs
        };
        let inputs = [
            Input::new(0.0, 0.0),
            Input::new(2.5, -1.5),
            Input::new(-7.0, 4.0),
        ];
        for xr in states() {
            let xa = rel.to_absolute(&xr);
            assert!((rel.from_absolute(&xa) - xr).norm() < 1e-14);
            assert!((rel.energy(&xr) - abs.energy(&xa)).abs() < 1e-10);
            assert!((rel.tip(&xr) - abs.tip(&xa)).norm() < 1e-14);
            for ur in inputs {
                let ua = ArmParams::relative_input_to_absolute(&ur);
                assert!((ArmParams::absolute_input_to_relative(&ua) - ur).norm() < 1e-14);
                let fr = rel.dynamics(&xr, &ur);
                let fa = abs.dynamics(&xa, &ua);
                // phi2'' = th1'' + th2'' in the relative convention
                let mapped = State::new(fr[0], fr[1], fr[0] + fr[2], fr[1] + fr[3]);
                assert!(
                    (mapped - fa).norm() < 1e-10,
                    "x={xr:?} u={ur:?}: {mapped:?} vs {fa:?}"
                );
            }
        }
    }

    #[test]
    fn inverse_dynamics_inverts_accelerations() {
        for conv in BOTH {
            let p = params(conv);
            for x in states() {
                let u = Input::new(3.0 * x[0].sin(), -2.0 + x[1]);
                let qdd = p.accelerations(&x, &u);
                let back = p.inverse_dynamics(&x, &qdd);
                assert!((back - u).norm() < 1e-10, "{conv:?} {x:?}");
                let qdd2 = Vector2::new(0.7, -1.3);
                assert!(
                    (p.accelerations(&x, &p.inverse_dynamics(&x, &qdd2)) - qdd2).norm() < 1e-10
                );
            }
        }
    }

    #[test]
    fn holding_input_gives_zero_acceleration() {
        for conv in BOTH {
            let p = params(conv);
            for x in states() {
                let still = State::new(x[0], 0.0, x[2], 0.0);
                let u = p.holding_input(&x);
                let f = p.dynamics(&still, &u);
                assert!(f.norm() < 1e-12, "{conv:?} {x:?}: {f:?}");
            }
        }
    }

    #[test]
    fn paper_start_and_goal_need_zero_holding_torque() {
        let p = ArmParams::default();
        for x in [
            State::new(PI / 2.0, 0.0, PI / 2.0, 0.0),
            State::new(-PI / 2.0, 0.0, -PI / 2.0, 0.0),
            State::new(1.5 * PI, 0.0, 1.5 * PI, 0.0),
        ] {
            assert!(p.holding_input(&x).norm() < 1e-12, "{x:?}");
        }
        // Horizontal links need the full gravity moments.
        let u = p.holding_input(&State::zeros());
        assert!((u[0] - 2.0 * 9.81).abs() < 1e-12 && (u[1] - 9.81).abs() < 1e-12);
    }

    #[test]
    fn energy_of_paper_configurations() {
        let p = ArmParams::default();
        let up = p.energy(&State::new(PI / 2.0, 0.0, PI / 2.0, 0.0));
        let down = p.energy(&State::new(-PI / 2.0, 0.0, -PI / 2.0, 0.0));
        // elbow at y = +-1, tip at y = +-2
        assert!((up - 3.0 * 9.81).abs() < 1e-12);
        assert!((up - down - 6.0 * 9.81).abs() < 1e-12);
    }
}
