//! The packaged controller FMU arm_nmpc loaded through the host: identity, description against
//! binary, refused settings naming the variable, the fmi2Warning path of an infeasible OCP, FMU
//! state, and short closed loops with the plant FMU through `cosim::simulate`.
#![forbid(unsafe_code)]

mod common;

use fmi2_host::cosim::{self, Options, Ordering};
use fmi2_host::scenario::{STATE, ScenarioFile};
use fmi2_host::{Fmu, Instance, InstanceOptions, Status, Value};

fn controller() -> Fmu {
    common::open("arm_nmpc")
}

fn plant() -> Fmu {
    common::open("two_link_arm")
}

fn scenarios() -> ScenarioFile {
    ScenarioFile::read(&common::root().join("scripts/scenarios.toml")).unwrap()
}

fn command(c: &mut Instance) -> [f64; 2] {
    let vrs = c.value_references(&["u1", "u2"]).unwrap();
    let mut u = [0.0; 2];
    c.get_real(&vrs, &mut u).unwrap();
    u
}

#[test]
fn controller_loads_with_all_functions_and_reports_platform_and_version() {
    let fmu = controller();
    assert_eq!(fmu.description().model_identifier, "arm_nmpc");
    assert_eq!(fmu.types_platform(), "default");
    assert_eq!(fmu.version(), "2.0");
    assert!(fmu.description().can_get_and_set_fmu_state);
    for name in STATE {
        let v = fmu.description().variable(name).unwrap();
        assert_eq!(v.causality, fmi2_host::Causality::Input, "{name}");
    }
}

#[test]
fn controller_binary_agrees_with_its_model_description() {
    let fmu = controller();
    let found = common::disagreements(&fmu);
    assert!(found.is_empty(), "disagreements:\n{}", found.join("\n"));
}

#[test]
fn horizon_zero_is_refused_at_initialisation_naming_it() {
    let fmu = controller();
    let mut c = fmu
        .instantiate("controller", InstanceOptions::default())
        .unwrap();
    c.setup_experiment(None, 0.0, None).unwrap();
    c.set("horizon", 0).unwrap();
    c.enter_initialization_mode().unwrap();
    let err = c.exit_initialization_mode().unwrap_err();
    assert_eq!(err.status(), Some(Status::Error), "{err}");
    assert!(
        err.log()
            .iter()
            .any(|l| l.message.contains("horizon must be >= 1, was 0")),
        "{err}"
    );
}

#[test]
fn step_size_other_than_dt_is_refused_naming_it() {
    let fmu = controller();
    let mut c = common::initialised(&fmu, "controller", &[]);
    let err = c.do_step(0.0, 0.05, true).unwrap_err();
    assert_eq!(err.status(), Some(Status::Error), "{err}");
    assert!(
        err.log()
            .iter()
            .any(|l| l.message.contains("communicationStepSize")),
        "{err}"
    );
}

#[test]
fn infeasible_ocp_steps_with_a_recorded_warning_and_status_2() {
    // the paper's failure case 2: approach B, N = 10, eps = 0.01 cannot reach the terminal set
    let fmu = controller();
    let options = InstanceOptions {
        logging_on: true,
        ..InstanceOptions::default()
    };
    let mut c = fmu.instantiate("controller", options).unwrap();
    c.setup_experiment(None, 0.0, None).unwrap();
    c.set("approach", 1).unwrap();
    c.set("horizon", 10).unwrap();
    c.set("epsilon", 0.01).unwrap();
    c.enter_initialization_mode().unwrap();
    c.exit_initialization_mode().unwrap();
    let before = c.warnings().len();
    c.do_step(0.0, 0.1, true).unwrap();
    assert_eq!(c.get("status").unwrap(), Value::Integer(2));
    let warnings = &c.warnings()[before..];
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(warnings[0].function, "fmi2DoStep");
    assert!(
        warnings[0]
            .log
            .iter()
            .any(|l| l.status == Status::Warning && l.category == "logNmpcStatus"),
        "{warnings:?}"
    );
}

#[test]
fn controller_state_restores_the_same_command_bit_for_bit() {
    let fmu = controller();
    let mut c = common::initialised(&fmu, "controller", &[]);
    let x = c.value_references(&STATE).unwrap();
    c.set_real(&x, &[1.5, 0.1, 1.6, -0.1]).unwrap();
    c.do_step(0.0, 0.1, false).unwrap();
    let saved = c.get_fmu_state().unwrap();
    c.set_real(&x, &[1.45, -0.2, 1.62, 0.05]).unwrap();
    c.do_step(0.1, 0.1, false).unwrap();
    let first = command(&mut c);
    c.set_fmu_state(&saved).unwrap();
    c.set_real(&x, &[1.45, -0.2, 1.62, 0.05]).unwrap();
    c.do_step(0.1, 0.1, false).unwrap();
    assert_eq!(command(&mut c).map(f64::to_bits), first.map(f64::to_bits));
    let bytes = c.serialize_fmu_state(&saved).unwrap();
    let copy = c.deserialize_fmu_state(&bytes).unwrap();
    c.set_fmu_state(&copy).unwrap();
    c.set_real(&x, &[1.45, -0.2, 1.62, 0.05]).unwrap();
    c.do_step(0.1, 0.1, false).unwrap();
    assert_eq!(command(&mut c).map(f64::to_bits), first.map(f64::to_bits));
    c.free_fmu_state(saved).unwrap();
    // `copy` is freed by Drop
}

fn deterministic_columns(run: &cosim::Run) -> Vec<Vec<u64>> {
    run.rows
        .iter()
        .map(|r| {
            let mut v: Vec<u64> = r.plant.iter().map(|x| x.to_bits()).collect();
            for (name, x) in cosim::CONTROLLER_REAL.iter().zip(r.controller) {
                if *name != "solve_time" {
                    v.push(x.to_bits());
                }
            }
            v.push(r.status as u64);
            v.push(r.iterations as u64);
            v
        })
        .collect()
}

#[test]
fn gauss_seidel_closed_loop_is_deterministic_and_within_limits() {
    let (c, p, file) = (controller(), plant(), scenarios());
    let sc = file.get(None).unwrap();
    let options = Options {
        stop_time: Some(3.0),
        ..Options::default()
    };
    let a = cosim::simulate(&c, &p, sc, &options).unwrap();
    let b = cosim::simulate(&c, &p, sc, &options).unwrap();
    assert_eq!(a.rows.len(), 31);
    assert!(!a.delay_compensation);
    assert_eq!(deterministic_columns(&a), deterministic_columns(&b));
    let chk = cosim::checks(&a, sc).unwrap();
    assert!(chk.u_within_limits, "{chk:?}");
    assert!(chk.min_clearance >= 0.0, "{chk:?}");
    assert_eq!(chk.fallback_steps, 0, "{chk:?}");
    // Gauss-Seidel: row 0's command is the solve from x0, which the controller also made at init
    assert_eq!(
        a.rows[0].controller[..2]
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        a.init_outputs.real[..2]
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );
    // the command moves the arm: theta1 leaves pi/2
    assert!(
        (a.rows[30].plant[0] - sc.x0[0]).abs() > 0.05,
        "{:?}",
        a.rows[30]
    );
}

#[test]
fn jacobi_closed_loop_applies_the_init_command_first_with_delay_compensation() {
    let (c, p, file) = (controller(), plant(), scenarios());
    let sc = file.get(None).unwrap();
    let options = Options {
        stop_time: Some(2.0),
        ordering: Ordering::Jacobi,
        ..Options::default()
    };
    let run = cosim::simulate(&c, &p, sc, &options).unwrap();
    assert!(run.delay_compensation);
    assert_eq!(run.rows.len(), 21);
    assert_eq!(run.rows[0].controller, run.init_outputs.real);
    let chk = cosim::checks(&run, sc).unwrap();
    assert!(chk.u_within_limits, "{chk:?}");

    let zero = Options {
        zero_start: true,
        ..options
    };
    let run = cosim::simulate(&c, &p, sc, &zero).unwrap();
    assert_eq!(run.rows[0].status, -1);
    assert_eq!(&run.rows[0].controller[..2], &[0.0, 0.0]);
    let err = cosim::simulate(
        &c,
        &p,
        sc,
        &Options {
            zero_start: true,
            ..Options::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("needs ordering jacobi"), "{err}");
}

#[test]
fn stop_time_that_is_no_multiple_of_dt_is_refused() {
    let (c, p, file) = (controller(), plant(), scenarios());
    let sc = file.get(None).unwrap();
    let err = cosim::simulate(
        &c,
        &p,
        sc,
        &Options {
            stop_time: Some(0.25),
            ..Options::default()
        },
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "stop_time must be a positive multiple of dt = 0.1, was 0.25"
    );
}

#[test]
fn every_bad_parameter_is_refused_naming_the_variable() {
    let nan = f64::NAN;
    let cases: Vec<(&str, Value)> = vec![
        ("horizon", Value::Integer(-2)),
        ("approach", Value::Integer(3)),
        ("integrator", Value::Integer(7)),
        ("convention", Value::Integer(3)),
        ("mode", Value::Integer(2)),
        ("qp_solver", Value::Integer(3)),
        ("obstacle_count", Value::Integer(9)),
        ("max_iterations", Value::Integer(0)),
        ("epsilon", Value::Real(-0.01)),
        ("q1", Value::Real(-1.0)),
        ("q4", Value::Real(nan)),
        ("r1", Value::Real(0.0)),
        ("r2", Value::Real(-3.0)),
        ("u1_max", Value::Real(0.0)),
        ("u2_max", Value::Real(f64::INFINITY)),
        ("omega1_max", Value::Real(-5.0)),
        ("omega2_max", Value::Real(0.0)),
        ("dt", Value::Real(0.0)),
        ("target_theta1", Value::Real(nan)),
        ("target_theta2", Value::Real(f64::INFINITY)),
        ("obstacle_x", Value::Real(nan)),
        ("obstacle_r", Value::Real(-0.4)),
        ("L1", Value::Real(0.0)),
        ("L2", Value::Real(-1.0)),
        ("M1", Value::Real(0.0)),
        ("M2", Value::Real(nan)),
        ("g", Value::Real(-9.81)),
        ("time_limit", Value::Real(-1.0)),
    ];
    let fmu = controller();
    for (name, value) in cases {
        let mut c = fmu
            .instantiate("controller", InstanceOptions::default())
            .unwrap();
        c.setup_experiment(None, 0.0, None).unwrap();
        // NaN is refused when set; everything else when the NMPC is built
        let err = match c.set(name, value.clone()) {
            Err(e) => e,
            Ok(()) => {
                c.enter_initialization_mode().unwrap();
                c.exit_initialization_mode()
                    .expect_err(&format!("{name} = {value:?} was accepted"))
            }
        };
        assert_eq!(err.status(), Some(Status::Error), "{name}: {err}");
        assert!(
            err.log().iter().any(|l| l.message.contains(name)),
            "{name} = {value:?}: the log does not name it: {err}"
        );
    }
}

#[test]
fn non_finite_measurement_is_refused_and_the_outputs_kept() {
    let fmu = controller();
    let mut c = common::initialised(
        &fmu,
        "controller",
        &[("q1", Value::Real(15.0)), ("q3", Value::Real(15.0))],
    );
    c.do_step(0.0, 0.1, true).unwrap();
    let before = command(&mut c);
    for (name, bad) in [
        ("theta1", f64::NAN),
        ("omega2", f64::INFINITY),
        ("theta2", f64::NEG_INFINITY),
    ] {
        let err = c.set(name, Value::Real(bad)).unwrap_err();
        assert_eq!(err.status(), Some(Status::Error), "{err}");
        assert!(err.log().iter().any(|l| l.message.contains(name)), "{err}");
        assert_eq!(
            command(&mut c),
            before,
            "the output changed after {name} = {bad}"
        );
    }
    // the instance is still usable: the next step solves from the last good measurement
    c.do_step(0.1, 0.1, true).unwrap();
}

#[test]
fn two_instances_with_different_settings_do_not_interfere() {
    let fmu = controller();
    let q15 = [("q1", Value::Real(15.0)), ("q3", Value::Real(15.0))];
    let mut alone = common::initialised(&fmu, "controller", &q15);
    let mut reference = Vec::new();
    for k in 0..5 {
        alone.do_step(k as f64 * 0.1, 0.1, true).unwrap();
        reference.push(command(&mut alone));
    }
    drop(alone);
    let mut a = common::initialised(&fmu, "controller", &q15);
    let mut b = common::initialised(
        &fmu,
        "controller",
        &[
            ("approach", Value::Integer(1)),
            ("horizon", Value::Integer(10)),
            ("epsilon", Value::Real(0.5)),
            ("u1_max", Value::Real(7.0)),
        ],
    );
    for (k, want) in reference.iter().enumerate() {
        a.do_step(k as f64 * 0.1, 0.1, true).unwrap();
        b.do_step(k as f64 * 0.1, 0.1, true).unwrap();
        assert_eq!(&command(&mut a), want, "step {k}");
        assert!(command(&mut b)[0].abs() <= 7.0 + 1e-12);
    }
}
