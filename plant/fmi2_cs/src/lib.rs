//! Safe FMI 2.0 Co-Simulation export layer shared by both FMUs. It owns the C types, the call-order
//! state machine, the logger, instance bookkeeping, FMU-state snapshots and the `export_fmu!` macro
//! that each FMU crate expands to export the 34 CS functions. It exports no C symbols itself.
//!
//! Layout: `ffi` (raw C types), `glue` (the unsafe pointer side of each exported function),
//! `logger` (the variadic logger call), `export` (the macro); everything else is safe code that
//! forbids `unsafe`: `sequence` (which call is legal in which phase), `instance` (the state machine
//! and the frame around every model call), `snapshot` (FMU state and its serialized form),
//! `state_codec` (`StateWriter` / `StateReader` for models), `vec_log` (`VecLog` for tests).
//!
//! FMU crates must build with `panic = "unwind"` (the workspace profiles set it): model panics are
//! caught and become fmi2Error only when they unwind.

pub mod description;
mod export;
pub mod ffi;
pub mod glue;
mod instance;
mod logger;
mod sequence;
mod snapshot;
mod state_codec;
mod vec_log;

pub use logger::{
    LOG_FMI_CALLS, LOG_STATUS_DISCARD, LOG_STATUS_ERROR, LOG_STATUS_FATAL, LOG_STATUS_WARNING,
};
pub use state_codec::{StateReader, StateWriter};
pub use vec_log::{LogLine, VecLog};

// API CONTRACT (the model side; fixed so that both FMU crates can code against it).

/// Value reference.
pub type ValueRef = u32;

/// How a failed model call is reported to the importer.
#[derive(Debug, Clone, PartialEq)]
pub enum FmuError {
    /// fmi2Error: the call was refused (bad value, unknown value reference, illegal change).
    /// The instance stays usable where the standard allows.
    Error(String),
    /// fmi2Discard: the step could not be completed (e.g. a NaN appeared); state unchanged.
    Discard(String),
    /// fmi2Fatal: the instance is broken.
    Fatal(String),
}

/// A warning logged while the call itself succeeds (fmi2Warning), with its log category.
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub category: &'static str,
    pub message: String,
}

/// Where the instance is in the FMI 2.0 CS state machine (standard section 4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    Terminated,
    Error,
}

/// What a model sees of its environment during a call: log through the importer's logger.
pub trait Log {
    /// Log under `category` (only delivered when logging is on and the category enabled).
    fn log(&mut self, status: LogStatus, category: &'static str, message: &str);

    /// Whether an OK line under `category` would be delivered now; lets a model skip formatting
    /// a trace it would throw away. Errors and warnings are delivered regardless.
    fn enabled(&self, category: &str) -> bool {
        let _ = category;
        true
    }

    /// Log a `Warning` (status fmi2Warning; the call then returns fmi2Warning if it succeeds).
    fn warning(&mut self, warning: &Warning) {
        self.log(LogStatus::Warning, warning.category, &warning.message);
    }
}

/// Status attached to a log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogStatus {
    Ok,
    Warning,
    Discard,
    Error,
    Fatal,
}

/// An FMU model: the physics or controller behind the exported C functions. The layer checks call
/// order, value-reference ranges for the phase, and catches panics; the model checks values.
pub trait Model: Sized + Send + 'static {
    /// Must equal the `guid` attribute of the model description.
    const GUID: &'static str;
    /// Log categories declared in the model description (first ones enabled by default as the
    /// standard says: all when `fmi2SetDebugLogging(.., fmi2True, 0, NULL)`).
    const LOG_CATEGORIES: &'static [&'static str];

    /// A new instance with start values. `resource_location` is the fmuResourceLocation URI.
    fn instantiate(instance_name: &str, resource_location: &str) -> Result<Self, FmuError>;
    /// `fmi2Reset`: back to start values.
    fn reset(&mut self) -> Result<(), FmuError>;

    fn get_real(&self, vr: ValueRef) -> Result<f64, FmuError>;
    fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError>;
    fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError>;
    fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError>;

    /// Set a value; `phase` tells the model which causality/variability may change now.
    fn set_real(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError>;
    fn set_integer(&mut self, vr: ValueRef, value: i32, phase: Phase) -> Result<(), FmuError>;
    fn set_boolean(&mut self, vr: ValueRef, value: bool, phase: Phase) -> Result<(), FmuError>;
    fn set_string(&mut self, vr: ValueRef, value: &str, phase: Phase) -> Result<(), FmuError>;

    /// `fmi2SetupExperiment`.
    fn setup_experiment(
        &mut self,
        start_time: f64,
        stop_time: Option<f64>,
        tolerance: Option<f64>,
    ) -> Result<(), FmuError> {
        let _ = (start_time, stop_time, tolerance);
        Ok(())
    }
    fn enter_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError>;
    fn exit_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError>;
    /// Advance from `t` by `h` (the standard's currentCommunicationPoint, communicationStepSize).
    fn do_step(&mut self, t: f64, h: f64, log: &mut dyn Log) -> Result<(), FmuError>;
    fn terminate(&mut self) -> Result<(), FmuError> {
        Ok(())
    }

    /// The whole model state as bytes (FMU state and serialization both use it).
    fn save_state(&self) -> Vec<u8>;
    /// Restore from `save_state` bytes; refuse bytes that are not a state of this model.
    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), FmuError>;
}
