//! Doctored copies of the packaged plant FMU, made here, show that the host refuses a broken FMU
//! and names the problem: a missing Co-Simulation function, a wrongly named library, a foreign
//! GUID, a start value in the XML that the binary does not hold, and archives that are no FMU.
#![forbid(unsafe_code)]

mod common;

use std::path::PathBuf;

use fmi2_host::{FmiError, Fmu, InstanceOptions};

const LIB: &str = "binaries/linux64/two_link_arm.so";

fn doctored(
    dir: &tempfile::TempDir,
    edit: impl FnMut(&str, Vec<u8>) -> Option<(String, Vec<u8>)>,
) -> PathBuf {
    let dst = dir.path().join("two_link_arm.fmu");
    common::doctor(&common::packaged("two_link_arm"), &dst, edit);
    dst
}

fn edit_xml(f: impl Fn(&str) -> String) -> impl FnMut(&str, Vec<u8>) -> Option<(String, Vec<u8>)> {
    move |name, bytes| {
        if name == "modelDescription.xml" {
            let xml = String::from_utf8(bytes).unwrap();
            let new = f(&xml);
            assert_ne!(new, xml, "the doctoring must change the XML");
            Some((name.to_owned(), new.into_bytes()))
        } else {
            Some((name.to_owned(), bytes))
        }
    }
}

#[test]
fn an_unchanged_copy_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(&dir, |n, b| Some((n.to_owned(), b)));
    let fmu = Fmu::open(&path).unwrap();
    assert!(common::disagreements(&fmu).is_empty());
}

#[test]
fn library_lacking_co_simulation_functions_is_refused_naming_each() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(&dir, |name, mut bytes| {
        if name == LIB {
            // Renaming the exported names in the dynamic string table (same length) makes
            // dlsym miss exactly these two functions, as if the library never defined them.
            assert!(common::patch_bytes(&mut bytes, b"fmi2CancelStep\0", b"fmi2CancelStXp\0") >= 1);
            assert!(
                common::patch_bytes(
                    &mut bytes,
                    b"fmi2GetStringStatus\0",
                    b"fmi2GetStringStatuX\0"
                ) >= 1
            );
        }
        Some((name.to_owned(), bytes))
    });
    let err = Fmu::open(&path).unwrap_err();
    match &err {
        FmiError::MissingSymbols { symbols, .. } => {
            assert_eq!(symbols, &["fmi2CancelStep", "fmi2GetStringStatus"]);
        }
        other => panic!("expected MissingSymbols, got {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains(
            "lacks 2 of the 34 FMI 2.0 Co-Simulation functions: fmi2CancelStep, fmi2GetStringStatus"
        ),
        "{text}"
    );
}

#[test]
fn library_under_the_wrong_name_is_refused_naming_the_expected_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(&dir, |name, bytes| {
        let name = if name == LIB {
            "binaries/linux64/libtwo_link_arm.so".to_owned()
        } else {
            name.to_owned()
        };
        Some((name, bytes))
    });
    let err = Fmu::open(&path).unwrap_err().to_string();
    assert!(
        err.contains("modelIdentifier is \"two_link_arm\", so the binary must be binaries/linux64/two_link_arm.so, but it is missing (the archive holds binaries/linux64/libtwo_link_arm.so)"),
        "{err}"
    );
}

#[test]
fn model_identifier_that_names_no_library_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(
        &dir,
        edit_xml(|x| {
            x.replace(
                "modelIdentifier=\"two_link_arm\"",
                "modelIdentifier=\"arm\"",
            )
        }),
    );
    let err = Fmu::open(&path).unwrap_err().to_string();
    assert!(
        err.contains("binaries/linux64/arm.so, but it is missing"),
        "{err}"
    );
}

#[test]
fn foreign_guid_is_refused_by_the_fmu_and_the_host_shows_why() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(
        &dir,
        edit_xml(|x| {
            let start = x.find("guid=\"").unwrap() + 6;
            let end = start + x[start..].find('"').unwrap();
            format!(
                "{}{{00000000-0000-0000-0000-000000000000}}{}",
                &x[..start],
                &x[end..]
            )
        }),
    );
    let fmu = Fmu::open(&path).unwrap();
    let err = fmu
        .instantiate("plant", InstanceOptions::default())
        .unwrap_err();
    assert!(matches!(err, FmiError::Instantiate { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("fmi2Instantiate of \"plant\" returned NULL"),
        "{text}"
    );
    assert!(
        text.to_lowercase().contains("guid"),
        "the FMU's reason must be shown: {text}"
    );
}

#[test]
fn xml_start_value_the_binary_does_not_hold_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(
        &dir,
        edit_xml(|x| {
            let at = x.find("name=\"L1\"").unwrap();
            let start = at + x[at..].find("start=\"1.0\"").unwrap();
            format!("{}start=\"2.0\"{}", &x[..start], &x[start + 11..])
        }),
    );
    let fmu = Fmu::open(&path).unwrap();
    let found = common::disagreements(&fmu);
    assert_eq!(found, vec!["L1: binary holds 1, XML start is 2".to_owned()]);
}

#[test]
fn xml_value_reference_the_binary_does_not_know_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(
        &dir,
        edit_xml(|x| {
            x.replace(
                "name=\"energy\" valueReference=\"25\"",
                "name=\"energy\" valueReference=\"2500\"",
            )
        }),
    );
    let fmu = Fmu::open(&path).unwrap();
    let found = common::disagreements(&fmu);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("energy (vr 2500): fmi2GetReal on \"agreement\" returned Error"),
        "{found:?}"
    );
}

#[test]
fn archive_without_model_description_and_non_zip_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(&dir, |name, bytes| {
        (name != "modelDescription.xml").then(|| (name.to_owned(), bytes))
    });
    let err = Fmu::open(&path).unwrap_err().to_string();
    assert!(
        err.ends_with("the archive has no modelDescription.xml at its root"),
        "{err}"
    );

    let not_zip = dir.path().join("text.fmu");
    std::fs::write(&not_zip, "not an archive").unwrap();
    let err = Fmu::open(&not_zip).unwrap_err().to_string();
    assert!(err.contains("not a zip archive"), "{err}");

    let err = Fmu::open(dir.path().join("absent.fmu"))
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("cannot open FMU"), "{err}");
}

#[test]
fn description_of_another_fmi_version_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = doctored(
        &dir,
        edit_xml(|x| x.replacen("fmiVersion=\"2.0\"", "fmiVersion=\"3.0\"", 1)),
    );
    let err = Fmu::open(&path).unwrap_err().to_string();
    assert_eq!(
        err,
        "modelDescription.xml: fmiVersion must be 2.0, was \"3.0\""
    );
}
