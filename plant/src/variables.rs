//! The plant's variable table: the single source of every value reference, name, type, causality,
//! variability, unit, start value and description. `modelDescription/two_link_arm.xml` is generated
//! from it (a test checks the committed file), and the get/set dispatch uses the same constants.

use arm_model::Convention;
use arm_model::obstacle;
use fmi2_cs::description::{
    Causality, Enumeration, InitialDependencies, ModelInfo, Start, Variability, Variable,
};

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

/// The whole model description.
pub fn model_info() -> ModelInfo {
    use Causality::{Input, Output, Parameter};
    use Variability::{Continuous, Fixed};
    let half_pi = std::f64::consts::FRAC_PI_2;
    let out = Variable::calculated_reals(Output, Continuous);
    let par = Variable::reals(Parameter, Fixed);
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
        par("L1", VR_L1, 1.0, "m", "length of link 1"),
        par("L2", VR_L2, 1.0, "m", "length of link 2"),
        par("M1", VR_M1, 1.0, "kg", "point mass at the elbow"),
        par("M2", VR_M2, 1.0, "kg", "point mass at the tip"),
        par("g", VR_G, 9.81, "m/s2", "gravitational acceleration"),
        par(
            "damping1",
            VR_DAMPING1,
            0.0,
            "N.m.s/rad",
            "viscous damping on theta1",
        ),
        par(
            "damping2",
            VR_DAMPING2,
            0.0,
            "N.m.s/rad",
            "viscous damping on theta2",
        ),
        par("theta1_0", VR_THETA1_0, half_pi, "rad", "initial theta1"),
        par("omega1_0", VR_OMEGA1_0, 0.0, "rad/s", "initial omega1"),
        par("theta2_0", VR_THETA2_0, half_pi, "rad", "initial theta2"),
        par("omega2_0", VR_OMEGA2_0, 0.0, "rad/s", "initial omega2"),
        par(
            "max_substep",
            VR_MAX_SUBSTEP,
            5e-4,
            "s",
            "largest internal RK4 substep",
        ),
        par(
            "u1_saturation",
            VR_U1_SATURATION,
            1e6,
            "N.m",
            "actuator saturation: the plant clips |u1| to this",
        ),
        par(
            "u2_saturation",
            VR_U2_SATURATION,
            1e6,
            "N.m",
            "actuator saturation: the plant clips |u2| to this",
        ),
    ];
    v.extend(obstacle::variables().map(|(i, c, name, vr, what)| {
        let start = Start::Real(Some(obstacle_start(i, c)));
        Variable::new(name, vr, Parameter, Fixed, start, "m", what)
    }));
    v.push(
        Variable::new(
            "convention",
            VR_CONVENTION,
            Parameter,
            Fixed,
            Start::Integer(Some(Convention::Absolute.index())),
            "",
            "angle convention of theta2 and u",
        )
        .enumerated(convention_type()),
    );
    v.push(Variable::new(
        "obstacle_count",
        VR_OBSTACLE_COUNT,
        Parameter,
        Fixed,
        Start::Integer(Some(1)),
        "",
        format!("number of active obstacles, 0 to {MAX_OBSTACLES}"),
    ));
    declare_ranges(&mut v);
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

/// `[min, max]` of every parameter: the validator's own ranges, so that the declaration and the
/// refusal cannot drift apart.
fn declare_ranges(v: &mut [Variable]) {
    use crate::{ANGLE, DAMPING, GRAVITY, LENGTH, MASS, RATE, SATURATION, SUBSTEP};
    let mut ranges = vec![
        ("L1", LENGTH),
        ("L2", LENGTH),
        ("M1", MASS),
        ("M2", MASS),
        ("g", GRAVITY),
        ("damping1", DAMPING),
        ("damping2", DAMPING),
        ("theta1_0", ANGLE),
        ("omega1_0", RATE),
        ("theta2_0", ANGLE),
        ("omega2_0", RATE),
        ("max_substep", SUBSTEP),
        ("u1_saturation", SATURATION),
        ("u2_saturation", SATURATION),
        ("obstacle_count", (0.0, MAX_OBSTACLES as f64)),
    ];
    for names in obstacle::NAMES {
        ranges.extend(names.into_iter().zip(arm_model::limits::OBSTACLE));
    }
    fmi2_cs::description::declare_ranges(v, &ranges);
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
    for (name, on) in dependencies {
        let var = v
            .iter_mut()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no output {name}"));
        var.initial_dependencies =
            InitialDependencies::Only(on.iter().map(|n| n.to_string()).collect());
    }
}

/// `Convention`, from [`Convention::ITEMS`] (the controller declares the same type).
fn convention_type() -> Enumeration {
    Enumeration {
        name: "Convention",
        description: Convention::DESCRIPTION,
        items: Convention::ITEMS
            .iter()
            .map(|&(c, name, what)| (name, c.index(), what))
            .collect(),
    }
}
