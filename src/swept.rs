//! Obstacle clearance between the nodes: the minimum over one interval of the arm's predicted path,
//! with its gradient in that interval's state and input, for the OCP's swept-clearance rows.
//!
//! The nodes are 0.1 s apart; at the speed limit a link turns 0.5 rad between two of them and can
//! pass straight through a small circle while both nodes are clear (bug C2). So for every interval
//! `k` (0..N-1) and every (link, circle) pair the OCP also asks
//! ```text
//! g_k = min_{tau in [0, 1]} h(q(tau)) >= 0,   h = d - r,
//! q(tau) = q_k + tau dt omega_k + 1/2 (tau dt)^2 qdd(x_k, u_k)
//! ```
//! `q(tau)` is the second-order Taylor path of the plant under the held input `u_k`: it does not
//! depend on the prediction model (forward Euler's node `x_(k+1)` is its first-order part), and for
//! the interval that is actually applied (k = 0, from the measurement) it follows the plant to
//! O(dt^3). `tau*` is found by sampling [`SAMPLES`] + 1 points and a golden-section refinement of
//! the best bracket, skipped where a bound on the arm's speed along the path shows that the pair
//! stays clearer than `REFINE_BELOW` between the samples (the row is inactive); the gradient is that of `h(q(tau*))` at fixed `tau*` (envelope theorem: the
//! derivative through `tau*` vanishes at an interior minimum and is one-sided at an end).
//! The margin: `d - r >= m(tau)` with `m` affine in tau. On the interval that is applied (k = 0)
//! the OCP ramps it from 0 at the measurement (a clear measurement closer than the margin must not
//! look infeasible) to `clearance_margin` at its end: the path model's error grows from 0 like
//! tau^3, and the ramp covers it. The predicted intervals use 0 (their nodes carry the margin).

use arm_model::{
    ArmParams, Circle, ClearanceConstraint, Input, Link, Obstacle, State, clearance_constraints_at,
    link_clearance,
};
use nalgebra::{Vector2, Vector4};

/// Sampling intervals of `tau` in [0, 1] before the refinement.
pub const SAMPLES: usize = 8;
/// Golden-section iterations on the best bracket (width 2 / SAMPLES -> 1.2e-3 * that).
const REFINE: usize = 14;
/// A pair is refined unless its sampled minimum, less the most it can dip between two samples,
/// stays above this [m]: then the row is inactive whatever the exact minimum.
const REFINE_BELOW: f64 = 0.05;

/// One swept-clearance row: the minimum of `d - r` over an interval and its gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweptClearance {
    /// `min_tau d - r - m(tau)` [m], the row's value (`m` the margin ramp)
    pub value: f64,
    /// `d - r` at the minimiser [m], the clearance itself
    pub clearance: f64,
    /// where the minimum is, in [0, 1]
    pub tau: f64,
    /// d value / d x_k
    pub gx: Vector4<f64>,
    /// d value / d u_k
    pub gu: Vector2<f64>,
}

impl SweptClearance {
    pub const EMPTY: SweptClearance = SweptClearance {
        value: 0.0,
        clearance: 0.0,
        tau: 0.0,
        gx: Vector4::new(0.0, 0.0, 0.0, 0.0),
        gu: Vector2::new(0.0, 0.0),
    };
}

/// The predicted path of one interval: `q(tau)` and its derivatives in `(x_k, u_k)`.
struct Path {
    x: State,
    h: f64,
    qdd: Vector2<f64>,
    /// d qdd / d x (rows theta1'', theta2'') and d qdd / d u
    qdd_x: [Vector4<f64>; 2],
    qdd_u: [Vector2<f64>; 2],
}

impl Path {
    fn new(arm: &ArmParams, x: &State, u: &Input, h: f64) -> Path {
        let (f, fx, fu) = arm.dynamics_jacobian(x, u);
        Path {
            x: *x,
            h,
            qdd: Vector2::new(f[1], f[3]),
            qdd_x: [fx.row(1).transpose(), fx.row(3).transpose()],
            qdd_u: [fu.row(1).transpose(), fu.row(3).transpose()],
        }
    }

    /// The configuration at `tau` as a state (rates unused by the clearance).
    fn at(&self, tau: f64) -> State {
        let t = tau * self.h;
        let c = 0.5 * t * t;
        State::new(
            self.x[0] + t * self.x[1] + c * self.qdd[0],
            0.0,
            self.x[2] + t * self.x[3] + c * self.qdd[1],
            0.0,
        )
    }

    /// An upper bound on how far any point of the arm moves per unit of `tau` [m]: the elbow and
    /// link 2 turn with at most |theta1'| + |theta2'| in either convention.
    fn speed_bound(&self, arm: &ArmParams) -> f64 {
        let h = self.h;
        let w1 = self.x[1].abs() + h * self.qdd[0].abs();
        let w2 = self.x[3].abs() + h * self.qdd[1].abs();
        (arm.l1 + arm.l2) * (w1 + w2) * h
    }

    /// Chain rule from the configuration gradient `(g1, g2)` at `tau` to `(x_k, u_k)`.
    fn pull_back(&self, tau: f64, g1: f64, g2: f64) -> (Vector4<f64>, Vector2<f64>) {
        let t = tau * self.h;
        let c = 0.5 * t * t;
        let gx =
            Vector4::new(g1, g1 * t, g2, g2 * t) + (self.qdd_x[0] * g1 + self.qdd_x[1] * g2) * c;
        let gu = (self.qdd_u[0] * g1 + self.qdd_u[1] * g2) * c;
        (gx, gu)
    }
}

/// `d - r` of pair `j` (link 1 to every circle, then link 2) at configuration `x`, time `t`.
fn pair_clearance(arm: &ArmParams, obstacles: Moving, x: &State, t: f64, j: usize) -> f64 {
    let (circles, velocities, _) = obstacles;
    let n = circles.len();
    let (link, i) = if j < n {
        (Link::Link1, j)
    } else {
        (Link::Link2, j - n)
    };
    match velocities.get(i) {
        Some(v) => link_clearance(arm, x, link, &circles[i].translated(&(v * t))),
        None => link_clearance(arm, x, link, &circles[i]),
    }
}

/// The obstacles of one interval: circles, their velocities (none past the end: at rest) and the
/// time [s] of the interval's start after the one the circles' positions are for.
pub type Moving<'a> = (&'a [Circle], &'a [Vector2<f64>], f64);

/// The swept-clearance rows of one interval into `out` (one per (link, circle) pair, link 1
/// first, as [`clearance_constraints`]); `scratch` is reused. `out.len()` must be `2 circles`.
/// `margin` = (m(0), m(1)): the row asks `d - r >= m(tau)`, m affine in tau.
#[allow(clippy::too_many_arguments)]
pub fn swept_clearances(
    arm: &ArmParams,
    obstacles: Moving,
    x: &State,
    u: &Input,
    dt: f64,
    margin: [f64; 2],
    scratch: &mut Vec<ClearanceConstraint>,
    out: &mut [SweptClearance],
) {
    let (circles, velocities, t0) = obstacles;
    let pairs = 2 * circles.len();
    debug_assert_eq!(out.len(), pairs);
    let path = Path::new(arm, x, u, dt);
    let m = |tau: f64| margin[0] + (margin[1] - margin[0]) * tau;
    // best sample per pair: (value, tau)
    for o in out.iter_mut() {
        o.value = f64::INFINITY;
        o.tau = 0.0;
    }
    for i in 0..=SAMPLES {
        let tau = i as f64 / SAMPLES as f64;
        let t = t0 + tau * dt;
        clearance_constraints_at(arm, &path.at(tau), circles, velocities, t, 0.0, scratch);
        for (o, c) in out.iter_mut().zip(scratch.iter()) {
            // NaN (a non-finite path) is kept, so that the caller sees it.
            let v = c.clearance - m(tau);
            if v < o.value || v.is_nan() {
                o.value = v;
                o.tau = tau;
            }
        }
    }
    let step = 1.0 / SAMPLES as f64;
    let dip = 0.5 * step * path.speed_bound(arm);
    for (j, o) in out.iter_mut().enumerate() {
        if o.value.is_finite() && o.value - dip < REFINE_BELOW {
            let (mut a, mut b) = ((o.tau - step).max(0.0), (o.tau + step).min(1.0));
            let phi =
                |tau: f64| pair_clearance(arm, obstacles, &path.at(tau), t0 + tau * dt, j) - m(tau);
            let g = 0.5 * (5f64.sqrt() - 1.0);
            let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
            let (mut fc, mut fd) = (phi(c), phi(d));
            for _ in 0..REFINE {
                if fc < fd {
                    b = d;
                    d = c;
                    fd = fc;
                    c = b - g * (b - a);
                    fc = phi(c);
                } else {
                    a = c;
                    c = d;
                    fc = fd;
                    d = a + g * (b - a);
                    fd = phi(d);
                }
            }
            let (tau, v) = if fc < fd { (c, fc) } else { (d, fd) };
            if v < o.value {
                o.value = v;
                o.tau = tau;
            }
        }
        let t = t0 + o.tau * dt;
        clearance_constraints_at(arm, &path.at(o.tau), circles, velocities, t, 0.0, scratch);
        let c = &scratch[j];
        o.clearance = c.clearance;
        o.value = c.clearance - m(o.tau);
        let (gx, gu) = path.pull_back(o.tau, c.gradient[0], c.gradient[2]);
        o.gx = gx;
        o.gu = gu;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::{paper_arm, paper_obstacle};
    use arm_model::{Convention, clearance};

    fn brute_min(arm: &ArmParams, circles: &[Circle], x: &State, u: &Input, dt: f64) -> f64 {
        let path = Path::new(arm, x, u, dt);
        (0..=20_000)
            .map(|i| clearance(arm, &path.at(i as f64 / 20_000.0), circles))
            .fold(f64::INFINITY, f64::min)
    }

    fn rows(arm: &ArmParams, circles: &[Circle], x: &State, u: &Input) -> Vec<SweptClearance> {
        ramped_rows(arm, circles, x, u, [0.0; 2])
    }

    fn ramped_rows(
        arm: &ArmParams,
        circles: &[Circle],
        x: &State,
        u: &Input,
        margin: [f64; 2],
    ) -> Vec<SweptClearance> {
        let mut scratch = Vec::new();
        let mut out = vec![SweptClearance::EMPTY; 2 * circles.len()];
        swept_clearances(
            arm,
            (circles, &[], 0.0),
            x,
            u,
            0.1,
            margin,
            &mut scratch,
            &mut out,
        );
        out
    }

    /// Link 1 at the speed limit jumps over a small circle between two clear nodes: the swept row
    /// sees the penetration the node rows miss.
    #[test]
    fn a_fast_link_through_a_small_circle_is_caught() {
        let arm = paper_arm();
        let small = [Circle {
            center: Vector2::new(1.5 * 0.25f64.cos(), 1.5 * 0.25f64.sin()),
            r: 0.1,
        }];
        let x = State::new(0.0, 5.0, 0.0, 5.0);
        let u = arm.holding_input(&x);
        let end = State::new(0.5, 5.0, 0.5, 5.0);
        assert!(clearance(&arm, &x, &small) > 0.05 && clearance(&arm, &end, &small) > 0.05);
        let r = rows(&arm, &small, &x, &u);
        let min = r.iter().map(|o| o.value).fold(f64::INFINITY, f64::min);
        assert!(min < -0.09, "swept minimum {min}");
        assert!((min - brute_min(&arm, &small, &x, &u, 0.1)).abs() < 1e-6);
    }

    #[test]
    fn minimum_matches_brute_force_on_random_intervals() {
        let mut arm = paper_arm();
        let circles = [
            paper_obstacle(),
            Circle {
                center: Vector2::new(-0.6, 1.1),
                r: 0.25,
            },
        ];
        let mut seed = 7u64;
        let mut rnd = |lo: f64, hi: f64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
        };
        for case in 0..400 {
            arm.convention = if case % 2 == 0 {
                Convention::Absolute
            } else {
                Convention::Relative
            };
            let x = State::new(
                rnd(-3.2, 3.2),
                rnd(-5.0, 5.0),
                rnd(-3.2, 3.2),
                rnd(-5.0, 5.0),
            );
            let u = Input::new(rnd(-10.0, 10.0), rnd(-10.0, 10.0));
            let ours = rows(&arm, &circles, &x, &u)
                .iter()
                .map(|o| o.clearance)
                .fold(f64::INFINITY, f64::min);
            let brute = brute_min(&arm, &circles, &x, &u, 0.1);
            // Only the binding region matters: there the search must be exact. Deep inside a
            // circle, where a link crosses its centre, d has a cusp and the bracket's width shows.
            if brute < REFINE_BELOW {
                let tol = if brute > -0.1 { 1e-5 } else { 1e-3 };
                assert!(
                    (ours - brute).abs() < tol,
                    "case {case}: {ours} vs brute force {brute}"
                );
            } else {
                assert!(ours >= brute - 1e-9);
            }
        }
    }

    /// The row asks d - r >= m(tau): its value is the minimum of d - r - m(tau), its clearance
    /// the true d - r there; a zero ramp at tau = 0 leaves a clear start clear.
    #[test]
    fn the_margin_ramp_shifts_the_value_not_the_clearance() {
        let arm = paper_arm();
        let circles = [paper_obstacle()];
        let x = State::new(0.9, -2.5, 1.2, 1.5);
        let u = Input::new(4.0, -3.0);
        let plain = rows(&arm, &circles, &x, &u);
        let ramped = ramped_rows(&arm, &circles, &x, &u, [0.0, 0.2]);
        for (p, r) in plain.iter().zip(&ramped) {
            assert!((r.value - (r.clearance - 0.2 * r.tau)).abs() < 1e-12);
            assert!(r.value <= p.value + 1e-12 && r.value >= p.value - 0.2 - 1e-12);
            assert!(r.clearance >= p.clearance - 1e-12);
        }
    }

    #[test]
    fn gradient_matches_central_differences() {
        for convention in [Convention::Absolute, Convention::Relative] {
            let mut arm = paper_arm();
            arm.convention = convention;
            let circles = [paper_obstacle()];
            let x = State::new(0.9, -2.5, 1.2, 1.5);
            let u = Input::new(4.0, -3.0);
            let r = rows(&arm, &circles, &x, &u);
            let e = 1e-6;
            for (j, o) in r.iter().enumerate() {
                assert!(o.value < 0.4, "pair {j} is near the obstacle");
                for i in 0..6 {
                    let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
                    if i < 4 {
                        xp[i] += e;
                        xm[i] -= e;
                    } else {
                        up[i - 4] += e;
                        um[i - 4] -= e;
                    }
                    let fd = (rows(&arm, &circles, &xp, &up)[j].value
                        - rows(&arm, &circles, &xm, &um)[j].value)
                        / (2.0 * e);
                    let an = if i < 4 { o.gx[i] } else { o.gu[i - 4] };
                    assert!(
                        (fd - an).abs() < 1e-4 * (1.0 + an.abs()),
                        "{convention:?} pair {j} d/d{i}: analytic {an}, differences {fd}"
                    );
                }
            }
        }
    }

    /// A circle that moves across a link at rest between two nodes: the row is the minimum over the
    /// interval of the clearance to the circle where it is at each instant, at the interval's time.
    #[test]
    fn a_moving_circle_is_seen_where_it_is_within_the_interval() {
        let arm = paper_arm();
        let x = State::new(0.0, 0.0, 0.0, 0.0);
        let u = arm.holding_input(&x);
        let c = [Circle {
            center: Vector2::new(1.5, 0.3),
            r: 0.1,
        }];
        let v = [Vector2::new(0.0, -3.0)];
        for t0 in [0.0, 0.05] {
            let mut scratch = Vec::new();
            let mut out = vec![SweptClearance::EMPTY; 2];
            let moving = (&c[..], &v[..], t0);
            swept_clearances(&arm, moving, &x, &u, 0.1, [0.0; 2], &mut scratch, &mut out);
            let path = Path::new(&arm, &x, &u, 0.1);
            let brute = (0..=20_000)
                .map(|i| {
                    let tau = i as f64 / 20_000.0;
                    let moved = c[0].translated(&(v[0] * (t0 + 0.1 * tau)));
                    clearance(&arm, &path.at(tau), &[moved])
                })
                .fold(f64::INFINITY, f64::min);
            let row = out[0].value.min(out[1].value);
            assert!((row - brute).abs() < 1e-6, "t0 {t0}: {row} vs {brute}");
        }
        // from t0 = 0 it only reaches y = 0, the link's own line, at the interval's end
        let mut scratch = Vec::new();
        let mut out = vec![SweptClearance::EMPTY; 2];
        swept_clearances(
            &arm,
            (&c, &v, 0.0),
            &x,
            &u,
            0.1,
            [0.0; 2],
            &mut scratch,
            &mut out,
        );
        assert!((out[1].value + 0.1).abs() < 1e-6, "{out:?}");
    }
}
