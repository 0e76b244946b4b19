//! `modelDescription/two_link_arm.xml` agrees with the binary: it is the text generated from the
//! plant's variable table, and every start value in that table is what the instance reports.

use arm_model::Convention;
use fmi2_cs::Model;
use fmi2_cs::description::{Causality, Start};
use reliability_support::dl::workspace_root;
use two_link_arm::Plant;
use two_link_arm::variables::{LOG_CATEGORIES, model_info};

#[test]
fn committed_xml_is_generated_from_the_variable_table() {
    let path = workspace_root(env!("CARGO_MANIFEST_DIR")).join("modelDescription/two_link_arm.xml");
    model_info().check_committed(&path).unwrap();
}

#[test]
fn guid_and_log_categories_match_the_model() {
    let info = model_info();
    assert_eq!(info.guid, Plant::GUID);
    let names: Vec<&str> = LOG_CATEGORIES.iter().map(|c| c.0).collect();
    assert_eq!(names, Plant::LOG_CATEGORIES);
}

#[test]
fn every_start_value_is_what_a_fresh_instance_reports() {
    let plant = Plant::instantiate("t", "").unwrap();
    let mut checked = 0;
    for v in model_info().variables {
        match v.start {
            Start::Real(Some(s)) => assert_eq!(plant.get_real(v.vr).unwrap(), s, "{}", v.name),
            Start::Integer(Some(s)) => {
                assert_eq!(plant.get_integer(v.vr).unwrap(), s, "{}", v.name)
            }
            Start::Real(None) => assert!(plant.get_real(v.vr).is_ok(), "{} readable", v.name),
            other => panic!("{}: unexpected {other:?}", v.name),
        }
        checked += 1;
    }
    assert_eq!(checked, 12 + 14 + 3 * 8 + 2 * 8 + 2 * 8 + 2);
}

#[test]
fn description_has_no_problem_a_tool_would_trip_over() {
    assert_eq!(model_info().problems(), Vec::<String>::new());
}

#[test]
fn convention_items_are_the_models_encoding() {
    let info = model_info();
    let e = info
        .variable("convention")
        .unwrap()
        .enumeration
        .clone()
        .unwrap();
    for (name, value, _) in &e.items {
        let c = Convention::from_index(*value).unwrap_or_else(|| panic!("{name} = {value}"));
        assert_eq!(c.index(), *value);
    }
    let (min, max) = e.range();
    assert_eq!(Convention::from_index(min - 1), None);
    assert_eq!(Convention::from_index(max + 1), None);
}

#[test]
fn initial_outputs_depend_on_start_values_and_geometry_never_on_the_inputs() {
    let info = model_info();
    let index = |name: &str| 1 + info.variables.iter().position(|v| v.name == name).unwrap();
    for v in info
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output)
    {
        let deps = info.initial_dependencies(v);
        assert!(!deps.is_empty(), "{}", v.name);
        assert!(
            !deps.contains(&index("u1")) && !deps.contains(&index("u2")),
            "{}",
            v.name
        );
    }
    let theta1 = info.variable("theta1").unwrap();
    assert_eq!(info.initial_dependencies(theta1), vec![index("theta1_0")]);
}
