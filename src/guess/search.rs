//! Time-optimal grid search on the torus with winding tracking: A* over the 8-connected free
//! nodes of a [`ConfigGrid`], from the (unwrapped) start to whichever lift `target + 2 pi k` the
//! cheapest collision-free path reaches.
//!
//! The search runs on the torus (each node once) but carries every node's unwrapped integer lift
//! from its parent, so the winding of the returned path is that of the cheapest path on the torus,
//! which is the cheapest over all lifts of the target.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use arm_model::nearest_equivalent;

use super::grid::{ConfigGrid, MOVES};

/// Nodes this many cells around the start (and the target) are tried as connections to it.
const WINDOW: i64 = 2;

/// Weight of the Euclidean tie-break added to the time cost: the time metric
/// `max(|d1|/w1, |d2|/w2)` makes many grid paths equally fast, and this prefers the straighter one.
const TIE_BREAK: f64 = 1e-3;

/// Outcome of the search.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SearchResult {
    /// Unwrapped polyline from the exact start to the exact target lift.
    pub vertices: Vec<[f64; 2]>,
    /// The lift of the target the polyline ends at.
    pub target: [f64; 2],
    /// False: no collision-free path; `vertices` is the straight line to the nearest lift.
    pub found: bool,
    /// The start violates the margin; the path first moves straight to the nearest free node.
    pub start_in_collision: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    /// `dist + heuristic`: the A* key.
    key: f64,
    /// the cost from the start when pushed
    cost: f64,
    idx: usize,
}
impl Eq for Entry {}
impl Ord for Entry {
    // Min-heap on cost, ties by index, so the search order (and the result) is deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Travel time \[s\] of the straight step `d` at joint speeds `w`, plus the tie-break.
pub(crate) fn step_cost(d: [f64; 2], w: [f64; 2]) -> f64 {
    let a = d[0].abs() / w[0];
    let b = d[1].abs() / w[1];
    a.max(b) + TIE_BREAK * a.hypot(b)
}

/// Search from `start` (unwrapped) to any lift of `target` with joint speed limits `w` (A*).
pub(crate) fn search(
    grid: &ConfigGrid,
    start: [f64; 2],
    target: [f64; 2],
    w: [f64; 2],
) -> SearchResult {
    search_with(grid, start, target, w, true)
}

/// [`search`] as A* (`astar`) or as plain Dijkstra (the reference the tests compare A* with).
fn search_with(
    grid: &ConfigGrid,
    start: [f64; 2],
    target: [f64; 2],
    w: [f64; 2],
    astar: bool,
) -> SearchResult {
    let margin = grid.margin();
    let h = grid.cell();
    let n = grid.resolution();
    let direct = [
        nearest_equivalent(target[0], start[0]),
        nearest_equivalent(target[1], start[1]),
    ];
    let no_path = |start_in_collision| SearchResult {
        vertices: vec![start, direct],
        target: direct,
        found: false,
        start_in_collision,
    };

    // Seeds: free nodes near the start reachable in a straight clear line, with their lifts.
    let mut seeds: Vec<([i64; 2], f64)> = Vec::new();
    let start_free = grid.config_clearance(start) >= margin;
    if start_free {
        for lift in window(start, h) {
            let q = node_config(lift, h);
            if grid.is_free(lift[0], lift[1]) && grid.segment_clear(start, q, margin) {
                seeds.push((lift, step_cost(sub(q, start), w)));
            }
        }
    }
    let start_in_collision = seeds.is_empty();
    if start_in_collision {
        // Escape to the nearest connected free node (time metric, any winding); the escape itself
        // is not collision-free, but it is the shortest way out.
        let mut best: Option<([i64; 2], f64)> = None;
        for i in 0..n as i64 {
            for j in 0..n as i64 {
                // An isolated free node would be a dead end.
                if grid.edges_at(grid.index(i, j)) == 0 {
                    continue;
                }
                let q = [
                    nearest_equivalent(i as f64 * h, start[0]),
                    nearest_equivalent(j as f64 * h, start[1]),
                ];
                let c = step_cost(sub(q, start), w);
                if best.is_none_or(|(_, bc)| c < bc) {
                    best = Some(([(q[0] / h).round() as i64, (q[1] / h).round() as i64], c));
                }
            }
        }
        match best {
            Some(b) => seeds.push(b),
            None => return no_path(true),
        }
    }

    // Goals: free nodes near the target with a clear straight line to it (cost by torus index).
    let mut goal_cost = vec![f64::INFINITY; n * n];
    let mut any_goal = false;
    if grid.config_clearance(target) >= margin {
        for lift in window(target, h) {
            let q = node_config(lift, h);
            let idx = grid.index(lift[0], lift[1]);
            if grid.free_at(idx) && grid.segment_clear(q, target, margin) {
                let c = step_cost(sub(target, q), w);
                if c < goal_cost[idx] {
                    goal_cost[idx] = c;
                    any_goal = true;
                }
            }
        }
    }
    if !any_goal {
        return no_path(start_in_collision);
    }

    // A* heuristic: the time metric's cost of the torus-wrapped straight line to the target, a
    // lower bound on any path's (the metric is a norm and grid moves are straight), and consistent
    // (the triangle inequality); shrunk by 1e-9 against rounding.
    let heuristic = |l: [i64; 2]| {
        if !astar {
            return 0.0;
        }
        let q = node_config(l, h);
        let d = [
            nearest_equivalent(target[0], q[0]) - q[0],
            nearest_equivalent(target[1], q[1]) - q[1],
        ];
        step_cost(d, w) * (1.0 - 1e-9)
    };
    let mut dist = vec![f64::INFINITY; n * n];
    let mut parent = vec![usize::MAX; n * n];
    let mut lift = vec![[0i64; 2]; n * n];
    let mut heap = BinaryHeap::new();
    for &(l, c) in &seeds {
        let idx = grid.index(l[0], l[1]);
        if c < dist[idx] {
            dist[idx] = c;
            lift[idx] = l;
            heap.push(Entry {
                key: c + heuristic(l),
                cost: c,
                idx,
            });
        }
    }
    let moves = MOVES.map(|d| step_cost([d[0] as f64 * h, d[1] as f64 * h], w));
    let mut best: Option<(usize, f64)> = None;
    while let Some(Entry { key, cost, idx }) = heap.pop() {
        if cost > dist[idx] {
            continue;
        }
        if best.is_some_and(|(_, b)| key >= b) {
            break;
        }
        let total = cost + goal_cost[idx];
        if total < best.map_or(f64::INFINITY, |(_, b)| b) {
            best = Some((idx, total));
        }
        let l = lift[idx];
        let allowed = grid.edges_at(idx);
        for (k, d) in MOVES.iter().enumerate() {
            if allowed & (1 << k) == 0 {
                continue;
            }
            let nl = [l[0] + d[0], l[1] + d[1]];
            let nidx = grid.index(nl[0], nl[1]);
            let nc = cost + moves[k];
            if nc < dist[nidx] {
                dist[nidx] = nc;
                parent[nidx] = idx;
                lift[nidx] = nl;
                heap.push(Entry {
                    key: nc + heuristic(nl),
                    cost: nc,
                    idx: nidx,
                });
            }
        }
    }
    let Some((end, _)) = best else {
        return no_path(start_in_collision);
    };

    let mut nodes = Vec::new();
    let mut k = end;
    loop {
        nodes.push(node_config(lift[k], h));
        if parent[k] == usize::MAX {
            break;
        }
        k = parent[k];
    }
    nodes.reverse();
    let last = lift[end];
    let target_lift = [
        nearest_equivalent(target[0], last[0] as f64 * h),
        nearest_equivalent(target[1], last[1] as f64 * h),
    ];
    let mut vertices = Vec::with_capacity(nodes.len() + 2);
    vertices.push(start);
    vertices.extend(nodes);
    vertices.push(target_lift);
    SearchResult {
        vertices,
        target: target_lift,
        found: true,
        start_in_collision,
    }
}

/// Unwrapped node lifts in a `(2 WINDOW)^2` window around `q`.
fn window(q: [f64; 2], h: f64) -> impl Iterator<Item = [i64; 2]> {
    let b = [(q[0] / h).floor() as i64, (q[1] / h).floor() as i64];
    (b[0] - WINDOW + 1..=b[0] + WINDOW)
        .flat_map(move |i| (b[1] - WINDOW + 1..=b[1] + WINDOW).map(move |j| [i, j]))
}

fn node_config(l: [i64; 2], h: f64) -> [f64; 2] {
    [l[0] as f64 * h, l[1] as f64 * h]
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Winding numbers `k` with `lift = target + 2 pi k` (rounded).
#[cfg(test)]
pub(crate) fn winding(lift: [f64; 2], target: [f64; 2]) -> [i64; 2] {
    use std::f64::consts::TAU;
    [
        ((lift[0] - target[0]) / TAU).round() as i64,
        ((lift[1] - target[1]) / TAU).round() as i64,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::{ArmParams, Circle};
    use nalgebra::Vector2;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    #[test]
    fn paper_case_turns_counter_clockwise() {
        let arm = ArmParams::default();
        let obs = [Circle {
            center: Vector2::new(0.75, 0.0),
            r: 0.4,
        }];
        let g = ConfigGrid::new(&arm, &obs, 180, 0.02).unwrap();
        let r = search(
            &g,
            [FRAC_PI_2, FRAC_PI_2],
            [-FRAC_PI_2, -FRAC_PI_2],
            [5.0, 5.0],
        );
        assert!(r.found && !r.start_in_collision);
        assert_eq!(winding(r.target, [-FRAC_PI_2, -FRAC_PI_2])[0], 1);
        assert!((r.target[0] - 1.5 * PI).abs() < 1e-12);
        // Every grid vertex keeps the margin, and theta1 never dips into the blocked band.
        for v in &r.vertices {
            assert!(g.config_clearance(*v) >= 0.02);
            assert!(v[0] >= FRAC_PI_2 - 1e-9 && v[0] <= 1.5 * PI + 1e-9, "{v:?}");
        }
    }

    fn path_cost(r: &SearchResult, w: [f64; 2]) -> f64 {
        r.vertices
            .windows(2)
            .map(|p| step_cost(sub(p[1], p[0]), w))
            .sum()
    }

    #[test]
    fn astar_finds_paths_as_fast_as_dijkstra() {
        let arm = ArmParams::default();
        let mut seed = 11u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut found = 0;
        for _ in 0..30 {
            let obs: Vec<Circle> = (0..1 + (rnd() * 3.0) as usize)
                .map(|_| {
                    let (ang, d) = (rnd() * TAU, 0.5 + rnd() * 1.6);
                    Circle {
                        center: Vector2::new(d * ang.cos(), d * ang.sin()),
                        r: 0.1 + rnd() * 0.4,
                    }
                })
                .collect();
            let g = ConfigGrid::new(&arm, &obs, 90, 0.02).unwrap();
            let start = [(rnd() - 0.5) * 20.0, (rnd() - 0.5) * 20.0];
            let target = [(rnd() - 0.5) * 20.0, (rnd() - 0.5) * 20.0];
            let w = [1.0 + 4.0 * rnd(), 1.0 + 4.0 * rnd()];
            let a = search_with(&g, start, target, w, true);
            let d = search_with(&g, start, target, w, false);
            assert_eq!(a.found, d.found);
            assert_eq!(a.start_in_collision, d.start_in_collision);
            if a.found {
                found += 1;
                let (ca, cd) = (path_cost(&a, w), path_cost(&d, w));
                assert!(
                    (ca - cd).abs() <= 1e-9 * cd.max(1.0),
                    "A* {ca} vs Dijkstra {cd}"
                );
            }
        }
        assert!(found >= 10, "only {found} scenes had a path");
    }

    #[test]
    fn free_space_takes_the_short_way_round() {
        let arm = ArmParams::default();
        let g = ConfigGrid::new(&arm, &[], 90, 0.02).unwrap();
        // From 350 deg to 10 deg: the short way crosses 2 pi.
        let a = 350f64.to_radians();
        let r = search(&g, [a, 0.3], [10f64.to_radians(), 0.3], [5.0, 5.0]);
        assert!(r.found);
        assert!((r.target[0] - (TAU + 10f64.to_radians())).abs() < 1e-12);
        assert!((r.target[1] - 0.3).abs() < 1e-12);
    }
}
