//! `modelDescription/arm_nmpc.xml` is the text generated from the controller's variable table.

use arm_nmpc::fmu::variables::model_info;

#[test]
fn committed_xml_is_generated_from_the_variable_table() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/modelDescription/arm_nmpc.xml");
    model_info().check_committed(path.as_ref()).unwrap();
}
