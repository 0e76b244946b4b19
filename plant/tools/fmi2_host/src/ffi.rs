//! The host side of the FMI 2.0 C ABI: the standard's types come from `fmi2_cs::ffi` (one
//! transcription of the headers for export and import); this module adds only what the host owns,
//! the environment struct of the C logger shim and the C functions the host passes as callbacks.
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case)]

use core::ffi::c_void;

pub use fmi2_cs::ffi::*;

/// The non-variadic sink the C shim forwards a formatted line to:
/// `(ctx, instanceName, status, category, message)`.
pub type SinkFn = unsafe extern "C" fn(*mut c_void, fmi2String, fmi2Status, fmi2String, fmi2String);

/// `struct fmi2_host_env` of csrc/logger_shim.c; passed as the component environment.
#[repr(C)]
#[derive(Debug)]
pub struct HostEnv {
    pub sink: Option<SinkFn>,
    pub ctx: *mut c_void,
}

unsafe extern "C" {
    /// Defined in csrc/logger_shim.c; the host's value of `fmi2CallbackLogger`.
    pub fn arm_nmpc_fmi2_host_logger(
        env: fmi2ComponentEnvironment,
        instance: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        format: fmi2String,
        ...
    );
    pub fn calloc(nobj: usize, size: usize) -> *mut c_void;
    pub fn free(p: *mut c_void);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_env_is_two_pointers_and_the_shim_fits_the_logger_type() {
        let p = core::mem::size_of::<*const c_void>();
        assert_eq!(core::mem::size_of::<HostEnv>(), 2 * p);
        // Compiles only while the shim's signature is the standard's variadic logger.
        let logger: fmi2CallbackLogger = Some(arm_nmpc_fmi2_host_logger);
        assert!(logger.is_some());
    }
}
