//! `export_fmu!`: the macro an FMU crate expands once at its root to export the 34 FMI 2.0
//! Co-Simulation functions as unmangled C symbols. The forwarders it writes only pass their
//! arguments to `glue::<fn>::<Model>`; this crate itself exports no symbol (a `#[no_mangle]` here
//! would leak into every cdylib linking it, and two FMUs would collide).

/// Export the 34 FMI 2.0 Co-Simulation functions for `$model: fmi2_cs::Model`.
///
/// Expand exactly once, at the crate root of a `cdylib` FMU crate built with `panic = "unwind"`
/// (the workspace profiles set it): the layer catches every model panic with `catch_unwind` and
/// turns it into fmi2Error, which only works when panics unwind. Under `panic = "abort"` a model
/// panic aborts the importing process.
///
/// The expansion is accepted under `#![forbid(unsafe_code)]` in the FMU crate: lints do not fire
/// on code that comes from another crate's macro, and no `allow` attribute is emitted (an `allow`
/// against a `forbid` would be a hard error).
///
/// Two crates that both expand this macro define the same C symbols and cannot be linked into one
/// binary; gate the expansion behind a feature if a test needs both, or drive a model through
/// `fmi2_cs::glue::*::<Model>` directly, which needs no symbols.
///
/// ```text
/// fmi2_cs::export_fmu!(crate::fmu::Plant);
/// ```
#[macro_export]
macro_rules! export_fmu {
    ($model:ty) => {
        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetTypesPlatform() -> $crate::ffi::fmi2String {
            $crate::glue::get_types_platform()
        }
        const _: $crate::ffi::fmi2GetTypesPlatformTYPE = fmi2GetTypesPlatform;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetVersion() -> $crate::ffi::fmi2String {
            $crate::glue::get_version()
        }
        const _: $crate::ffi::fmi2GetVersionTYPE = fmi2GetVersion;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetDebugLogging(
            c: $crate::ffi::fmi2Component,
            logging_on: $crate::ffi::fmi2Boolean,
            n_categories: usize,
            categories: *const $crate::ffi::fmi2String,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::set_debug_logging::<$model>(c, logging_on, n_categories, categories)
            }
        }
        const _: $crate::ffi::fmi2SetDebugLoggingTYPE = fmi2SetDebugLogging;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2Instantiate(
            instance_name: $crate::ffi::fmi2String,
            fmu_type: $crate::ffi::fmi2Type,
            fmu_guid: $crate::ffi::fmi2String,
            fmu_resource_location: $crate::ffi::fmi2String,
            functions: *const $crate::ffi::fmi2CallbackFunctions,
            visible: $crate::ffi::fmi2Boolean,
            logging_on: $crate::ffi::fmi2Boolean,
        ) -> $crate::ffi::fmi2Component {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::instantiate::<$model>(
                    instance_name,
                    fmu_type,
                    fmu_guid,
                    fmu_resource_location,
                    functions,
                    visible,
                    logging_on,
                )
            }
        }
        const _: $crate::ffi::fmi2InstantiateTYPE = fmi2Instantiate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2FreeInstance(c: $crate::ffi::fmi2Component) {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::free_instance::<$model>(c) }
        }
        const _: $crate::ffi::fmi2FreeInstanceTYPE = fmi2FreeInstance;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetupExperiment(
            c: $crate::ffi::fmi2Component,
            tolerance_defined: $crate::ffi::fmi2Boolean,
            tolerance: $crate::ffi::fmi2Real,
            start_time: $crate::ffi::fmi2Real,
            stop_time_defined: $crate::ffi::fmi2Boolean,
            stop_time: $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::setup_experiment::<$model>(
                    c,
                    tolerance_defined,
                    tolerance,
                    start_time,
                    stop_time_defined,
                    stop_time,
                )
            }
        }
        const _: $crate::ffi::fmi2SetupExperimentTYPE = fmi2SetupExperiment;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2EnterInitializationMode(
            c: $crate::ffi::fmi2Component,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::enter_initialization_mode::<$model>(c) }
        }
        const _: $crate::ffi::fmi2EnterInitializationModeTYPE = fmi2EnterInitializationMode;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2ExitInitializationMode(
            c: $crate::ffi::fmi2Component,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::exit_initialization_mode::<$model>(c) }
        }
        const _: $crate::ffi::fmi2ExitInitializationModeTYPE = fmi2ExitInitializationMode;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2Terminate(
            c: $crate::ffi::fmi2Component,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::terminate::<$model>(c) }
        }
        const _: $crate::ffi::fmi2TerminateTYPE = fmi2Terminate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2Reset(
            c: $crate::ffi::fmi2Component,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::reset::<$model>(c) }
        }
        const _: $crate::ffi::fmi2ResetTYPE = fmi2Reset;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetReal(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_real::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2GetRealTYPE = fmi2GetReal;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetInteger(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::ffi::fmi2Integer,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_integer::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2GetIntegerTYPE = fmi2GetInteger;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetBoolean(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::ffi::fmi2Boolean,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_boolean::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2GetBooleanTYPE = fmi2GetBoolean;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetString(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *mut $crate::ffi::fmi2String,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_string::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2GetStringTYPE = fmi2GetString;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetReal(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_real::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2SetRealTYPE = fmi2SetReal;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetInteger(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::ffi::fmi2Integer,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_integer::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2SetIntegerTYPE = fmi2SetInteger;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetBoolean(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::ffi::fmi2Boolean,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_boolean::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2SetBooleanTYPE = fmi2SetBoolean;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetString(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            value: *const $crate::ffi::fmi2String,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_string::<$model>(c, vr, nvr, value) }
        }
        const _: $crate::ffi::fmi2SetStringTYPE = fmi2SetString;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetFMUstate(
            c: $crate::ffi::fmi2Component,
            fmu_state: *mut $crate::ffi::fmi2FMUstate,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_fmu_state::<$model>(c, fmu_state) }
        }
        const _: $crate::ffi::fmi2GetFMUstateTYPE = fmi2GetFMUstate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetFMUstate(
            c: $crate::ffi::fmi2Component,
            fmu_state: $crate::ffi::fmi2FMUstate,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_fmu_state::<$model>(c, fmu_state) }
        }
        const _: $crate::ffi::fmi2SetFMUstateTYPE = fmi2SetFMUstate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2FreeFMUstate(
            c: $crate::ffi::fmi2Component,
            fmu_state: *mut $crate::ffi::fmi2FMUstate,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::free_fmu_state::<$model>(c, fmu_state) }
        }
        const _: $crate::ffi::fmi2FreeFMUstateTYPE = fmi2FreeFMUstate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
            c: $crate::ffi::fmi2Component,
            fmu_state: $crate::ffi::fmi2FMUstate,
            size: *mut usize,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::serialized_fmu_state_size::<$model>(c, fmu_state, size) }
        }
        const _: $crate::ffi::fmi2SerializedFMUstateSizeTYPE = fmi2SerializedFMUstateSize;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SerializeFMUstate(
            c: $crate::ffi::fmi2Component,
            fmu_state: $crate::ffi::fmi2FMUstate,
            serialized_state: *mut $crate::ffi::fmi2Byte,
            size: usize,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::serialize_fmu_state::<$model>(c, fmu_state, serialized_state, size)
            }
        }
        const _: $crate::ffi::fmi2SerializeFMUstateTYPE = fmi2SerializeFMUstate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
            c: $crate::ffi::fmi2Component,
            serialized_state: *const $crate::ffi::fmi2Byte,
            size: usize,
            fmu_state: *mut $crate::ffi::fmi2FMUstate,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::de_serialize_fmu_state::<$model>(c, serialized_state, size, fmu_state)
            }
        }
        const _: $crate::ffi::fmi2DeSerializeFMUstateTYPE = fmi2DeSerializeFMUstate;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
            c: $crate::ffi::fmi2Component,
            v_unknown_ref: *const $crate::ffi::fmi2ValueReference,
            n_unknown: usize,
            v_known_ref: *const $crate::ffi::fmi2ValueReference,
            n_known: usize,
            dv_known: *const $crate::ffi::fmi2Real,
            dv_unknown: *mut $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::get_directional_derivative::<$model>(
                    c,
                    v_unknown_ref,
                    n_unknown,
                    v_known_ref,
                    n_known,
                    dv_known,
                    dv_unknown,
                )
            }
        }
        const _: $crate::ffi::fmi2GetDirectionalDerivativeTYPE = fmi2GetDirectionalDerivative;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            order: *const $crate::ffi::fmi2Integer,
            value: *const $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::set_real_input_derivatives::<$model>(c, vr, nvr, order, value) }
        }
        const _: $crate::ffi::fmi2SetRealInputDerivativesTYPE = fmi2SetRealInputDerivatives;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
            c: $crate::ffi::fmi2Component,
            vr: *const $crate::ffi::fmi2ValueReference,
            nvr: usize,
            order: *const $crate::ffi::fmi2Integer,
            value: *mut $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_real_output_derivatives::<$model>(c, vr, nvr, order, value) }
        }
        const _: $crate::ffi::fmi2GetRealOutputDerivativesTYPE = fmi2GetRealOutputDerivatives;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2DoStep(
            c: $crate::ffi::fmi2Component,
            current_communication_point: $crate::ffi::fmi2Real,
            communication_step_size: $crate::ffi::fmi2Real,
            no_set_fmu_state_prior_to_current_point: $crate::ffi::fmi2Boolean,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe {
                $crate::glue::do_step::<$model>(
                    c,
                    current_communication_point,
                    communication_step_size,
                    no_set_fmu_state_prior_to_current_point,
                )
            }
        }
        const _: $crate::ffi::fmi2DoStepTYPE = fmi2DoStep;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2CancelStep(
            c: $crate::ffi::fmi2Component,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::cancel_step::<$model>(c) }
        }
        const _: $crate::ffi::fmi2CancelStepTYPE = fmi2CancelStep;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetStatus(
            c: $crate::ffi::fmi2Component,
            s: $crate::ffi::fmi2StatusKind,
            value: *mut $crate::ffi::fmi2Status,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_status::<$model>(c, s, value) }
        }
        const _: $crate::ffi::fmi2GetStatusTYPE = fmi2GetStatus;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetRealStatus(
            c: $crate::ffi::fmi2Component,
            s: $crate::ffi::fmi2StatusKind,
            value: *mut $crate::ffi::fmi2Real,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_real_status::<$model>(c, s, value) }
        }
        const _: $crate::ffi::fmi2GetRealStatusTYPE = fmi2GetRealStatus;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetIntegerStatus(
            c: $crate::ffi::fmi2Component,
            s: $crate::ffi::fmi2StatusKind,
            value: *mut $crate::ffi::fmi2Integer,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_integer_status::<$model>(c, s, value) }
        }
        const _: $crate::ffi::fmi2GetIntegerStatusTYPE = fmi2GetIntegerStatus;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetBooleanStatus(
            c: $crate::ffi::fmi2Component,
            s: $crate::ffi::fmi2StatusKind,
            value: *mut $crate::ffi::fmi2Boolean,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_boolean_status::<$model>(c, s, value) }
        }
        const _: $crate::ffi::fmi2GetBooleanStatusTYPE = fmi2GetBooleanStatus;

        #[unsafe(no_mangle)]
        #[allow(non_snake_case, clippy::missing_safety_doc)]
        pub unsafe extern "C" fn fmi2GetStringStatus(
            c: $crate::ffi::fmi2Component,
            s: $crate::ffi::fmi2StatusKind,
            value: *mut $crate::ffi::fmi2String,
        ) -> $crate::ffi::fmi2Status {
            // SAFETY: the arguments are passed on unchanged, so the importer's FMI 2.0 pointer
            // contracts are exactly those `glue` documents.
            unsafe { $crate::glue::get_string_status::<$model>(c, s, value) }
        }
        const _: $crate::ffi::fmi2GetStringStatusTYPE = fmi2GetStringStatus;
    };
}
