//! Kinematics (link directions, elbow and tip) and exact whole-body clearance `d - r` of both links
//! to obstacles of any [`Obstacle`] shape, with its gradient in the joint angles. The optimiser's
//! constraint is `d - r`, not the smoother `d^2 - r^2`, whose gradient vanishes where a link
//! crosses a circle's centre and traps a penalised SQP there.
//!
//! ```text
//! link from P, unit direction e, length L; obstacle core nearest at K:
//!   w = P + s* e - K     d = |w|     clearance h = d - r
//! d^2 is C1 in the state: s* minimises the distance on [0, L], so (envelope theorem, or the
//! chain rule through s*, whose own term vanishes) d(d^2)/dtheta = 2 w . (dP/dtheta + s* de/dtheta)
//! and dh/dtheta = d(d^2)/dtheta / (2 d), taken at d >= MIN_DISTANCE.
//! ```

use nalgebra::{Matrix2, Vector2, Vector4};

use crate::obstacle::{Circle, MIN_DISTANCE, Obstacle, segment_clearance};
use crate::{ArmParams, Convention, State};

/// Which link a clearance value belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    Link1,
    Link2,
}

/// One clearance constraint `d - r >= margin` between one link and one obstacle, with its
/// gradient in the state (entries 1 and 3, the rates, are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearanceConstraint {
    pub link: Link,
    /// index of the obstacle in the slice passed in
    pub obstacle: usize,
    /// `d - r - margin` \[m\], the constraint's value
    pub value: f64,
    /// d value / d x (that of `d - r`)
    pub gradient: Vector4<f64>,
    /// `d - r` \[m\]
    pub clearance: f64,
    /// `w / d`: d clearance / d (link point); an obstacle moving with `v` changes it by `-normal . v`
    pub normal: Vector2<f64>,
}

impl ClearanceConstraint {
    /// A placeholder for preallocated buffers.
    pub const EMPTY: ClearanceConstraint = ClearanceConstraint {
        link: Link::Link1,
        obstacle: 0,
        value: 0.0,
        gradient: Vector4::new(0.0, 0.0, 0.0, 0.0),
        clearance: 0.0,
        normal: Vector2::new(0.0, 0.0),
    };
}

fn unit(phi: f64) -> Vector2<f64> {
    let (s, c) = phi.sin_cos();
    Vector2::new(c, s)
}

/// `e` turned by +90 deg: d e(phi) / d phi.
fn perp(e: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-e[1], e[0])
}

impl ArmParams {
    /// Absolute directions (phi1, phi2) of link 1 and link 2 \[rad\].
    pub fn link_angles(&self, x: &State) -> (f64, f64) {
        match self.convention {
            Convention::Absolute => (x[0], x[2]),
            Convention::Relative => (x[0], x[0] + x[2]),
        }
    }

    /// Elbow position \[m\].
    pub fn elbow(&self, x: &State) -> Vector2<f64> {
        unit(x[0]) * self.l1
    }

    /// Tip (end effector) position \[m\].
    pub fn tip(&self, x: &State) -> Vector2<f64> {
        let (phi1, phi2) = self.link_angles(x);
        unit(phi1) * self.l1 + unit(phi2) * self.l2
    }

    /// The two links as segments `(start, unit direction, length)`, link 1 first.
    pub fn segments(&self, x: &State) -> [(Vector2<f64>, Vector2<f64>, f64); 2] {
        let (phi1, phi2) = self.link_angles(x);
        let e1 = unit(phi1);
        [
            (Vector2::zeros(), e1, self.l1),
            (e1 * self.l1, unit(phi2), self.l2),
        ]
    }
}

/// Clearance `d - r` \[m\] of one link to one obstacle.
pub fn link_clearance<O: Obstacle>(params: &ArmParams, x: &State, link: Link, obstacle: &O) -> f64 {
    let (p, e, len) = params.segments(x)[link as usize];
    segment_clearance(&p, &e, len, obstacle)
}

/// Minimum clearance `d - r` \[m\] of the whole arm (both links) to all obstacles; +inf with none.
pub fn clearance<O: Obstacle>(params: &ArmParams, x: &State, obstacles: &[O]) -> f64 {
    let [(origin, e1, l1), (elbow, e2, l2)] = params.segments(x);
    obstacles
        .iter()
        .map(|c| segment_clearance(&origin, &e1, l1, c).min(segment_clearance(&elbow, &e2, l2, c)))
        .fold(f64::INFINITY, f64::min)
}

/// Every (link, obstacle) constraint `d - r >= margin` with its gradient, link 1 first, obstacle
/// order kept; appended to `out` (cleared first) so the caller can reuse the allocation.
pub fn clearance_constraints<O: Obstacle>(
    params: &ArmParams,
    x: &State,
    obstacles: &[O],
    margin: f64,
    out: &mut Vec<ClearanceConstraint>,
) {
    clearance_constraints_at(params, x, obstacles, &[], 0.0, margin, out);
}

/// [`clearance_constraints`] to obstacles moving at constant velocity, at time `t` \[s\] after
/// the one their positions are for: obstacle i is moved by `velocities[i] t` (none past the end).
pub fn clearance_constraints_at<O: Obstacle>(
    params: &ArmParams,
    x: &State,
    obstacles: &[O],
    velocities: &[Vector2<f64>],
    t: f64,
    margin: f64,
    out: &mut Vec<ClearanceConstraint>,
) {
    out.clear();
    let [(origin, e1, l1), (elbow, e2, l2)] = params.segments(x);
    let n1 = perp(&e1);
    let n2 = perp(&e2);
    for (i, c) in obstacles.iter().enumerate() {
        let moved = velocities.get(i).map(|v| c.translated(&(v * t)));
        let c = moved.as_ref().unwrap_or(c);
        let (s, w) = c.closest(&origin, &e1, l1);
        // Link 1 turns with phi1 = theta1 in both conventions.
        let g_th1 = 2.0 * s * w.dot(&n1);
        out.push(constraint(
            Link::Link1,
            i,
            &w,
            c.radius(),
            margin,
            g_th1,
            0.0,
        ));
    }
    for (i, c) in obstacles.iter().enumerate() {
        let moved = velocities.get(i).map(|v| c.translated(&(v * t)));
        let c = moved.as_ref().unwrap_or(c);
        let (s, w) = c.closest(&elbow, &e2, l2);
        // The elbow moves with theta1; the direction of link 2 depends on phi2.
        let via_elbow = 2.0 * l1 * w.dot(&n1);
        let via_dir = 2.0 * s * w.dot(&n2);
        let (g_th1, g_th2) = match params.convention {
            Convention::Absolute => (via_elbow, via_dir),
            Convention::Relative => (via_elbow + via_dir, via_dir),
        };
        out.push(constraint(
            Link::Link2,
            i,
            &w,
            c.radius(),
            margin,
            g_th1,
            g_th2,
        ));
    }
}

/// Hessian in (theta1, theta2) of the clearance `d - r` of `link` to `circle` (at its position
/// of the moment), analytic; `None` within [`MIN_DISTANCE`] of the core (the gradient's kink).
///
/// ```text
/// X(phi, s) = P + s e   link point, absolute link angles phi,  w = X(s*) - K,  d = |w|
/// J = dX/dphi, T_ab = w . d2X/dphi_a dphi_b (at fixed s),  sigma_a = e . X_a + w . de/dphi_a
/// H_phi = (J'J + T - (J'w)(J'w)' / d^2 - [0 < s* < L] sigma sigma') / d
/// ```
/// (the last term: s* moves with phi inside the link, d2 min_s = d2_phiphi - d2_phis d2_sphi / d2_ss
/// with d2_ss = 1 / d), then `H = M' H_phi M` with `phi = M theta` of the convention.
pub fn circle_clearance_hessian(
    params: &ArmParams,
    x: &State,
    circle: &Circle,
    link: Link,
) -> Option<Matrix2<f64>> {
    let [(origin, e1, l1), (elbow, e2, l2)] = params.segments(x);
    let (n1, n2) = (perp(&e1), perp(&e2));
    let zero = Vector2::zeros();
    // X_a, the diagonal d2X/dphi_a^2 (the mixed one is 0) and de/dphi_a, once s is known.
    let (p, e, len) = match link {
        Link::Link1 => (origin, e1, l1),
        Link::Link2 => (elbow, e2, l2),
    };
    let (s, w) = circle.closest(&p, &e, len);
    let d = w.norm_squared().sqrt();
    if d < MIN_DISTANCE {
        return None;
    }
    let (xa, xaa, ea) = match link {
        Link::Link1 => ([n1 * s, zero], [-e1 * s, zero], [n1, zero]),
        Link::Link2 => ([n1 * l1, n2 * s], [-e1 * l1, -e2 * s], [zero, n2]),
    };
    let interior = s > 0.0 && s < len;
    let jw = [w.dot(&xa[0]), w.dot(&xa[1])];
    let sigma = [e.dot(&xa[0]) + w.dot(&ea[0]), e.dot(&xa[1]) + w.dot(&ea[1])];
    let mut hp = Matrix2::zeros();
    for a in 0..2 {
        for b in 0..2 {
            let mut v = xa[a].dot(&xa[b]) - jw[a] * jw[b] / (d * d);
            if a == b {
                v += w.dot(&xaa[a]);
            }
            if interior {
                v -= sigma[a] * sigma[b];
            }
            hp[(a, b)] = v / d;
        }
    }
    let m = match params.convention {
        Convention::Absolute => Matrix2::identity(),
        Convention::Relative => Matrix2::new(1.0, 0.0, 1.0, 1.0),
    };
    Some(m.transpose() * hp * m)
}

/// The constraint from the offset `w` and the gradient of `d^2` in (theta1, theta2).
fn constraint(
    link: Link,
    obstacle: usize,
    w: &Vector2<f64>,
    r: f64,
    margin: f64,
    g_th1: f64,
    g_th2: f64,
) -> ClearanceConstraint {
    let d = w.norm_squared().sqrt();
    let clearance = d - r;
    let scale = 2.0 * d.max(MIN_DISTANCE);
    ClearanceConstraint {
        link,
        obstacle,
        value: clearance - margin,
        gradient: Vector4::new(g_th1 / scale, 0.0, g_th2 / scale, 0.0),
        clearance,
        normal: w / d.max(MIN_DISTANCE),
    }
}

/// Squared distance `d^2` of one link to one obstacle's core: smooth in time even where the link
/// sweeps through the core, which is what makes it the quantity to minimise.
pub(crate) fn link_distance_sq<O: Obstacle>(
    params: &ArmParams,
    x: &State,
    link: Link,
    obstacle: &O,
) -> f64 {
    let (p, e, len) = params.segments(x)[link as usize];
    obstacle.closest(&p, &e, len).1.norm_squared()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::{Circle, NONE};
    use std::f64::consts::PI;

    fn circle(x: f64, y: f64, r: f64) -> Circle {
        Circle::new(Vector2::new(x, y), r).unwrap()
    }

    fn paper_obstacle() -> Circle {
        circle(0.75, 0.0, 0.4)
    }

    #[test]
    fn circle_clearance_hessian_matches_differences_of_the_gradient() {
        let circles = [
            circle(0.75, 0.0, 0.4),
            circle(-0.6, 1.1, 0.3),
            circle(1.6, 0.9, 0.2),
        ];
        let states = [
            State::new(0.3, 0.0, 1.9, 0.0),
            State::new(-0.4, 0.0, 0.2, 0.0),
            State::new(2.2, 0.0, -1.0, 0.0),
            State::new(1.2, 0.0, 2.8, 0.0),
        ];
        let (mut out, mut outp, mut outm) = (Vec::new(), Vec::new(), Vec::new());
        let mut interior = 0;
        for conv in [Convention::Absolute, Convention::Relative] {
            let p = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            for x in states {
                clearance_constraints(&p, &x, &circles, 0.0, &mut out);
                for (j, c) in out.iter().enumerate() {
                    let (link, i) = (c.link, c.obstacle);
                    let h = circle_clearance_hessian(&p, &x, &circles[i], link).unwrap();
                    let (pt, e, len) = p.segments(&x)[link as usize];
                    let (s, _) = circles[i].closest(&pt, &e, len);
                    interior += usize::from(s > 0.0 && s < len);
                    for (col, ia) in [0usize, 2].iter().enumerate() {
                        let eps = 1e-6;
                        let (mut xp, mut xm) = (x, x);
                        xp[*ia] += eps;
                        xm[*ia] -= eps;
                        clearance_constraints(&p, &xp, &circles, 0.0, &mut outp);
                        clearance_constraints(&p, &xm, &circles, 0.0, &mut outm);
                        for (row, ib) in [0usize, 2].iter().enumerate() {
                            let fd = (outp[j].gradient[*ib] - outm[j].gradient[*ib]) / (2.0 * eps);
                            assert!(
                                (h[(row, col)] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                                "{conv:?} x={x:?} pair {j}: H[{row},{col}] {} against {fd}",
                                h[(row, col)]
                            );
                        }
                    }
                }
            }
        }
        // Both cases of the closest point: inside a link and at one of its ends.
        assert!(interior > 0 && interior < 2 * 2 * states.len() * circles.len());
    }

    #[test]
    fn segment_clearance_inside_on_and_outside() {
        let p = Vector2::new(0.0, 0.0);
        let e = Vector2::new(1.0, 0.0);
        // closest point interior
        assert!((segment_clearance(&p, &e, 2.0, &circle(1.0, 0.5, 0.3)) - 0.2).abs() < 1e-15);
        assert!(segment_clearance(&p, &e, 2.0, &circle(1.0, 0.5, 0.5)).abs() < 1e-15);
        assert!((segment_clearance(&p, &e, 2.0, &circle(1.0, 0.1, 0.5)) + 0.4).abs() < 1e-15);
        // centre on the segment: deepest penetration is -r
        assert!((segment_clearance(&p, &e, 2.0, &circle(1.0, 0.0, 0.5)) + 0.5).abs() < 1e-15);
        // s* clamped at the start
        assert!((segment_clearance(&p, &e, 2.0, &circle(-3.0, 4.0, 1.0)) - 4.0).abs() < 1e-14);
        // s* clamped at the end
        assert!((segment_clearance(&p, &e, 2.0, &circle(5.0, 4.0, 1.0)) - 4.0).abs() < 1e-14);
        assert!((segment_clearance(&p, &e, 2.0, &circle(2.5, 0.0, 0.5))).abs() < 1e-15);
        assert!((segment_clearance(&p, &e, 2.0, &circle(2.3, 0.0, 0.5)) + 0.2).abs() < 1e-14);
    }

    #[test]
    fn link_clearances_in_both_conventions() {
        // In a frame where link 1 lies along +x and link 2 along +y from (1, 0); the whole picture
        // is turned by alpha so the two conventions see different theta2 for the same arm.
        let alpha = 0.4f64;
        let turn = |x: f64, y: f64| {
            let (s, c) = alpha.sin_cos();
            Vector2::new(c * x - s * y, s * x + c * y)
        };
        let cases = [
            // (circle in the link frame, link 1 clearance, link 2 clearance)
            // below link 1: interior closest point on link 1, link 2 clamped at the elbow
            (
                (0.5, -0.3, 0.2),
                0.1,
                (0.5f64 * 0.5 + 0.3 * 0.3).sqrt() - 0.2,
            ),
            (
                (0.5, -0.3, 0.3),
                0.0,
                (0.5f64 * 0.5 + 0.3 * 0.3).sqrt() - 0.3,
            ),
            (
                (0.5, -0.3, 0.35),
                -0.05,
                (0.5f64 * 0.5 + 0.3 * 0.3).sqrt() - 0.35,
            ),
            // beside link 2: interior closest point on link 2, link 1 clamped at the elbow
            (
                (1.5, 0.5, 0.3),
                (0.5f64 * 0.5 + 0.5 * 0.5).sqrt() - 0.3,
                0.2,
            ),
            (
                (1.3, 0.5, 0.3),
                (0.3f64 * 0.3 + 0.5 * 0.5).sqrt() - 0.3,
                0.0,
            ),
            (
                (1.2, 0.5, 0.3),
                (0.2f64 * 0.2 + 0.5 * 0.5).sqrt() - 0.3,
                -0.1,
            ),
            // above the tip: link 2 clamped at its end
            ((1.0, 1.6, 0.4), 1.6 - 0.4, 0.2),
            ((1.0, 1.4, 0.4), 1.4 - 0.4, 0.0),
            ((1.0, 1.3, 0.4), 1.3 - 0.4, -0.1),
            // behind the shoulder: link 1 clamped at the origin, link 2 at the elbow
            (
                (-0.6, -0.8, 0.5),
                0.5,
                (1.6f64 * 1.6 + 0.8 * 0.8).sqrt() - 0.5,
            ),
            (
                (-0.3, -0.4, 0.5),
                0.0,
                (1.3f64 * 1.3 + 0.4 * 0.4).sqrt() - 0.5,
            ),
            (
                (-0.3, -0.4, 0.6),
                -0.1,
                (1.3f64 * 1.3 + 0.4 * 0.4).sqrt() - 0.6,
            ),
        ];
        for conv in [Convention::Absolute, Convention::Relative] {
            let p = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            let x = match conv {
                Convention::Absolute => State::new(alpha, 0.0, alpha + PI / 2.0, 0.0),
                Convention::Relative => State::new(alpha, 0.0, PI / 2.0, 0.0),
            };
            let mut cons = Vec::new();
            for ((cx, cy, r), h1, h2) in cases {
                let c = Circle {
                    center: turn(cx, cy),
                    r,
                };
                clearance_constraints(&p, &x, &[c], 0.0, &mut cons);
                assert_eq!(cons.len(), 2);
                assert_eq!(cons[0].link, Link::Link1);
                assert_eq!(cons[1].link, Link::Link2);
                let what = format!("{conv:?} circle ({cx}, {cy}, {r})");
                assert!(
                    (cons[0].clearance - h1).abs() < 1e-12,
                    "{what}: link 1 {}",
                    cons[0].clearance
                );
                assert!(
                    (cons[1].clearance - h2).abs() < 1e-12,
                    "{what}: link 2 {}",
                    cons[1].clearance
                );
                assert_eq!(cons[0].value, cons[0].clearance, "{what}");
                assert_eq!(cons[1].value, cons[1].clearance, "{what}");
                assert!((link_clearance(&p, &x, Link::Link1, &c) - h1).abs() < 1e-12);
                assert!((link_clearance(&p, &x, Link::Link2, &c) - h2).abs() < 1e-12);
                assert!(
                    (clearance(&p, &x, &[c]) - h1.min(h2)).abs() < 1e-12,
                    "{what}"
                );
            }
        }
    }

    #[test]
    fn clearance_with_several_circles_and_none() {
        let p = ArmParams::default();
        let x = State::new(0.0, 0.0, 0.0, 0.0);
        assert_eq!(clearance(&p, &x, NONE), f64::INFINITY);
        let cs = [
            circle(1.0, 2.0, 0.5),
            circle(1.5, -0.7, 0.2),
            circle(-1.0, 0.0, 0.1),
        ];
        assert!((clearance(&p, &x, &cs) - 0.5).abs() < 1e-12);
        let mut cons = Vec::new();
        clearance_constraints(&p, &x, &cs, 0.0, &mut cons);
        let order: Vec<(Link, usize)> = cons.iter().map(|c| (c.link, c.obstacle)).collect();
        assert_eq!(
            order,
            vec![
                (Link::Link1, 0),
                (Link::Link1, 1),
                (Link::Link1, 2),
                (Link::Link2, 0),
                (Link::Link2, 1),
                (Link::Link2, 2)
            ]
        );
        clearance_constraints(&p, &x, &cs[..1], 0.0, &mut cons);
        assert_eq!(cons.len(), 2);
    }

    #[test]
    fn paper_link1_collides_iff_within_32_23_degrees() {
        let p = ArmParams::default();
        let c = [paper_obstacle()];
        let h1 = |deg: f64| {
            let x = State::new(deg.to_radians(), 0.0, PI / 2.0, 0.0);
            link_clearance(&p, &x, Link::Link1, &c[0])
        };
        assert!(h1(32.0) < 0.0);
        assert!(h1(-32.0) < 0.0);
        assert!(h1(32.0 + 360.0) < 0.0);
        assert!(h1(32.5) > 0.0);
        assert!(h1(-32.5) > 0.0);
        assert!(h1(-32.5 - 720.0) > 0.0);
        let exact = (0.4f64 / 0.75).asin().to_degrees();
        assert!((exact - 32.231).abs() < 1e-3);
        assert!(h1(exact).abs() < 1e-12);
        assert!(h1(exact - 1e-6) < 0.0 && h1(exact + 1e-6) > 0.0);
        for i in 0..720 {
            let deg = i as f64 * 0.5 - 180.0 + 0.25;
            assert_eq!(h1(deg) < 0.0, deg.abs() < exact, "theta1 = {deg} deg");
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let circles = [
            paper_obstacle(),
            circle(0.2, 1.4, 0.3),
            circle(-1.1, -0.4, 0.25),
            circle(1.7, 0.9, 0.6),
        ];
        let states = [
            State::new(0.3, 1.0, 1.2, -2.0),
            State::new(2.0, 0.0, -0.7, 0.0),
            State::new(-1.3, 0.0, 0.9, 0.0),
            State::new(0.8, 0.0, 2.6, 0.0),
            State::new(4.1, 0.0, -2.2, 0.0),
            State::new(PI / 2.0 + 0.3, 0.0, PI / 2.0 - 0.2, 0.0),
        ];
        for conv in [Convention::Absolute, Convention::Relative] {
            let p = ArmParams {
                l1: 1.1,
                l2: 0.9,
                convention: conv,
                ..ArmParams::default()
            };
            let mut cons = Vec::new();
            let mut plus = Vec::new();
            let mut minus = Vec::new();
            for x in states {
                clearance_constraints(&p, &x, &circles, 0.02, &mut cons);
                for j in 0..4 {
                    let eps = 1e-6;
                    let mut dx = State::zeros();
                    dx[j] = eps;
                    clearance_constraints(&p, &(x + dx), &circles, 0.02, &mut plus);
                    clearance_constraints(&p, &(x - dx), &circles, 0.02, &mut minus);
                    for k in 0..cons.len() {
                        let fd = (plus[k].value - minus[k].value) / (2.0 * eps);
                        let g = cons[k].gradient[j];
                        assert!(
                            (g - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                            "{conv:?} x={x:?} {:?} circle {} d/dx{j}: {g} vs {fd}",
                            cons[k].link,
                            cons[k].obstacle
                        );
                    }
                }
                for c in &cons {
                    assert_eq!(c.gradient[1], 0.0);
                    assert_eq!(c.gradient[3], 0.0);
                    assert_eq!(c.value, c.clearance - 0.02);
                    let o = &circles[c.obstacle];
                    assert_eq!(c.clearance, link_clearance(&p, &x, c.link, o));
                }
            }
        }
    }

    #[test]
    fn kinematics_per_convention() {
        let abs = ArmParams::default();
        let rel = ArmParams {
            convention: Convention::Relative,
            ..abs
        };
        let x = State::new(PI / 2.0, 0.0, PI / 2.0, 0.0);
        assert!((abs.tip(&x) - Vector2::new(0.0, 2.0)).norm() < 1e-12);
        assert!((rel.tip(&x) - Vector2::new(-1.0, 1.0)).norm() < 1e-12);
        assert!((rel.elbow(&x) - Vector2::new(0.0, 1.0)).norm() < 1e-12);
        assert_eq!(rel.link_angles(&x), (PI / 2.0, PI));
    }
}
