//! What the host's integration tests share: the packaged FMUs (which must exist: they are built by
//! scripts/build_fmus.py before `cargo test`), rewriting an archive into a doctored copy, and the
//! check that a binary agrees with its model description.
#![forbid(unsafe_code)]
#![allow(dead_code)]

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use fmi2_host::{Causality, Fmu, Instance, InstanceOptions, Value};

pub fn root() -> PathBuf {
    PathBuf::from(env!("ARM_NMPC_ROOT"))
}

/// target/fmu/<id>.fmu; panics with the command that builds it when it is missing.
pub fn packaged(id: &str) -> PathBuf {
    let path = root().join("target/fmu").join(format!("{id}.fmu"));
    assert!(
        path.is_file(),
        "{} is missing: build the FMUs before `cargo test` \
         (`source scripts/venv.sh && $PY scripts/build_fmus.py`; scripts/test does this first)",
        path.display()
    );
    path
}

/// The packaged FMU `id`, opened.
pub fn open(id: &str) -> Fmu {
    Fmu::open(packaged(id)).unwrap()
}

/// An instance `name` of `fmu` with `params` set, set up at t = 0 and initialised.
pub fn initialised(fmu: &Fmu, name: &str, params: &[(&str, Value)]) -> Instance {
    let mut inst = fmu.instantiate(name, InstanceOptions::default()).unwrap();
    inst.setup_experiment(None, 0.0, None).unwrap();
    for (name, value) in params {
        inst.set(name, value.clone()).unwrap();
    }
    inst.enter_initialization_mode().unwrap();
    inst.exit_initialization_mode().unwrap();
    inst
}

/// Copy the archive `src` to `dst`, passing each entry through `edit(name, bytes)`, which returns
/// the new (name, bytes) or `None` to leave the entry out.
pub fn doctor(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&str, Vec<u8>) -> Option<(String, Vec<u8>)>,
) {
    let mut input = zip::ZipArchive::new(std::fs::File::open(src).unwrap()).unwrap();
    let mut out = zip::ZipWriter::new(std::fs::File::create(dst).unwrap());
    for i in 0..input.len() {
        let mut entry = input.by_index(i).unwrap();
        if entry.is_dir() {
            continue;
        }
        let name = entry.name().unwrap().into_owned();
        let mut bytes = Vec::new();
        entry.read_to_end(&mut bytes).unwrap();
        if let Some((name, bytes)) = edit(&name, bytes) {
            out.start_file(name, zip::write::SimpleFileOptions::default())
                .unwrap();
            out.write_all(&bytes).unwrap();
        }
    }
    out.finish().unwrap();
}

/// Replace every occurrence of `from` by `to` (same length) in `bytes`; returns how many.
pub fn patch_bytes(bytes: &mut [u8], from: &[u8], to: &[u8]) -> usize {
    assert_eq!(from.len(), to.len(), "a binary patch must keep the length");
    let mut n = 0;
    let mut i = 0;
    while i + from.len() <= bytes.len() {
        if &bytes[i..i + from.len()] == from {
            bytes[i..i + from.len()].copy_from_slice(to);
            n += 1;
            i += from.len();
        } else {
            i += 1;
        }
    }
    n
}

/// Every way the binary disagrees with its model description, as readable lines: each variable
/// must be readable in initialisation mode with its declared type (so its value reference and type
/// exist in the binary), and each parameter or input with a start value must hold exactly it.
pub fn disagreements(fmu: &Fmu) -> Vec<String> {
    let mut found = Vec::new();
    let mut inst = match fmu.instantiate("agreement", InstanceOptions::default()) {
        Ok(i) => i,
        Err(e) => return vec![e.to_string()],
    };
    if let Err(e) = inst
        .setup_experiment(None, 0.0, None)
        .and_then(|()| inst.enter_initialization_mode())
    {
        return vec![e.to_string()];
    }
    for var in &fmu.description().variables {
        match inst.get_variable(var) {
            Err(e) => found.push(format!("{} (vr {}): {e}", var.name, var.value_reference)),
            Ok(value) => {
                let checks_start = matches!(var.causality, Causality::Parameter | Causality::Input);
                if let (true, Some(start)) = (checks_start, &var.start) {
                    let equal = match (start, &value) {
                        (Value::Real(a), Value::Real(b)) => a.to_bits() == b.to_bits(),
                        (a, b) => a == b,
                    };
                    if !equal {
                        found.push(format!(
                            "{}: binary holds {value}, XML start is {start}",
                            var.name
                        ));
                    }
                }
            }
        }
    }
    found
}

/// Columns of a CSV file with a header line.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|c| c.trim().parse().unwrap()).collect())
        .collect();
    (header, rows)
}
