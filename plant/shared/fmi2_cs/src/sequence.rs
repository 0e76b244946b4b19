//! The FMI 2.0 Co-Simulation call-order table (standard section 4.2.4): which exported function is
//! legal in which `Phase`. The layer never returns fmi2Pending, so the standard's `stepInProgress`
//! and `stepCanceled` states never occur and are not represented.
//!
//! One deliberate widening of the table: the status queries (`fmi2GetStatus` and friends) are also
//! legal in `Error`, so that a master can still ask what happened; they change nothing.
#![forbid(unsafe_code)]

use crate::Phase;

/// An exported FMI 2.0 function that takes a component (the two without one, GetTypesPlatform and
/// GetVersion, are legal everywhere and need no entry).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    SetDebugLogging,
    Instantiate,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

impl Call {
    /// The C name, used as the prefix of every log line about this call.
    pub fn name(self) -> &'static str {
        match self {
            Call::SetDebugLogging => "fmi2SetDebugLogging",
            Call::Instantiate => "fmi2Instantiate",
            Call::FreeInstance => "fmi2FreeInstance",
            Call::SetupExperiment => "fmi2SetupExperiment",
            Call::EnterInitializationMode => "fmi2EnterInitializationMode",
            Call::ExitInitializationMode => "fmi2ExitInitializationMode",
            Call::Terminate => "fmi2Terminate",
            Call::Reset => "fmi2Reset",
            Call::GetReal => "fmi2GetReal",
            Call::GetInteger => "fmi2GetInteger",
            Call::GetBoolean => "fmi2GetBoolean",
            Call::GetString => "fmi2GetString",
            Call::SetReal => "fmi2SetReal",
            Call::SetInteger => "fmi2SetInteger",
            Call::SetBoolean => "fmi2SetBoolean",
            Call::SetString => "fmi2SetString",
            Call::GetFMUstate => "fmi2GetFMUstate",
            Call::SetFMUstate => "fmi2SetFMUstate",
            Call::FreeFMUstate => "fmi2FreeFMUstate",
            Call::SerializedFMUstateSize => "fmi2SerializedFMUstateSize",
            Call::SerializeFMUstate => "fmi2SerializeFMUstate",
            Call::DeSerializeFMUstate => "fmi2DeSerializeFMUstate",
            Call::GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            Call::SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            Call::GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            Call::DoStep => "fmi2DoStep",
            Call::CancelStep => "fmi2CancelStep",
            Call::GetStatus => "fmi2GetStatus",
            Call::GetRealStatus => "fmi2GetRealStatus",
            Call::GetIntegerStatus => "fmi2GetIntegerStatus",
            Call::GetBooleanStatus => "fmi2GetBooleanStatus",
            Call::GetStringStatus => "fmi2GetStringStatus",
        }
    }

    /// Whether the standard's table allows this call in `phase`.
    pub fn allowed_in(self, phase: Phase) -> bool {
        use Phase::*;
        let ok: &[Phase] = match self {
            // Instantiate has no component; it is checked by the glue, not against a phase.
            Call::Instantiate => &[],
            Call::SetDebugLogging
            | Call::FreeInstance
            | Call::Reset
            | Call::GetFMUstate
            | Call::SetFMUstate
            | Call::FreeFMUstate
            | Call::SerializedFMUstateSize
            | Call::SerializeFMUstate
            | Call::DeSerializeFMUstate => &[
                Instantiated,
                InitializationMode,
                StepComplete,
                StepFailed,
                Terminated,
                Error,
            ],
            Call::SetupExperiment | Call::EnterInitializationMode => &[Instantiated],
            Call::ExitInitializationMode => &[InitializationMode],
            Call::Terminate => &[StepComplete, StepFailed],
            Call::GetReal
            | Call::GetInteger
            | Call::GetBoolean
            | Call::GetString
            | Call::GetDirectionalDerivative => &[
                InitializationMode,
                StepComplete,
                StepFailed,
                Terminated,
                Error,
            ],
            Call::SetReal
            | Call::SetInteger
            | Call::SetBoolean
            | Call::SetString
            | Call::SetRealInputDerivatives => &[Instantiated, InitializationMode, StepComplete],
            Call::GetRealOutputDerivatives => &[StepComplete, StepFailed, Terminated, Error],
            Call::DoStep => &[StepComplete],
            // Only legal in stepInProgress, which a synchronous slave never enters.
            Call::CancelStep => &[],
            Call::GetStatus
            | Call::GetRealStatus
            | Call::GetIntegerStatus
            | Call::GetBooleanStatus
            | Call::GetStringStatus => &[StepComplete, StepFailed, Terminated, Error],
        };
        ok.contains(&phase)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_phase_allows_only_recovery_getters_and_queries() {
        let allowed_in_error = [
            Call::SetDebugLogging,
            Call::FreeInstance,
            Call::Reset,
            Call::GetReal,
            Call::GetFMUstate,
            Call::SetFMUstate,
            Call::GetStatus,
        ];
        for c in allowed_in_error {
            assert!(c.allowed_in(Phase::Error), "{}", c.name());
        }
        for c in [
            Call::DoStep,
            Call::SetReal,
            Call::Terminate,
            Call::ExitInitializationMode,
            Call::EnterInitializationMode,
            Call::CancelStep,
        ] {
            assert!(!c.allowed_in(Phase::Error), "{}", c.name());
        }
    }

    #[test]
    fn do_step_only_in_step_complete() {
        use Phase::*;
        for p in [
            Instantiated,
            InitializationMode,
            StepFailed,
            Terminated,
            Error,
        ] {
            assert!(!Call::DoStep.allowed_in(p), "{p:?}");
        }
        assert!(Call::DoStep.allowed_in(StepComplete));
    }
}
