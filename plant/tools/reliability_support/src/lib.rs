//! Shared harness of the reliability tests of both FMUs: the in-process importer of
//! `fmi2_cs::testing` (test logger, `Api` filled by `fmu_api!` from the crate's own `#[no_mangle]`
//! symbols, `Fmu`, the counting global allocator, glibc's heap counter), re-exported, plus what
//! only these tests need: a seeded generator, environment knobs, the result files, and the
//! oracle (`misuse`), the dlopen'ed FMU (`dl`) and the coupled pair (`coupled`).
//!
//! A dev-dependency of the controller (`tests/reliability_*.rs`) and of the plant
//! (`plant/two_link_arm/tests/reliability_*.rs`); it links neither FMU crate: the two cannot be
//! linked into one binary (same C symbols), so each test binary fills its `Api` from the one FMU
//! crate it links.
#![allow(dead_code)]

pub mod coupled;
pub mod dl;
pub mod misuse;

pub use fmi2_cs::ffi::*;
// Not every test binary fills an `Api`.
#[allow(unused_imports)]
pub use fmi2_cs::fmu_api;
pub use fmi2_cs::testing::*;

// The seeded generator lives in `arm_model`, where the Monte Carlo sampler of `arm_nmpc` uses it too.
pub use arm_model::Rng;

/// The body of a `harness = false` test binary that measures the process's heap: runs `test` on
/// the main thread with nothing else running, in libtest's words. (libtest would run it on a
/// thread of its own while its main thread allocates its bookkeeping, at a moment the scheduler
/// picks, inside the measured window: CI saw 900 B in 4 allocations appear that way.) A failed
/// assertion panics and the process exits with code 101, which `cargo test` reports as the
/// binary's failure. Measured on Linux (x86_64, aarch64) only, as the other reliability tests.
pub fn run_alone(name: &str, test: fn()) {
    if !cfg!(all(
        target_os = "linux",
        any(target_arch = "x86_64", target_arch = "aarch64")
    )) {
        println!("{name}: measured on Linux (x86_64, aarch64) only");
        return;
    }
    println!("\nrunning 1 test (harness = false)");
    test();
    println!("test {name} ... ok\n\ntest result: ok. 1 passed; 0 failed");
}

/// `name` from the environment as a number, or `default`.
pub fn env_usize(name: &str, default: usize) -> usize {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name} must be a non-negative integer, was {v:?}")),
        Err(_) => default,
    }
}

/// Write `text` to `target/results/reliability/<name>` (for the summary); the workspace root is
/// found from this crate's manifest dir.
pub fn write_result(manifest_dir: &str, name: &str, text: &str) {
    let mut root = std::path::PathBuf::from(manifest_dir);
    while !root.join("Cargo.lock").exists() {
        if !root.pop() {
            return;
        }
    }
    let dir = root.join("target").join("results").join("reliability");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), text);
}

/// `attribute="..."` of the element of `xml` that has `name="<name>"` (or of the root element when
/// `name` is None): enough for the generated model descriptions of this project.
pub fn xml_attribute(xml: &str, name: Option<&str>, attribute: &str) -> String {
    let start = match name {
        Some(n) => xml
            .find(&format!("name=\"{n}\""))
            .unwrap_or_else(|| panic!("no variable {n}")),
        None => xml
            .find("<fmiModelDescription")
            .expect("a model description"),
    };
    let rest = &xml[start..];
    let end = rest.find('>').unwrap();
    let key = format!("{attribute}=\"");
    let at = rest[..end]
        .find(&key)
        .unwrap_or_else(|| panic!("no {attribute} on {name:?}"));
    let value = &rest[at + key.len()..];
    value[..value.find('"').unwrap()].to_string()
}
