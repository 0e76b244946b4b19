//! Kinematics (link directions, elbow and tip) and exact whole-body clearance of both links to
//! circular obstacles, with the smooth constraint `d^2 - r^2` and its state gradient.
//!
//! ```text
//! link from P, unit direction e, length L; circle (C, r):
//!   s* = clamp((C - P).e, 0, L)     w = P + s* e - C     d = |w|     clearance h = d - r
//! d^2 is C1 in the state: s* minimises |P + s e - C|^2 on [0, L], so (envelope theorem, or the
//! chain rule through s*, whose own term vanishes) d(d^2)/dtheta = 2 w . (dP/dtheta + s* de/dtheta)
//! ```

use nalgebra::{Vector2, Vector4};

use crate::{ArmParams, Convention, State};

/// A circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// centre \[m\]
    pub center: Vector2<f64>,
    /// radius \[m\], > 0
    pub r: f64,
}

/// Which link a clearance value belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    Link1,
    Link2,
}

/// One smooth clearance constraint `c(x) = d^2 - r^2 >= 0` between one link and one circle, with its
/// gradient in the state (entries 1 and 3, the rates, are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearanceConstraint {
    pub link: Link,
    /// index of the circle in the slice passed in
    pub circle: usize,
    /// `d^2 - r^2` \[m^2\]
    pub value: f64,
    /// d value / d x
    pub gradient: Vector4<f64>,
    /// `d - r` \[m\]
    pub clearance: f64,
}

fn unit(phi: f64) -> Vector2<f64> {
    let (s, c) = phi.sin_cos();
    Vector2::new(c, s)
}

/// `e` turned by +90 deg: d e(phi) / d phi.
fn perp(e: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-e[1], e[0])
}

/// Closest point parameter and offset `w = P + s* e - C`.
fn closest(p: &Vector2<f64>, e: &Vector2<f64>, len: f64, c: &Vector2<f64>) -> (f64, Vector2<f64>) {
    let s = (c - p).dot(e).clamp(0.0, len);
    (s, p + e * s - c)
}

impl Circle {
    /// A circle with a finite centre and a finite radius > 0.
    pub fn new(center: Vector2<f64>, r: f64) -> Result<Circle, crate::ParamError> {
        for (field, value) in [
            ("obstacle_x", center[0]),
            ("obstacle_y", center[1]),
            ("obstacle_r", r),
        ] {
            if !value.is_finite() {
                return Err(crate::ParamError {
                    field,
                    value,
                    reason: "must be finite",
                });
            }
        }
        if r <= 0.0 {
            return Err(crate::ParamError {
                field: "obstacle_r",
                value: r,
                reason: "must be > 0",
            });
        }
        Ok(Circle { center, r })
    }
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
}

/// Exact distance from the segment `P + s e, s in [0, len]` (unit `e`) to the circle's centre, minus r.
pub fn segment_clearance(p: &Vector2<f64>, e: &Vector2<f64>, len: f64, circle: &Circle) -> f64 {
    let (_, w) = closest(p, e, len, &circle.center);
    w.norm() - circle.r
}

/// Minimum clearance `d - r` \[m\] of the whole arm (both links) to all circles; +inf with no circles.
pub fn clearance(params: &ArmParams, x: &State, circles: &[Circle]) -> f64 {
    let (phi1, phi2) = params.link_angles(x);
    let e1 = unit(phi1);
    let e2 = unit(phi2);
    let origin = Vector2::zeros();
    let elbow = e1 * params.l1;
    circles
        .iter()
        .map(|c| {
            segment_clearance(&origin, &e1, params.l1, c)
                .min(segment_clearance(&elbow, &e2, params.l2, c))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Every (link, circle) constraint with its gradient, link 1 first, circle order kept; appended to `out`
/// (cleared first) so the caller can reuse the allocation.
pub fn clearance_constraints(
    params: &ArmParams,
    x: &State,
    circles: &[Circle],
    out: &mut Vec<ClearanceConstraint>,
) {
    out.clear();
    let (phi1, phi2) = params.link_angles(x);
    let e1 = unit(phi1);
    let e2 = unit(phi2);
    let n1 = perp(&e1);
    let n2 = perp(&e2);
    let origin = Vector2::zeros();
    let elbow = e1 * params.l1;
    for (i, c) in circles.iter().enumerate() {
        let (s, w) = closest(&origin, &e1, params.l1, &c.center);
        // Link 1 turns with phi1 = theta1 in both conventions.
        let g_th1 = 2.0 * s * w.dot(&n1);
        out.push(constraint(Link::Link1, i, &w, c.r, g_th1, 0.0));
    }
    for (i, c) in circles.iter().enumerate() {
        let (s, w) = closest(&elbow, &e2, params.l2, &c.center);
        // The elbow moves with theta1; the direction of link 2 depends on phi2.
        let via_elbow = 2.0 * params.l1 * w.dot(&n1);
        let via_dir = 2.0 * s * w.dot(&n2);
        let (g_th1, g_th2) = match params.convention {
            Convention::Absolute => (via_elbow, via_dir),
            Convention::Relative => (via_elbow + via_dir, via_dir),
        };
        out.push(constraint(Link::Link2, i, &w, c.r, g_th1, g_th2));
    }
}

fn constraint(
    link: Link,
    circle: usize,
    w: &Vector2<f64>,
    r: f64,
    g_th1: f64,
    g_th2: f64,
) -> ClearanceConstraint {
    let d2 = w.norm_squared();
    ClearanceConstraint {
        link,
        circle,
        value: d2 - r * r,
        gradient: Vector4::new(g_th1, 0.0, g_th2, 0.0),
        clearance: d2.sqrt() - r,
    }
}

/// Squared distance `d^2` of one link to one circle's centre: smooth in time even where the link
/// sweeps through the centre, which is what makes it the quantity to minimise.
pub(crate) fn link_distance_sq(params: &ArmParams, x: &State, link: Link, circle: &Circle) -> f64 {
    let (phi1, phi2) = params.link_angles(x);
    let e1 = unit(phi1);
    let (_, w) = match link {
        Link::Link1 => closest(&Vector2::zeros(), &e1, params.l1, &circle.center),
        Link::Link2 => closest(&(e1 * params.l1), &unit(phi2), params.l2, &circle.center),
    };
    w.norm_squared()
}

/// Clearance `d - r` of one link to one circle.
#[cfg(test)]
fn link_clearance(params: &ArmParams, x: &State, link: Link, circle: &Circle) -> f64 {
    link_distance_sq(params, x, link, circle).sqrt() - circle.r
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn circle(x: f64, y: f64, r: f64) -> Circle {
        Circle::new(Vector2::new(x, y), r).unwrap()
    }

    fn paper_obstacle() -> Circle {
        circle(0.75, 0.0, 0.4)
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
                clearance_constraints(&p, &x, &[c], &mut cons);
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
                assert!(
                    (cons[0].value - ((h1 + r).powi(2) - r * r)).abs() < 1e-12,
                    "{what}"
                );
                assert!(
                    (cons[1].value - ((h2 + r).powi(2) - r * r)).abs() < 1e-12,
                    "{what}"
                );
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
        assert_eq!(clearance(&p, &x, &[]), f64::INFINITY);
        let cs = [
            circle(1.0, 2.0, 0.5),
            circle(1.5, -0.7, 0.2),
            circle(-1.0, 0.0, 0.1),
        ];
        assert!((clearance(&p, &x, &cs) - 0.5).abs() < 1e-12);
        let mut cons = Vec::new();
        clearance_constraints(&p, &x, &cs, &mut cons);
        let order: Vec<(Link, usize)> = cons.iter().map(|c| (c.link, c.circle)).collect();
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
        clearance_constraints(&p, &x, &cs[..1], &mut cons);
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
                clearance_constraints(&p, &x, &circles, &mut cons);
                for j in 0..4 {
                    let eps = 1e-6;
                    let mut dx = State::zeros();
                    dx[j] = eps;
                    clearance_constraints(&p, &(x + dx), &circles, &mut plus);
                    clearance_constraints(&p, &(x - dx), &circles, &mut minus);
                    for k in 0..cons.len() {
                        let fd = (plus[k].value - minus[k].value) / (2.0 * eps);
                        let g = cons[k].gradient[j];
                        assert!(
                            (g - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                            "{conv:?} x={x:?} {:?} circle {} d/dx{j}: {g} vs {fd}",
                            cons[k].link,
                            cons[k].circle
                        );
                    }
                }
                for c in &cons {
                    assert_eq!(c.gradient[1], 0.0);
                    assert_eq!(c.gradient[3], 0.0);
                    let d = (c.value + circles[c.circle].r.powi(2)).sqrt();
                    assert!((d - circles[c.circle].r - c.clearance).abs() < 1e-12);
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

    #[test]
    fn circle_validation_names_the_field() {
        assert!(Circle::new(Vector2::new(0.0, 0.0), 0.0).is_err());
        let e = Circle::new(Vector2::new(f64::NAN, 0.0), 1.0).unwrap_err();
        assert_eq!(e.field, "obstacle_x");
        assert_eq!(
            Circle::new(Vector2::new(0.0, 0.0), -1.0)
                .unwrap_err()
                .to_string(),
            "obstacle_r must be > 0, was -1"
        );
    }
}
