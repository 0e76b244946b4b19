//! The packaged plant FMU two_link_arm loaded through the host: identity, description against
//! binary, the golden trajectory, FMU state, and refused bad input naming the variable.
#![forbid(unsafe_code)]

mod common;

use fmi2_host::{FmiError, Fmu, Instance, InstanceOptions, Status, Value};

const STATE: [&str; 4] = ["theta1", "omega1", "theta2", "omega2"];

fn plant() -> Fmu {
    common::open("two_link_arm")
}

fn state(p: &mut Instance) -> [f64; 4] {
    let vrs = p.value_references(&STATE).unwrap();
    let mut x = [0.0; 4];
    p.get_real(&vrs, &mut x).unwrap();
    x
}

#[test]
fn plant_loads_with_all_functions_and_reports_platform_and_version() {
    let fmu = plant();
    assert_eq!(fmu.description().model_identifier, "two_link_arm");
    assert_eq!(fmu.types_platform(), "default");
    assert_eq!(fmu.version(), "2.0");
    assert!(
        fmu.library_path()
            .ends_with("binaries/linux64/two_link_arm.so")
    );
    assert!(fmu.description().can_get_and_set_fmu_state);
}

#[test]
fn plant_binary_agrees_with_its_model_description() {
    let fmu = plant();
    let found = common::disagreements(&fmu);
    assert!(found.is_empty(), "disagreements:\n{}", found.join("\n"));
    let params = fmu
        .description()
        .variables
        .iter()
        .filter(|v| v.start.is_some())
        .count();
    assert!(params >= 20, "only {params} variables have a start value");
}

#[test]
fn plant_follows_the_independent_golden_trajectory() {
    let fmu = plant();
    let (header, rows) = common::read_csv(
        &common::root().join("plant/shared/arm_model/tests/golden/forced_absolute.csv"),
    );
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let x0 = STATE.map(|n| rows[0][col(n)]);
    let mut p = common::initialised(
        &fmu,
        "plant",
        &[
            ("theta1_0", Value::Real(x0[0])),
            ("omega1_0", Value::Real(x0[1])),
            ("theta2_0", Value::Real(x0[2])),
            ("omega2_0", Value::Real(x0[3])),
            ("convention", Value::Integer(0)),
            ("obstacle_count", Value::Integer(0)),
        ],
    );
    // golden rows every 0.01 s; the plant steps 0.1 s with the input of the step's start
    let mut worst = 0.0f64;
    let mut t = 0.0;
    for k in 0..(rows.len() - 1) / 10 {
        let row = &rows[10 * k];
        p.set("u1", row[col("u1")]).unwrap();
        p.set("u2", row[col("u2")]).unwrap();
        p.do_step(t, 0.1, true).unwrap();
        t = 0.1 * (k + 1) as f64;
        let x = state(&mut p);
        let want = &rows[10 * (k + 1)];
        for (i, n) in STATE.iter().enumerate() {
            worst = worst.max((x[i] - want[col(n)]).abs());
        }
    }
    assert!(rows.len() > 100);
    assert!(worst < 1e-6, "max state error {worst}");
}

#[test]
fn plant_state_restores_bit_for_bit_also_through_bytes() {
    let fmu = plant();
    let mut p = common::initialised(&fmu, "plant", &[]);
    p.set("u1", 1.5).unwrap();
    p.set("u2", -0.5).unwrap();
    p.do_step(0.0, 0.1, false).unwrap();
    let saved = p.get_fmu_state().unwrap();
    p.do_step(0.1, 0.1, false).unwrap();
    let first = state(&mut p);
    p.set_fmu_state(&saved).unwrap();
    p.do_step(0.1, 0.1, false).unwrap();
    assert_eq!(state(&mut p).map(f64::to_bits), first.map(f64::to_bits));
    let bytes = p.serialize_fmu_state(&saved).unwrap();
    p.free_fmu_state(saved).unwrap();
    assert!(!bytes.is_empty());

    let mut q = common::initialised(&fmu, "plant", &[]);
    let restored = q.deserialize_fmu_state(&bytes).unwrap();
    q.set_fmu_state(&restored).unwrap();
    q.set("u1", 1.5).unwrap();
    q.set("u2", -0.5).unwrap();
    q.do_step(0.1, 0.1, false).unwrap();
    assert_eq!(state(&mut q).map(f64::to_bits), first.map(f64::to_bits));
    // a state of another instance is refused by the host before it reaches the FMU
    let err = p.set_fmu_state(&restored).unwrap_err();
    assert!(
        err.to_string()
            .contains("not taken from instance \"plant\""),
        "{err}"
    );
}

#[test]
fn nan_input_is_refused_with_error_status_and_a_log_line_naming_it() {
    let fmu = plant();
    let mut p = common::initialised(&fmu, "plant", &[]);
    let err = p.set("u1", f64::NAN).unwrap_err();
    assert_eq!(err.status(), Some(Status::Error), "{err}");
    assert!(
        err.log().iter().any(|l| l.message.contains("u1")),
        "the log of the failed call must name u1: {err}"
    );
    assert!(
        err.to_string()
            .starts_with("fmi2SetReal on \"plant\" returned Error"),
        "{err}"
    );
}

#[test]
fn non_positive_mass_fails_initialisation_naming_the_variable() {
    let fmu = plant();
    let mut p = fmu
        .instantiate("plant", InstanceOptions::default())
        .unwrap();
    p.setup_experiment(None, 0.0, None).unwrap();
    p.set("M1", -1.0).unwrap();
    p.enter_initialization_mode().unwrap();
    let err = p.exit_initialization_mode().unwrap_err();
    assert_eq!(err.status(), Some(Status::Error));
    assert!(err.log().iter().any(|l| l.message.contains("M1")), "{err}");
}

#[test]
fn unknown_value_reference_and_wrong_type_are_refused() {
    let fmu = plant();
    let mut p = common::initialised(&fmu, "plant", &[]);
    let mut v = [0.0];
    let err = p.get_real(&[987_654], &mut v).unwrap_err();
    assert_eq!(err.status(), Some(Status::Error), "{err}");
    assert!(!err.log().is_empty(), "a refused call must be logged");
    let err = p.set("convention", 0.5).unwrap_err();
    assert!(matches!(err, FmiError::InvalidArgument { .. }), "{err}");
    assert!(
        err.to_string().contains("convention is Enumeration"),
        "{err}"
    );
    let err = p.get("no_such_variable").unwrap_err();
    assert_eq!(
        err.to_string(),
        "two_link_arm has no variable \"no_such_variable\""
    );
}

#[test]
fn instances_outlive_the_fmu_handle_and_run_independently() {
    let fmu = plant();
    let mut a = common::initialised(&fmu, "plant", &[("theta1_0", Value::Real(0.3))]);
    let mut b = common::initialised(&fmu, "plant", &[("theta1_0", Value::Real(-0.3))]);
    drop(fmu);
    for k in 0..10 {
        a.do_step(0.1 * k as f64, 0.1, true).unwrap();
        b.do_step(0.1 * k as f64, 0.1, true).unwrap();
    }
    let (xa, xb) = (state(&mut a), state(&mut b));
    // mirror images under gravity along -y: theta1 -> pi - theta1 is not a symmetry of the
    // starting pose here, so only check both moved and differ
    assert_ne!(xa[0], 0.3);
    assert_ne!(xa[0], xb[0]);
    a.terminate().unwrap();
    b.terminate().unwrap();
}

#[test]
fn debug_logging_delivers_ok_lines_to_the_host_logger() {
    let fmu = plant();
    let options = InstanceOptions {
        logging_on: true,
        ..InstanceOptions::default()
    };
    let mut p = fmu.instantiate("verbose", options).unwrap();
    p.set_debug_logging(true, &[]).unwrap();
    p.setup_experiment(None, 0.0, None).unwrap();
    p.enter_initialization_mode().unwrap();
    p.exit_initialization_mode().unwrap();
    let log = p.log();
    assert!(
        log.iter().all(|l| l.instance == "verbose"),
        "every line names the instance: {log:?}"
    );
    assert!(!log.is_empty(), "debug logging on, yet nothing was logged");
}
