//! The controller's variable table: its inputs, outputs, value references and enumeration types,
//! and its parameters as the rows of [`crate::settings::FIELDS`] that the FMU declares (with the
//! obstacle slots). `modelDescription/arm_nmpc.xml` is generated from it (a test checks the
//! committed file), and the FMU's get/set dispatch uses the same rows.

use arm_model::Convention;
use fmi2_cs::description::{Causality, Enumeration, ModelInfo, Start, Variability, Variable};

use crate::settings::{
    Approach, Declared, FIELDS, Field, InputCost, Integrator, Kind, Mode, QpBackend, Settings,
};

/// Start values of the measurement inputs: the paper's x0 (straight up, at rest).
pub const MEASUREMENT_START: [f64; 4] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    std::f64::consts::FRAC_PI_2,
    0.0,
];

/// The obstacle scheme shared with the plant ([`arm_model::obstacle`]): `obstacle_count` <=
/// `MAX_OBSTACLES`, obstacle i (0-based) at `VR_OBSTACLE0 + 3 i + {0, 1, 2}` for x, y, r.
pub use arm_model::obstacle::{MAX_OBSTACLES, VR_OBSTACLE0};

/// GUID of the model description.
pub const GUID: &str = "{db6dc134-0cca-4df9-8566-1c732d499b87}";

/// Category of warnings when the OCP becomes infeasible or a fallback is applied (once per change).
pub const LOG_NMPC_STATUS: &str = "logNmpcStatus";
/// Category of one line per solve (off by default).
pub const LOG_SOLVER: &str = "logSolver";
/// Initialisation and parameter changes.
pub const LOG_EVENTS: &str = "logEvents";

/// Log categories, as declared in the model description.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    (LOG_EVENTS, "initialisation and parameter changes"),
    (
        LOG_NMPC_STATUS,
        "the OCP became infeasible, the solver failed or a fallback was applied (once per change of status)",
    ),
    (
        LOG_SOLVER,
        "one line per solve: status, cost, iterations, time",
    ),
    ("logStatusWarning", "warnings"),
    ("logStatusError", "errors and refused calls"),
    ("logAll", "everything"),
];

// Real value references
pub const VR_THETA1: u32 = 1;
pub const VR_OMEGA1: u32 = 2;
pub const VR_THETA2: u32 = 3;
pub const VR_OMEGA2: u32 = 4;
pub const VR_U1: u32 = 10;
pub const VR_U2: u32 = 11;
pub const VR_COST: u32 = 12;
pub const VR_SOLVE_TIME: u32 = 13;
pub const VR_PREDICTED_CLEARANCE: u32 = 14;
pub const VR_TERMINAL_ERROR: u32 = 15;
pub const VR_KKT_RESIDUAL: u32 = 16;
pub const VR_MAX_SLACK: u32 = 17;
pub const VR_EPSILON: u32 = 100;
/// q1..q4 are `VR_Q1 + i`.
pub const VR_Q1: u32 = 101;
pub const VR_R1: u32 = 105;
pub const VR_R2: u32 = 106;
pub const VR_U1_MAX: u32 = 107;
pub const VR_U2_MAX: u32 = 108;
pub const VR_OMEGA1_MAX: u32 = 109;
pub const VR_OMEGA2_MAX: u32 = 110;
pub const VR_DT: u32 = 111;
pub const VR_TARGET_THETA1: u32 = 112;
pub const VR_TARGET_THETA2: u32 = 113;
pub const VR_L1: u32 = 114;
pub const VR_L2: u32 = 115;
pub const VR_M1: u32 = 116;
pub const VR_M2: u32 = 117;
pub const VR_G: u32 = 118;
pub const VR_TIME_LIMIT: u32 = 119;
pub const VR_CLEARANCE_MARGIN: u32 = 120;
// Integer value references
pub const VR_STATUS: u32 = 10;
pub const VR_ITERATIONS: u32 = 11;
pub const VR_HORIZON_USED: u32 = 12;
pub const VR_APPROACH: u32 = 1;
pub const VR_HORIZON: u32 = 2;
pub const VR_INTEGRATOR: u32 = 3;
pub const VR_CONVENTION: u32 = 4;
pub const VR_OBSTACLE_COUNT: u32 = 5;
pub const VR_MODE: u32 = 6;
pub const VR_MAX_ITERATIONS: u32 = 7;
pub const VR_QP_SOLVER: u32 = 8;
pub const VR_INPUT_COST: u32 = 9;
pub const VR_MAX_QP_ITERATIONS: u32 = 13;
pub const VR_QP_ITERATIONS: u32 = 14;
// Boolean value references
pub const VR_DELAY_COMPENSATION: u32 = 1;
pub const VR_STATE_CONSTRAINTS: u32 = 2;
pub const VR_SWEPT_CLEARANCE: u32 = 3;
pub const VR_MEASUREMENT_CHECK: u32 = 4;

/// The FMI type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Type {
    Real,
    Integer,
    Boolean,
    String,
}

impl Type {
    /// How an FMU declares a setting of this kind.
    fn of(kind: Kind) -> Type {
        match kind {
            Kind::Count | Kind::Choice(_) => Type::Integer,
            Kind::Flag => Type::Boolean,
            _ => Type::Real,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Type::Real => "Real",
            Type::Integer => "Integer",
            Type::Boolean => "Boolean",
            Type::String => "String",
        }
    }
}

/// The row of [`FIELDS`] that the FMU declares as the parameter of type `ty` at `vr`, with its
/// index.
pub(crate) fn parameter(ty: Type, vr: u32) -> Option<(usize, &'static Field, &'static Declared)> {
    FIELDS.iter().enumerate().find_map(|(i, f)| {
        let d = f.fmu.as_ref()?;
        (d.vr == vr && Type::of(f.kind) == ty).then_some((i, f, d))
    })
}

/// The whole model description. Start values are [`Settings::fmu_default`].
pub fn model_info() -> ModelInfo {
    use Causality::{Input, Output};
    use Variability::{Continuous, Discrete};
    let x0 = MEASUREMENT_START;
    let input = Variable::reals(Input, Continuous);
    let out = Variable::calculated_reals(Output, Discrete);
    let mut v = vec![
        input(
            "theta1",
            VR_THETA1,
            x0[0],
            "rad",
            "measured theta1 (unwrapped)",
        ),
        input("omega1", VR_OMEGA1, x0[1], "rad/s", "measured omega1"),
        input(
            "theta2",
            VR_THETA2,
            x0[2],
            "rad",
            "measured theta2 (unwrapped; absolute or elbow angle per convention)",
        ),
        input("omega2", VR_OMEGA2, x0[3], "rad/s", "measured omega2"),
        out(
            "u1",
            VR_U1,
            "N.m",
            "command for theta1, held until the next step",
        ),
        out(
            "u2",
            VR_U2,
            "N.m",
            "command for theta2, held until the next step",
        ),
        Variable::new(
            "status",
            VR_STATUS,
            Output,
            Discrete,
            Start::Integer(None),
            "",
            "0 solved, 1 solved inexactly or at a limit, 2 OCP infeasible (slacks active), 3 solver failure, fallback applied, 4 measurement rejected: a jump no arm within its limits can make, 5 target not reachable (the arm at rest there is within clearance_margin of or inside an obstacle, or holding it needs more than u_max; logged with the clearance or the torque): the controller drives to the nearest configuration that is clear and holdable; 5 outranks 0, 1, 2 and 4 (max_slack > 0 still shows an infeasible OCP)",
        ),
        Variable::new(
            "iterations",
            VR_ITERATIONS,
            Output,
            Discrete,
            Start::Integer(None),
            "",
            "SQP iterations of this step's solve",
        ),
        Variable::new(
            "qp_iterations",
            VR_QP_ITERATIONS,
            Output,
            Discrete,
            Start::Integer(None),
            "",
            "interior-point iterations of this step's solve, summed over its QPs (bounded by max_qp_iterations plus one QP's own limit)",
        ),
        Variable::new(
            "horizon_used",
            VR_HORIZON_USED,
            Output,
            Discrete,
            Start::Integer(None),
            "",
            "horizon of the OCP whose plan is applied: horizon, or the one approach 2 (minimum time) decided; 0 while approach 2's regulator holds the target or when no plan was found",
        ),
        out(
            "cost",
            VR_COST,
            "1",
            "J = sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} (u_k - u_ref)' R (u_k - u_ref) of the current OCP at its solution (e_k = x_k - x_target, u_ref per input_cost)",
        ),
        out(
            "solve_time",
            VR_SOLVE_TIME,
            "s",
            "wall time of this step's solve",
        ),
        out(
            "predicted_clearance",
            VR_PREDICTED_CLEARANCE,
            "m",
            "minimum clearance d - r of the plan: nodes 1..N and, with swept_clearance, the path between them; +inf without obstacles",
        ),
        out(
            "terminal_error",
            VR_TERMINAL_ERROR,
            "1",
            "|x_N - x_target| of the plan, angles wrapped",
        ),
        out(
            "kkt_residual",
            VR_KKT_RESIDUAL,
            "1",
            "KKT residual of the returned solution",
        ),
        out(
            "max_slack",
            VR_MAX_SLACK,
            "1",
            "largest constraint slack of the returned solution, in its constraint's unit (m, rad/s or state norm; > 0: the OCP was infeasible)",
        ),
    ];
    v.extend(parameters());
    ModelInfo {
        model_identifier: "arm_nmpc",
        guid: GUID,
        description: "Nonlinear MPC of a two-link arm (the paper's approaches A and B, and minimum time), SQP over a Riccati interior-point QP solver (Clarabel as its fallback and reference)",
        version: env!("CARGO_PKG_VERSION"),
        license: env!("CARGO_PKG_LICENSE"),
        log_categories: LOG_CATEGORIES,
        default_experiment: (0.0, 30.0, 0.1),
        can_handle_variable_step: false,
        variables: v,
    }
}

/// The rows of [`FIELDS`] that the FMU declares as inputs (tunable parameters in the Rust API): a
/// master may stream them.
pub const INPUT_FIELDS: [&str; 2] = ["target_theta1", "target_theta2"];

/// The parameter rows: every declared row of [`FIELDS`] (those of [`INPUT_FIELDS`] as inputs), the
/// obstacle inputs and `obstacle_count`, Reals, then Integers, then Booleans, each in
/// value-reference order.
fn parameters() -> Vec<Variable> {
    use Variability::{Continuous, Fixed, Tunable};
    let d = Settings::fmu_default();
    let start = d.fields();
    let mut v: Vec<Variable> = FIELDS
        .iter()
        .zip(start)
        .filter_map(|(f, start)| {
            let fmu = f.fmu.as_ref()?;
            let input = INPUT_FIELDS.contains(&f.name);
            let (causality, variability) = match (input, fmu.tunable) {
                (true, _) => (Causality::Input, Continuous),
                (false, true) => (Causality::Parameter, Tunable),
                (false, false) => (Causality::Parameter, Fixed),
            };
            let start = match Type::of(f.kind) {
                Type::Integer => Start::Integer(Some(start as i32)),
                Type::Boolean => Start::Boolean(Some(start != 0.0)),
                _ => Start::Real(Some(start)),
            };
            let mut var = Variable::new(
                f.name,
                fmu.vr,
                causality,
                variability,
                start,
                fmu.unit,
                fmu.description,
            );
            (var.min, var.max) = (f.range.map(|r| r.0), f.range.map(|r| r.1));
            Some(match fmu.enumeration {
                Some(e) => var.enumerated(e()),
                None => var,
            })
        })
        .collect();
    let mut slots: Vec<Variable> = arm_model::obstacle::variables()
        .map(|(i, c, name, vr, what)| {
            let start = d.obstacles.get(i).map_or([0.0; 3], |o| o.slot())[c];
            let what = format!(
                "{what}, at the last change (input: {}; the plan predicts each obstacle at constant velocity)",
                arm_model::obstacle::INPUT_SEMANTICS
            );
            Variable::new(
                name,
                vr,
                Causality::Input,
                Continuous,
                Start::Real(Some(start)),
                "m",
                what,
            )
        })
        .collect();
    let (vmin, vmax) = arm_model::obstacle::VELOCITY;
    slots.extend(
        arm_model::obstacle::velocity_variables().map(|(_, _, name, vr, what)| {
            let mut var = Variable::new(
                name,
                vr,
                Causality::Input,
                Continuous,
                Start::Real(Some(0.0)),
                "m/s",
                what,
            );
            (var.min, var.max) = (Some(vmin), Some(vmax));
            var
        }),
    );
    let names = arm_model::obstacle::NAMES;
    for (var, range) in slots
        .iter_mut()
        .zip(names.iter().flat_map(|_| arm_model::limits::OBSTACLE))
    {
        (var.min, var.max) = (Some(range.0), Some(range.1));
    }
    v.extend(slots);
    let mut count = Variable::new(
        "obstacle_count",
        VR_OBSTACLE_COUNT,
        Causality::Parameter,
        Fixed,
        Start::Integer(Some(d.obstacles.len() as i32)),
        "",
        format!("number of active obstacles, 0 to {MAX_OBSTACLES}"),
    );
    (count.min, count.max) = (Some(0.0), Some(MAX_OBSTACLES as f64));
    v.push(count);
    let order = |t: &Start| match t {
        Start::Real(_) => 0,
        Start::Integer(_) => 1,
        Start::Boolean(_) => 2,
    };
    v.sort_by_key(|var| (order(&var.start), var.vr));
    v
}

/// `Approach` of the FMU: its items are [`Approach::index`].
pub(crate) fn approach_type() -> Enumeration {
    Enumeration {
        name: "Approach",
        description: "formulation of the OCP",
        items: vec![
            (
                "A",
                Approach::A.index(),
                "long horizon, no terminal constraint",
            ),
            (
                "B",
                Approach::B.index(),
                "terminal region |x_N - x_target|^2 <= epsilon",
            ),
            (
                "minimum_time",
                Approach::MinTime.index(),
                "each step the shortest horizon (up to horizon) whose terminal-region OCP is feasible; a regulator inside the region",
            ),
        ],
    }
}

/// `Integrator` of the FMU: its items are [`Integrator::index`].
pub(crate) fn integrator_type() -> Enumeration {
    Enumeration {
        name: "Integrator",
        description: "discretisation of the prediction model over one dt",
        items: vec![
            (
                "Euler",
                Integrator::Euler.index(),
                "forward Euler (the paper's model)",
            ),
            ("RK4", Integrator::Rk4.index(), "one classical RK4 step"),
        ],
    }
}

/// `Convention`, from [`Convention::ITEMS`] (the plant declares the same type).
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

/// `Mode` of the FMU: its items are the FMU's mode indices.
pub(crate) fn mode_type() -> Enumeration {
    Enumeration {
        name: "Mode",
        description: "how much optimisation each controller step does",
        items: vec![
            (
                "SQP",
                Mode::Sqp.index(),
                "SQP to tolerance (or a limit) every step",
            ),
            (
                "RTI",
                Mode::Rti.index(),
                "real-time iteration: one QP per step (a cold start runs the full SQP)",
            ),
        ],
    }
}

/// `QpSolver` of the FMU: its items are [`QpBackend::index`].
pub(crate) fn qp_solver_type() -> Enumeration {
    Enumeration {
        name: "QpSolver",
        description: "QP solver of the SQP's subproblems",
        items: vec![
            (
                "auto",
                QpBackend::Auto.index(),
                "the Riccati interior-point solver, Clarabel for the QPs it fails on or, with approach B's cone, needs more than 50 iterations for",
            ),
            ("Clarabel", QpBackend::Clarabel.index(), "Clarabel alone"),
            (
                "Riccati",
                QpBackend::Riccati.index(),
                "the Riccati interior-point solver alone",
            ),
        ],
    }
}

/// `InputCost` of the FMU: its items are [`InputCost::index`].
pub(crate) fn input_cost_type() -> Enumeration {
    Enumeration {
        name: "InputCost",
        description: "reference u_ref of the input cost (u - u_ref)' R (u - u_ref)",
        items: vec![
            (
                "steady_state",
                InputCost::SteadyState.index(),
                "u_ref = the generalised forces (or joint torques, by convention) that hold the target at rest against gravity",
            ),
            (
                "paper",
                InputCost::Paper.index(),
                "u_ref = 0, the paper's u' R u",
            ),
        ],
    }
}
