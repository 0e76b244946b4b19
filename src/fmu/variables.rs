//! The controller's variable table: the single source of every value reference, name, type,
//! causality, variability, unit, start value and description of `arm_nmpc`.
//! `modelDescription/arm_nmpc.xml` is generated from it (a test checks the committed file), and the
//! FMU's get/set dispatch uses the same constants.

use arm_model::Convention;
use fmi2_cs::description::{Causality, Enumeration, ModelInfo, Start, Variability, Variable};

use crate::settings::{Approach, Integrator, Mode, QpBackend, Settings, limits};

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
pub const VR_APPROACH: u32 = 1;
pub const VR_HORIZON: u32 = 2;
pub const VR_INTEGRATOR: u32 = 3;
pub const VR_CONVENTION: u32 = 4;
pub const VR_OBSTACLE_COUNT: u32 = 5;
pub const VR_MODE: u32 = 6;
pub const VR_MAX_ITERATIONS: u32 = 7;
pub const VR_QP_SOLVER: u32 = 8;
// Boolean value references
pub const VR_DELAY_COMPENSATION: u32 = 1;
pub const VR_STATE_CONSTRAINTS: u32 = 2;
pub const VR_SWEPT_CLEARANCE: u32 = 3;
pub const VR_MEASUREMENT_CHECK: u32 = 4;

/// The whole model description. Start values are `Settings::default()`: the paper's setup
/// (approach A, N = 20).
pub fn model_info() -> ModelInfo {
    use Causality::{Input, Output, Parameter};
    use Variability::{Continuous, Discrete, Fixed, Tunable};
    let d = Settings::default();
    let x0 = MEASUREMENT_START;
    let input = Variable::reals(Input, Continuous);
    let out = Variable::calculated_reals(Output, Discrete);
    let fixed = Variable::reals(Parameter, Fixed);
    let tunable = Variable::reals(Parameter, Tunable);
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
            "0 solved, 1 solved inexactly or at a limit, 2 OCP infeasible (slacks active), 3 solver failure, fallback applied, 4 measurement rejected: a jump no arm within its limits can make",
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
        out(
            "cost",
            VR_COST,
            "1",
            "J = sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} u_k' R u_k of the current OCP at its solution (e_k = x_k - x_target)",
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
        tunable(
            "epsilon",
            VR_EPSILON,
            d.epsilon,
            "1",
            "approach B terminal region: |x_N - x_target|^2 <= epsilon (state components as numbers: rad, rad/s)",
        ),
    ];
    for (i, start) in d.q.into_iter().enumerate() {
        let units = ["1/rad2", "s2/rad2", "1/rad2", "s2/rad2"];
        let d = format!("state weight Q[{i},{i}]", i = i + 1);
        v.push(tunable(
            &format!("q{}", i + 1),
            VR_Q1 + i as u32,
            start,
            units[i],
            &d,
        ));
    }
    v.extend([
        tunable("r1", VR_R1, d.r[0], "1/(N.m)2", "input weight R[1,1]"),
        tunable("r2", VR_R2, d.r[1], "1/(N.m)2", "input weight R[2,2]"),
        tunable(
            "u1_max",
            VR_U1_MAX,
            d.u_max[0],
            "N.m",
            "limit |u1| <= u1_max",
        ),
        tunable(
            "u2_max",
            VR_U2_MAX,
            d.u_max[1],
            "N.m",
            "limit |u2| <= u2_max",
        ),
        tunable(
            "omega1_max",
            VR_OMEGA1_MAX,
            d.omega_max[0],
            "rad/s",
            "limit |omega1| <= omega1_max at nodes 1..N",
        ),
        tunable(
            "omega2_max",
            VR_OMEGA2_MAX,
            d.omega_max[1],
            "rad/s",
            "limit |omega2| <= omega2_max at nodes 1..N",
        ),
        fixed(
            "dt",
            VR_DT,
            d.dt,
            "s",
            "sampling time of the OCP; fmi2DoStep must use this step",
        ),
        tunable(
            "target_theta1",
            VR_TARGET_THETA1,
            d.target[0],
            "rad",
            "target theta1 (any representative: the controller picks the equivalent one)",
        ),
        tunable(
            "target_theta2",
            VR_TARGET_THETA2,
            d.target[1],
            "rad",
            "target theta2 (any representative)",
        ),
        fixed("L1", VR_L1, d.arm.l1, "m", "model: length of link 1"),
        fixed("L2", VR_L2, d.arm.l2, "m", "model: length of link 2"),
        fixed(
            "M1",
            VR_M1,
            d.arm.m1,
            "kg",
            "model: point mass at the elbow",
        ),
        fixed("M2", VR_M2, d.arm.m2, "kg", "model: point mass at the tip"),
        fixed(
            "g",
            VR_G,
            d.arm.g,
            "m/s2",
            "model: gravitational acceleration",
        ),
        tunable(
            "time_limit",
            VR_TIME_LIMIT,
            d.solver.time_limit,
            "s",
            "wall-time limit of one solve (status 1 when hit)",
        ),
        tunable(
            "clearance_margin",
            VR_CLEARANCE_MARGIN,
            d.clearance_margin,
            "m",
            "safety margin of the obstacle constraint: d - r >= clearance_margin at the nodes (covers the motion between nodes; 0 is the paper's exact node constraint)",
        ),
    ]);
    v.extend(
        arm_model::obstacle::variables().map(|(i, c, name, vr, what)| {
            let start = d.obstacles.get(i).map_or([0.0; 3], |o| o.slot())[c];
            Variable::new(
                name,
                vr,
                Parameter,
                Tunable,
                Start::Real(Some(start)),
                "m",
                what,
            )
        }),
    );
    let int = |name: &str, vr, var, start, d: &str| {
        Variable::new(name, vr, Parameter, var, Start::Integer(Some(start)), "", d)
    };
    v.extend([
        int(
            "approach",
            VR_APPROACH,
            Fixed,
            d.approach.index(),
            "formulation: A long horizon, B terminal region |e_N|^2 <= epsilon",
        )
        .enumerated(approach_type()),
        int(
            "horizon",
            VR_HORIZON,
            Fixed,
            d.horizon as i32,
            "prediction horizon N",
        ),
        int(
            "integrator",
            VR_INTEGRATOR,
            Fixed,
            d.integrator.index(),
            "prediction model: forward Euler (paper) or RK4",
        )
        .enumerated(integrator_type()),
        int(
            "convention",
            VR_CONVENTION,
            Fixed,
            d.arm.convention.index(),
            "angle convention of theta2 and u",
        )
        .enumerated(convention_type()),
        int(
            "obstacle_count",
            VR_OBSTACLE_COUNT,
            Fixed,
            d.obstacles.len() as i32,
            &format!("number of active obstacles, 0 to {MAX_OBSTACLES}"),
        ),
        int(
            "mode",
            VR_MODE,
            Fixed,
            super::mode_index(d.mode),
            "how much optimisation each step does",
        )
        .enumerated(mode_type()),
        int(
            "max_iterations",
            VR_MAX_ITERATIONS,
            Tunable,
            d.solver.max_iterations as i32,
            "SQP iteration limit per step (status 1 when hit)",
        ),
        int(
            "qp_solver",
            VR_QP_SOLVER,
            Fixed,
            d.solver.qp_solver.index(),
            "QP solver of the SQP's subproblems",
        )
        .enumerated(qp_solver_type()),
    ]);
    let boolean = |name: &str, vr, start, d: &str| {
        Variable::new(
            name,
            vr,
            Parameter,
            Fixed,
            Start::Boolean(Some(start)),
            "",
            d,
        )
    };
    v.extend([
        boolean("delay_compensation", VR_DELAY_COMPENSATION, d.delay_compensation, "plan from the state predicted one step ahead with the command in flight (for Jacobi masters)"),
        boolean("state_constraints", VR_STATE_CONSTRAINTS, d.state_constraints, "false drops the obstacle and speed constraints (the paper's failure case 1)"),
        boolean("swept_clearance", VR_SWEPT_CLEARANCE, d.swept_clearance, "the obstacle constraint also holds along the predicted path between the nodes (false: the paper's node-only constraint)"),
        boolean("measurement_check", VR_MEASUREMENT_CHECK, d.measurement_check, "reject a measurement no arm within the limits can reach in one step from the expected state (status 4) and plan from the expected state; the first step is checked against the measurement set during initialisation"),
    ]);
    declare_ranges(&mut v);
    ModelInfo {
        model_identifier: "arm_nmpc",
        guid: GUID,
        description: "Nonlinear MPC of a two-link arm (paper approaches A and B), SQP over a Riccati interior-point QP solver (Clarabel as its fallback and reference)",
        version: env!("CARGO_PKG_VERSION"),
        license: env!("CARGO_PKG_LICENSE"),
        log_categories: LOG_CATEGORIES,
        default_experiment: (0.0, 30.0, 0.1),
        can_handle_variable_step: false,
        variables: v,
    }
}

/// `[min, max]` of every bounded parameter: the validator's own ranges ([`limits`]), so that the
/// declaration and the refusal cannot drift apart.
fn declare_ranges(v: &mut [Variable]) {
    use limits::*;
    let int = |(min, max): (usize, usize)| (min as f64, max as f64);
    let mut ranges = vec![
        ("horizon", int(HORIZON)),
        ("max_iterations", int(ITERATIONS)),
        ("obstacle_count", (0.0, MAX_OBSTACLES as f64)),
        ("epsilon", WEIGHT),
        ("q1", WEIGHT),
        ("q2", WEIGHT),
        ("q3", WEIGHT),
        ("q4", WEIGHT),
        ("r1", INPUT_WEIGHT),
        ("r2", INPUT_WEIGHT),
        ("u1_max", TORQUE),
        ("u2_max", TORQUE),
        ("omega1_max", SPEED),
        ("omega2_max", SPEED),
        ("dt", DT),
        ("target_theta1", ANGLE),
        ("target_theta2", ANGLE),
        ("L1", LENGTH),
        ("L2", LENGTH),
        ("M1", MASS),
        ("M2", MASS),
        ("g", G),
        ("time_limit", TIME_LIMIT),
        ("clearance_margin", RADIUS),
    ];
    for names in arm_model::obstacle::NAMES {
        ranges.extend(names.into_iter().zip(arm_model::limits::OBSTACLE));
    }
    fmi2_cs::description::declare_ranges(v, &ranges);
}

/// `Approach` of the FMU: its items are [`Approach::index`].
fn approach_type() -> Enumeration {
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
        ],
    }
}

/// `Integrator` of the FMU: its items are [`Integrator::index`].
fn integrator_type() -> Enumeration {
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

/// `Mode` of the FMU: its items are the FMU's mode indices.
fn mode_type() -> Enumeration {
    Enumeration {
        name: "Mode",
        description: "how much optimisation each controller step does",
        items: vec![
            (
                "SQP",
                super::mode_index(Mode::Sqp),
                "SQP to tolerance (or a limit) every step",
            ),
            (
                "RTI",
                super::mode_index(Mode::Rti),
                "real-time iteration: one QP per step (a cold start runs the full SQP)",
            ),
        ],
    }
}

/// `QpSolver` of the FMU: its items are [`QpBackend::index`].
fn qp_solver_type() -> Enumeration {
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
