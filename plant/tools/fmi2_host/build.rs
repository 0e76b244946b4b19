//! Compiles the C shim that implements the variadic FMI 2.0 logger callback.

fn main() {
    println!("cargo:rerun-if-changed=csrc/logger_shim.c");
    cc::Build::new()
        .file("csrc/logger_shim.c")
        .warnings(true)
        .extra_warnings(true)
        .compile("fmi2_host_logger_shim");
}
