//! Path shortening and time parameterisation: shortcut a configuration-space polyline with
//! certified-clear straight segments, then time it with a trapezoidal speed profile along the path
//! parameter under joint speed and acceleration limits ([`TimedPath`]).
//!
//! Within segment `i` the configuration is `q = q_i + u_i s`, `u_i = delta_i / l_i`,
//! `l_i = max_j |delta_ij| / w_j`, so a path speed `ds/dt <= 1` keeps every joint within `w`. The
//! velocity vector jumps at a vertex; the speed there is limited so the jump is at most one sample
//! step of the acceleration limit, which is what the guess's finite differences will see.

use arm_model::State;

use super::grid::ConfigGrid;

/// Above this many vertices the shortcut scans forward and stops at the first blocked segment
/// (linear work); below it, it looks for the farthest visible vertex (quadratic, better).
const EXHAUSTIVE_BELOW: usize = 48;

/// Shortcut `v` keeping every segment clear by `threshold`; the first segment is kept as it is
/// when it is not clear (an escape from a start in collision).
pub(crate) fn shortcut(grid: &ConfigGrid, v: &[[f64; 2]], threshold: f64) -> Vec<[f64; 2]> {
    if v.len() <= 2 {
        return v.to_vec();
    }
    let greedy = farthest(grid, v, threshold, false);
    farthest(grid, &greedy, threshold, greedy.len() < EXHAUSTIVE_BELOW)
}

fn farthest(grid: &ConfigGrid, v: &[[f64; 2]], threshold: f64, exhaustive: bool) -> Vec<[f64; 2]> {
    let last = v.len() - 1;
    let mut out = vec![v[0]];
    let mut anchor = 0;
    while anchor < last {
        let mut next = anchor + 1;
        if exhaustive {
            for k in (anchor + 2..=last).rev() {
                if grid.segment_clear(v[anchor], v[k], threshold) {
                    next = k;
                    break;
                }
            }
        } else {
            let mut k = anchor + 2;
            while k <= last && grid.segment_clear(v[anchor], v[k], threshold) {
                next = k;
                k += 1;
            }
        }
        out.push(v[next]);
        anchor = next;
    }
    out
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    q0: [f64; 2],
    /// dq/ds
    u: [f64; 2],
    /// length in s \[s at full speed\]
    len: f64,
    /// path acceleration limit
    a: f64,
    v0: f64,
    vp: f64,
    v1: f64,
    /// start time \[s\]
    t0: f64,
    t_acc: f64,
    t_cruise: f64,
    t_dec: f64,
    s_acc: f64,
    s_cruise: f64,
}

/// A polyline in configuration space timed at bounded joint speed and acceleration, ending at
/// rest on its last vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPath {
    vertices: Vec<[f64; 2]>,
    segments: Vec<Segment>,
    duration: f64,
}

impl TimedPath {
    /// Time `vertices` with joint speed limits `w` \[rad/s\], joint acceleration limits
    /// `alpha` \[rad/s^2\], sample step `dt` \[s\] (for the vertex speed limit) and initial joint
    /// rates `qd0`, of which the component along the first segment is kept (clamped to the speed
    /// limit).
    pub(crate) fn new(
        vertices: &[[f64; 2]],
        w: [f64; 2],
        alpha: [f64; 2],
        dt: f64,
        qd0: [f64; 2],
    ) -> TimedPath {
        let mut segments: Vec<Segment> = Vec::new();
        let mut kept = vec![vertices[0]];
        for p in &vertices[1..] {
            let q0 = *kept.last().unwrap();
            let d = [p[0] - q0[0], p[1] - q0[1]];
            let len = (d[0].abs() / w[0]).max(d[1].abs() / w[1]);
            if len <= 1e-12 {
                continue;
            }
            let u = [d[0] / len, d[1] / len];
            let a = (0..2)
                .filter(|&j| u[j] != 0.0)
                .map(|j| alpha[j] / u[j].abs())
                .fold(f64::INFINITY, f64::min);
            segments.push(Segment {
                q0,
                u,
                len,
                a,
                v0: 0.0,
                vp: 0.0,
                v1: 0.0,
                t0: 0.0,
                t_acc: 0.0,
                t_cruise: 0.0,
                t_dec: 0.0,
                s_acc: 0.0,
                s_cruise: 0.0,
            });
            kept.push(*p);
        }
        let m = segments.len();
        if m == 0 {
            return TimedPath {
                vertices: kept,
                segments,
                duration: 0.0,
            };
        }

        // Vertex speed limits: measured start, junction jumps, rest at the end.
        let mut v = vec![1.0f64; m + 1];
        let u0 = segments[0].u;
        let proj = (qd0[0] * u0[0] + qd0[1] * u0[1]) / (u0[0] * u0[0] + u0[1] * u0[1]);
        v[0] = if proj.is_finite() {
            proj.clamp(0.0, 1.0)
        } else {
            0.0
        };
        for i in 1..m {
            let (a, b) = (segments[i - 1].u, segments[i].u);
            for j in 0..2 {
                let jump = (a[j] - b[j]).abs();
                if jump > 0.0 {
                    v[i] = v[i].min(alpha[j] * dt / jump);
                }
            }
        }
        v[m] = 0.0;
        for i in 0..m {
            let s = &segments[i];
            v[i + 1] = v[i + 1].min((v[i] * v[i] + 2.0 * s.a * s.len).sqrt());
        }
        for i in (0..m).rev() {
            let s = &segments[i];
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * s.a * s.len).sqrt());
        }

        let mut t = 0.0;
        for (i, s) in segments.iter_mut().enumerate() {
            let (va, vb, a) = (v[i], v[i + 1], s.a);
            let vp = ((2.0 * a * s.len + va * va + vb * vb) / 2.0)
                .sqrt()
                .min(1.0)
                .max(va.max(vb));
            let s_acc = ((vp * vp - va * va) / (2.0 * a)).max(0.0);
            let s_dec = ((vp * vp - vb * vb) / (2.0 * a)).max(0.0);
            let s_cruise = (s.len - s_acc - s_dec).max(0.0);
            s.v0 = va;
            s.vp = vp;
            s.v1 = vb;
            s.t0 = t;
            s.t_acc = (vp - va) / a;
            s.t_cruise = if vp > 0.0 { s_cruise / vp } else { 0.0 };
            s.t_dec = (vp - vb) / a;
            s.s_acc = s_acc;
            s.s_cruise = s_cruise;
            t += s.t_acc + s.t_cruise + s.t_dec;
        }
        TimedPath {
            vertices: kept,
            segments,
            duration: t,
        }
    }

    /// Time \[s\] from the start until the path is at rest on its last vertex.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The (unwrapped) vertices of the polyline, start and end included.
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }

    /// Configuration and joint rates at time `t` \[s\] (clamped to 0 from below); from
    /// [`duration`](Self::duration) on, the end at rest.
    pub fn sample(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        let end = *self.vertices.last().unwrap();
        if self.segments.is_empty() || t >= self.duration {
            return (end, [0.0, 0.0]);
        }
        let t = t.max(0.0);
        let i = self
            .segments
            .partition_point(|s| s.t0 <= t)
            .saturating_sub(1);
        let sg = &self.segments[i];
        let tau = t - sg.t0;
        let (s, sd) = if tau < sg.t_acc {
            (sg.v0 * tau + 0.5 * sg.a * tau * tau, sg.v0 + sg.a * tau)
        } else if tau < sg.t_acc + sg.t_cruise {
            (sg.s_acc + sg.vp * (tau - sg.t_acc), sg.vp)
        } else {
            let r = (tau - sg.t_acc - sg.t_cruise).min(sg.t_dec);
            (
                sg.s_acc + sg.s_cruise + sg.vp * r - 0.5 * sg.a * r * r,
                (sg.vp - sg.a * r).max(0.0),
            )
        };
        let s = s.clamp(0.0, sg.len);
        (
            [sg.q0[0] + sg.u[0] * s, sg.q0[1] + sg.u[1] * s],
            [sg.u[0] * sd, sg.u[1] * sd],
        )
    }

    /// [`sample`](Self::sample) as a state `[theta1, omega1, theta2, omega2]`.
    pub fn state(&self, t: f64) -> State {
        let (q, qd) = self.sample(t);
        State::new(q[0], qd[0], q[1], qd[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_to_rest_single_segment_is_a_trapezoid() {
        // 4 rad on joint 1 at w = 2 rad/s, alpha = 1 rad/s^2: s-length 2, s-accel 0.5.
        let p = TimedPath::new(
            &[[0.0, 0.0], [4.0, 1.0]],
            [2.0, 2.0],
            [1.0, 1.0],
            0.1,
            [0.0, 0.0],
        );
        // Triangular in s: peak sqrt(a len) = 1 exactly, t = 2 * 1 / 0.5 = 4 s.
        assert!((p.duration() - 4.0).abs() < 1e-12, "{}", p.duration());
        let (q, qd) = p.sample(2.0);
        assert!(
            (q[0] - 2.0).abs() < 1e-12 && (qd[0] - 2.0).abs() < 1e-12,
            "{q:?} {qd:?}"
        );
        assert_eq!(p.sample(4.0), ([4.0, 1.0], [0.0, 0.0]));
        assert_eq!(p.sample(10.0), ([4.0, 1.0], [0.0, 0.0]));
    }

    #[test]
    fn limits_hold_on_a_polyline() {
        let v = [
            [0.0, 0.0],
            [3.0, 0.5],
            [3.5, 3.0],
            [1.0, 4.0],
            [1.0, 4.0],
            [-2.0, 2.0],
        ];
        let (w, alpha, dt) = ([4.0, 3.0], [1.5, 2.5], 0.1);
        let p = TimedPath::new(&v, w, alpha, dt, [1.0, -2.0]);
        assert_eq!(p.vertices().len(), 5, "the repeated vertex is dropped");
        let steps = (p.duration() / 0.001).ceil() as usize;
        let mut prev = p.sample(0.0);
        for k in 1..=steps {
            let cur = p.sample(k as f64 * 0.001);
            for j in 0..2 {
                assert!(
                    cur.1[j].abs() <= w[j] * (1.0 + 1e-12),
                    "speed {j} at step {k}"
                );
                // positions are continuous
                assert!((cur.0[j] - prev.0[j]).abs() <= w[j] * 0.001 * (1.0 + 1e-9));
            }
            prev = cur;
        }
        assert_eq!(prev, ([-2.0, 2.0], [0.0, 0.0]));
    }

    #[test]
    fn measured_velocity_along_the_path_is_kept() {
        let p = TimedPath::new(
            &[[0.0, 0.0], [10.0, 0.0]],
            [5.0, 5.0],
            [2.0, 2.0],
            0.1,
            [3.0, 0.7],
        );
        let (_, qd) = p.sample(0.0);
        assert!((qd[0] - 3.0).abs() < 1e-12 && qd[1] == 0.0, "{qd:?}");
        // Against the path direction: start from rest.
        let p = TimedPath::new(
            &[[0.0, 0.0], [10.0, 0.0]],
            [5.0, 5.0],
            [2.0, 2.0],
            0.1,
            [-3.0, 0.0],
        );
        assert_eq!(p.sample(0.0).1, [0.0, 0.0]);
    }
}
