//! `modelDescription/two_link_arm.xml` agrees with the binary: it is the text generated from the
//! plant's variable table, and every start value in that table is what the instance reports.

use fmi2_cs::Model;
use fmi2_cs::description::Start;
use two_link_arm::Plant;
use two_link_arm::variables::{LOG_CATEGORIES, model_info};

#[test]
fn committed_xml_is_generated_from_the_variable_table() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../modelDescription/two_link_arm.xml"
    );
    model_info().check_committed(path.as_ref()).unwrap();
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
    assert_eq!(checked, 12 + 14 + 3 * 8 + 2);
}
