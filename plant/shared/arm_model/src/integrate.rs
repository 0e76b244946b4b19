//! Time integration: single RK4 and forward Euler steps (the controller's discretisations) and the
//! plant's accurate interval integrator with a minimum clearance that is dense in time.

use crate::geometry::link_distance_sq;
use nalgebra::Vector2;

use crate::{ArmParams, ClearanceConstraint, Input, Obstacle, State, clearance_constraints_at};

/// One classical RK4 step of `f` with `u` held.
pub fn rk4_step(params: &ArmParams, x: &State, u: &Input, h: f64) -> State {
    rk4_with_k1(params, x, &params.dynamics(x, u), u, h)
}

fn rk4_with_k1(params: &ArmParams, x: &State, k1: &State, u: &Input, h: f64) -> State {
    let k2 = params.dynamics(&(x + k1 * (0.5 * h)), u);
    let k3 = params.dynamics(&(x + k2 * (0.5 * h)), u);
    let k4 = params.dynamics(&(x + k3 * h), u);
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// One forward Euler step (the paper's discretisation).
pub fn euler_step(params: &ArmParams, x: &State, u: &Input, h: f64) -> State {
    x + params.dynamics(x, u) * h
}

/// Result of [`integrate_interval`]: the final state and the minimum clearance over the interval,
/// found densely in time (internal substeps of at most `max_substep` seconds plus local
/// refinement), both ends included.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalResult {
    /// state at the end of the interval
    pub x: State,
    /// minimum of [`crate::clearance`] over the interval \[m\]; +inf with no circles
    pub min_clearance: f64,
}

/// Golden-section iterations per refined substep: the bracket shrinks to 0.618^12 = 0.3 % of the
/// substep before the final parabolic step.
const GOLDEN_ITERATIONS: usize = 12;

/// Plant integrator: fixed RK4 substeps (count = ceil(h / max_substep)), clearance checked densely.
///
/// Clearance is evaluated at the start and at every substep end; where one (link, circle) distance
/// is not rising at the start of a substep and rising at its end, the minimum inside is located by a
/// golden-section search on the cubic Hermite interpolant of the angles (exact to O(dt^4)).
/// `h <= 0` or non-finite returns the start state; `max_substep` that is not > 0 gives one substep.
pub fn integrate_interval<O: Obstacle>(
    params: &ArmParams,
    x: &State,
    u: &Input,
    h: f64,
    circles: &[O],
    max_substep: f64,
) -> IntervalResult {
    integrate_interval_moving(params, x, u, h, circles, &[], max_substep)
}

/// [`integrate_interval`] with obstacle i moving at `velocities[i]` \[m/s\] from where it is at
/// the start (none past the end of `velocities`): its clearance is that to the moving obstacle.
pub fn integrate_interval_moving<O: Obstacle>(
    params: &ArmParams,
    x: &State,
    u: &Input,
    h: f64,
    circles: &[O],
    velocities: &[Vector2<f64>],
    max_substep: f64,
) -> IntervalResult {
    let mut cons: Vec<ClearanceConstraint> = Vec::with_capacity(2 * circles.len());
    clearance_constraints_at(params, x, circles, velocities, 0.0, 0.0, &mut cons);
    let mut min_clearance = cons
        .iter()
        .map(|c| c.clearance)
        .fold(f64::INFINITY, f64::min);
    if !(h.is_finite() && h > 0.0) {
        return IntervalResult {
            x: *x,
            min_clearance,
        };
    }
    let n = substep_count(h, max_substep);
    let dt = h / n as f64;
    let velocity = |j: usize| velocities.get(j).copied().unwrap_or_else(Vector2::zeros);

    let mut rates: Vec<f64> = cons
        .iter()
        .map(|c| rate(c, x, &velocity(c.obstacle)))
        .collect();
    let mut xa = *x;
    let mut fa = params.dynamics(&xa, u);
    for k in 0..n {
        let xb = rk4_with_k1(params, &xa, &fa, u, dt);
        let fb = params.dynamics(&xb, u);
        if !circles.is_empty() {
            let (ta, tb) = (k as f64 * dt, (k + 1) as f64 * dt);
            clearance_constraints_at(params, &xb, circles, velocities, tb, 0.0, &mut cons);
            for (j, c) in cons.iter().enumerate() {
                min_clearance = min_clearance.min(c.clearance);
                let v = velocity(c.obstacle);
                let rate_b = rate(c, &xb, &v);
                if rates[j] <= 0.0 && rate_b > 0.0 {
                    let moving = (ta, v);
                    let inner = refine(params, &xa, &xb, dt, c, &circles[c.obstacle], moving);
                    min_clearance = min_clearance.min(inner);
                }
                rates[j] = rate_b;
            }
        }
        xa = xb;
        fa = fb;
    }
    IntervalResult {
        x: xa,
        min_clearance,
    }
}

fn substep_count(h: f64, max_substep: f64) -> usize {
    if max_substep.is_nan() || max_substep <= 0.0 {
        return 1;
    }
    // A ratio like 0.1 / 0.001 may round to just above an integer; that must not add a substep.
    let ratio = h / max_substep * (1.0 - 1e-12);
    (ratio.ceil() as usize).max(1)
}

/// Time derivative of `d - r` along the motion (the angles move the links, `v` the obstacle).
fn rate(c: &ClearanceConstraint, x: &State, v: &Vector2<f64>) -> f64 {
    c.gradient[0] * x[1] + c.gradient[2] * x[3] - c.normal.dot(v)
}

/// Minimum of one link-circle clearance inside a substep, on the Hermite interpolant of the angles:
/// golden-section search on `d^2`, then one parabolic step on the final bracket (exact when `d^2` is
/// quadratic in time near its minimum, also where the link sweeps through the centre and `d` has
/// a kink).
fn refine<O: Obstacle>(
    params: &ArmParams,
    xa: &State,
    xb: &State,
    dt: f64,
    c: &ClearanceConstraint,
    circle: &O,
    (t_start, velocity): (f64, Vector2<f64>),
) -> f64 {
    let at = |tau: f64| {
        let t2 = tau * tau;
        let t3 = t2 * tau;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + tau;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        let th1 = h00 * xa[0] + h10 * dt * xa[1] + h01 * xb[0] + h11 * dt * xb[1];
        let th2 = h00 * xa[2] + h10 * dt * xa[3] + h01 * xb[2] + h11 * dt * xb[3];
        let q = State::new(th1, 0.0, th2, 0.0);
        if velocity == Vector2::zeros() {
            link_distance_sq(params, &q, c.link, circle)
        } else {
            let moved = circle.translated(&(velocity * (t_start + tau * dt)));
            link_distance_sq(params, &q, c.link, &moved)
        }
    };
    let inv_phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, 1.0);
    let (mut f_lo, mut f_hi) = (at(lo), at(hi));
    let mut t1 = hi - inv_phi * (hi - lo);
    let mut t2 = lo + inv_phi * (hi - lo);
    let mut f1 = at(t1);
    let mut f2 = at(t2);
    for _ in 0..GOLDEN_ITERATIONS {
        if f1 <= f2 {
            (hi, f_hi) = (t2, f2);
            (t2, f2) = (t1, f1);
            t1 = hi - inv_phi * (hi - lo);
            f1 = at(t1);
        } else {
            (lo, f_lo) = (t1, f1);
            (t1, f1) = (t2, f2);
            t2 = lo + inv_phi * (hi - lo);
            f2 = at(t2);
        }
    }
    let mut best = f_lo.min(f_hi).min(f1).min(f2);
    let (a, fa, m, fm, b, fb) = if f1 <= f2 {
        (lo, f_lo, t1, f1, t2, f2)
    } else {
        (t1, f1, t2, f2, hi, f_hi)
    };
    let num = (m - a).powi(2) * (fm - fb) - (m - b).powi(2) * (fm - fa);
    let den = (m - a) * (fm - fb) - (m - b) * (fm - fa);
    if den != 0.0 {
        let vertex = (m - 0.5 * num / den).clamp(a, b);
        best = best.min(at(vertex));
    }
    best.max(0.0).sqrt() - circle.radius()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacle::NONE;
    use crate::{Circle, Convention, clearance};
    use nalgebra::Vector2;
    use std::f64::consts::PI;

    fn free_swing() -> State {
        State::new(PI / 2.0 + 0.3, 0.0, PI / 2.0 - 0.2, 0.0)
    }

    #[test]
    fn energy_conserved_without_input_and_damping() {
        for conv in [Convention::Absolute, Convention::Relative] {
            let p = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            let x0 = p.from_absolute(&free_swing());
            let e0 = p.energy(&x0);
            let r = integrate_interval(&p, &x0, &Input::zeros(), 20.0, NONE, 1e-3);
            let drift = (p.energy(&r.x) - e0).abs();
            println!("{conv:?}: energy drift over 20 s {drift:e} J");
            assert!(drift < 1e-6, "{conv:?}: energy drift {drift} J");
            // the swing really moved (chaotic motion, far from the start)
            assert!((r.x - x0).norm() > 0.1);
            assert_eq!(r.min_clearance, f64::INFINITY);
        }
    }

    #[test]
    fn energy_decreases_with_damping() {
        let p = ArmParams {
            damping1: 0.2,
            damping2: 0.1,
            ..ArmParams::default()
        };
        let mut x = free_swing();
        let mut e = p.energy(&x);
        let e0 = e;
        for _ in 0..50 {
            x = integrate_interval(&p, &x, &Input::zeros(), 0.1, NONE, 1e-3).x;
            let e_next = p.energy(&x);
            assert!(e_next < e + 1e-12, "energy rose from {e} to {e_next}");
            e = e_next;
        }
        assert!(e < e0 - 1.0, "damping removed only {} J", e0 - e);
    }

    #[test]
    fn substep_count_is_ceiling() {
        assert_eq!(substep_count(0.1, 1e-3), 100);
        assert_eq!(substep_count(0.3, 0.1), 3);
        assert_eq!(substep_count(0.7, 0.1), 7);
        assert_eq!(substep_count(0.1005, 1e-3), 101);
        assert_eq!(substep_count(1e-5, 1e-3), 1);
        assert_eq!(substep_count(0.1, 0.0), 1);
        assert_eq!(substep_count(0.1, f64::NAN), 1);
    }

    #[test]
    fn interval_integration_matches_rk4_substeps() {
        let p = ArmParams::default();
        let x0 = free_swing();
        let u = Input::new(1.0, -0.5);
        let r = integrate_interval(&p, &x0, &u, 0.1, NONE, 0.01);
        let mut x = x0;
        for _ in 0..10 {
            x = rk4_step(&p, &x, &u, 0.01);
        }
        assert!((r.x - x).norm() < 1e-14);
        // a step shorter than max_substep is one RK4 step
        let r = integrate_interval(&p, &x0, &u, 0.004, NONE, 0.01);
        assert!((r.x - rk4_step(&p, &x0, &u, 0.004)).norm() < 1e-15);
        // h <= 0 keeps the state
        assert_eq!(integrate_interval(&p, &x0, &u, 0.0, NONE, 0.01).x, x0);
    }

    #[test]
    fn euler_step_is_first_order() {
        let p = ArmParams::default();
        let x0 = free_swing();
        let u = Input::new(0.5, 0.2);
        let x1 = euler_step(&p, &x0, &u, 0.1);
        assert!((x1 - (x0 + p.dynamics(&x0, &u) * 0.1)).norm() < 1e-15);
    }

    #[test]
    fn min_clearance_is_dense_in_time() {
        // Link 1 sweeps past a circle whose closest approach falls between substep ends.
        let p = ArmParams {
            g: 0.0,
            ..ArmParams::default()
        };
        let c = [Circle {
            center: Vector2::new(0.0, 0.8),
            r: 0.1,
        }];
        // rotate link 1 at 2 rad/s through pi/2; closest approach at t = (pi/2 - 1.0) / 2
        let x0 = State::new(1.0, 2.0, 1.0, 2.0);
        let t_star = (PI / 2.0 - 1.0) / 2.0;
        let r = integrate_interval(&p, &x0, &Input::zeros(), 0.6, &c, 0.1);
        // at t*, link 1 passes through the centre line: clearance -0.1
        assert!((r.min_clearance + 0.1).abs() < 1e-6, "{}", r.min_clearance);
        // the substep samples alone miss it by far
        let sampled = (0..=6)
            .map(|k| {
                let x = integrate_interval(&p, &x0, &Input::zeros(), 0.1 * k as f64, NONE, 0.1).x;
                clearance(&p, &x, &c)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(sampled > -0.1 + 0.02, "sampled {sampled}");
        assert!(t_star > 0.2 && t_star < 0.3);
    }

    #[test]
    fn min_clearance_matches_brute_force_sampling() {
        // A free swing passing near several circles; truth = clearance at every 10 us RK4 step.
        let circles = [
            Circle {
                center: Vector2::new(0.75, 0.0),
                r: 0.4,
            },
            Circle {
                center: Vector2::new(-1.2, -0.9),
                r: 0.3,
            },
            Circle {
                center: Vector2::new(0.9, -1.5),
                r: 0.2,
            },
        ];
        for conv in [Convention::Absolute, Convention::Relative] {
            let p = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            let mut x = p.from_absolute(&free_swing());
            let u = Input::new(0.5, -0.3);
            let mut worst: f64 = 0.0;
            let mut kinked = 0;
            let mut worst_coarse: f64 = 0.0;
            let mut worst_end: f64 = 0.0;
            for _ in 0..20 {
                let mut truths: Vec<f64> =
                    circles.iter().map(|c| clearance(&p, &x, &[*c])).collect();
                let mut xf = x;
                for _ in 0..10_000 {
                    xf = rk4_step(&p, &xf, &u, 1e-5);
                    for (t, c) in truths.iter_mut().zip(&circles) {
                        *t = t.min(clearance(&p, &xf, &[*c]));
                    }
                }
                for (c, &truth) in circles.iter().map(std::slice::from_ref).zip(&truths) {
                    let dense = integrate_interval(&p, &x, &u, 0.1, c, 1e-3);
                    let coarse = integrate_interval(&p, &x, &u, 0.1, c, 1e-2);
                    let end = clearance(&p, &dense.x, c);
                    assert!(dense.min_clearance <= end && dense.min_clearance <= truth + 1e-9);
                    let (dense, coarse) = (dense.min_clearance, coarse.min_clearance);
                    // Samples can only overestimate a minimum.
                    assert!(
                        dense <= truth + 1e-9,
                        "{conv:?}: dense {dense} truth {truth}"
                    );
                    if truth > -c[0].r + 0.05 {
                        worst = worst.max((dense - truth).abs());
                        assert!((dense - truth).abs() < 1e-8, "{conv:?}: {dense} vs {truth}");
                        // 10 ms substeps: this also holds the RK4 trajectory error at 10 ms
                        let end_err =
                            (integrate_interval(&p, &x, &u, 0.1, NONE, 1e-2).x - xf).amax();
                        worst_coarse = worst_coarse.max((coarse - truth).abs());
                        worst_end = worst_end.max(end_err);
                        assert!(
                            (coarse - truth).abs() < 1e-5,
                            "{conv:?}: {coarse} vs {truth}"
                        );
                    } else {
                        // The link sweeps through or near the centre: d is sharp (a kink at
                        // d = 0), so the 10 us samples miss the minimum by up to speed * 5 us.
                        kinked += 1;
                        assert!(truth - dense < 1e-4, "{conv:?}: {dense} vs {truth}");
                    }
                }
                x = integrate_interval(&p, &x, &u, 0.1, NONE, 1e-3).x;
            }
            assert!(
                kinked > 0 && kinked < 40,
                "{conv:?}: {kinked} sweeps through a centre"
            );
            println!(
                "{conv:?}: worst clearance error {worst:e} m (1 ms), {worst_coarse:e} m (10 ms, \
                 state error {worst_end:e}), {kinked} kinked minima"
            );
        }
    }

    #[test]
    fn a_moving_circle_is_caught_passing_through_a_link_at_rest() {
        let p = ArmParams {
            g: 0.0,
            ..ArmParams::default()
        };
        let x = State::zeros();
        let c = [Circle {
            center: Vector2::new(0.5, 1.0),
            r: 0.1,
        }];
        let down = [Vector2::new(0.0, -10.0)];
        for substep in [0.2, 1e-3] {
            let r = integrate_interval_moving(&p, &x, &Input::zeros(), 0.2, &c, &down, substep);
            assert!((r.min_clearance + 0.1).abs() < 1e-9, "{}", r.min_clearance);
            let fixed = integrate_interval(&p, &x, &Input::zeros(), 0.2, &c, substep);
            assert!((fixed.min_clearance - 0.9).abs() < 1e-12);
            assert_eq!(r.x, fixed.x);
        }
    }
}
