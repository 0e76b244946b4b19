//! The obstacle parameters, one scheme for both FMUs: obstacle i (0-based) is three Real
//! parameters, `obstacle_x`, `obstacle_y`, `obstacle_r` for i = 0 and `obstacle<i+1>_x`, ... after,
//! at value references `VR_OBSTACLE0 + 3 i + {0, 1, 2}`. Owns their names, their value
//! references, their rows of the variable table and their part of each FMU's state, so that the
//! plant and the controller cannot number or name them differently.
#![forbid(unsafe_code)]

use super::{Causality, Start, Variability, Variable};
use crate::{FmuError, StateReader, StateWriter};

/// Maximum number of circular obstacles (`obstacle_count` <= this).
pub const MAX_OBSTACLES: usize = 8;

/// Value reference of `obstacle_x`; obstacle i's (x, y, r) follow at `+ 3 i + {0, 1, 2}`.
pub const VR_OBSTACLE0: u32 = 200;

/// (x, y, r) of every obstacle slot, active or not.
pub type Obstacles = [[f64; 3]; MAX_OBSTACLES];

/// The FMU names, `NAMES[i][c]` for obstacle i and component c (0 = x, 1 = y, 2 = r); static
/// because log messages name the variable with a `&'static str`.
pub const NAMES: [[&str; 3]; MAX_OBSTACLES] = [
    ["obstacle_x", "obstacle_y", "obstacle_r"],
    ["obstacle2_x", "obstacle2_y", "obstacle2_r"],
    ["obstacle3_x", "obstacle3_y", "obstacle3_r"],
    ["obstacle4_x", "obstacle4_y", "obstacle4_r"],
    ["obstacle5_x", "obstacle5_y", "obstacle5_r"],
    ["obstacle6_x", "obstacle6_y", "obstacle6_r"],
    ["obstacle7_x", "obstacle7_y", "obstacle7_r"],
    ["obstacle8_x", "obstacle8_y", "obstacle8_r"],
];

/// Value reference of component c of obstacle i.
pub fn vr(i: usize, c: usize) -> u32 {
    VR_OBSTACLE0 + (3 * i + c) as u32
}

/// (obstacle index, component 0 = x, 1 = y, 2 = r) of an obstacle value reference.
pub fn component(vr: u32) -> Option<(usize, usize)> {
    let offset = vr.checked_sub(VR_OBSTACLE0)? as usize;
    let i = offset / 3;
    (i < MAX_OBSTACLES).then_some((i, offset % 3))
}

/// The 3 `MAX_OBSTACLES` parameter rows (unit m), in value-reference order; `start(i)` is obstacle
/// i's (x, y, r).
pub fn variables(variability: Variability, start: impl Fn(usize) -> [f64; 3]) -> Vec<Variable> {
    let what = ["centre x", "centre y", "radius (> 0 when active)"];
    let mut v = Vec::with_capacity(3 * MAX_OBSTACLES);
    for (i, names) in NAMES.iter().enumerate() {
        let start = start(i);
        for (c, name) in names.iter().enumerate() {
            v.push(Variable::new(
                *name,
                vr(i, c),
                Causality::Parameter,
                variability,
                Start::Real(Some(start[c])),
                "m",
                format!("obstacle {} {}", i + 1, what[c]),
            ));
        }
    }
    v
}

/// Write `obstacle_count` and every slot (the FMU-state form; `get` reads it back).
pub fn put(w: &mut StateWriter, count: i32, obstacles: &Obstacles) {
    w.put_i32(count);
    for o in obstacles {
        w.put_f64_slice(o);
    }
}

/// Read what `put` wrote: (`obstacle_count`, every slot). The count is not checked here: each FMU
/// validates it with its other parameters.
pub fn get(r: &mut StateReader) -> Result<(i32, Obstacles), FmuError> {
    let count = r.get_i32()?;
    let mut obstacles = [[0.0; 3]; MAX_OBSTACLES];
    for o in obstacles.iter_mut() {
        r.get_f64_into(o)?;
    }
    Ok((count, obstacles))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_rule_and_value_references_round_trip() {
        for (i, names) in NAMES.iter().enumerate() {
            let prefix = if i == 0 {
                "obstacle".to_string()
            } else {
                format!("obstacle{}", i + 1)
            };
            for (c, coordinate) in ["x", "y", "r"].iter().enumerate() {
                assert_eq!(names[c], format!("{prefix}_{coordinate}"));
                assert_eq!(component(vr(i, c)), Some((i, c)));
            }
        }
        assert_eq!(component(VR_OBSTACLE0 - 1), None);
        assert_eq!(component(vr(MAX_OBSTACLES, 0)), None);
    }

    #[test]
    fn state_form_round_trips() {
        let mut obstacles = [[0.0; 3]; MAX_OBSTACLES];
        obstacles[0] = [0.75, 0.0, 0.4];
        obstacles[7] = [-1.0, 2.0, f64::INFINITY];
        let mut w = StateWriter::new();
        put(&mut w, 3, &obstacles);
        let bytes = w.finish();
        let mut r = StateReader::new(&bytes);
        let (count, back) = get(&mut r).unwrap();
        r.finish().unwrap();
        assert_eq!(count, 3);
        assert_eq!(back, obstacles);
    }

    #[test]
    fn rows_are_in_value_reference_order_with_their_starts() {
        let v = variables(Variability::Tunable, |i| [i as f64, 0.0, 1.0]);
        assert_eq!(v.len(), 3 * MAX_OBSTACLES);
        assert!(v.windows(2).all(|w| w[1].vr == w[0].vr + 1));
        assert_eq!(v[3].name, "obstacle2_x");
        assert_eq!(v[3].start, Start::Real(Some(1.0)));
        assert_eq!(v[5].description, "obstacle 2 radius (> 0 when active)");
    }
}
