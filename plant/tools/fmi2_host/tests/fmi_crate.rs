//! Independent cross-check with the `fmi` crate (rust-fmi, FMI 2.0 import side, bindgen bindings):
//! both packaged FMUs load through its importer, and the same Gauss-Seidel closed loop run through
//! its instances reproduces this host's `cosim::simulate` bit for bit. Behind the `fmi-crate`
//! feature because `fmi-sys` needs libclang at build time:
//! `cargo test --release -p fmi2_host --features fmi-crate --test fmi_crate`.
#![cfg(feature = "fmi-crate")]
#![forbid(unsafe_code)]

mod common;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::traits::FmiImport;
use fmi2_host::cosim::{self, Options};
use fmi2_host::scenario::{STATE, ScenarioFile};
use fmi2_host::{Fmu, Value, VarType};

fn import(id: &str) -> Fmi2Import {
    fmi::import::from_path(common::packaged(id))
        .unwrap_or_else(|e| panic!("the fmi crate cannot import {id}: {e}"))
}

/// Set a scenario value through the fmi crate, typed by this host's reading of the description.
fn set(inst: &mut InstanceCS, fmu: &Fmu, name: &str, value: &Value) {
    let var = fmu.description().variable(name).unwrap();
    let vr = [var.value_reference];
    let r = match (var.var_type, value) {
        (VarType::Real, Value::Real(v)) => inst.set_real(&vr, &[*v]),
        (VarType::Real, Value::Integer(v)) => inst.set_real(&vr, &[f64::from(*v)]),
        (VarType::Integer | VarType::Enumeration, Value::Integer(v)) => {
            inst.set_integer(&vr, &[*v])
        }
        (VarType::Boolean, Value::Boolean(v)) => inst.set_boolean(&vr, &[i32::from(*v)]),
        (t, v) => panic!("{name}: cannot set {t} to {v}"),
    };
    r.unwrap_or_else(|e| panic!("set {name}: {e}"));
}

fn vrs(fmu: &Fmu, names: &[&str]) -> Vec<u32> {
    names
        .iter()
        .map(|n| fmu.description().variable(n).unwrap().value_reference)
        .collect()
}

#[test]
fn fmi_crate_parses_both_descriptions_like_this_host() {
    for id in ["two_link_arm", "arm_nmpc"] {
        let imp = import(id);
        let theirs = imp.model_description();
        let ours = Fmu::open(common::packaged(id)).unwrap();
        assert_eq!(theirs.guid, ours.description().guid, "{id}");
        assert_eq!(
            theirs.co_simulation.as_ref().unwrap().model_identifier,
            ours.description().model_identifier
        );
        assert_eq!(
            theirs.num_variables(),
            ours.description().variables.len(),
            "{id}"
        );
        for v in theirs.get_model_variables() {
            let mine = ours.description().variable(&v.name).unwrap();
            assert_eq!(v.value_reference, mine.value_reference, "{id}: {}", v.name);
        }
    }
}

#[test]
fn fmi_crate_closed_loop_reproduces_this_host_bit_for_bit() {
    let file = ScenarioFile::read(&common::root().join("scripts/scenarios.toml")).unwrap();
    let sc = file.get(None).unwrap();
    let (plant_fmu, ctrl_fmu) = (
        Fmu::open(common::packaged("two_link_arm")).unwrap(),
        Fmu::open(common::packaged("arm_nmpc")).unwrap(),
    );
    let stop_time = 2.0;
    let ours = cosim::simulate(
        &ctrl_fmu,
        &plant_fmu,
        sc,
        &Options {
            stop_time: Some(stop_time),
            ..Options::default()
        },
    )
    .unwrap();

    let (plant_imp, ctrl_imp) = (import("two_link_arm"), import("arm_nmpc"));
    let mut plant = plant_imp.instantiate_cs("plant", false, false).unwrap();
    let mut ctrl = ctrl_imp.instantiate_cs("controller", false, true).unwrap();
    Common::set_debug_logging(&mut ctrl, true, &cosim::LOG_CATEGORIES).unwrap();
    Common::setup_experiment(&mut plant, None, 0.0, None).unwrap();
    for (name, value) in sc.plant_parameters() {
        set(&mut plant, &plant_fmu, &name, &value);
    }
    Common::enter_initialization_mode(&mut plant).unwrap();
    Common::exit_initialization_mode(&mut plant).unwrap();
    let (x_plant, x_ctrl) = (vrs(&plant_fmu, &STATE), vrs(&ctrl_fmu, &STATE));
    let y_vrs = vrs(&plant_fmu, &cosim::PLANT_OUTPUTS);
    let c_vrs = vrs(&ctrl_fmu, &cosim::CONTROLLER_REAL);
    let u_vrs = vrs(&plant_fmu, &["u1", "u2"]);
    let mut x = [0.0; 4];
    plant.get_real(&x_plant, &mut x).unwrap();
    Common::setup_experiment(&mut ctrl, None, 0.0, None).unwrap();
    for (name, value) in sc.controller_parameters(false) {
        set(&mut ctrl, &ctrl_fmu, &name, &value);
    }
    ctrl.set_real(&x_ctrl, &x).unwrap();
    Common::enter_initialization_mode(&mut ctrl).unwrap();
    Common::exit_initialization_mode(&mut ctrl).unwrap();

    let steps = (stop_time / sc.dt).round() as usize;
    assert_eq!(ours.rows.len(), steps + 1);
    for (k, row) in ours.rows.iter().enumerate() {
        let t = k as f64 * sc.dt;
        let mut y = [0.0; 10];
        plant.get_real(&y_vrs, &mut y).unwrap();
        ctrl.set_real(&x_ctrl, &y[..4]).unwrap();
        ctrl.do_step(t, sc.dt, true).unwrap();
        let mut c = [0.0; 8];
        ctrl.get_real(&c_vrs, &mut c).unwrap();
        assert_eq!(row.time.to_bits(), t.to_bits());
        assert_eq!(
            y.map(f64::to_bits),
            row.plant.map(f64::to_bits),
            "plant outputs differ at t = {t}"
        );
        assert_eq!(
            [c[0].to_bits(), c[1].to_bits()],
            [row.controller[0].to_bits(), row.controller[1].to_bits()],
            "command differs at t = {t}"
        );
        if k == steps {
            break;
        }
        plant.set_real(&u_vrs, &c[..2]).unwrap();
        plant.do_step(t, sc.dt, true).unwrap();
    }
}
