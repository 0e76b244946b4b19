//! Safe FMI 2.0 Co-Simulation export layer shared by both FMUs. It owns the C types, the call-order
//! state machine, the logger, instance bookkeeping, FMU-state snapshots and the `export_fmu!` macro
//! that each FMU crate expands to export the 34 CS functions. It exports no C symbols itself.
//!
//! Layout: `ffi` (raw C types), `glue` (the unsafe pointer side of each exported function),
//! `logger` (the variadic logger call), `export` (the macro); everything else is safe code that
//! forbids `unsafe`: `sequence` (which call is legal in which phase), `instance` (the state machine
//! and the frame around every model call), `snapshot` (FMU state and its serialized form),
//! `state_codec` (`StateWriter` / `StateReader` for models), `vec_log` (`VecLog` for tests).
//! `testing` (feature `test-support`, tests only; allows `unsafe`) is the in-process importer of the
//! C API and reliability tests.
//!
//! FMU crates must build with `panic = "unwind"` (the workspace profiles set it): model panics are
//! caught and become fmi2Error only when they unwind.
//!
//! # Usage
//!
//! An FMU crate implements [`Model`] and expands [`export_fmu!`] once at its root (the crate may
//! keep `#![forbid(unsafe_code)]`):
//!
//! ```
//! use fmi2_cs::{FmuError, Log, LogStatus, Model, Phase, StateReader, StateWriter, ValueRef};
//!
//! /// x' = u, with a gain parameter k on the output y = k x.
//! #[derive(Debug)]
//! pub struct Integrator { k: f64, u: f64, x: f64 }
//!
//! const K: ValueRef = 0;
//! const U: ValueRef = 1;
//! const Y: ValueRef = 2;
//!
//! fn unknown(vr: ValueRef) -> FmuError {
//!     FmuError::Error(format!("unknown value reference {vr}"))
//! }
//!
//! impl Model for Integrator {
//!     const GUID: &'static str = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}";
//!     const LOG_CATEGORIES: &'static [&'static str] =
//!         &["logEvents", fmi2_cs::LOG_STATUS_WARNING, fmi2_cs::LOG_STATUS_ERROR];
//!
//!     fn instantiate(_name: &str, _resources: &str) -> Result<Self, FmuError> {
//!         Ok(Integrator { k: 1.0, u: 0.0, x: 0.0 })
//!     }
//!     fn reset(&mut self) -> Result<(), FmuError> {
//!         *self = Integrator { k: 1.0, u: 0.0, x: 0.0 };
//!         Ok(())
//!     }
//!     fn get_real(&self, vr: ValueRef) -> Result<f64, FmuError> {
//!         match vr {
//!             K => Ok(self.k),
//!             U => Ok(self.u),
//!             Y => Ok(self.k * self.x),
//!             _ => Err(unknown(vr)),
//!         }
//!     }
//!     fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError> { Err(unknown(vr)) }
//!     fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError> { Err(unknown(vr)) }
//!     fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError> { Err(unknown(vr)) }
//!     fn set_real(&mut self, vr: ValueRef, v: f64, phase: Phase) -> Result<(), FmuError> {
//!         if !v.is_finite() {
//!             // The layer logs "fmi2SetReal: vr 1: u must be finite, was NaN".
//!             let name = if vr == K { "k" } else { "u" };
//!             return Err(FmuError::Error(format!("{name} must be finite, was {v}")));
//!         }
//!         match (vr, phase) {
//!             (K, Phase::Instantiated | Phase::InitializationMode) => self.k = v,
//!             (K, _) => return Err(FmuError::Error("k is fixed after initialization".into())),
//!             (U, _) => self.u = v,
//!             _ => return Err(unknown(vr)),
//!         }
//!         Ok(())
//!     }
//!     fn set_integer(&mut self, vr: ValueRef, _: i32, _: Phase) -> Result<(), FmuError> {
//!         Err(unknown(vr))
//!     }
//!     fn set_boolean(&mut self, vr: ValueRef, _: bool, _: Phase) -> Result<(), FmuError> {
//!         Err(unknown(vr))
//!     }
//!     fn set_string(&mut self, vr: ValueRef, _: &str, _: Phase) -> Result<(), FmuError> {
//!         Err(unknown(vr))
//!     }
//!     fn enter_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> { Ok(()) }
//!     fn exit_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> { Ok(()) }
//!     fn do_step(&mut self, t: f64, h: f64, log: &mut dyn Log) -> Result<(), FmuError> {
//!         let x = self.x + h * self.u;
//!         if !x.is_finite() {
//!             // fmi2Discard, phase StepFailed; the state is left unchanged.
//!             return Err(FmuError::Discard(format!("x became {x} at t = {t}")));
//!         }
//!         if log.enabled("logEvents") {
//!             log.log(LogStatus::Ok, "logEvents", &format!("t = {t}: x = {x}"));
//!         }
//!         self.x = x;
//!         Ok(())
//!     }
//!     fn save_state(&self) -> Vec<u8> {
//!         let mut w = StateWriter::new();
//!         w.put_bytes(b"INT1").put_f64(self.k).put_f64(self.u).put_f64(self.x);
//!         w.finish()
//!     }
//!     fn restore_state(&mut self, bytes: &[u8]) -> Result<(), FmuError> {
//!         let mut r = StateReader::new(bytes);
//!         r.expect_bytes(b"INT1")?;
//!         let (k, u, x) = (r.get_f64()?, r.get_f64()?, r.get_f64()?);
//!         r.finish()?;
//!         *self = Integrator { k, u, x };
//!         Ok(())
//!     }
//! }
//!
//! fmi2_cs::export_fmu!(Integrator);
//!
//! // A unit test of the model needs no importer: `VecLog` collects what it logs.
//! let mut m = Integrator::instantiate("i", "").unwrap();
//! m.set_real(U, 2.0, Phase::StepComplete).unwrap();
//! let mut log = fmi2_cs::VecLog::new();
//! m.do_step(0.0, 0.5, &mut log).unwrap();
//! assert_eq!(m.get_real(Y).unwrap(), 1.0);
//! assert!(log.contains("x = 1"));
//! ```
// Unsafe is opted into per file: only `glue` (pointers) and `logger` (the C call) allow it.
#![deny(unsafe_code)]

pub mod description;
mod export;
pub mod ffi;
pub mod glue;
mod instance;
mod logger;
mod sequence;
mod snapshot;
mod state_codec;
#[cfg(all(
    feature = "test-support",
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
pub mod testing;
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
