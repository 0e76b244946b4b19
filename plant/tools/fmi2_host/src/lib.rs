//! An FMI 2.0 Co-Simulation importer: open a `.fmu` ([`Fmu::open`]), look its variables up by name
//! ([`ModelDescription::variable`]), instantiate ([`Fmu::instantiate`]) and drive the instance
//! through safe methods whose failures are [`FmiError`]s carrying the FMU's log lines. Also the
//! closed loop of this project's two FMUs ([`cosim`]) behind the `cosim` binary.
//!
//! Layout: `ffi` (the C types of `fmi2_cs::ffi` plus the logger shim's), `library` (dlopen and the 34
//! functions), `logger` (the Rust end of the C logger shim), `fmu` (archive and description),
//! `instance` (the safe calls); `description`, `error`, `scenario` and `cosim` forbid `unsafe`.
//! The host exports no C symbols; the C shim defines one, `arm_nmpc_fmi2_host_logger`.

pub mod cosim;
mod description;
mod error;
mod ffi;
mod fmu;
mod instance;
mod library;
mod logger;
pub mod scenario;

pub use description::{
    Causality, DefaultExperiment, ModelDescription, Value, VarType, Variability, Variable,
};
pub use error::{CallWarning, FmiError, LogLine, Status};
pub use fmu::{Fmu, LIBRARY_EXTENSION, PLATFORM};
pub use instance::{FmuState, Instance, InstanceOptions};
pub use library::CO_SIMULATION_FUNCTIONS;
