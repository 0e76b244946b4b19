//! `modelDescription/arm_nmpc.xml` is the text generated from the controller's variable table, and
//! that table declares what a tool relies on: units, start values inside their ranges, and
//! Enumerations whose items are the settings' own encodings.

use arm_nmpc::fmu::variables::model_info;
use arm_nmpc::settings::{Approach, Integrator, QpBackend};

#[test]
fn committed_xml_is_generated_from_the_variable_table() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/modelDescription/arm_nmpc.xml");
    model_info().check_committed(path.as_ref()).unwrap();
}

#[test]
fn description_has_no_problem_a_tool_would_trip_over() {
    let info = model_info();
    assert_eq!(info.problems(), Vec::<String>::new());
    for v in &info.variables {
        assert!(!v.description.contains("DESIGN"), "{}", v.name);
    }
}

#[test]
fn enumeration_items_are_the_settings_encodings() {
    type Decode = fn(i32) -> bool;
    let cases: [(&str, Decode); 4] = [
        ("approach", |i| {
            Approach::from_index(i).is_some_and(|a| a.index() == i)
        }),
        ("integrator", |i| {
            Integrator::from_index(i).is_some_and(|a| a.index() == i)
        }),
        ("qp_solver", |i| {
            QpBackend::from_index(i).is_some_and(|a| a.index() == i)
        }),
        ("convention", |i| {
            arm_model::Convention::from_index(i).is_some_and(|a| a.index() == i)
        }),
    ];
    let info = model_info();
    for (name, decodes) in cases {
        let e = info.variable(name).unwrap().enumeration.clone().unwrap();
        for (item, value, _) in &e.items {
            assert!(decodes(*value), "{name}: {item} = {value}");
        }
        let (min, max) = e.range();
        assert!(!decodes(min - 1) && !decodes(max + 1), "{name}");
        assert_eq!(e.items.len() as i32, max - min + 1, "{name}");
    }
    let mode = info.variable("mode").unwrap().enumeration.clone().unwrap();
    assert_eq!(mode.range(), (0, 1));
}
