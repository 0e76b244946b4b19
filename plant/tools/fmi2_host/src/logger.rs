//! The host end of the FMU logger: the C shim (csrc/logger_shim.c) formats the variadic message and
//! calls [`sink`] with the finished string; the sink appends a [`LogLine`] to the instance's
//! [`LogBook`] and, when asked, echoes it to stderr.

use core::ffi::{CStr, c_void};
use std::sync::Mutex;

use crate::error::{LogLine, Status};
use crate::ffi::{HostEnv, fmi2Status, fmi2String};

/// The log lines of one instance. Lives in a `Box` owned by the instance, so its address, which
/// the FMU holds through the component environment, is stable until after fmi2FreeInstance.
#[derive(Debug, Default)]
pub(crate) struct LogBook {
    lines: Mutex<Vec<LogLine>>,
    echo: bool,
}

impl LogBook {
    pub(crate) fn new(echo: bool) -> LogBook {
        LogBook {
            lines: Mutex::new(Vec::new()),
            echo,
        }
    }

    fn push(&self, line: LogLine) {
        if self.echo {
            eprintln!("{line}");
        }
        self.lines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(line);
    }

    pub(crate) fn len(&self) -> usize {
        self.lines.lock().unwrap_or_else(|p| p.into_inner()).len()
    }

    pub(crate) fn since(&self, mark: usize) -> Vec<LogLine> {
        let lines = self.lines.lock().unwrap_or_else(|p| p.into_inner());
        lines
            .get(mark..)
            .map(<[LogLine]>::to_vec)
            .unwrap_or_default()
    }

    pub(crate) fn take(&self) -> Vec<LogLine> {
        std::mem::take(&mut *self.lines.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// The environment the shim receives: a pointer back to this book and the sink.
    pub(crate) fn env(&self) -> HostEnv {
        HostEnv {
            sink: Some(sink),
            ctx: self as *const LogBook as *mut c_void,
        }
    }
}

fn text(s: fmi2String) -> String {
    if s.is_null() {
        return String::new();
    }
    // SAFETY: the FMU passes NUL-terminated strings valid for the duration of the logger call;
    // the shim passes its own NUL-terminated buffer as the message.
    unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
}

/// Called by the C shim with the formatted message.
unsafe extern "C" fn sink(
    ctx: *mut c_void,
    instance: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    message: fmi2String,
) {
    // A panic must not unwind into C.
    let _ = std::panic::catch_unwind(|| {
        if ctx.is_null() {
            return;
        }
        // SAFETY: ctx is the `LogBook` address set in `env()`; the instance keeps that box alive
        // until after fmi2FreeInstance, and only shared access (behind the mutex) happens here.
        let book = unsafe { &*(ctx as *const LogBook) };
        book.push(LogLine {
            instance: text(instance),
            status: Status::from_raw(status),
            category: text(category),
            message: text(message),
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::arm_nmpc_fmi2_host_logger;

    #[test]
    fn shim_formats_variadic_arguments_and_forwards_them() {
        let book = LogBook::new(false);
        let mut env = book.env();
        let long = "x".repeat(2000);
        let long_c = std::ffi::CString::new(long.clone()).unwrap();
        // SAFETY: the format strings match their arguments (%s with a C string, %d with an int),
        // and env points to a HostEnv whose ctx is `book`, alive for the whole test.
        unsafe {
            arm_nmpc_fmi2_host_logger(
                (&mut env as *mut HostEnv).cast(),
                c"inst".as_ptr(),
                3,
                c"logStatusError".as_ptr(),
                c"horizon must be >= %d, was %d (%s)".as_ptr(),
                1 as core::ffi::c_int,
                0 as core::ffi::c_int,
                c"N".as_ptr(),
            );
            arm_nmpc_fmi2_host_logger(
                (&mut env as *mut HostEnv).cast(),
                c"inst".as_ptr(),
                0,
                c"logAll".as_ptr(),
                c"%s".as_ptr(),
                long_c.as_ptr(),
            );
        }
        let lines = book.take();
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[0],
            LogLine {
                instance: "inst".into(),
                status: Status::Error,
                category: "logStatusError".into(),
                message: "horizon must be >= 1, was 0 (N)".into(),
            }
        );
        assert_eq!(lines[1].message, long, "long messages are kept whole");
    }
}
