//! The configuration-space occupancy grid on the torus [0, 2 pi)^2 and the exact, certified
//! collision test of straight configuration-space segments.
//!
//! Node `(i, j)` is the configuration `(theta1, theta2) = (i h, j h)`, `h = 2 pi / n`, in the arm's
//! own convention. Clearance is Lipschitz in the configuration: moving `(theta1, theta2)` by
//! `(d1, d2)` moves no point of the arm by more than `lip[0] |d1| + lip[1] |d2|` metres
//! (chord <= arc).
//! A node is free when its clearance is at least the margin; an 8-connected edge is allowed when
//! the whole straight segment keeps the margin, certified by the end values alone when they are
//! large enough (`(c_a + c_b - lip_length) / 2 >= margin`) and by [`ConfigGrid::segment_clear`]
//! otherwise (only edges near obstacles). So grid paths keep the margin along their whole length.

use std::f64::consts::TAU;

use arm_model::{ArmParams, Circle, State, clearance};

use super::GuessError;

/// Default number of grid nodes per axis (2 deg cells).
pub const DEFAULT_RESOLUTION: usize = 180;
/// Default safety margin \[m\] between any point of the arm and any obstacle.
pub const DEFAULT_MARGIN: f64 = 0.02;

/// The 8 grid moves; move `d` and move `7 - d` are opposite.
pub(crate) const MOVES: [[i64; 2]; 8] = [
    [-1, -1],
    [-1, 0],
    [-1, 1],
    [0, -1],
    [0, 1],
    [1, -1],
    [1, 0],
    [1, 1],
];

/// Smallest step \[m, in the Lipschitz measure\] of the segment test; a sample closer than this to
/// the threshold makes the test fail (conservatively), which bounds the work near tangencies.
const SEGMENT_TOL: f64 = 2e-3;

/// Occupancy grid for one arm geometry and one obstacle set; build once, plan many times.
#[derive(Debug, Clone)]
pub struct ConfigGrid {
    arm: ArmParams,
    obstacles: Vec<Circle>,
    n: usize,
    h: f64,
    margin: f64,
    lip: [f64; 2],
    /// clearance \[m\] of node `i * n + j`
    clearance: Vec<f64>,
    free: Vec<bool>,
    /// bit `d` of node `idx`: move `MOVES[d]` from it is allowed
    edges: Vec<u8>,
}

impl ConfigGrid {
    /// Evaluate the clearance at `resolution^2` nodes and certify their edges (allocates one
    /// clearance, one flag and one edge byte per node). `resolution` is the node count per axis
    /// (>= 8), `margin` \[m\] the clearance every planned path keeps (finite, >= 0).
    pub fn new(
        arm: &ArmParams,
        obstacles: &[Circle],
        resolution: usize,
        margin: f64,
    ) -> Result<ConfigGrid, GuessError> {
        arm.validate().map_err(|e| {
            GuessError::new(
                format!("arm.{}", e.field),
                format!("{}, was {}", e.reason, e.value),
            )
        })?;
        validate_obstacles(obstacles)?;
        if resolution < 8 {
            return Err(GuessError::new(
                "resolution",
                format!("must be >= 8, was {resolution}"),
            ));
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(GuessError::new(
                "margin",
                format!("must be finite and >= 0, was {margin}"),
            ));
        }
        let n = resolution;
        let h = TAU / n as f64;
        let lip = lipschitz(arm);
        let mut clear = Vec::with_capacity(n * n);
        let mut x = State::zeros();
        for i in 0..n {
            x[0] = i as f64 * h;
            for j in 0..n {
                x[2] = j as f64 * h;
                clear.push(clearance(arm, &x, obstacles));
            }
        }
        let free: Vec<bool> = clear.iter().map(|&c| c >= margin).collect();
        let mut grid = ConfigGrid {
            arm: *arm,
            obstacles: obstacles.to_vec(),
            n,
            h,
            margin,
            lip,
            clearance: clear,
            free,
            edges: vec![0; n * n],
        };
        // Each undirected edge once, through the four forward moves.
        for i in 0..n as i64 {
            for j in 0..n as i64 {
                let a = grid.index(i, j);
                if !grid.free[a] {
                    continue;
                }
                for d in 4..8 {
                    let m = MOVES[d];
                    let b = grid.index(i + m[0], j + m[1]);
                    if !grid.free[b] {
                        continue;
                    }
                    let len = grid.lip_length([m[0] as f64 * h, m[1] as f64 * h]);
                    let certified = 0.5 * (grid.clearance[a] + grid.clearance[b] - len) >= margin;
                    let qa = [i as f64 * h, j as f64 * h];
                    let qb = [(i + m[0]) as f64 * h, (j + m[1]) as f64 * h];
                    if certified || grid.segment_clear(qa, qb, margin) {
                        grid.edges[a] |= 1 << d;
                        grid.edges[b] |= 1 << (7 - d);
                    }
                }
            }
        }
        Ok(grid)
    }

    /// Nodes per axis.
    pub fn resolution(&self) -> usize {
        self.n
    }

    /// Cell size \[rad\].
    pub fn cell(&self) -> f64 {
        self.h
    }

    /// Clearance \[m\] every planned segment keeps.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The arm the grid was built for.
    pub fn arm(&self) -> &ArmParams {
        &self.arm
    }

    /// The obstacles the grid was built for.
    pub fn obstacles(&self) -> &[Circle] {
        &self.obstacles
    }

    /// Number of free nodes.
    pub fn free_count(&self) -> usize {
        self.free.iter().filter(|&&f| f).count()
    }

    /// Whether node `(i, j)` (indices taken mod n) is free.
    pub fn is_free(&self, i: i64, j: i64) -> bool {
        self.free[self.index(i, j)]
    }

    /// Clearance \[m\] at node `(i, j)` (indices taken mod n).
    pub fn node_clearance(&self, i: i64, j: i64) -> f64 {
        self.clearance[self.index(i, j)]
    }

    /// Torus index of the (possibly unwrapped) node `(i, j)`.
    pub(crate) fn index(&self, i: i64, j: i64) -> usize {
        let n = self.n as i64;
        (i.rem_euclid(n) * n + j.rem_euclid(n)) as usize
    }

    pub(crate) fn free_at(&self, idx: usize) -> bool {
        self.free[idx]
    }

    /// Allowed moves from node `idx` as a bit set over [`MOVES`].
    pub(crate) fn edges_at(&self, idx: usize) -> u8 {
        self.edges[idx]
    }

    /// Whether the geometry (lengths, convention, obstacles) matches; masses do not matter here.
    pub(crate) fn matches(&self, arm: &ArmParams, obstacles: &[Circle]) -> bool {
        self.arm.l1 == arm.l1
            && self.arm.l2 == arm.l2
            && self.arm.convention == arm.convention
            && self.obstacles.as_slice() == obstacles
    }

    /// Exact clearance \[m\] of the arm at configuration `q` (unwrapped is fine).
    pub fn config_clearance(&self, q: [f64; 2]) -> f64 {
        clearance(
            &self.arm,
            &State::new(q[0], 0.0, q[1], 0.0),
            &self.obstacles,
        )
    }

    /// Lipschitz length \[m\] of the configuration step `d`.
    pub(crate) fn lip_length(&self, d: [f64; 2]) -> f64 {
        self.lip[0] * d[0].abs() + self.lip[1] * d[1].abs()
    }

    /// Certified test that every configuration on the straight segment `a -> b` has clearance of
    /// at least `threshold` \[m\]. Sphere tracing: a sample with clearance `c` certifies the next
    /// `c - threshold` metres of Lipschitz length, so free space is crossed in a few steps.
    pub fn segment_clear(&self, a: [f64; 2], b: [f64; 2], threshold: f64) -> bool {
        if self.obstacles.is_empty() {
            return true;
        }
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = self.lip_length(d);
        let mut s = 0.0;
        loop {
            let q = [a[0] + s * d[0], a[1] + s * d[1]];
            let c = self.config_clearance(q);
            // NaN fails too.
            if c.is_nan() || c < threshold + SEGMENT_TOL {
                return false;
            }
            if s >= 1.0 {
                return true;
            }
            let step = (c - threshold) / len;
            s = if step.is_finite() {
                (s + step).min(1.0)
            } else {
                1.0
            };
        }
    }
}

/// Coefficients bounding the displacement of any arm point per radian of theta1 and theta2,
/// read from the convention through `link_angles` (both conventions are linear in the angles).
fn lipschitz(arm: &ArmParams) -> [f64; 2] {
    let (p0, q0) = arm.link_angles(&State::zeros());
    let (p1, q1) = arm.link_angles(&State::new(1.0, 0.0, 0.0, 0.0));
    let (p2, q2) = arm.link_angles(&State::new(0.0, 0.0, 1.0, 0.0));
    [
        arm.l1 * (p1 - p0).abs() + arm.l2 * (q1 - q0).abs(),
        arm.l1 * (p2 - p0).abs() + arm.l2 * (q2 - q0).abs(),
    ]
}

/// The one obstacle check of arm_model; the error names the FMU variable (`obstacle2_y`).
pub(crate) fn validate_obstacles(obstacles: &[Circle]) -> Result<(), GuessError> {
    arm_model::obstacle::validate_all(obstacles).map_err(|e| {
        GuessError::new(
            e.field,
            format!("must be {}, was {}", e.requirement, e.value),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::Convention;
    use nalgebra::Vector2;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn paper_obstacle() -> Vec<Circle> {
        vec![Circle {
            center: Vector2::new(0.75, 0.0),
            r: 0.4,
        }]
    }

    #[test]
    fn paper_link1_blocked_band_matches_design_fact() {
        let arm = ArmParams::default();
        let g = ConfigGrid::new(&arm, &paper_obstacle(), 180, 0.0).unwrap();
        // Link 1 alone collides for |theta1| < 32.23 deg: every theta2 blocked there.
        for i in [-15i64, 0, 15] {
            assert!(
                (0..180).all(|j| !g.is_free(i, j)),
                "theta1 node {i} should be blocked"
            );
        }
        // Straight down, both links, is far from the obstacle.
        assert!(g.is_free(135, 135));
        assert!(g.node_clearance(135, 135) > 0.34);
    }

    #[test]
    fn lipschitz_depends_on_convention() {
        let mut arm = ArmParams::default();
        assert_eq!(lipschitz(&arm), [1.0, 1.0]);
        arm.convention = Convention::Relative;
        assert_eq!(lipschitz(&arm), [2.0, 1.0]);
    }

    #[test]
    fn lipschitz_bound_holds_on_random_steps() {
        for conv in [Convention::Absolute, Convention::Relative] {
            let arm = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            let g = ConfigGrid::new(&arm, &paper_obstacle(), 36, 0.0).unwrap();
            let mut seed = 12345u64;
            let mut rnd = || {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..2000 {
                let a = [rnd() * TAU, rnd() * TAU];
                let d = [(rnd() - 0.5) * 0.5, (rnd() - 0.5) * 0.5];
                let b = [a[0] + d[0], a[1] + d[1]];
                let dc = (g.config_clearance(a) - g.config_clearance(b)).abs();
                assert!(
                    dc <= g.lip_length(d) + 1e-12,
                    "{conv:?}: {dc} > {}",
                    g.lip_length(d)
                );
            }
        }
    }

    #[test]
    fn segment_test_agrees_with_dense_sampling() {
        let arm = ArmParams::default();
        let g = ConfigGrid::new(&arm, &paper_obstacle(), 36, 0.02).unwrap();
        let up = [FRAC_PI_2, FRAC_PI_2];
        // Clockwise through theta1 = 0 hits the obstacle; counter-clockwise does not.
        assert!(!g.segment_clear(up, [-FRAC_PI_2, -FRAC_PI_2], 0.02));
        assert!(g.segment_clear(up, [3.0 * FRAC_PI_2, 3.0 * FRAC_PI_2], 0.02));
        let dense_min = (0..=10000)
            .map(|k| {
                let s = k as f64 / 10000.0;
                g.config_clearance([up[0] + s * PI, up[1] + s * PI])
            })
            .fold(f64::INFINITY, f64::min);
        assert!(dense_min >= 0.02);
    }

    #[test]
    fn allowed_grid_edges_are_clear_and_symmetric() {
        let arm = ArmParams::default();
        let obs = vec![
            Circle {
                center: Vector2::new(0.75, 0.0),
                r: 0.4,
            },
            Circle {
                center: Vector2::new(-1.2, 0.9),
                r: 0.3,
            },
        ];
        let g = ConfigGrid::new(&arm, &obs, 60, 0.02).unwrap();
        let h = g.cell();
        let mut allowed = 0;
        let mut refused_between_free = 0;
        for i in 0..60i64 {
            for j in 0..60i64 {
                let a = g.index(i, j);
                for (d, m) in MOVES.iter().enumerate() {
                    let b = g.index(i + m[0], j + m[1]);
                    let bit = g.edges_at(a) & (1 << d) != 0;
                    assert_eq!(bit, g.edges_at(b) & (1 << (7 - d)) != 0, "asymmetric edge");
                    if !bit {
                        if g.free_at(a) && g.free_at(b) {
                            refused_between_free += 1;
                        }
                        continue;
                    }
                    assert!(g.free_at(a) && g.free_at(b));
                    allowed += 1;
                    let min = (0..=40)
                        .map(|k| {
                            let s = k as f64 / 40.0;
                            g.config_clearance([
                                (i as f64 + s * m[0] as f64) * h,
                                (j as f64 + s * m[1] as f64) * h,
                            ])
                        })
                        .fold(f64::INFINITY, f64::min);
                    assert!(min >= 0.02, "edge ({i},{j})+{m:?} clearance {min}");
                }
            }
        }
        // Both outcomes occur, so the test exercises the certificate and the refusal.
        assert!(
            allowed > 10000 && refused_between_free > 0,
            "{allowed} {refused_between_free}"
        );
    }

    #[test]
    fn free_space_grid_allows_every_edge() {
        let g = ConfigGrid::new(&ArmParams::default(), &[], 20, 0.02).unwrap();
        assert_eq!(g.free_count(), 400);
        assert!((0..400).all(|k| g.edges_at(k) == 0xff));
    }

    #[test]
    fn bad_grid_input_is_refused_with_field_name() {
        let arm = ArmParams::default();
        let e = ConfigGrid::new(&arm, &paper_obstacle(), 4, 0.02).unwrap_err();
        assert_eq!(e.field, "resolution");
        let e = ConfigGrid::new(&arm, &paper_obstacle(), 180, f64::NAN).unwrap_err();
        assert_eq!(e.field, "margin");
        let bad = vec![Circle {
            center: Vector2::new(0.0, f64::NAN),
            r: 0.4,
        }];
        let e = ConfigGrid::new(&arm, &bad, 180, 0.02).unwrap_err();
        assert_eq!(e.field, "obstacle_y");
        assert!(e.to_string().contains("NaN"), "{e}");
    }
}
