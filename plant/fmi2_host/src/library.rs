//! The shared library of an FMU and its 34 FMI 2.0 Co-Simulation functions, resolved once at load.
//! A library lacking any of them is refused with all the missing names, as fmpy does.

use std::path::Path;

use crate::error::FmiError;
use crate::ffi;

macro_rules! functions {
    ($($field:ident: $ty:ident = $sym:literal,)*) => {
        /// Every FMI 2.0 Co-Simulation entry point of one loaded library.
        // All 34 are resolved so that an incomplete FMU is refused at load, as other importers
        // would refuse it; the host calls only some of them.
        #[allow(dead_code)]
        #[derive(Debug, Clone, Copy)]
        pub(crate) struct Functions {
            $(pub(crate) $field: ffi::$ty,)*
        }

        /// The names of the 34 functions, in the order of the standard's header.
        pub const CO_SIMULATION_FUNCTIONS: [&str; [$($sym),*].len()] = [$($sym),*];

        fn resolve(lib: &libloading::Library) -> Result<Functions, Vec<&'static str>> {
            let mut missing = Vec::new();
            $(
                // SAFETY: the symbol is declared by the FMI 2.0 headers with exactly this
                // signature; the pointer is only used while `lib` stays loaded (both live in
                // `Library`).
                let $field = unsafe { lib.get::<ffi::$ty>($sym) }.ok().map(|s| *s);
                if $field.is_none() {
                    missing.push($sym);
                }
            )*
            match ($($field,)*) {
                ($(Some($field),)*) => Ok(Functions { $($field,)* }),
                _ => Err(missing),
            }
        }
    };
}

functions! {
    get_types_platform: fmi2GetTypesPlatformTYPE = "fmi2GetTypesPlatform",
    get_version: fmi2GetVersionTYPE = "fmi2GetVersion",
    set_debug_logging: fmi2SetDebugLoggingTYPE = "fmi2SetDebugLogging",
    instantiate: fmi2InstantiateTYPE = "fmi2Instantiate",
    free_instance: fmi2FreeInstanceTYPE = "fmi2FreeInstance",
    setup_experiment: fmi2SetupExperimentTYPE = "fmi2SetupExperiment",
    enter_initialization_mode: fmi2EnterInitializationModeTYPE = "fmi2EnterInitializationMode",
    exit_initialization_mode: fmi2ExitInitializationModeTYPE = "fmi2ExitInitializationMode",
    terminate: fmi2TerminateTYPE = "fmi2Terminate",
    reset: fmi2ResetTYPE = "fmi2Reset",
    get_real: fmi2GetRealTYPE = "fmi2GetReal",
    get_integer: fmi2GetIntegerTYPE = "fmi2GetInteger",
    get_boolean: fmi2GetBooleanTYPE = "fmi2GetBoolean",
    get_string: fmi2GetStringTYPE = "fmi2GetString",
    set_real: fmi2SetRealTYPE = "fmi2SetReal",
    set_integer: fmi2SetIntegerTYPE = "fmi2SetInteger",
    set_boolean: fmi2SetBooleanTYPE = "fmi2SetBoolean",
    set_string: fmi2SetStringTYPE = "fmi2SetString",
    get_fmu_state: fmi2GetFMUstateTYPE = "fmi2GetFMUstate",
    set_fmu_state: fmi2SetFMUstateTYPE = "fmi2SetFMUstate",
    free_fmu_state: fmi2FreeFMUstateTYPE = "fmi2FreeFMUstate",
    serialized_fmu_state_size: fmi2SerializedFMUstateSizeTYPE = "fmi2SerializedFMUstateSize",
    serialize_fmu_state: fmi2SerializeFMUstateTYPE = "fmi2SerializeFMUstate",
    de_serialize_fmu_state: fmi2DeSerializeFMUstateTYPE = "fmi2DeSerializeFMUstate",
    get_directional_derivative: fmi2GetDirectionalDerivativeTYPE = "fmi2GetDirectionalDerivative",
    set_real_input_derivatives: fmi2SetRealInputDerivativesTYPE = "fmi2SetRealInputDerivatives",
    get_real_output_derivatives: fmi2GetRealOutputDerivativesTYPE = "fmi2GetRealOutputDerivatives",
    do_step: fmi2DoStepTYPE = "fmi2DoStep",
    cancel_step: fmi2CancelStepTYPE = "fmi2CancelStep",
    get_status: fmi2GetStatusTYPE = "fmi2GetStatus",
    get_real_status: fmi2GetRealStatusTYPE = "fmi2GetRealStatus",
    get_integer_status: fmi2GetIntegerStatusTYPE = "fmi2GetIntegerStatus",
    get_boolean_status: fmi2GetBooleanStatusTYPE = "fmi2GetBooleanStatus",
    get_string_status: fmi2GetStringStatusTYPE = "fmi2GetStringStatus",
}

/// A dlopen'ed FMU binary with its resolved functions. Dropping it unloads the library, so it is
/// kept behind the `Arc` that every instance holds.
#[derive(Debug)]
pub(crate) struct Library {
    pub(crate) functions: Functions,
    // Declared after `functions` only for clarity; fn pointers have no drop glue.
    _lib: libloading::Library,
}

impl Library {
    pub(crate) fn load(path: &Path) -> Result<Library, FmiError> {
        // SAFETY: loading runs the library's initialisers. An FMU binary is trusted code by the
        // nature of FMI import; the host only loads the file named by the model description.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| FmiError::Library {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let functions = resolve(&lib).map_err(|symbols| FmiError::MissingSymbols {
            path: path.to_owned(),
            symbols,
        })?;
        Ok(Library {
            functions,
            _lib: lib,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_has_34_co_simulation_functions() {
        assert_eq!(CO_SIMULATION_FUNCTIONS.len(), 34);
        let mut names = CO_SIMULATION_FUNCTIONS.to_vec();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 34);
    }
}
