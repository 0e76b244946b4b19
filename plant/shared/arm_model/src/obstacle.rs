//! Obstacles, one concept for every shape and every user: the [`Obstacle`] trait a shape
//! implements, the [`Circle`] of both FMUs, the one validator with the one set of bounds, and the
//! one naming and value-reference scheme of the obstacle variables that both FMUs declare.
//!
//! A shape is a convex core (a point for a circle, a segment for a capsule, ...) inflated by a
//! radius: all it answers is the closest point of its core to a link segment. From that,
//! [`crate::clearance_constraints`] derives the clearance `d - r` and its gradient in the joint
//! angles for every shape alike, so a new shape is a new type behind this trait.
//!
//! ```text
//! link P + s e, s in [0, L]; core point K(s) nearest to it:  w = P + s* e - K   d = |w|
//! clearance h = d - r;  dh/dq = (w / d) . (dP/dq + s* de/dq)   (envelope theorem: s*, K move freely)
//! ```

use nalgebra::Vector2;

use crate::limits;

/// Below this distance \[m\] from an obstacle's core the clearance gradient is that of
/// `d^2 / (2 MIN_DISTANCE)`: finite where a link crosses the core and `d - r` has a kink.
pub const MIN_DISTANCE: f64 = 1e-9;

/// A shape the arm must keep clear of.
pub trait Obstacle {
    /// Closest approach of the segment `p + s e`, `s in [0, len]` (unit `e`) to the core:
    /// `(s*, w)` with `w` the offset from the nearest core point to the segment point `p + s* e`.
    fn closest(&self, p: &Vector2<f64>, e: &Vector2<f64>, len: f64) -> (f64, Vector2<f64>);

    /// The radius the core is inflated by \[m\]: the clearance is `|w| - radius`.
    fn radius(&self) -> f64;

    /// The same shape moved by `offset` \[m\] (a moving obstacle at a later time).
    fn translated(&self, offset: &Vector2<f64>) -> Self
    where
        Self: Sized;

    /// Finite and within [`limits`]; `index` (0-based) names the FMU variable in the error.
    fn validate(&self, index: usize) -> Result<(), ObstacleError>;
}

/// Clearance `d - r` \[m\] of the segment `p + s e`, `s in [0, len]` (unit `e`) to one obstacle.
pub fn segment_clearance<O: Obstacle>(
    p: &Vector2<f64>,
    e: &Vector2<f64>,
    len: f64,
    obstacle: &O,
) -> f64 {
    let (_, w) = obstacle.closest(p, e, len);
    w.norm() - obstacle.radius()
}

/// A circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// centre \[m\]
    pub center: Vector2<f64>,
    /// radius \[m\], > 0
    pub r: f64,
}

impl Circle {
    /// A validated circle (named as obstacle 1 in an error).
    pub fn new(center: Vector2<f64>, r: f64) -> Result<Circle, ObstacleError> {
        let c = Circle { center, r };
        c.validate(0)?;
        Ok(c)
    }

    /// The circle of one FMU slot `(x, y, r)`, unchecked.
    pub fn from_slot(&[x, y, r]: &Slot) -> Circle {
        Circle {
            center: Vector2::new(x, y),
            r,
        }
    }

    /// This circle as an FMU slot `(x, y, r)`.
    pub fn slot(&self) -> Slot {
        [self.center[0], self.center[1], self.r]
    }
}

impl Obstacle for Circle {
    fn closest(&self, p: &Vector2<f64>, e: &Vector2<f64>, len: f64) -> (f64, Vector2<f64>) {
        let s = (self.center - p).dot(e).clamp(0.0, len);
        (s, p + e * s - self.center)
    }

    fn radius(&self) -> f64 {
        self.r
    }

    fn translated(&self, offset: &Vector2<f64>) -> Circle {
        Circle {
            center: self.center + offset,
            r: self.r,
        }
    }

    fn validate(&self, index: usize) -> Result<(), ObstacleError> {
        validate_slot(index, &self.slot(), true)
    }
}

/// No obstacle, for the generic functions (`&[]` alone names no shape).
pub const NONE: &[Circle] = &[];

/// Maximum number of obstacles, in both FMUs and in the Rust API.
pub const MAX_OBSTACLES: usize = 8;

/// Value reference of `obstacle_x` in both FMUs; obstacle i's (x, y, r) follow at `+ 3 i + c`.
pub const VR_OBSTACLE0: u32 = 200;

/// One FMU obstacle slot: centre x, centre y, radius \[m\].
pub type Slot = [f64; 3];

/// Every FMU obstacle slot, active or not.
pub type Slots = [Slot; MAX_OBSTACLES];

/// The FMU names, `NAMES[i][c]` for obstacle i (0-based) and component c (0 = x, 1 = y, 2 = r):
/// `obstacle_x` for the first, `obstacle2_x` after; static so that errors name them with a
/// `&'static str`.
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

/// The naming rule behind [`NAMES`], for any obstacle `i` (0-based) and component `"x"`, `"y"`, `"r"`
/// (a scenario with more obstacles than the FMUs take names the first one they lack).
pub fn name(i: usize, component: &str) -> String {
    if i == 0 {
        format!("obstacle_{component}")
    } else {
        format!("obstacle{}_{component}", i + 1)
    }
}

/// The velocity names, `VELOCITY_NAMES[i][c]` for obstacle i and component c (0 = vx, 1 = vy).
pub const VELOCITY_NAMES: [[&str; 2]; MAX_OBSTACLES] = [
    ["obstacle_vx", "obstacle_vy"],
    ["obstacle2_vx", "obstacle2_vy"],
    ["obstacle3_vx", "obstacle3_vy"],
    ["obstacle4_vx", "obstacle4_vy"],
    ["obstacle5_vx", "obstacle5_vy"],
    ["obstacle6_vx", "obstacle6_vy"],
    ["obstacle7_vx", "obstacle7_vy"],
    ["obstacle8_vx", "obstacle8_vy"],
];

/// Range of each velocity component \[m/s\].
pub const VELOCITY: (f64, f64) = (-1e3, 1e3);

/// A velocity of obstacle `index`: finite and within [`VELOCITY`].
pub fn validate_velocity(index: usize, v: &Vector2<f64>) -> Result<(), ObstacleError> {
    let names = VELOCITY_NAMES.get(index).ok_or_else(|| ObstacleError {
        field: "obstacle_count",
        requirement: format!("<= {MAX_OBSTACLES}"),
        value: (index + 1) as f64,
    })?;
    let (min, max) = VELOCITY;
    for (&field, &value) in names.iter().zip(v.iter()) {
        let requirement = if !value.is_finite() {
            "finite".to_string()
        } else if !(min..=max).contains(&value) {
            format!("in [{min}, {max}]")
        } else {
            continue;
        };
        return Err(ObstacleError {
            field,
            requirement,
            value,
        });
    }
    Ok(())
}

/// Value reference of `obstacle_vx` in both FMUs; obstacle i's (vx, vy) follow at `+ 2 i + c`.
pub const VR_VELOCITY0: u32 = 230;

/// Value reference of velocity component c (0 = vx, 1 = vy) of obstacle i.
pub fn velocity_vr(i: usize, c: usize) -> u32 {
    VR_VELOCITY0 + (2 * i + c) as u32
}

/// (obstacle index, component) of a velocity value reference.
pub fn velocity_component(vr: u32) -> Option<(usize, usize)> {
    let offset = vr.checked_sub(VR_VELOCITY0)? as usize;
    let i = offset / 2;
    (i < MAX_OBSTACLES).then_some((i, offset % 2))
}

/// Every velocity variable (unit m/s) as (obstacle i, component c, name, value reference,
/// description), in value-reference order: what both FMUs declare.
pub fn velocity_variables() -> impl Iterator<Item = (usize, usize, &'static str, u32, String)> {
    (0..MAX_OBSTACLES).flat_map(|i| {
        (0..2).map(move |c| {
            let what = format!(
                "obstacle {} velocity {}: the centre moves at it from where it was at the last \
                 change of an obstacle input",
                i + 1,
                ["x", "y"][c]
            );
            (i, c, VELOCITY_NAMES[i][c], velocity_vr(i, c), what)
        })
    })
}

/// How both FMUs read their obstacle inputs, for the variables' descriptions.
pub const INPUT_SEMANTICS: &str = "a set that changes an obstacle's position, radius or velocity \
    re-anchors it at the current communication point; between changes its centre moves at its \
    velocity from that anchor (values set before initialisation are the positions at the start time)";

/// One obstacle as the FMU inputs describe it: the values last set, and the anchor its centre
/// moves from at the set velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// (x, y, r) as last set \[m\]
    pub slot: Slot,
    /// (vx, vy) as last set \[m/s\]
    pub velocity: [f64; 2],
    /// the centre at `anchor_time` \[m\]
    pub anchor: [f64; 2],
    /// \[s\]
    pub anchor_time: f64,
}

/// Every obstacle's track, active or not.
pub type Tracks = [Track; MAX_OBSTACLES];

/// Values per track in [`encode_tracks`]'s form.
pub const TRACK_VALUES: usize = 8;

impl Track {
    /// At rest at `slot`, anchored at time 0.
    pub fn at_rest(slot: Slot) -> Track {
        Track {
            slot,
            velocity: [0.0; 2],
            anchor: [slot[0], slot[1]],
            anchor_time: 0.0,
        }
    }

    /// The centre at time `t` \[m\].
    pub fn center_at(&self, t: f64) -> Vector2<f64> {
        let dt = t - self.anchor_time;
        Vector2::new(
            self.anchor[0] + self.velocity[0] * dt,
            self.anchor[1] + self.velocity[1] * dt,
        )
    }

    /// The circle at time `t`.
    pub fn circle_at(&self, t: f64) -> Circle {
        Circle {
            center: self.center_at(t),
            r: self.slot[2],
        }
    }

    /// Start from the values set so far: anchored at the set position at `t0`.
    pub fn start(&mut self, t0: f64) {
        self.anchor = [self.slot[0], self.slot[1]];
        self.anchor_time = t0;
    }

    /// Is it moving?
    pub fn moving(&self) -> bool {
        self.velocity != [0.0; 2]
    }
}

/// The tracks of the given slots, at rest.
pub fn tracks_at_rest(slots: &Slots) -> Tracks {
    std::array::from_fn(|i| Track::at_rest(slots[i]))
}

/// Is `vr` an obstacle input (a position, radius or velocity component)?
pub fn is_input(vr: u32) -> bool {
    component(vr).is_some() || velocity_component(vr).is_some()
}

/// The value last set of the obstacle input `vr` (None: not an obstacle input).
pub fn input_value(tracks: &Tracks, vr: u32) -> Option<f64> {
    if let Some((i, c)) = component(vr) {
        return Some(tracks[i].slot[c]);
    }
    velocity_component(vr).map(|(i, c)| tracks[i].velocity[c])
}

/// Set the obstacle input `vr` at time `now` (None: not an obstacle input); `active`: its obstacle
/// is in use, so its radius must be > 0. A value outside its range is refused by name and changes
/// nothing; a changed value re-anchors its obstacle where it
/// is at `now` (the position component set to `value`), a repeated one changes nothing, so a
/// master that sets the start values again every step keeps the motion.
pub fn set_input(
    tracks: &mut Tracks,
    vr: u32,
    value: f64,
    now: f64,
    active: bool,
) -> Option<Result<(), ObstacleError>> {
    let (i, kind, c) = match (component(vr), velocity_component(vr)) {
        (Some((i, c)), _) => (i, 0, c),
        (None, Some((i, c))) => (i, 1, c),
        _ => return None,
    };
    let check = if kind == 0 {
        let mut slot = tracks[i].slot;
        slot[c] = value;
        validate_slot(i, &slot, active)
    } else {
        let mut v = tracks[i].velocity;
        v[c] = value;
        validate_velocity(i, &Vector2::new(v[0], v[1]))
    };
    if let Err(e) = check {
        return Some(Err(e));
    }
    let t = &mut tracks[i];
    let here = t.center_at(now);
    let input = if kind == 0 {
        &mut t.slot[c]
    } else {
        &mut t.velocity[c]
    };
    let changed = *input != value;
    // stored even when equal, so that -0 reads back as set
    *input = value;
    if changed {
        t.anchor = [here[0], here[1]];
        t.anchor_time = now;
        if kind == 0 && c < 2 {
            t.anchor[c] = value;
        }
    }
    Some(Ok(()))
}

/// The first `count` obstacles at time `t` with their velocities (an empty list when none moves,
/// so that obstacles at rest take the path of fixed ones), every slot checked by
/// [`validate_slot`] at its set values (a moved centre may leave that range).
pub fn circles_at(
    count: i32,
    tracks: &Tracks,
    t: f64,
) -> Result<(Vec<Circle>, Vec<Vector2<f64>>), ObstacleError> {
    let slots: Slots = std::array::from_fn(|i| tracks[i].slot);
    circles_from_slots(count, &slots)?;
    let active = &tracks[..count as usize];
    let circles: Vec<Circle> = active.iter().map(|k| k.circle_at(t)).collect();
    let velocities = if active.iter().any(Track::moving) {
        active
            .iter()
            .map(|k| Vector2::new(k.velocity[0], k.velocity[1]))
            .collect()
    } else {
        Vec::new()
    };
    Ok((circles, velocities))
}

/// A step starts at the master's `t`: the anchors set at the FMU's own clock `now` (the end of
/// the last step, `t` up to rounding) move to `t`, so that a position streamed at `t` is exactly
/// where the obstacle is at `t`.
pub fn retime(tracks: &mut Tracks, now: f64, t: f64) {
    for k in tracks.iter_mut().filter(|k| k.anchor_time == now) {
        k.anchor_time = t;
    }
}

/// Append every track's [`TRACK_VALUES`] values (the FMU-state form).
pub fn encode_tracks(tracks: &Tracks, out: &mut Vec<f64>) {
    for t in tracks {
        out.extend_from_slice(&t.slot);
        out.extend_from_slice(&t.velocity);
        out.extend_from_slice(&t.anchor);
        out.push(t.anchor_time);
    }
}

/// The tracks of [`encode_tracks`]'s form (`v` holds `MAX_OBSTACLES * TRACK_VALUES` values).
pub fn decode_tracks(v: &[f64; MAX_OBSTACLES * TRACK_VALUES]) -> Tracks {
    std::array::from_fn(|i| {
        let w = &v[i * TRACK_VALUES..(i + 1) * TRACK_VALUES];
        Track {
            slot: [w[0], w[1], w[2]],
            velocity: [w[3], w[4]],
            anchor: [w[5], w[6]],
            anchor_time: w[7],
        }
    })
}

/// What each component of a slot is, for the variables' descriptions.
pub const COMPONENTS: [&str; 3] = ["centre x", "centre y", "radius (> 0 when active)"];

/// Value reference of component c of obstacle i.
pub fn vr(i: usize, c: usize) -> u32 {
    VR_OBSTACLE0 + (3 * i + c) as u32
}

/// (obstacle index, component) of an obstacle value reference.
pub fn component(vr: u32) -> Option<(usize, usize)> {
    let offset = vr.checked_sub(VR_OBSTACLE0)? as usize;
    let i = offset / 3;
    (i < MAX_OBSTACLES).then_some((i, offset % 3))
}

/// Every obstacle variable (unit m) as (obstacle i, component c, name, value reference,
/// description), in value-reference order: what both FMUs declare.
pub fn variables() -> impl Iterator<Item = (usize, usize, &'static str, u32, String)> {
    (0..MAX_OBSTACLES).flat_map(|i| {
        (0..3).map(move |c| {
            let what = format!("obstacle {} {}", i + 1, COMPONENTS[c]);
            (i, c, NAMES[i][c], vr(i, c), what)
        })
    })
}

/// A refused obstacle value: "obstacle2_y must be finite, was NaN".
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleError {
    /// the FMU variable
    pub field: &'static str,
    /// what it must be
    pub requirement: String,
    pub value: f64,
}

impl std::fmt::Display for ObstacleError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} must be {}, was {}",
            self.field, self.requirement, self.value
        )
    }
}

impl std::error::Error for ObstacleError {}

/// The one check of an obstacle slot: finite, within [`limits::OBSTACLE`], and a radius > 0 when
/// `active` (an inactive slot keeps to the declared range so that the description holds for it).
pub fn validate_slot(index: usize, slot: &Slot, active: bool) -> Result<(), ObstacleError> {
    let names = NAMES.get(index).ok_or_else(|| ObstacleError {
        field: "obstacle_count",
        requirement: format!("<= {MAX_OBSTACLES}"),
        value: (index + 1) as f64,
    })?;
    for ((&field, &value), (min, max)) in names.iter().zip(slot).zip(limits::OBSTACLE) {
        let requirement = if field == names[2] && active && !(value.is_finite() && value > 0.0) {
            "finite and > 0".to_string()
        } else if !value.is_finite() {
            "finite".to_string()
        } else if !(min..=max).contains(&value) {
            format!("in [{min}, {max}]")
        } else {
            continue;
        };
        return Err(ObstacleError {
            field,
            requirement,
            value,
        });
    }
    Ok(())
}

/// Validate `obstacles` as active obstacles 1, 2, ... (at most [`MAX_OBSTACLES`]).
pub fn validate_all<O: Obstacle>(obstacles: &[O]) -> Result<(), ObstacleError> {
    if obstacles.len() > MAX_OBSTACLES {
        return Err(ObstacleError {
            field: "obstacle_count",
            requirement: format!("between 0 and {MAX_OBSTACLES}"),
            value: obstacles.len() as f64,
        });
    }
    obstacles
        .iter()
        .enumerate()
        .try_for_each(|(i, o)| o.validate(i))
}

/// The active obstacles of FMU slots with `count` in use, every slot checked by [`validate_slot`].
pub fn circles_from_slots(count: i32, slots: &Slots) -> Result<Vec<Circle>, ObstacleError> {
    if !(0..=MAX_OBSTACLES as i32).contains(&count) {
        return Err(ObstacleError {
            field: "obstacle_count",
            requirement: format!("between 0 and {MAX_OBSTACLES}"),
            value: count as f64,
        });
    }
    let count = count as usize;
    for (i, s) in slots.iter().enumerate() {
        validate_slot(i, s, i < count)?;
    }
    Ok(slots[..count].iter().map(Circle::from_slot).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_rule_and_value_references_round_trip() {
        for (i, names) in NAMES.iter().enumerate() {
            for (c, coordinate) in ["x", "y", "r"].iter().enumerate() {
                assert_eq!(names[c], name(i, coordinate));
                assert_eq!(component(vr(i, c)), Some((i, c)));
            }
        }
        assert_eq!(name(1, "y"), "obstacle2_y");
        for (i, names) in VELOCITY_NAMES.iter().enumerate() {
            assert_eq!(names, &[name(i, "vx"), name(i, "vy")]);
        }
        let e = validate_velocity(1, &Vector2::new(0.0, f64::NAN)).unwrap_err();
        assert_eq!(e.to_string(), "obstacle2_vy must be finite, was NaN");
        assert_eq!(component(VR_OBSTACLE0 - 1), None);
        assert_eq!(component(vr(MAX_OBSTACLES, 0)), None);
        let v: Vec<_> = variables().collect();
        assert_eq!(v.len(), 3 * MAX_OBSTACLES);
        assert!(v.windows(2).all(|w| w[1].3 == w[0].3 + 1));
        let second_r = (
            1,
            2,
            "obstacle2_r",
            205,
            "obstacle 2 radius (> 0 when active)".into(),
        );
        assert_eq!(v[5], second_r);
    }

    #[test]
    fn one_validator_names_the_variable_and_the_rule() {
        let msg = |i, s: Slot, active| validate_slot(i, &s, active).unwrap_err().to_string();
        assert_eq!(
            msg(0, [0.0, 0.0, 0.0], true),
            "obstacle_r must be finite and > 0, was 0"
        );
        assert_eq!(
            msg(1, [0.0, f64::NAN, 1.0], true),
            "obstacle2_y must be finite, was NaN"
        );
        assert_eq!(
            msg(0, [-5e3, 0.0, 1.0], true),
            "obstacle_x must be in [-1000, 1000], was -5000"
        );
        assert_eq!(
            msg(2, [0.0, 0.0, -1.0], false),
            "obstacle3_r must be in [0, 1000], was -1"
        );
        assert_eq!(
            msg(7, [0.0, 0.0, f64::INFINITY], false),
            "obstacle8_r must be finite, was inf"
        );
        // an inactive slot may have radius 0, an active one may not
        assert!(validate_slot(3, &[0.0, 0.0, 0.0], false).is_ok());
        assert!(Circle::new(Vector2::new(0.75, 0.0), 0.4).is_ok());
        let mut slots = [[0.0; 3]; MAX_OBSTACLES];
        slots[0] = [0.75, 0.0, 0.4];
        assert_eq!(circles_from_slots(1, &slots).unwrap().len(), 1);
        assert_eq!(
            circles_from_slots(2, &slots).unwrap_err().to_string(),
            "obstacle2_r must be finite and > 0, was 0"
        );
        assert_eq!(
            circles_from_slots(9, &slots).unwrap_err().to_string(),
            "obstacle_count must be between 0 and 8, was 9"
        );
        let many = vec![Circle::from_slot(&slots[0]); MAX_OBSTACLES + 1];
        assert!(validate_all(&many).is_err());
        assert!(validate_all(&many[..MAX_OBSTACLES]).is_ok());
    }

    #[test]
    fn a_changed_input_re_anchors_its_obstacle_and_a_repeated_one_keeps_the_motion() {
        let mut slots = [[0.0; 3]; MAX_OBSTACLES];
        slots[0] = [0.75, 0.0, 0.4];
        let mut tracks = tracks_at_rest(&slots);
        assert!(
            set_input(&mut tracks, velocity_vr(0, 1), 0.5, 0.0, true)
                .unwrap()
                .is_ok()
        );
        tracks[0].start(1.0);
        assert_eq!(tracks[0].center_at(3.0), Vector2::new(0.75, 1.0));
        // the start value again: no new anchor
        assert!(
            set_input(&mut tracks, vr(0, 0), 0.75, 3.0, true)
                .unwrap()
                .is_ok()
        );
        assert_eq!(tracks[0].center_at(5.0), Vector2::new(0.75, 2.0));
        // a new x: anchored at (new x, current y) now
        assert!(
            set_input(&mut tracks, vr(0, 0), 1.0, 5.0, true)
                .unwrap()
                .is_ok()
        );
        assert_eq!(tracks[0].anchor, [1.0, 2.0]);
        assert_eq!(tracks[0].center_at(6.0), Vector2::new(1.0, 2.5));
        // a new velocity: continues from where it is
        assert!(
            set_input(&mut tracks, velocity_vr(0, 0), -1.0, 6.0, true)
                .unwrap()
                .is_ok()
        );
        assert_eq!(tracks[0].center_at(7.0), Vector2::new(0.0, 3.0));
        let before = tracks;
        let e = set_input(&mut tracks, velocity_vr(0, 0), f64::NAN, 7.0, true).unwrap();
        assert_eq!(
            e.unwrap_err().to_string(),
            "obstacle_vx must be finite, was NaN"
        );
        let e = set_input(&mut tracks, vr(1, 1), 2e3, 7.0, true).unwrap();
        assert_eq!(
            e.unwrap_err().to_string(),
            "obstacle2_y must be in [-1000, 1000], was 2000"
        );
        assert_eq!(tracks, before);
        assert!(set_input(&mut tracks, 999, 0.0, 0.0, true).is_none());
        let (circles, v) = circles_at(1, &tracks, 7.0).unwrap();
        assert_eq!(
            (circles[0].center, v[0]),
            (Vector2::new(0.0, 3.0), Vector2::new(-1.0, 0.5))
        );
        let e = set_input(&mut tracks, vr(0, 2), 0.0, 7.0, true).unwrap();
        assert_eq!(
            e.unwrap_err().to_string(),
            "obstacle_r must be finite and > 0, was 0"
        );
        assert!(
            set_input(&mut tracks, vr(1, 2), 0.0, 7.0, false)
                .unwrap()
                .is_ok()
        );
        let mut flat = Vec::new();
        encode_tracks(&tracks, &mut flat);
        assert_eq!(decode_tracks(&flat.try_into().unwrap()), tracks);
        let at_rest = tracks_at_rest(&slots);
        assert!(circles_at(1, &at_rest, 3.0).unwrap().1.is_empty());
        let names: Vec<_> = velocity_variables().map(|v| (v.2, v.3)).collect();
        assert_eq!(names[3], ("obstacle2_vy", 233));
        assert_eq!(velocity_component(velocity_vr(7, 1)), Some((7, 1)));
        assert_eq!(velocity_component(velocity_vr(8, 0)), None);
    }

    /// A second shape, to show that one is a type behind [`Obstacle`] and nothing else: a capsule
    /// (a wall of thickness 2 r), the segment `a..b` inflated by `r`.
    #[derive(Debug, Clone, Copy)]
    struct Capsule {
        a: Vector2<f64>,
        b: Vector2<f64>,
        r: f64,
    }

    /// Nearest point of the segment `a..b` to `q`, as its parameter in [0, 1].
    fn nearest_on(a: &Vector2<f64>, b: &Vector2<f64>, q: &Vector2<f64>) -> f64 {
        let ab = b - a;
        ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    }

    impl Obstacle for Capsule {
        fn closest(&self, p: &Vector2<f64>, e: &Vector2<f64>, len: f64) -> (f64, Vector2<f64>) {
            // Segment-segment distance (both convex): the minimum is at an end point of one of
            // them unless they cross, when it is 0 at the crossing.
            let ab = self.b - self.a;
            let cross = |u: &Vector2<f64>, v: &Vector2<f64>| u[0] * v[1] - u[1] * v[0];
            let den = cross(e, &ab);
            if den != 0.0 {
                let s = cross(&(self.a - p), &ab) / den;
                let t = cross(&(self.a - p), e) / den;
                if (0.0..=len).contains(&s) && (0.0..=1.0).contains(&t) {
                    return (s, Vector2::zeros());
                }
            }
            let q = p + e * len;
            let link_end = |s: f64, at: &Vector2<f64>| {
                let k = self.a + ab * nearest_on(&self.a, &self.b, at);
                (s, at - k)
            };
            let core_end = |k: &Vector2<f64>| {
                let s = (k - p).dot(e).clamp(0.0, len);
                (s, p + e * s - k)
            };
            [
                link_end(0.0, p),
                link_end(len, &q),
                core_end(&self.a),
                core_end(&self.b),
            ]
            .into_iter()
            .min_by(|x, y| x.1.norm().total_cmp(&y.1.norm()))
            .unwrap()
        }

        fn radius(&self) -> f64 {
            self.r
        }

        fn translated(&self, offset: &Vector2<f64>) -> Capsule {
            Capsule {
                a: self.a + offset,
                b: self.b + offset,
                r: self.r,
            }
        }

        fn validate(&self, index: usize) -> Result<(), ObstacleError> {
            validate_slot(index, &[self.a[0], self.a[1], self.r], true)?;
            validate_slot(index, &[self.b[0], self.b[1], self.r], true)
        }
    }

    #[test]
    fn a_capsule_is_an_obstacle_for_the_clearance_its_gradient_and_the_plant() {
        use crate::{ArmParams, Convention, Input, Link, State};
        let walls = [
            Capsule {
                a: Vector2::new(0.6, -0.8),
                b: Vector2::new(1.2, 0.3),
                r: 0.1,
            },
            Capsule {
                a: Vector2::new(-1.5, 1.0),
                b: Vector2::new(-0.4, 1.6),
                r: 0.05,
            },
        ];
        assert!(validate_all(&walls).is_ok());
        let mut rng = crate::Rng::new(7);
        let mut cons = Vec::new();
        let (mut plus, mut minus) = (Vec::new(), Vec::new());
        for conv in [Convention::Absolute, Convention::Relative] {
            let arm = ArmParams {
                convention: conv,
                ..ArmParams::default()
            };
            for _ in 0..200 {
                let x = State::new(rng.range(-4.0, 4.0), 0.0, rng.range(-4.0, 4.0), 0.0);
                crate::clearance_constraints(&arm, &x, &walls, 0.0, &mut cons);
                for c in &cons {
                    // brute force: 2000 points of the link against the core segment
                    let (p, e, len) = arm.segments(&x)[c.link as usize];
                    let wall = &walls[c.obstacle];
                    let brute = (0..=2000)
                        .map(|k| {
                            let q = p + e * (len * k as f64 / 2000.0);
                            let t = nearest_on(&wall.a, &wall.b, &q);
                            (q - wall.a - (wall.b - wall.a) * t).norm()
                        })
                        .fold(f64::INFINITY, f64::min)
                        - wall.r;
                    assert!(c.clearance <= brute + 1e-12 && c.clearance > brute - 1e-3);
                    assert_eq!(c.clearance, crate::link_clearance(&arm, &x, c.link, wall));
                }
                // the gradient of d - r, by central differences where the pair is clear of its core
                for j in [0, 2] {
                    let mut dx = State::zeros();
                    dx[j] = 1e-6;
                    crate::clearance_constraints(&arm, &(x + dx), &walls, 0.0, &mut plus);
                    crate::clearance_constraints(&arm, &(x - dx), &walls, 0.0, &mut minus);
                    for k in 0..cons.len() {
                        if cons[k].clearance + walls[cons[k].obstacle].r > 1e-3 {
                            let fd = (plus[k].clearance - minus[k].clearance) / 2e-6;
                            let g = cons[k].gradient[j];
                            assert!(
                                (g - fd).abs() < 1e-5,
                                "{conv:?} {x:?} pair {k}: {g} vs {fd}"
                            );
                        }
                    }
                }
            }
            // The plant's dense clearance sees a link swing through a wall within one substep.
            let x0 = arm.from_absolute(&State::new(-1.3, 20.0, -1.3, 20.0));
            let r = crate::integrate_interval(&arm, &x0, &Input::zeros(), 0.1, &walls, 0.1);
            let end = crate::clearance(&arm, &r.x, &walls);
            let start = crate::clearance(&arm, &x0, &walls);
            assert!(
                r.min_clearance < start.min(end) - 0.05,
                "{start} {end} {}",
                r.min_clearance
            );
            let moved = walls[0].translated(&Vector2::new(0.0, 5.0));
            let x = State::new(-0.2, 0.0, -0.2, 0.0);
            assert!(crate::link_clearance(&arm, &x, Link::Link1, &walls[0]) < 0.0);
            assert!(crate::link_clearance(&arm, &x, Link::Link1, &moved) > 3.0);
        }
    }
}
