//! The raw FMI 2.0 C types, transcribed by hand from `fmi2TypesPlatform.h` and
//! `fmi2FunctionTypes.h` (standard 2.0.4). Nothing here is safe to use directly: the typed layer
//! above (`glue`, `logger`) turns these into slices, strings and Rust enums.
//!
//! C enums (`fmi2Status`, `fmi2Type`, `fmi2StatusKind`) are plain `c_int` aliases with constants, not
//! Rust enums: an importer can pass any integer, and an out-of-range value in a Rust enum is UB.
#![allow(non_camel_case_types, non_upper_case_globals, non_snake_case)]
#![forbid(unsafe_code)]

use core::ffi::{c_char, c_double, c_int, c_uint, c_void};

/// Opaque pointer to one FMU instance (ours is a `Box<Instance<M>>`).
pub type fmi2Component = *mut c_void;
/// Opaque pointer the importer passes back to its callbacks.
pub type fmi2ComponentEnvironment = *mut c_void;
/// Opaque pointer to an FMU state snapshot.
pub type fmi2FMUstate = *mut c_void;
pub type fmi2ValueReference = c_uint;
pub type fmi2Real = c_double;
pub type fmi2Integer = c_int;
/// `int` in fmi2TypesPlatform.h, not `bool`.
pub type fmi2Boolean = c_int;
pub type fmi2Char = c_char;
pub type fmi2String = *const fmi2Char;
pub type fmi2Byte = c_char;

pub const fmi2True: fmi2Boolean = 1;
pub const fmi2False: fmi2Boolean = 0;

/// `fmi2TypesPlatform` as returned by `fmi2GetTypesPlatform`.
pub const fmi2TypesPlatform: &core::ffi::CStr = c"default";
/// `fmi2Version` as returned by `fmi2GetVersion`.
pub const fmi2Version: &core::ffi::CStr = c"2.0";

/// `typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;`
pub type fmi2Status = c_int;
pub const fmi2OK: fmi2Status = 0;
pub const fmi2Warning: fmi2Status = 1;
pub const fmi2Discard: fmi2Status = 2;
pub const fmi2Error: fmi2Status = 3;
pub const fmi2Fatal: fmi2Status = 4;
pub const fmi2Pending: fmi2Status = 5;

/// `typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;`
pub type fmi2Type = c_int;
pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;

/// `typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated }
/// fmi2StatusKind;`
pub type fmi2StatusKind = c_int;
pub const fmi2DoStepStatus: fmi2StatusKind = 0;
pub const fmi2PendingStatus: fmi2StatusKind = 1;
pub const fmi2LastSuccessfulTime: fmi2StatusKind = 2;
pub const fmi2Terminated: fmi2StatusKind = 3;

/// `typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String instanceName,
/// fmi2Status, fmi2String category, fmi2String message, ...);`
/// `None` is the C null pointer (guaranteed by the niche of `Option<fn>`).
pub type fmi2CallbackLogger = Option<
    unsafe extern "C" fn(
        fmi2ComponentEnvironment,
        fmi2String,
        fmi2Status,
        fmi2String,
        fmi2String,
        ...
    ),
>;
/// `typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);`
pub type fmi2CallbackAllocateMemory = Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>;
/// `typedef void (*fmi2CallbackFreeMemory)(void*);`
pub type fmi2CallbackFreeMemory = Option<unsafe extern "C" fn(*mut c_void)>;
/// `typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);`
pub type fmi2StepFinished = Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>;

/// `fmi2CallbackFunctions`, field order and types as in fmi2FunctionTypes.h.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct fmi2CallbackFunctions {
    pub logger: fmi2CallbackLogger,
    pub allocateMemory: fmi2CallbackAllocateMemory,
    pub freeMemory: fmi2CallbackFreeMemory,
    pub stepFinished: fmi2StepFinished,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

// Function types of fmi2FunctionTypes.h (`fmi2XxxTYPE`). `export_fmu!` assigns each exported
// function to its type, so a forwarder whose signature drifts from the header fails to compile.
pub type fmi2GetTypesPlatformTYPE = unsafe extern "C" fn() -> fmi2String;
pub type fmi2GetVersionTYPE = unsafe extern "C" fn() -> fmi2String;
pub type fmi2SetDebugLoggingTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2Boolean, usize, *const fmi2String) -> fmi2Status;
pub type fmi2InstantiateTYPE = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
pub type fmi2FreeInstanceTYPE = unsafe extern "C" fn(fmi2Component);
pub type fmi2SetupExperimentTYPE = unsafe extern "C" fn(
    fmi2Component,
    fmi2Boolean,
    fmi2Real,
    fmi2Real,
    fmi2Boolean,
    fmi2Real,
) -> fmi2Status;
pub type fmi2EnterInitializationModeTYPE = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub type fmi2ExitInitializationModeTYPE = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub type fmi2TerminateTYPE = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub type fmi2ResetTYPE = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub type fmi2GetRealTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *mut fmi2Real,
) -> fmi2Status;
pub type fmi2GetIntegerTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *mut fmi2Integer,
) -> fmi2Status;
pub type fmi2GetBooleanTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *mut fmi2Boolean,
) -> fmi2Status;
pub type fmi2GetStringTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *mut fmi2String,
) -> fmi2Status;
pub type fmi2SetRealTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Real,
) -> fmi2Status;
pub type fmi2SetIntegerTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Integer,
) -> fmi2Status;
pub type fmi2SetBooleanTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Boolean,
) -> fmi2Status;
pub type fmi2SetStringTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2String,
) -> fmi2Status;
pub type fmi2GetFMUstateTYPE = unsafe extern "C" fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
pub type fmi2SetFMUstateTYPE = unsafe extern "C" fn(fmi2Component, fmi2FMUstate) -> fmi2Status;
pub type fmi2FreeFMUstateTYPE =
    unsafe extern "C" fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
pub type fmi2SerializedFMUstateSizeTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut usize) -> fmi2Status;
pub type fmi2SerializeFMUstateTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2FMUstate, *mut fmi2Byte, usize) -> fmi2Status;
pub type fmi2DeSerializeFMUstateTYPE =
    unsafe extern "C" fn(fmi2Component, *const fmi2Byte, usize, *mut fmi2FMUstate) -> fmi2Status;
pub type fmi2GetDirectionalDerivativeTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2ValueReference,
    usize,
    *const fmi2Real,
    *mut fmi2Real,
) -> fmi2Status;
pub type fmi2SetRealInputDerivativesTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Integer,
    *const fmi2Real,
) -> fmi2Status;
pub type fmi2GetRealOutputDerivativesTYPE = unsafe extern "C" fn(
    fmi2Component,
    *const fmi2ValueReference,
    usize,
    *const fmi2Integer,
    *mut fmi2Real,
) -> fmi2Status;
pub type fmi2DoStepTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
pub type fmi2CancelStepTYPE = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
pub type fmi2GetStatusTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut fmi2Status) -> fmi2Status;
pub type fmi2GetRealStatusTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut fmi2Real) -> fmi2Status;
pub type fmi2GetIntegerStatusTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut fmi2Integer) -> fmi2Status;
pub type fmi2GetBooleanStatusTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut fmi2Boolean) -> fmi2Status;
pub type fmi2GetStringStatusTYPE =
    unsafe extern "C" fn(fmi2Component, fmi2StatusKind, *mut fmi2String) -> fmi2Status;

/// Expands `$m! { <args> ; field = symbol: TYPE, ... }` over the 34 Co-Simulation functions, in
/// the order of the standard's header (`field` is the snake-case name the tables use, `TYPE` the
/// function type above): the one list behind every table of them, the test importer's `Api`,
/// `fmu_api!`, the tests' dlopen'ed FMU and `fmi2_host`'s loader. Call it as
/// `with_cs_functions!([path::to::m] args...)`.
#[macro_export]
macro_rules! with_cs_functions {
    ([$($m:tt)*] $($args:tt)*) => {
        $($m)*! {
            $($args)* ;
            get_types_platform = fmi2GetTypesPlatform: fmi2GetTypesPlatformTYPE,
            get_version = fmi2GetVersion: fmi2GetVersionTYPE,
            set_debug_logging = fmi2SetDebugLogging: fmi2SetDebugLoggingTYPE,
            instantiate = fmi2Instantiate: fmi2InstantiateTYPE,
            free_instance = fmi2FreeInstance: fmi2FreeInstanceTYPE,
            setup_experiment = fmi2SetupExperiment: fmi2SetupExperimentTYPE,
            enter_initialization_mode = fmi2EnterInitializationMode: fmi2EnterInitializationModeTYPE,
            exit_initialization_mode = fmi2ExitInitializationMode: fmi2ExitInitializationModeTYPE,
            terminate = fmi2Terminate: fmi2TerminateTYPE,
            reset = fmi2Reset: fmi2ResetTYPE,
            get_real = fmi2GetReal: fmi2GetRealTYPE,
            get_integer = fmi2GetInteger: fmi2GetIntegerTYPE,
            get_boolean = fmi2GetBoolean: fmi2GetBooleanTYPE,
            get_string = fmi2GetString: fmi2GetStringTYPE,
            set_real = fmi2SetReal: fmi2SetRealTYPE,
            set_integer = fmi2SetInteger: fmi2SetIntegerTYPE,
            set_boolean = fmi2SetBoolean: fmi2SetBooleanTYPE,
            set_string = fmi2SetString: fmi2SetStringTYPE,
            get_fmu_state = fmi2GetFMUstate: fmi2GetFMUstateTYPE,
            set_fmu_state = fmi2SetFMUstate: fmi2SetFMUstateTYPE,
            free_fmu_state = fmi2FreeFMUstate: fmi2FreeFMUstateTYPE,
            serialized_fmu_state_size = fmi2SerializedFMUstateSize: fmi2SerializedFMUstateSizeTYPE,
            serialize_fmu_state = fmi2SerializeFMUstate: fmi2SerializeFMUstateTYPE,
            de_serialize_fmu_state = fmi2DeSerializeFMUstate: fmi2DeSerializeFMUstateTYPE,
            get_directional_derivative = fmi2GetDirectionalDerivative: fmi2GetDirectionalDerivativeTYPE,
            set_real_input_derivatives = fmi2SetRealInputDerivatives: fmi2SetRealInputDerivativesTYPE,
            get_real_output_derivatives = fmi2GetRealOutputDerivatives: fmi2GetRealOutputDerivativesTYPE,
            do_step = fmi2DoStep: fmi2DoStepTYPE,
            cancel_step = fmi2CancelStep: fmi2CancelStepTYPE,
            get_status = fmi2GetStatus: fmi2GetStatusTYPE,
            get_real_status = fmi2GetRealStatus: fmi2GetRealStatusTYPE,
            get_integer_status = fmi2GetIntegerStatus: fmi2GetIntegerStatusTYPE,
            get_boolean_status = fmi2GetBooleanStatus: fmi2GetBooleanStatusTYPE,
            get_string_status = fmi2GetStringStatus: fmi2GetStringStatusTYPE,
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn callback_struct_has_c_layout_of_five_pointers() {
        let p = core::mem::size_of::<*const c_void>();
        assert_eq!(core::mem::size_of::<fmi2CallbackFunctions>(), 5 * p);
        assert_eq!(core::mem::size_of::<fmi2CallbackLogger>(), p);
        assert_eq!(
            core::mem::size_of::<fmi2Boolean>(),
            core::mem::size_of::<c_int>()
        );
    }
}
