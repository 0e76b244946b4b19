//! Compiles the C shim that implements the variadic FMI 2.0 logger callback, and tells the crate
//! where the project it runs for lives.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=csrc/logger_shim.c");
    cc::Build::new()
        .file("csrc/logger_shim.c")
        .warnings(true)
        .extra_warnings(true)
        .compile("fmi2_host_logger_shim");

    // The project root (the workspace's directory, holding Cargo.lock) is found here once, so that
    // the crate names the project's files (scripts/scenarios.toml, target/fmu) from one place and
    // never by counting `../` from its own folder.
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root = manifest
        .ancestors()
        .find(|d| d.join("Cargo.lock").is_file())
        .expect("fmi2_host is built inside the arm_nmpc workspace");
    let scenarios = root.join("scripts/scenarios.toml");
    println!("cargo:rerun-if-changed={}", scenarios.display());
    println!("cargo:rustc-env=ARM_NMPC_ROOT={}", root.display());
}
