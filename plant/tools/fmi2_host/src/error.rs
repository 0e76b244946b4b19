//! Statuses, log lines and the host's error type. A call that returns fmi2Warning succeeds with the
//! warning recorded on the instance; Discard, Error, Fatal and Pending become `FmiError::Call`
//! carrying the status and the log lines the FMU sent during that call.
#![forbid(unsafe_code)]

use std::fmt;
use std::path::PathBuf;

/// `fmi2Status`. `Unknown` keeps an out-of-range integer an FMU returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// fmi2OK: all well.
    Ok,
    /// fmi2Warning: "things are not quite right, but the computation can continue".
    Warning,
    /// fmi2Discard: the step could not be completed; the slave may be stepped again with a smaller
    /// step.
    Discard,
    /// fmi2Error: "the FMU encountered an error"; the instance may only be freed or reset.
    Error,
    /// fmi2Fatal: "the model computations are irreparably corrupted for all FMU instances".
    Fatal,
    /// fmi2Pending: an asynchronous doStep is still running (the host never asks for one).
    Pending,
    /// A value outside the enumeration.
    Unknown(i32),
}

impl Status {
    /// Decode an `fmi2Status`.
    pub fn from_raw(raw: i32) -> Status {
        use fmi2_cs::ffi;
        match raw {
            ffi::fmi2OK => Status::Ok,
            ffi::fmi2Warning => Status::Warning,
            ffi::fmi2Discard => Status::Discard,
            ffi::fmi2Error => Status::Error,
            ffi::fmi2Fatal => Status::Fatal,
            ffi::fmi2Pending => Status::Pending,
            other => Status::Unknown(other),
        }
    }

    /// The name the standard uses, as fmpy and the FMUs print it.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "OK",
            Status::Warning => "Warning",
            Status::Discard => "Discard",
            Status::Error => "Error",
            Status::Fatal => "Fatal",
            Status::Pending => "Pending",
            Status::Unknown(_) => "Unknown",
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Status::Unknown(v) => write!(f, "Unknown({v})"),
            s => f.write_str(s.name()),
        }
    }
}

/// One message an FMU sent through the logger callback, already formatted.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    pub instance: String,
    pub status: Status,
    pub category: String,
    pub message: String,
}

impl fmt::Display for LogLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "[{}] {} {}: {}",
            self.status, self.instance, self.category, self.message
        )
    }
}

/// A call that returned fmi2Warning, with the lines logged during it.
#[derive(Debug, Clone, PartialEq)]
pub struct CallWarning {
    pub function: &'static str,
    pub log: Vec<LogLine>,
}

/// Everything that can go wrong opening, loading or driving an FMU.
#[derive(Debug)]
pub enum FmiError {
    /// Reading or unpacking a file failed.
    Io {
        path: PathBuf,
        what: &'static str,
        source: std::io::Error,
    },
    /// The archive is not a usable FMU (not a zip, missing entry, wrong library name).
    Archive { path: PathBuf, message: String },
    /// modelDescription.xml is malformed or lacks something the host needs.
    Description { message: String },
    /// dlopen failed.
    Library { path: PathBuf, message: String },
    /// The shared library lacks Co-Simulation functions (all missing ones are named).
    MissingSymbols {
        path: PathBuf,
        symbols: Vec<&'static str>,
    },
    /// fmi2Instantiate returned NULL.
    Instantiate { instance: String, log: Vec<LogLine> },
    /// A call returned Discard, Error, Fatal, Pending or an unknown status.
    Call {
        function: &'static str,
        instance: String,
        status: Status,
        log: Vec<LogLine>,
    },
    /// No variable of that name in the model description.
    UnknownVariable { model: String, name: String },
    /// A value of the wrong type for the variable, or a bad argument to a host method.
    InvalidArgument { message: String },
}

impl FmiError {
    /// The status of a failed call, if this is one.
    pub fn status(&self) -> Option<Status> {
        match self {
            FmiError::Call { status, .. } => Some(*status),
            _ => None,
        }
    }

    /// The log lines the FMU sent during the failed call (empty for host-side errors).
    pub fn log(&self) -> &[LogLine] {
        match self {
            FmiError::Call { log, .. } | FmiError::Instantiate { log, .. } => log,
            _ => &[],
        }
    }
}

fn write_log(f: &mut fmt::Formatter<'_>, log: &[LogLine]) -> fmt::Result {
    if log.is_empty() {
        return f.write_str(" (the FMU logged nothing)");
    }
    for line in log {
        write!(f, "\n  {line}")?;
    }
    Ok(())
}

impl fmt::Display for FmiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FmiError::Io { path, what, source } => {
                write!(f, "{what} {}: {source}", path.display())
            }
            FmiError::Archive { path, message } => write!(f, "{}: {message}", path.display()),
            FmiError::Description { message } => write!(f, "modelDescription.xml: {message}"),
            FmiError::Library { path, message } => {
                write!(f, "cannot load {}: {message}", path.display())
            }
            FmiError::MissingSymbols { path, symbols } => write!(
                f,
                "{} lacks {} of the 34 FMI 2.0 Co-Simulation functions: {}",
                path.display(),
                symbols.len(),
                symbols.join(", ")
            ),
            FmiError::Instantiate { instance, log } => {
                write!(f, "fmi2Instantiate of {instance:?} returned NULL")?;
                write_log(f, log)
            }
            FmiError::Call {
                function,
                instance,
                status,
                log,
            } => {
                write!(f, "{function} on {instance:?} returned {status}")?;
                write_log(f, log)
            }
            FmiError::UnknownVariable { model, name } => {
                write!(f, "{model} has no variable {name:?}")
            }
            FmiError::InvalidArgument { message } => f.write_str(message),
        }
    }
}

impl std::error::Error for FmiError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FmiError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}
