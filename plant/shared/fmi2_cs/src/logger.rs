//! Delivery of log lines to the importer's variadic `fmi2CallbackLogger`, and which lines are
//! delivered: lines with status Warning, Discard, Error or Fatal always (an importer that turned
//! logging off still needs to learn why a call failed); OK lines only when debug logging is on for
//! their category (`fmi2Instantiate(.., loggingOn)`, `fmi2SetDebugLogging`).
//!
//! The only unsafe here is the one call through the importer's function pointer.

#![allow(unsafe_code)]

use std::ffi::{CStr, CString};

use crate::ffi::{
    fmi2CallbackFunctions, fmi2ComponentEnvironment, fmi2Error, fmi2Fatal, fmi2OK, fmi2Status,
    fmi2String, fmi2Warning,
};
use crate::{Log, LogStatus};

/// Category of the layer's own lines about failed calls (the standard's suggested name).
pub const LOG_STATUS_ERROR: &str = "logStatusError";
/// Category of the layer's own lines about calls returning fmi2Discard.
pub const LOG_STATUS_DISCARD: &str = "logStatusDiscard";
/// Category of the layer's own lines about calls returning fmi2Warning.
pub const LOG_STATUS_WARNING: &str = "logStatusWarning";
/// Category of the layer's own lines about calls returning fmi2Fatal.
pub const LOG_STATUS_FATAL: &str = "logStatusFatal";
/// When a model declares this category and it is enabled, the layer traces every FMI call at OK.
pub const LOG_FMI_CALLS: &str = "logFmiCalls";

type VariadicLogger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

/// Rank of a status for "worst status seen during this call".
pub(crate) fn rank(status: LogStatus) -> u8 {
    match status {
        LogStatus::Ok => 0,
        LogStatus::Warning => 1,
        LogStatus::Discard => 2,
        LogStatus::Error => 3,
        LogStatus::Fatal => 4,
    }
}

pub(crate) fn to_fmi2(status: LogStatus) -> fmi2Status {
    match status {
        LogStatus::Ok => fmi2OK,
        LogStatus::Warning => fmi2Warning,
        LogStatus::Discard => crate::ffi::fmi2Discard,
        LogStatus::Error => fmi2Error,
        LogStatus::Fatal => fmi2Fatal,
    }
}

/// Text as a C string; interior NULs are dropped rather than truncating the message.
pub(crate) fn c_string(text: &str) -> CString {
    CString::new(text.replace('\0', "")).unwrap_or_default()
}

/// The importer's logger plus this instance's logging switches. Models see it as `&mut dyn Log`.
#[derive(Debug)]
pub struct Sink {
    logger: VariadicLogger,
    env: fmi2ComponentEnvironment,
    instance_name: CString,
    categories: &'static [&'static str],
    /// Per entry of `categories`.
    enabled: Vec<bool>,
    /// The "all categories" switch (`nCategories = 0`); also governs undeclared categories.
    all_on: bool,
    worst: LogStatus,
}

impl Sink {
    /// `None` when the importer gave no logger (then nothing can be reported at all).
    pub(crate) fn new(
        callbacks: &fmi2CallbackFunctions,
        instance_name: &str,
        categories: &'static [&'static str],
        logging_on: bool,
    ) -> Option<Sink> {
        Some(Sink {
            logger: callbacks.logger?,
            env: callbacks.componentEnvironment,
            instance_name: c_string(instance_name),
            categories,
            enabled: vec![logging_on; categories.len()],
            all_on: logging_on,
            worst: LogStatus::Ok,
        })
    }

    /// Hand one line to the importer, unconditionally.
    pub(crate) fn emit(&self, status: LogStatus, category: &str, message: &str) {
        let category = c_string(category);
        let message = c_string(message);
        let format: &CStr = c"%s";
        // SAFETY: `logger` is the non-null function pointer the importer passed to fmi2Instantiate,
        // which FMI 2.0 requires to stay callable until fmi2FreeInstance. Every string argument is a
        // NUL-terminated CString/CStr alive for the whole call. The format is the literal "%s" with
        // exactly one `char*` vararg, so no user text is ever interpreted as a format.
        unsafe {
            (self.logger)(
                self.env,
                self.instance_name.as_ptr(),
                to_fmi2(status),
                category.as_ptr(),
                format.as_ptr(),
                message.as_ptr(),
            );
        }
    }

    /// Whether an OK line under `category` would be delivered.
    pub(crate) fn category_on(&self, category: &str) -> bool {
        match self.categories.iter().position(|c| *c == category) {
            Some(i) => self.enabled[i],
            None => self.all_on,
        }
    }

    /// Whether the model declares `category` and it is switched on (the call trace is opt-in).
    pub(crate) fn declared_and_on(&self, category: &str) -> bool {
        self.categories
            .iter()
            .position(|c| *c == category)
            .is_some_and(|i| self.enabled[i])
    }

    /// `fmi2SetDebugLogging`: validate every category first so a refused call changes nothing.
    pub(crate) fn set_debug_logging(
        &mut self,
        on: bool,
        categories: &[&str],
    ) -> Result<(), String> {
        let mut indices = Vec::with_capacity(categories.len());
        for cat in categories {
            match self.categories.iter().position(|c| c == cat) {
                Some(i) => indices.push(i),
                None => {
                    return Err(format!(
                        "unknown log category \"{cat}\"; declared categories: {}",
                        self.categories.join(", ")
                    ));
                }
            }
        }
        if categories.is_empty() {
            self.enabled.iter_mut().for_each(|e| *e = on);
            self.all_on = on;
        } else {
            indices.into_iter().for_each(|i| self.enabled[i] = on);
        }
        Ok(())
    }

    pub(crate) fn begin_call(&mut self) {
        self.worst = LogStatus::Ok;
    }

    /// Worst status logged through `Log` since `begin_call`.
    pub(crate) fn worst(&self) -> LogStatus {
        self.worst
    }
}

impl Log for Sink {
    fn log(&mut self, status: LogStatus, category: &'static str, message: &str) {
        if status == LogStatus::Ok && !self.category_on(category) {
            return;
        }
        if rank(status) > rank(self.worst) {
            self.worst = status;
        }
        self.emit(status, category, message);
    }

    fn enabled(&self, category: &str) -> bool {
        self.category_on(category)
    }
}
