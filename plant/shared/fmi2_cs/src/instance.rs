//! One FMU instance (what an `fmi2Component` points to) and the safe half of every exported
//! function. Each one runs inside `Instance::call`: check the call is legal in the current phase,
//! run the model inside `catch_unwind`, map `Ok` / `Err` / panic to an fmi2Status, log, and move
//! the phase.
//!
//! Phase policy on failure (the standard lets an importer treat any fmi2Error as the end of the
//! instance; this layer is only as strict as it has to be):
//! - illegal call sequence, panic, `FmuError::Fatal`, and `FmuError::Error` from a transition
//!   (initialization, DoStep, Terminate, Reset, SetFMUstate) -> phase `Error`;
//! - `FmuError::Error` / `Discard` from a call that changes nothing when refused (Get/Set of
//!   values, SetDebugLogging, SetupExperiment, FMU-state bookkeeping, status queries, the
//!   unsupported derivative functions) -> phase unchanged;
//! - `FmuError::Discard` from DoStep -> phase `StepFailed`.
//!
//! fmi2DoStep is refused (fmi2Error, phase `Error`) unless its currentCommunicationPoint is where
//! the FMU's time is: startTime of fmi2SetupExperiment for the first step, the previous point plus
//! its step size after a step, the restored time after fmi2SetFMUstate (standard section 4.2.2);
//! a model that starts from its own state cannot honour any other point.
//!
//! Arguments arrive already converted by the glue as `Arg<T>`: `Err` carries a message about a bad
//! pointer, reported only after the call-sequence check so that an illegal call is named as such.
//! Output arrays are `MaybeUninit` because an importer may pass uninitialized memory.
#![forbid(unsafe_code)]
// The FMI constants keep their C names, also where they are matched as patterns.
#![allow(non_upper_case_globals)]

use std::any::Any;
use std::ffi::CString;
use std::mem::MaybeUninit;
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::ffi::{
    fmi2Boolean, fmi2CallbackFunctions, fmi2CoSimulation, fmi2DoStepStatus, fmi2Error, fmi2False,
    fmi2LastSuccessfulTime, fmi2ModelExchange, fmi2OK, fmi2PendingStatus, fmi2Status,
    fmi2StatusKind, fmi2String, fmi2Terminated, fmi2True, fmi2Type, fmi2Warning,
};
use crate::logger::{
    LOG_FMI_CALLS, LOG_STATUS_DISCARD, LOG_STATUS_ERROR, LOG_STATUS_FATAL, Sink, c_string, rank,
    to_fmi2,
};
use crate::sequence::Call;
use crate::snapshot::{LayerState, Snapshot, fnv1a64};
use crate::{FmuError, LogStatus, Model, Phase, ValueRef};

/// A converted C argument, or why it could not be converted.
pub(crate) type Arg<T> = Result<T, String>;

/// Why a call failed.
#[derive(Debug)]
pub(crate) enum Failure {
    Model(FmuError),
    /// A panic, already worded ("panic in model: ...").
    Panic(String),
}

impl From<FmuError> for Failure {
    fn from(e: FmuError) -> Failure {
        Failure::Model(e)
    }
}

impl Failure {
    /// Prefix the message, e.g. with "vr 7".
    fn context(self, ctx: &str) -> Failure {
        let pre = |m: String| format!("{ctx}: {m}");
        match self {
            Failure::Model(FmuError::Error(m)) => Failure::Model(FmuError::Error(pre(m))),
            Failure::Model(FmuError::Discard(m)) => Failure::Model(FmuError::Discard(pre(m))),
            Failure::Model(FmuError::Fatal(m)) => Failure::Model(FmuError::Fatal(pre(m))),
            Failure::Panic(m) => Failure::Panic(pre(m)),
        }
    }
}

fn refuse(message: impl Into<String>) -> Failure {
    Failure::Model(FmuError::Error(message.into()))
}

fn discard(message: impl Into<String>) -> Failure {
    Failure::Model(FmuError::Discard(message.into()))
}

pub(crate) fn panic_message(payload: &(dyn Any + Send)) -> String {
    let text = if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(non-string panic payload)".to_owned()
    };
    format!("panic in model: {text}")
}

/// Run one model call; a panic becomes `Failure::Panic` and never leaves this function.
fn guard<T>(f: impl FnOnce() -> Result<T, FmuError>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r.map_err(Failure::Model),
        Err(p) => Err(Failure::Panic(panic_message(&*p))),
    }
}

fn kind_name(kind: fmi2StatusKind) -> Option<&'static str> {
    match kind {
        fmi2DoStepStatus => Some("fmi2DoStepStatus"),
        fmi2PendingStatus => Some("fmi2PendingStatus"),
        fmi2LastSuccessfulTime => Some("fmi2LastSuccessfulTime"),
        fmi2Terminated => Some("fmi2Terminated"),
        _ => None,
    }
}

/// fmi2Discard for a status kind the query does not answer (standard 4.2.3), fmi2Error for an
/// integer that is no fmi2StatusKind at all.
fn wrong_kind(kind: fmi2StatusKind, answers: &str) -> Failure {
    match kind_name(kind) {
        Some(name) => discard(format!("{name} is not answered here (only {answers})")),
        None => refuse(format!("status kind must be 0..=3, was {kind}")),
    }
}

/// Where the communication point the next fmi2DoStep must start at came from (it names the rule
/// in a refusal).
#[derive(Debug, Clone, Copy, PartialEq)]
enum TimeOrigin {
    /// startTime of fmi2SetupExperiment (0 without one), after instantiation or fmi2Reset.
    Start,
    /// The end of the last successful fmi2DoStep(t, h).
    Step { t: f64, h: f64 },
    /// The time of the FMU state restored by fmi2SetFMUstate.
    Restored,
}

/// Largest accepted |currentCommunicationPoint - expected| [s]: 1e-12 of the time, thousands of
/// ulps, covers any master's rounding (`t = t0 + k*h` or `t += h`), and 1e-9 of the step keeps
/// it meaningful when the time itself is tiny; both are far below anything a gap could hide.
fn time_tolerance(expected: f64, h: f64) -> f64 {
    (1e-12 * expected.abs()).max(1e-9 * h)
}

/// The refusal of a DoStep whose `t` is not `expected` (standard section 4.2.2: the first point is
/// startTime, each next one the previous point plus its step size), or `None` when it is.
fn time_mismatch(origin: TimeOrigin, expected: f64, t: f64, h: f64) -> Option<String> {
    let tol = time_tolerance(expected, h);
    if (t - expected).abs() <= tol {
        return None;
    }
    let rule = match origin {
        TimeOrigin::Start => "the startTime of fmi2SetupExperiment, 0 without it".to_owned(),
        TimeOrigin::Step { t: t0, h: h0 } => {
            format!("the end of the previous step, {t0} + {h0}")
        }
        TimeOrigin::Restored => "the time of the FMU state restored by fmi2SetFMUstate".to_owned(),
    };
    let what = if t > expected {
        format!("it would skip {} s", t - expected)
    } else {
        format!(
            "it would repeat {} s already simulated (fmi2SetFMUstate steps back)",
            expected - t
        )
    };
    Some(format!(
        "currentCommunicationPoint must be {expected} ({rule}; tolerance {tol:.1e} s), \
         was {t}: {what}"
    ))
}

/// One FMU instance behind an `fmi2Component`.
#[derive(Debug)]
pub(crate) struct Instance<M: Model> {
    model: M,
    sink: Sink,
    layer: LayerState,
    /// Not part of a snapshot: only the refusal message needs it.
    origin: TimeOrigin,
    /// Keeps the strings handed out by fmi2GetString alive until the next fmi2GetString.
    strings: Vec<CString>,
    /// Addresses of the FMU states handed out and not yet freed: fmi2FreeInstance frees them
    /// ("frees all the allocated memory ... allocated by the functions of the FMU interface").
    pub(crate) handed_out: Vec<usize>,
}

impl<M: Model> Instance<M> {
    /// `fmi2Instantiate`: `None` (after logging why, if a logger was given) when refused.
    pub(crate) fn instantiate(
        callbacks: &fmi2CallbackFunctions,
        instance_name: Arg<&str>,
        fmu_type: fmi2Type,
        guid: Arg<&str>,
        resource_location: &str,
        logging_on: bool,
    ) -> Option<Box<Instance<M>>> {
        let shown_name = instance_name.as_deref().unwrap_or("");
        let sink = Sink::new(callbacks, shown_name, M::LOG_CATEGORIES, logging_on)?;
        let fail = |why: String| {
            sink.emit(
                LogStatus::Error,
                LOG_STATUS_ERROR,
                &format!("{}: {why}", Call::Instantiate.name()),
            );
            None
        };
        let name = match instance_name {
            Ok("") => return fail("instanceName must not be empty".into()),
            Ok(n) => n.to_owned(),
            Err(why) => return fail(format!("instanceName {why}")),
        };
        if fmu_type != fmi2CoSimulation {
            let shown = if fmu_type == fmi2ModelExchange {
                " (fmi2ModelExchange)"
            } else {
                ""
            };
            return fail(format!(
                "fmuType must be fmi2CoSimulation ({fmi2CoSimulation}), was {fmu_type}{shown}: \
                 this FMU implements Co-Simulation only"
            ));
        }
        match guid {
            Ok(g) if g == M::GUID => {}
            Ok(g) => return fail(format!("GUID mismatch: expected {}, got {g}", M::GUID)),
            Err(why) => return fail(format!("GUID {why}; expected {}", M::GUID)),
        }
        match guard(|| M::instantiate(&name, resource_location)) {
            Ok(model) => Some(Box::new(Instance {
                model,
                sink,
                layer: LayerState::new(),
                origin: TimeOrigin::Start,
                strings: Vec::new(),
                handed_out: Vec::new(),
            })),
            Err(Failure::Model(e)) => {
                let (FmuError::Error(m) | FmuError::Discard(m) | FmuError::Fatal(m)) = e;
                fail(m)
            }
            Err(Failure::Panic(m)) => fail(m),
        }
    }

    /// `fmi2FreeInstance` (legal in every phase this layer has).
    pub(crate) fn free(self) {
        let Instance { model, sink, .. } = self;
        if sink.declared_and_on(LOG_FMI_CALLS) {
            sink.emit(LogStatus::Ok, LOG_FMI_CALLS, Call::FreeInstance.name());
        }
        if let Err(p) = catch_unwind(AssertUnwindSafe(move || drop(model))) {
            sink.emit(
                LogStatus::Error,
                LOG_STATUS_ERROR,
                &format!("fmi2FreeInstance: {}", panic_message(&*p)),
            );
        }
    }

    pub(crate) fn phase(&self) -> Phase {
        self.layer.phase
    }

    /// The frame of every call with a component.
    fn call(
        &mut self,
        call: Call,
        body: impl FnOnce(&mut Self) -> Result<(), Failure>,
    ) -> fmi2Status {
        self.call_traced(call, || call.name().to_owned(), body)
    }

    /// `call` with a custom line for the opt-in call trace (formatted only when traced).
    fn call_traced(
        &mut self,
        call: Call,
        trace: impl FnOnce() -> String,
        body: impl FnOnce(&mut Self) -> Result<(), Failure>,
    ) -> fmi2Status {
        if !call.allowed_in(self.layer.phase) {
            return self.illegal(call);
        }
        self.sink.begin_call();
        if self.sink.declared_and_on(LOG_FMI_CALLS) {
            self.sink.emit(LogStatus::Ok, LOG_FMI_CALLS, &trace());
        }
        let outcome = match catch_unwind(AssertUnwindSafe(|| body(self))) {
            Ok(r) => r,
            Err(p) => Err(Failure::Panic(panic_message(&*p))),
        };
        match outcome {
            Ok(()) if rank(self.sink.worst()) >= rank(LogStatus::Warning) => fmi2Warning,
            Ok(()) => fmi2OK,
            Err(f) => self.fail(call, f),
        }
    }

    fn illegal(&mut self, call: Call) -> fmi2Status {
        let why = if call == Call::CancelStep {
            " (fmi2DoStep is synchronous and never returns fmi2Pending, so nothing can be canceled)"
        } else {
            ""
        };
        self.sink.emit(
            LogStatus::Error,
            LOG_STATUS_ERROR,
            &format!(
                "Illegal call sequence: {} is not allowed in phase {:?}{why}",
                call.name(),
                self.layer.phase
            ),
        );
        self.layer.phase = Phase::Error;
        fmi2Error
    }

    fn fail(&mut self, call: Call, failure: Failure) -> fmi2Status {
        let transition = matches!(
            call,
            Call::EnterInitializationMode
                | Call::ExitInitializationMode
                | Call::DoStep
                | Call::Terminate
                | Call::Reset
                | Call::SetFMUstate
        );
        let (status, message, to_error) = match failure {
            Failure::Panic(m) => (LogStatus::Error, m, true),
            Failure::Model(FmuError::Fatal(m)) => (LogStatus::Fatal, m, true),
            Failure::Model(FmuError::Error(m)) => (LogStatus::Error, m, transition),
            Failure::Model(FmuError::Discard(m)) => {
                if call == Call::DoStep {
                    self.layer.phase = Phase::StepFailed;
                }
                (LogStatus::Discard, m, false)
            }
        };
        let category = match status {
            LogStatus::Fatal => LOG_STATUS_FATAL,
            LogStatus::Discard => LOG_STATUS_DISCARD,
            _ => LOG_STATUS_ERROR,
        };
        self.sink
            .emit(status, category, &format!("{}: {message}", call.name()));
        if to_error {
            self.layer.phase = Phase::Error;
        }
        to_fmi2(status)
    }

    pub(crate) fn set_debug_logging(&mut self, on: bool, categories: Arg<Vec<&str>>) -> fmi2Status {
        self.call(Call::SetDebugLogging, |me| {
            let categories = categories.map_err(refuse)?;
            me.sink.set_debug_logging(on, &categories).map_err(refuse)
        })
    }

    pub(crate) fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> fmi2Status {
        self.call(Call::SetupExperiment, |me| {
            if !start_time.is_finite() {
                return Err(refuse(format!(
                    "startTime must be finite, was {start_time}"
                )));
            }
            if let Some(stop) = stop_time
                && (stop.is_nan() || stop < start_time)
            {
                return Err(refuse(format!(
                    "stopTime must be >= startTime ({start_time}), was {stop}"
                )));
            }
            guard(|| me.model.setup_experiment(start_time, stop_time, tolerance))?;
            me.layer.start_time = start_time;
            me.layer.stop_time = stop_time;
            me.layer.last_successful_time = start_time;
            me.origin = TimeOrigin::Start;
            Ok(())
        })
    }

    pub(crate) fn enter_initialization_mode(&mut self) -> fmi2Status {
        self.call(Call::EnterInitializationMode, |me| {
            guard(|| me.model.enter_initialization(&mut me.sink))?;
            me.layer.phase = Phase::InitializationMode;
            Ok(())
        })
    }

    pub(crate) fn exit_initialization_mode(&mut self) -> fmi2Status {
        self.call(Call::ExitInitializationMode, |me| {
            guard(|| me.model.exit_initialization(&mut me.sink))?;
            me.layer.phase = Phase::StepComplete;
            Ok(())
        })
    }

    pub(crate) fn terminate(&mut self) -> fmi2Status {
        self.call(Call::Terminate, |me| {
            guard(|| me.model.terminate())?;
            me.layer.phase = Phase::Terminated;
            Ok(())
        })
    }

    pub(crate) fn reset(&mut self) -> fmi2Status {
        self.call(Call::Reset, |me| {
            guard(|| me.model.reset())?;
            me.layer = LayerState::new();
            me.origin = TimeOrigin::Start;
            me.strings.clear();
            Ok(())
        })
    }

    fn get_values<T>(
        &mut self,
        call: Call,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&mut [MaybeUninit<T>]>,
        get: impl Fn(&M, ValueRef) -> Result<T, FmuError>,
    ) -> fmi2Status {
        self.call(call, |me| {
            let vrs = vrs.map_err(refuse)?;
            let values = values.map_err(refuse)?;
            for (vr, out) in vrs.iter().zip(values.iter_mut()) {
                out.write(
                    guard(|| get(&me.model, *vr)).map_err(|f| f.context(&format!("vr {vr}")))?,
                );
            }
            Ok(())
        })
    }

    fn set_values<T>(
        &mut self,
        call: Call,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&[T]>,
        set: impl Fn(&mut M, ValueRef, &T, Phase) -> Result<(), FmuError>,
    ) -> fmi2Status {
        self.call(call, |me| {
            let vrs = vrs.map_err(refuse)?;
            let values = values.map_err(refuse)?;
            let phase = me.layer.phase;
            for (vr, v) in vrs.iter().zip(values.iter()) {
                guard(|| set(&mut me.model, *vr, v, phase))
                    .map_err(|f| f.context(&format!("vr {vr}")))?;
            }
            Ok(())
        })
    }

    pub(crate) fn get_real(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&mut [MaybeUninit<f64>]>,
    ) -> fmi2Status {
        self.get_values(Call::GetReal, vrs, values, |m, vr| m.get_real(vr))
    }

    pub(crate) fn get_integer(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&mut [MaybeUninit<i32>]>,
    ) -> fmi2Status {
        self.get_values(Call::GetInteger, vrs, values, |m, vr| m.get_integer(vr))
    }

    pub(crate) fn get_boolean(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&mut [MaybeUninit<fmi2Boolean>]>,
    ) -> fmi2Status {
        self.get_values(Call::GetBoolean, vrs, values, |m, vr| {
            m.get_boolean(vr)
                .map(|b| if b { fmi2True } else { fmi2False })
        })
    }

    /// The returned pointers stay valid until the next fmi2GetString on this instance (or
    /// fmi2Reset / fmi2FreeInstance), which is longer than the standard requires.
    pub(crate) fn get_string(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&mut [MaybeUninit<fmi2String>]>,
    ) -> fmi2Status {
        self.call(Call::GetString, |me| {
            let vrs = vrs.map_err(refuse)?;
            let values = values.map_err(refuse)?;
            me.strings.clear();
            for (vr, out) in vrs.iter().zip(values.iter_mut()) {
                let s = guard(|| me.model.get_string(*vr).map(c_string))
                    .map_err(|f| f.context(&format!("vr {vr}")))?;
                out.write(s.as_ptr());
                // Moving the CString moves only its handle; the bytes `out` points to stay put.
                me.strings.push(s);
            }
            Ok(())
        })
    }

    pub(crate) fn set_real(&mut self, vrs: Arg<&[ValueRef]>, values: Arg<&[f64]>) -> fmi2Status {
        self.set_values(Call::SetReal, vrs, values, |m, vr, v, p| {
            m.set_real(vr, *v, p)
        })
    }

    pub(crate) fn set_integer(&mut self, vrs: Arg<&[ValueRef]>, values: Arg<&[i32]>) -> fmi2Status {
        self.set_values(Call::SetInteger, vrs, values, |m, vr, v, p| {
            m.set_integer(vr, *v, p)
        })
    }

    /// Any nonzero fmi2Boolean counts as true, as in C.
    pub(crate) fn set_boolean(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&[fmi2Boolean]>,
    ) -> fmi2Status {
        self.set_values(Call::SetBoolean, vrs, values, |m, vr, v, p| {
            m.set_boolean(vr, *v != fmi2False, p)
        })
    }

    /// Each value was converted by the glue; a NULL or non-UTF-8 entry is refused with its vr.
    pub(crate) fn set_string(
        &mut self,
        vrs: Arg<&[ValueRef]>,
        values: Arg<&[Arg<&str>]>,
    ) -> fmi2Status {
        self.set_values(Call::SetString, vrs, values, |m, vr, v, p| {
            let s = v
                .as_deref()
                .map_err(|why| FmuError::Error(format!("value {why}")))?;
            m.set_string(vr, s, p)
        })
    }

    fn own_snapshot<'s>(&self, state: Option<&'s Snapshot>) -> Result<&'s Snapshot, Failure> {
        let snap = state.ok_or_else(|| refuse("FMUstate is NULL"))?;
        if snap.guid_hash != fnv1a64(M::GUID.as_bytes()) {
            return Err(refuse("FMUstate was not made by this FMU"));
        }
        Ok(snap)
    }

    /// `slot` is `*FMUstate`: an existing snapshot is overwritten in place (its pointer kept).
    pub(crate) fn get_fmu_state(&mut self, slot: Arg<&mut Option<Box<Snapshot>>>) -> fmi2Status {
        self.call(Call::GetFMUstate, |me| {
            let slot = slot.map_err(refuse)?;
            let model = guard(|| Ok(me.model.save_state()))?;
            let snap = Snapshot {
                guid_hash: fnv1a64(M::GUID.as_bytes()),
                model,
                layer: me.layer,
            };
            match slot {
                Some(existing) => **existing = snap,
                None => *slot = Some(Box::new(snap)),
            }
            Ok(())
        })
    }

    pub(crate) fn set_fmu_state(&mut self, state: Option<&Snapshot>) -> fmi2Status {
        self.call(Call::SetFMUstate, |me| {
            let snap = me.own_snapshot(state)?;
            guard(|| me.model.restore_state(&snap.model))?;
            me.layer = snap.layer;
            me.origin = TimeOrigin::Restored;
            Ok(())
        })
    }

    /// Drops the snapshot in `slot` (the glue then writes NULL back to `*FMUstate`).
    pub(crate) fn free_fmu_state(&mut self, slot: Arg<&mut Option<Box<Snapshot>>>) -> fmi2Status {
        self.call(Call::FreeFMUstate, |_| {
            *slot.map_err(refuse)? = None;
            Ok(())
        })
    }

    pub(crate) fn serialized_fmu_state_size(
        &mut self,
        state: Option<&Snapshot>,
        size: Arg<&mut MaybeUninit<usize>>,
    ) -> fmi2Status {
        self.call(Call::SerializedFMUstateSize, |me| {
            let size = size.map_err(refuse)?;
            size.write(me.own_snapshot(state)?.serialize(M::GUID).len());
            Ok(())
        })
    }

    pub(crate) fn serialize_fmu_state(
        &mut self,
        state: Option<&Snapshot>,
        buffer: Arg<&mut [MaybeUninit<u8>]>,
    ) -> fmi2Status {
        self.call(Call::SerializeFMUstate, |me| {
            let bytes = me.own_snapshot(state)?.serialize(M::GUID);
            let buffer = buffer.map_err(refuse)?;
            if buffer.len() < bytes.len() {
                return Err(refuse(format!(
                    "size must be >= {} (fmi2SerializedFMUstateSize), was {}",
                    bytes.len(),
                    buffer.len()
                )));
            }
            for (out, b) in buffer.iter_mut().zip(&bytes) {
                out.write(*b);
            }
            Ok(())
        })
    }

    pub(crate) fn de_serialize_fmu_state(
        &mut self,
        bytes: Arg<&[u8]>,
        slot: Arg<&mut Option<Box<Snapshot>>>,
    ) -> fmi2Status {
        self.call(Call::DeSerializeFMUstate, |_| {
            let bytes = bytes.map_err(refuse)?;
            let slot = slot.map_err(refuse)?;
            let snap = Snapshot::deserialize(bytes, M::GUID)?;
            match slot {
                Some(existing) => **existing = snap,
                None => *slot = Some(Box::new(snap)),
            }
            Ok(())
        })
    }

    /// The three derivative functions: the model description declares the capabilities false.
    pub(crate) fn unsupported(&mut self, call: Call, capability: &str) -> fmi2Status {
        self.call(call, |_| {
            Err(refuse(format!("not supported ({capability})")))
        })
    }

    /// Called for fmi2DoStep; `no_set_prior` (noSetFMUStatePriorToCurrentPoint) changes nothing.
    pub(crate) fn do_step(&mut self, t: f64, h: f64, _no_set_prior: bool) -> fmi2Status {
        let legal = Call::DoStep.allowed_in(self.layer.phase);
        let trace =
            || format!("fmi2DoStep(currentCommunicationPoint={t}, communicationStepSize={h})");
        let status = self.call_traced(Call::DoStep, trace, |me| {
            if !t.is_finite() {
                return Err(refuse(format!(
                    "currentCommunicationPoint must be finite, was {t}"
                )));
            }
            if !(h.is_finite() && h >= 0.0) {
                return Err(refuse(format!(
                    "communicationStepSize must be finite and >= 0, was {h}"
                )));
            }
            if let Some(why) = time_mismatch(me.origin, me.layer.last_successful_time, t, h) {
                return Err(refuse(why));
            }
            guard(|| me.model.do_step(t, h, &mut me.sink))?;
            me.layer.last_successful_time = t + h;
            me.origin = TimeOrigin::Step { t, h };
            Ok(())
        });
        if legal {
            self.layer.last_step_status = status;
        }
        status
    }

    pub(crate) fn cancel_step(&mut self) -> fmi2Status {
        // Always illegal: see `Call::allowed_in`.
        self.call(Call::CancelStep, |_| Ok(()))
    }

    pub(crate) fn get_status(
        &mut self,
        kind: fmi2StatusKind,
        value: Arg<&mut MaybeUninit<fmi2Status>>,
    ) -> fmi2Status {
        self.call(Call::GetStatus, |me| {
            let value = value.map_err(refuse)?;
            match kind {
                fmi2DoStepStatus => {
                    value.write(me.layer.last_step_status);
                    Ok(())
                }
                _ => Err(wrong_kind(kind, "fmi2DoStepStatus")),
            }
        })
    }

    pub(crate) fn get_real_status(
        &mut self,
        kind: fmi2StatusKind,
        value: Arg<&mut MaybeUninit<f64>>,
    ) -> fmi2Status {
        self.call(Call::GetRealStatus, |me| {
            let value = value.map_err(refuse)?;
            match kind {
                fmi2LastSuccessfulTime => {
                    value.write(me.layer.last_successful_time);
                    Ok(())
                }
                _ => Err(wrong_kind(kind, "fmi2LastSuccessfulTime")),
            }
        })
    }

    pub(crate) fn get_integer_status(
        &mut self,
        kind: fmi2StatusKind,
        value: Arg<&mut MaybeUninit<i32>>,
    ) -> fmi2Status {
        self.call(Call::GetIntegerStatus, |_| {
            value.map_err(refuse)?;
            Err(wrong_kind(kind, "none: FMI 2.0 defines no Integer status"))
        })
    }

    pub(crate) fn get_boolean_status(
        &mut self,
        kind: fmi2StatusKind,
        value: Arg<&mut MaybeUninit<fmi2Boolean>>,
    ) -> fmi2Status {
        self.call(Call::GetBooleanStatus, |_| {
            let value = value.map_err(refuse)?;
            match kind {
                // The slave never asks to end the simulation early.
                fmi2Terminated => {
                    value.write(fmi2False);
                    Ok(())
                }
                _ => Err(wrong_kind(kind, "fmi2Terminated")),
            }
        })
    }

    /// fmi2PendingStatus: "" with fmi2Discard, since no step is ever pending.
    pub(crate) fn get_string_status(
        &mut self,
        kind: fmi2StatusKind,
        value: Arg<&mut MaybeUninit<fmi2String>>,
    ) -> fmi2Status {
        self.call(Call::GetStringStatus, |_| {
            let value = value.map_err(refuse)?;
            value.write(c"".as_ptr());
            match kind {
                fmi2PendingStatus => Err(discard(
                    "fmi2PendingStatus: no step is pending (fmi2DoStep is synchronous)",
                )),
                _ => Err(wrong_kind(kind, "fmi2PendingStatus")),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_tolerance_covers_rounding_and_no_gap() {
        // A master computing t = t0 + k*h passes points a few ulps from the previous point plus h.
        for (t0, h) in [(0.0, 0.1), (0.0, 1e-3), (1234.5, 0.1), (-5.0, 1.0 / 3.0)] {
            for k in 1..=100_000 {
                let prev = t0 + (k - 1) as f64 * h;
                let master = t0 + k as f64 * h;
                let expected = prev + h;
                assert!(
                    (master - expected).abs() <= time_tolerance(expected, h),
                    "t0 {t0} h {h} k {k}"
                );
            }
        }
        // A hundredth of a step is a mismatch at any time scale the FMUs run on.
        for t in [0.0, 1.0, 3600.0, 1e6] {
            assert!(time_tolerance(t, 0.1) < 1e-3, "t {t}");
        }
        assert_eq!(time_tolerance(0.0, 0.0), 0.0);
    }

    #[test]
    fn time_mismatch_names_expected_given_and_rule() {
        assert_eq!(time_mismatch(TimeOrigin::Start, 0.0, 0.0, 0.1), None);
        let gap = time_mismatch(TimeOrigin::Step { t: 0.2, h: 0.1 }, 0.2 + 0.1, 0.5, 0.1).unwrap();
        let want = "currentCommunicationPoint must be 0.30000000000000004 \
                    (the end of the previous step, 0.2 + 0.1;";
        assert!(gap.starts_with(want), "{gap}");
        assert!(gap.contains("was 0.5: it would skip"), "{gap}");
        let back = time_mismatch(TimeOrigin::Restored, 1.0, 0.9, 0.1).unwrap();
        assert!(
            back.contains("restored by fmi2SetFMUstate")
                && back.contains("was 0.9: it would repeat"),
            "{back}"
        );
    }
}
