//! The plant's variable table: the single Rust-side source of every value reference, name, type,
//! causality, variability, unit, start value and description. `modelDescription/two_link_arm.xml` is
//! checked against it by a test, and the FMU's get/set dispatch uses the same constants.

/// Maximum number of circular obstacles (`obstacle_count` <= this).
pub const MAX_OBSTACLES: usize = 8;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Tunable,
    Continuous,
    Discrete,
}

/// A start value of the variable's type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    /// Outputs: `initial="calculated"`, no start value.
    None,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    pub name: &'static str,
    pub vr: u32,
    pub causality: Causality,
    pub variability: Variability,
    pub start: Start,
    /// unit name as declared in `UnitDefinitions`, "" for none
    pub unit: &'static str,
    pub description: &'static str,
}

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
/// Obstacle i (0-based) uses `VR_OBSTACLE0 + 3 i + {0, 1, 2}` for x, y, r.
pub const VR_OBSTACLE0: u32 = 200;
// Integers
pub const VR_CONVENTION: u32 = 1;
pub const VR_OBSTACLE_COUNT: u32 = 2;

/// Default obstacle: the paper's circle.
pub const PAPER_OBSTACLE: (f64, f64, f64) = (0.75, 0.0, 0.4);

const fn real(
    name: &'static str,
    vr: u32,
    causality: Causality,
    variability: Variability,
    start: Option<f64>,
    unit: &'static str,
    description: &'static str,
) -> Variable {
    Variable {
        name,
        vr,
        causality,
        variability,
        start: match start {
            Some(v) => Start::Real(v),
            None => Start::None,
        },
        unit,
        description,
    }
}

use Causality::{Input, Output, Parameter};
use Variability::{Continuous, Fixed};

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// Real variables except the obstacle circles (see [`obstacle_variables`]).
pub const REALS: &[Variable] = &[
    real("u1", VR_U1, Input, Continuous, Some(0.0), "N.m", "generalised force on theta1 (held over the step)"),
    real("u2", VR_U2, Input, Continuous, Some(0.0), "N.m", "generalised force on theta2 (held over the step)"),
    real("theta1", VR_THETA1, Output, Continuous, None, "rad", "angle of link 1 from the x axis (unwrapped)"),
    real("omega1", VR_OMEGA1, Output, Continuous, None, "rad/s", "angular rate of theta1"),
    real("theta2", VR_THETA2, Output, Continuous, None, "rad", "absolute angle of link 2 (absolute convention) or elbow angle (relative), unwrapped"),
    real("omega2", VR_OMEGA2, Output, Continuous, None, "rad/s", "angular rate of theta2"),
    real("elbow_x", VR_ELBOW_X, Output, Continuous, None, "m", "elbow position x"),
    real("elbow_y", VR_ELBOW_Y, Output, Continuous, None, "m", "elbow position y"),
    real("tip_x", VR_TIP_X, Output, Continuous, None, "m", "tip position x"),
    real("tip_y", VR_TIP_Y, Output, Continuous, None, "m", "tip position y"),
    real("clearance", VR_CLEARANCE, Output, Continuous, None, "m", "minimum distance of any point of either link to any obstacle, minus its radius, over the last communication step (dense in time); +inf without obstacles"),
    real("energy", VR_ENERGY, Output, Continuous, None, "J", "kinetic plus potential energy"),
    real("L1", VR_L1, Parameter, Fixed, Some(1.0), "m", "length of link 1"),
    real("L2", VR_L2, Parameter, Fixed, Some(1.0), "m", "length of link 2"),
    real("M1", VR_M1, Parameter, Fixed, Some(1.0), "kg", "point mass at the elbow"),
    real("M2", VR_M2, Parameter, Fixed, Some(1.0), "kg", "point mass at the tip"),
    real("g", VR_G, Parameter, Fixed, Some(9.81), "m/s2", "gravitational acceleration"),
    real("damping1", VR_DAMPING1, Parameter, Fixed, Some(0.0), "N.m.s/rad", "viscous damping on theta1"),
    real("damping2", VR_DAMPING2, Parameter, Fixed, Some(0.0), "N.m.s/rad", "viscous damping on theta2"),
    real("theta1_0", VR_THETA1_0, Parameter, Fixed, Some(HALF_PI), "rad", "initial theta1"),
    real("omega1_0", VR_OMEGA1_0, Parameter, Fixed, Some(0.0), "rad/s", "initial omega1"),
    real("theta2_0", VR_THETA2_0, Parameter, Fixed, Some(HALF_PI), "rad", "initial theta2"),
    real("omega2_0", VR_OMEGA2_0, Parameter, Fixed, Some(0.0), "rad/s", "initial omega2"),
    real("max_substep", VR_MAX_SUBSTEP, Parameter, Fixed, Some(1e-3), "s", "largest internal RK4 substep"),
    real("u1_saturation", VR_U1_SATURATION, Parameter, Fixed, Some(1e6), "N.m", "actuator saturation on u1 (the plant clips |u1| to this)"),
    real("u2_saturation", VR_U2_SATURATION, Parameter, Fixed, Some(1e6), "N.m", "actuator saturation on u2 (the plant clips |u2| to this)"),
];

/// Names of obstacle i's variables: `obstacle_x` for i = 0, `obstacle2_x` for i = 1, ...
pub fn obstacle_names(i: usize) -> [String; 3] {
    let prefix = if i == 0 { "obstacle".to_string() } else { format!("obstacle{}", i + 1) };
    [format!("{prefix}_x"), format!("{prefix}_y"), format!("{prefix}_r")]
}

/// (obstacle index, component 0 = x, 1 = y, 2 = r) of an obstacle value reference.
pub fn obstacle_component(vr: u32) -> Option<(usize, usize)> {
    let offset = vr.checked_sub(VR_OBSTACLE0)? as usize;
    let i = offset / 3;
    (i < MAX_OBSTACLES).then_some((i, offset % 3))
}

/// Start value of obstacle i's component: the paper's circle for i = 0, zeros (inactive) otherwise.
pub fn obstacle_start(i: usize, component: usize) -> f64 {
    if i == 0 {
        [PAPER_OBSTACLE.0, PAPER_OBSTACLE.1, PAPER_OBSTACLE.2][component]
    } else {
        0.0
    }
}
