//! The plant's variable table: the single source of every value reference, name, type, causality,
//! variability, unit, start value, range and description. `modelDescription/two_link_arm.xml` is
//! generated from it (a test checks the committed file); the get/set dispatch, the parameter check
//! and the FMU state use the same rows ([`REALS`], [`INTEGERS`]).

use arm_model::Convention;
use arm_model::obstacle;
use fmi2_cs::description::{
    Causality, Enumeration, InitialDependencies, ModelInfo, Start, Variability, Variable,
};

use crate::Parameters;

/// The obstacle scheme shared with the controller ([`arm_model::obstacle`]): `obstacle_count` <=
/// `MAX_OBSTACLES`, obstacle i (0-based) at `VR_OBSTACLE0 + 3 i + {0, 1, 2}` for x, y, r.
pub use arm_model::obstacle::{MAX_OBSTACLES, VR_OBSTACLE0};

// Value references. Reals and Integers have separate vr spaces in FMI 2.0.
pub const VR_U1: u32 = 1;
pub const VR_U2: u32 = 2;
pub const VR_THETA1: u32 = 10;
pub const VR_OMEGA1: u32 = 11;
pub const VR_THETA2: u32 = 12;
pub const VR_OMEGA2: u32 = 13;
pub const VR_ELBOW_X: u32 = 20;
pub const VR_ELBOW_Y: u32 = 21;
pub const VR_TIP_X: u32 = 22;
pub const VR_TIP_Y: u32 = 23;
pub const VR_CLEARANCE: u32 = 24;
pub const VR_ENERGY: u32 = 25;
pub const VR_L1: u32 = 100;
pub const VR_L2: u32 = 101;
pub const VR_M1: u32 = 102;
pub const VR_M2: u32 = 103;
pub const VR_G: u32 = 104;
pub const VR_DAMPING1: u32 = 105;
pub const VR_DAMPING2: u32 = 106;
pub const VR_THETA1_0: u32 = 110;
pub const VR_OMEGA1_0: u32 = 111;
pub const VR_THETA2_0: u32 = 112;
pub const VR_OMEGA2_0: u32 = 113;
pub const VR_MAX_SUBSTEP: u32 = 114;
pub const VR_U1_SATURATION: u32 = 115;
pub const VR_U2_SATURATION: u32 = 116;
/// `obstacle_x_now` (output): obstacle i's current centre (x, y) at `+ 2 i + c`.
pub const VR_OBSTACLE_NOW0: u32 = 250;
// Integers
pub const VR_CONVENTION: u32 = 1;
pub const VR_OBSTACLE_COUNT: u32 = 2;

/// Default obstacle: the paper's circle.
pub const PAPER_OBSTACLE: (f64, f64, f64) = (0.75, 0.0, 0.4);

/// GUID of the model description.
pub const GUID: &str = "{f05b4fb5-3742-410c-96a0-68c666556ca2}";

/// Log categories, as declared in the model description.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logEvents", "initialisation and parameter changes"),
    ("logStatusWarning", "warnings"),
    ("logStatusError", "errors and refused calls"),
    ("logAll", "everything"),
];

/// Start value of obstacle i's component: the paper's circle for i = 0, zeros (inactive) otherwise.
pub fn obstacle_start(i: usize, component: usize) -> f64 {
    if i == 0 {
        [PAPER_OBSTACLE.0, PAPER_OBSTACLE.1, PAPER_OBSTACLE.2][component]
    } else {
        0.0
    }
}

/// (obstacle index, component) of a current-position output.
pub fn position_component(vr: u32) -> Option<(usize, usize)> {
    let offset = vr.checked_sub(VR_OBSTACLE_NOW0)? as usize;
    let i = offset / 2;
    (i < MAX_OBSTACLES).then_some((i, offset % 2))
}

/// One parameter of the plant: everything its get, set, check, FMU state and description know.
pub(crate) struct Param<T: 'static> {
    pub name: &'static str,
    pub vr: u32,
    pub unit: &'static str,
    pub description: &'static str,
    /// Accepted `(min, max)`, declared as `min`/`max`.
    pub range: Option<(f64, f64)>,
    /// Refuse a non-finite value by that name before the range (initial states).
    pub finite: bool,
    pub enumeration: Option<fn() -> Enumeration>,
    pub get: fn(&Parameters) -> &T,
    pub slot: fn(&mut Parameters) -> &mut T,
}

impl<T> Param<T> {
    /// The value-reference lookup of `table`.
    pub fn find(table: &'static [Param<T>], vr: u32) -> Option<&'static Param<T>> {
        table.iter().find(|p| p.vr == vr)
    }
}

/// A row of [`REALS`].
macro_rules! real {
    ($name:literal, $vr:expr, $unit:literal, $range:expr, $description:literal, $($field:tt)+) => {
        Param {
            name: $name,
            vr: $vr,
            unit: $unit,
            description: $description,
            range: Some($range),
            finite: false,
            enumeration: None,
            get: |p| &p.$($field)+,
            slot: |p| &mut p.$($field)+,
        }
    };
}

/// A row of [`REALS`] for an initial state, refused by name when not finite.
macro_rules! initial {
    ($($row:tt)+) => {
        Param {
            finite: true,
            ..real!($($row)+)
        }
    };
}

/// The Real parameters (besides the obstacle slots), in value-reference order: a new parameter is
/// one row here plus its field in [`Parameters`] and its default.
#[rustfmt::skip]
pub(crate) const REALS: &[Param<f64>] = {
    use crate::{ANGLE, RATE, SATURATION, SUBSTEP};
    use arm_model::limits::{DAMPING, GRAVITY, LENGTH, MASS};
    &[
        // name, value reference, unit, range, description, field
        real!("L1", VR_L1, "m", LENGTH, "length of link 1", arm.l1),
        real!("L2", VR_L2, "m", LENGTH, "length of link 2", arm.l2),
        real!("M1", VR_M1, "kg", MASS, "point mass at the elbow", arm.m1),
        real!("M2", VR_M2, "kg", MASS, "point mass at the tip", arm.m2),
        real!("g", VR_G, "m/s2", GRAVITY, "gravitational acceleration", arm.g),
        real!("damping1", VR_DAMPING1, "N.m.s/rad", DAMPING, "viscous damping on theta1", arm.damping1),
        real!("damping2", VR_DAMPING2, "N.m.s/rad", DAMPING, "viscous damping on theta2", arm.damping2),
        initial!("theta1_0", VR_THETA1_0, "rad", ANGLE, "initial theta1", x0[0]),
        initial!("omega1_0", VR_OMEGA1_0, "rad/s", RATE, "initial omega1", x0[1]),
        initial!("theta2_0", VR_THETA2_0, "rad", ANGLE, "initial theta2", x0[2]),
        initial!("omega2_0", VR_OMEGA2_0, "rad/s", RATE, "initial omega2", x0[3]),
        real!("max_substep", VR_MAX_SUBSTEP, "s", SUBSTEP, "largest internal RK4 substep", max_substep),
        real!("u1_saturation", VR_U1_SATURATION, "N.m", SATURATION, "actuator saturation: the plant clips |u1| to this", saturation[0]),
        real!("u2_saturation", VR_U2_SATURATION, "N.m", SATURATION, "actuator saturation: the plant clips |u2| to this", saturation[1]),
    ]
};

/// The Integer parameters besides `obstacle_count` (which belongs to the obstacle slots).
pub(crate) const INTEGERS: &[Param<i32>] = &[Param {
    name: "convention",
    vr: VR_CONVENTION,
    unit: "",
    description: "angle convention of theta2 and u",
    range: None,
    finite: false,
    enumeration: Some(convention_type),
    get: |p| &p.convention,
    slot: |p| &mut p.convention,
}];

/// The description row of a parameter that starts at `start`.
fn row<T>(start: Start, p: &Param<T>) -> Variable {
    let (causality, variability) = (Causality::Parameter, Variability::Fixed);
    let mut var = Variable::new(
        p.name,
        p.vr,
        causality,
        variability,
        start,
        p.unit,
        p.description,
    );
    (var.min, var.max) = (p.range.map(|r| r.0), p.range.map(|r| r.1));
    match p.enumeration {
        Some(e) => var.enumerated(e()),
        None => var,
    }
}

/// The whole model description.
pub fn model_info() -> ModelInfo {
    use Causality::{Input, Output, Parameter};
    use Variability::{Continuous, Fixed};
    let out = Variable::calculated_reals(Output, Continuous);
    let mut v = vec![
        Variable::new(
            "u1",
            VR_U1,
            Input,
            Continuous,
            Start::Real(Some(0.0)),
            "N.m",
            "generalised force on theta1, held over the step",
        ),
        Variable::new(
            "u2",
            VR_U2,
            Input,
            Continuous,
            Start::Real(Some(0.0)),
            "N.m",
            "generalised force on theta2, held over the step",
        ),
        out(
            "theta1",
            VR_THETA1,
            "rad",
            "angle of link 1 from the x axis (unwrapped)",
        ),
        out("omega1", VR_OMEGA1, "rad/s", "angular rate of theta1"),
        out(
            "theta2",
            VR_THETA2,
            "rad",
            "absolute angle of link 2 (convention absolute) or elbow angle (convention relative), unwrapped",
        ),
        out("omega2", VR_OMEGA2, "rad/s", "angular rate of theta2"),
        out("elbow_x", VR_ELBOW_X, "m", "elbow position x"),
        out("elbow_y", VR_ELBOW_Y, "m", "elbow position y"),
        out("tip_x", VR_TIP_X, "m", "tip position x"),
        out("tip_y", VR_TIP_Y, "m", "tip position y"),
        out(
            "clearance",
            VR_CLEARANCE,
            "m",
            "minimum distance of any point of either link to any obstacle minus its radius, over the last communication step (dense in time); +inf without obstacles",
        ),
        out("energy", VR_ENERGY, "J", "kinetic plus potential energy"),
    ];
    let d = Parameters::default();
    v.extend(
        REALS
            .iter()
            .map(|p| row(Start::Real(Some(*(p.get)(&d))), p)),
    );
    let mut slots: Vec<Variable> = obstacle::variables()
        .map(|(i, c, name, vr, what)| {
            let start = Start::Real(Some(obstacle_start(i, c)));
            let what = format!(
                "{what}, at the last change (input: {})",
                obstacle::INPUT_SEMANTICS
            );
            Variable::new(name, vr, Input, Continuous, start, "m", what)
        })
        .collect();
    let ranges = obstacle::NAMES
        .iter()
        .flat_map(|_| arm_model::limits::OBSTACLE);
    for (var, (min, max)) in slots.iter_mut().zip(ranges) {
        (var.min, var.max) = (Some(min), Some(max));
    }
    v.extend(slots);
    let mut velocities: Vec<Variable> = obstacle::velocity_variables()
        .map(|(_, _, name, vr, what)| {
            Variable::new(
                name,
                vr,
                Input,
                Continuous,
                Start::Real(Some(0.0)),
                "m/s",
                what,
            )
        })
        .collect();
    for var in velocities.iter_mut() {
        (var.min, var.max) = (Some(obstacle::VELOCITY.0), Some(obstacle::VELOCITY.1));
    }
    v.extend(velocities);
    let out = &out;
    v.extend((0..MAX_OBSTACLES).flat_map(|i| {
        (0..2).map(move |c| {
            let coordinate = ["x", "y"][c];
            out(
                &obstacle::name(i, &format!("{coordinate}_now")),
                VR_OBSTACLE_NOW0 + (2 * i + c) as u32,
                "m",
                &format!(
                    "obstacle {} centre {coordinate} at the current communication point, where its velocity has moved it",
                    i + 1
                ),
            )
        })
    }));
    v.extend(
        INTEGERS
            .iter()
            .map(|p| row(Start::Integer(Some(*(p.get)(&d))), p)),
    );
    let mut count = Variable::new(
        "obstacle_count",
        VR_OBSTACLE_COUNT,
        Parameter,
        Fixed,
        Start::Integer(Some(d.obstacle_count)),
        "",
        format!("number of active obstacles, 0 to {MAX_OBSTACLES}"),
    );
    (count.min, count.max) = (Some(0.0), Some(MAX_OBSTACLES as f64));
    v.push(count);
    declare_initial_dependencies(&mut v);
    ModelInfo {
        model_identifier: "two_link_arm",
        guid: GUID,
        description: "Two-link planar robot arm: point masses at the link ends, Lagrangian dynamics, exact whole-body clearance to circular obstacles",
        version: env!("CARGO_PKG_VERSION"),
        license: env!("CARGO_PKG_LICENSE"),
        log_categories: LOG_CATEGORIES,
        default_experiment: (0.0, 30.0, 0.1),
        can_handle_variable_step: true,
        variables: v,
    }
}

/// What each output is at the end of initialisation: a function of the start state and the
/// geometry only, never of `u1, u2` (they act over the first step), so a master sees no loop.
fn declare_initial_dependencies(v: &mut [Variable]) {
    const STATE: [&str; 4] = ["theta1_0", "omega1_0", "theta2_0", "omega2_0"];
    let pose = ["L1", "L2", "convention", "theta1_0", "theta2_0"];
    let mut clearance: Vec<&str> = pose.to_vec();
    clearance.push("obstacle_count");
    clearance.extend(obstacle::NAMES.iter().flatten());
    let mut energy: Vec<&str> = vec!["L1", "L2", "M1", "M2", "g", "convention"];
    energy.extend(STATE);
    let dependencies: [(&str, &[&str]); 10] = [
        ("theta1", &STATE[0..1]),
        ("omega1", &STATE[1..2]),
        ("theta2", &STATE[2..3]),
        ("omega2", &STATE[3..4]),
        ("elbow_x", &["L1", "theta1_0"]),
        ("elbow_y", &["L1", "theta1_0"]),
        ("tip_x", &pose),
        ("tip_y", &pose),
        ("clearance", &clearance),
        ("energy", &energy),
    ];
    // at initialisation an obstacle is where it was set
    let now: Vec<(String, [&str; 1])> = (0..MAX_OBSTACLES)
        .flat_map(|i| {
            (0..2).map(move |c| {
                let name = obstacle::name(i, &format!("{}_now", ["x", "y"][c]));
                (name, [obstacle::NAMES[i][c]])
            })
        })
        .collect();
    let now_rows = now.iter().map(|(n, on)| (n.as_str(), &on[..]));
    for (name, on) in dependencies.into_iter().chain(now_rows) {
        let var = v
            .iter_mut()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no output {name}"));
        var.initial_dependencies =
            InitialDependencies::Only(on.iter().map(|n| n.to_string()).collect());
    }
}

/// `Convention`, from [`Convention::ITEMS`] (the controller declares the same type).
pub(crate) fn convention_type() -> Enumeration {
    Enumeration {
        name: "Convention",
        description: Convention::DESCRIPTION,
        items: Convention::ITEMS
            .iter()
            .map(|&(c, name, what)| (name, c.index(), what))
            .collect(),
    }
}
