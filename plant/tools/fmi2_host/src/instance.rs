//! One Co-Simulation instance of a loaded FMU: the safe face of every FMI 2.0 call the host makes.
//! Each method maps the returned status: OK and Warning succeed (a warning is recorded with the log
//! lines of that call), anything else is `FmiError::Call` with the status and those lines. Dropping
//! the instance frees its FMU states and the instance itself (not after fmi2Fatal, when the
//! standard allows no further call).

use core::ffi::c_void;
use std::ffi::{CStr, CString};
use std::sync::Arc;

use crate::description::{ModelDescription, Value, VarType, Variable};
use crate::error::{CallWarning, FmiError, LogLine, Status};
use crate::ffi::{
    self, HostEnv, arm_nmpc_fmi2_host_logger, fmi2CallbackFunctions, fmi2CoSimulation,
    fmi2Component, fmi2FMUstate, fmi2False, fmi2Status, fmi2String, fmi2True,
};
use crate::fmu::Loaded;
use crate::library::Functions;
use crate::logger::LogBook;

/// How to instantiate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InstanceOptions {
    /// `visible` argument of fmi2Instantiate.
    pub visible: bool,
    /// `loggingOn` argument of fmi2Instantiate (debug logging; errors are logged regardless by
    /// this project's FMUs).
    pub logging_on: bool,
    /// Also print every log line to stderr as it arrives.
    pub echo_log: bool,
}

/// An FMU state snapshot taken from one instance (fmi2GetFMUstate or fmi2DeSerializeFMUstate).
/// The instance frees any it still holds when dropped; [`Instance::free_fmu_state`] frees earlier.
#[derive(Debug)]
pub struct FmuState {
    ptr: fmi2FMUstate,
}

/// A live fmi2Component.
#[derive(Debug)]
pub struct Instance {
    component: fmi2Component,
    name: String,
    warnings: Vec<CallWarning>,
    states: Vec<fmi2FMUstate>,
    fatal: bool,
    // The FMU keeps pointers into these three boxes until fmi2FreeInstance, which `drop` calls
    // before the fields are dropped.
    log: Box<LogBook>,
    _env: Box<HostEnv>,
    _callbacks: Box<fmi2CallbackFunctions>,
    fmu: Arc<Loaded>,
}

fn bool_to_fmi(b: bool) -> ffi::fmi2Boolean {
    if b { fmi2True } else { fmi2False }
}

fn invalid(message: String) -> FmiError {
    FmiError::InvalidArgument { message }
}

fn c_string(what: &str, s: &str) -> Result<CString, FmiError> {
    CString::new(s).map_err(|_| invalid(format!("{what} must not contain NUL, was {s:?}")))
}

fn same_len(function: &str, vrs: usize, values: usize) -> Result<(), FmiError> {
    if vrs == values {
        Ok(())
    } else {
        Err(invalid(format!(
            "{function}: {vrs} value references but {values} values"
        )))
    }
}

/// `value` converted to the type of `var`: Integer widens to Real, an integral Real narrows to
/// Integer/Enumeration; other mixes are refused naming the variable.
fn coerce(var: &Variable, value: Value) -> Result<Value, FmiError> {
    let mismatch = |v: &Value| {
        invalid(format!(
            "{} is {}, cannot set it to {v}",
            var.name, var.var_type
        ))
    };
    Ok(match (var.var_type, value) {
        (VarType::Real, Value::Real(v)) => Value::Real(v),
        (VarType::Real, Value::Integer(v)) => Value::Real(f64::from(v)),
        (VarType::Integer | VarType::Enumeration, Value::Integer(v)) => Value::Integer(v),
        (VarType::Integer | VarType::Enumeration, Value::Real(v))
            if v.fract() == 0.0 && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) =>
        {
            Value::Integer(v as i32)
        }
        (VarType::Boolean, Value::Boolean(v)) => Value::Boolean(v),
        (VarType::String, Value::String(v)) => Value::String(v),
        (_, v) => return Err(mismatch(&v)),
    })
}

impl Instance {
    pub(crate) fn new(
        fmu: Arc<Loaded>,
        name: &str,
        options: InstanceOptions,
    ) -> Result<Instance, FmiError> {
        let name_c = c_string("instance name", name)?;
        let log = Box::new(LogBook::new(options.echo_log));
        let mut env = Box::new(log.env());
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(arm_nmpc_fmi2_host_logger),
            allocateMemory: Some(ffi::calloc),
            freeMemory: Some(ffi::free),
            stepFinished: None,
            componentEnvironment: (&mut *env as *mut HostEnv).cast::<c_void>(),
        });
        // SAFETY: all strings are NUL-terminated and outlive the call; `callbacks`, the
        // environment and the log book it points to are boxed and owned by the returned instance,
        // so they stay valid until after fmi2FreeInstance.
        let component = unsafe {
            (fmu.library.functions.instantiate)(
                name_c.as_ptr(),
                fmi2CoSimulation,
                fmu.guid.as_ptr(),
                fmu.resource_uri.as_ptr(),
                &*callbacks,
                bool_to_fmi(options.visible),
                bool_to_fmi(options.logging_on),
            )
        };
        if component.is_null() {
            return Err(FmiError::Instantiate {
                instance: name.to_owned(),
                log: log.take(),
            });
        }
        Ok(Instance {
            component,
            name: name.to_owned(),
            warnings: Vec::new(),
            states: Vec::new(),
            fatal: false,
            log,
            _env: env,
            _callbacks: callbacks,
            fmu,
        })
    }

    /// Run one FMI call and map its status.
    fn call(
        &mut self,
        function: &'static str,
        f: impl FnOnce(&Functions, fmi2Component) -> fmi2Status,
    ) -> Result<(), FmiError> {
        if self.fatal {
            return Err(invalid(format!(
                "{function} on {:?}: the instance returned fmi2Fatal earlier and accepts no call",
                self.name
            )));
        }
        let mark = self.log.len();
        let status = Status::from_raw(f(&self.fmu.library.functions, self.component));
        match status {
            Status::Ok => Ok(()),
            Status::Warning => {
                self.warnings.push(CallWarning {
                    function,
                    log: self.log.since(mark),
                });
                Ok(())
            }
            _ => {
                if status == Status::Fatal {
                    self.fatal = true;
                }
                Err(FmiError::Call {
                    function,
                    instance: self.name.clone(),
                    status,
                    log: self.log.since(mark),
                })
            }
        }
    }

    /// The instance name given at instantiation.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The model description of the FMU this instance belongs to.
    pub fn description(&self) -> &ModelDescription {
        &self.fmu.description
    }

    /// Every log line received so far (kept until [`Instance::take_log`]).
    pub fn log(&self) -> Vec<LogLine> {
        self.log.since(0)
    }

    /// Remove and return the log lines received so far.
    pub fn take_log(&mut self) -> Vec<LogLine> {
        self.log.take()
    }

    /// The calls that returned fmi2Warning, oldest first.
    pub fn warnings(&self) -> &[CallWarning] {
        &self.warnings
    }

    /// `fmi2SetDebugLogging`.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Result<(), FmiError> {
        let owned = categories
            .iter()
            .map(|c| c_string("log category", c))
            .collect::<Result<Vec<_>, _>>()?;
        let ptrs: Vec<fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: `ptrs` holds `ptrs.len()` NUL-terminated strings alive for the call.
        self.call("fmi2SetDebugLogging", |f, c| unsafe {
            (f.set_debug_logging)(c, bool_to_fmi(on), ptrs.len(), ptrs.as_ptr())
        })
    }

    /// `fmi2SetupExperiment(tolerance, startTime, stopTime)`; `None` = not defined.
    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> Result<(), FmiError> {
        // SAFETY: plain values only.
        self.call("fmi2SetupExperiment", |f, c| unsafe {
            (f.setup_experiment)(
                c,
                bool_to_fmi(tolerance.is_some()),
                tolerance.unwrap_or(0.0),
                start_time,
                bool_to_fmi(stop_time.is_some()),
                stop_time.unwrap_or(0.0),
            )
        })
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization_mode(&mut self) -> Result<(), FmiError> {
        // SAFETY: component only.
        self.call("fmi2EnterInitializationMode", |f, c| unsafe {
            (f.enter_initialization_mode)(c)
        })
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization_mode(&mut self) -> Result<(), FmiError> {
        // SAFETY: component only.
        self.call("fmi2ExitInitializationMode", |f, c| unsafe {
            (f.exit_initialization_mode)(c)
        })
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) -> Result<(), FmiError> {
        // SAFETY: component only.
        self.call("fmi2Terminate", |f, c| unsafe { (f.terminate)(c) })
    }

    /// `fmi2Reset`.
    pub fn reset(&mut self) -> Result<(), FmiError> {
        // SAFETY: component only.
        self.call("fmi2Reset", |f, c| unsafe { (f.reset)(c) })
    }

    /// `fmi2DoStep(currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint)`.
    pub fn do_step(
        &mut self,
        current_time: f64,
        step_size: f64,
        no_set_fmu_state_prior: bool,
    ) -> Result<(), FmiError> {
        // SAFETY: plain values only.
        self.call("fmi2DoStep", |f, c| unsafe {
            (f.do_step)(
                c,
                current_time,
                step_size,
                bool_to_fmi(no_set_fmu_state_prior),
            )
        })
    }

    /// `fmi2GetRealStatus(fmi2LastSuccessfulTime)`.
    pub fn last_successful_time(&mut self) -> Result<f64, FmiError> {
        let mut t = f64::NAN;
        // SAFETY: `t` is a valid out pointer for the call.
        self.call("fmi2GetRealStatus", |f, c| unsafe {
            (f.get_real_status)(c, 2, &mut t)
        })?;
        Ok(t)
    }

    /// `fmi2GetReal` into `values` (same length as `vrs`).
    pub fn get_real(&mut self, vrs: &[u32], values: &mut [f64]) -> Result<(), FmiError> {
        same_len("fmi2GetReal", vrs.len(), values.len())?;
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2GetReal", |f, c| unsafe {
            (f.get_real)(c, vrs.as_ptr(), vrs.len(), values.as_mut_ptr())
        })
    }

    /// `fmi2GetInteger` into `values`.
    pub fn get_integer(&mut self, vrs: &[u32], values: &mut [i32]) -> Result<(), FmiError> {
        same_len("fmi2GetInteger", vrs.len(), values.len())?;
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2GetInteger", |f, c| unsafe {
            (f.get_integer)(c, vrs.as_ptr(), vrs.len(), values.as_mut_ptr())
        })
    }

    /// `fmi2GetBoolean` into `values`.
    pub fn get_boolean(&mut self, vrs: &[u32], values: &mut [bool]) -> Result<(), FmiError> {
        same_len("fmi2GetBoolean", vrs.len(), values.len())?;
        let mut raw = vec![fmi2False; vrs.len()];
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2GetBoolean", |f, c| unsafe {
            (f.get_boolean)(c, vrs.as_ptr(), vrs.len(), raw.as_mut_ptr())
        })?;
        for (v, r) in values.iter_mut().zip(raw) {
            *v = r != fmi2False;
        }
        Ok(())
    }

    /// `fmi2GetString`, copied out before the FMU may reuse its buffers.
    pub fn get_string(&mut self, vrs: &[u32]) -> Result<Vec<String>, FmiError> {
        let mut raw: Vec<fmi2String> = vec![core::ptr::null(); vrs.len()];
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2GetString", |f, c| unsafe {
            (f.get_string)(c, vrs.as_ptr(), vrs.len(), raw.as_mut_ptr())
        })?;
        Ok(raw
            .into_iter()
            .map(|p| {
                if p.is_null() {
                    String::new()
                } else {
                    // SAFETY: on success the FMU filled NUL-terminated strings, valid until its
                    // next call; they are copied here.
                    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
                }
            })
            .collect())
    }

    /// `fmi2SetReal`.
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), FmiError> {
        same_len("fmi2SetReal", vrs.len(), values.len())?;
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2SetReal", |f, c| unsafe {
            (f.set_real)(c, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    /// `fmi2SetInteger`.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), FmiError> {
        same_len("fmi2SetInteger", vrs.len(), values.len())?;
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2SetInteger", |f, c| unsafe {
            (f.set_integer)(c, vrs.as_ptr(), vrs.len(), values.as_ptr())
        })
    }

    /// `fmi2SetBoolean`.
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), FmiError> {
        same_len("fmi2SetBoolean", vrs.len(), values.len())?;
        let raw: Vec<ffi::fmi2Boolean> = values.iter().map(|&b| bool_to_fmi(b)).collect();
        // SAFETY: both buffers hold vrs.len() elements.
        self.call("fmi2SetBoolean", |f, c| unsafe {
            (f.set_boolean)(c, vrs.as_ptr(), vrs.len(), raw.as_ptr())
        })
    }

    /// `fmi2SetString`.
    pub fn set_string(&mut self, vrs: &[u32], values: &[&str]) -> Result<(), FmiError> {
        same_len("fmi2SetString", vrs.len(), values.len())?;
        let owned = values
            .iter()
            .map(|s| c_string("String value", s))
            .collect::<Result<Vec<_>, _>>()?;
        let ptrs: Vec<fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: both buffers hold vrs.len() elements; the strings outlive the call.
        self.call("fmi2SetString", |f, c| unsafe {
            (f.set_string)(c, vrs.as_ptr(), vrs.len(), ptrs.as_ptr())
        })
    }

    /// The variable called `name` (a copy, so the instance can be borrowed mutably after).
    pub fn variable(&self, name: &str) -> Result<Variable, FmiError> {
        self.fmu.description.variable(name).cloned()
    }

    /// Read one variable by name, with the type the model description gives it.
    pub fn get(&mut self, name: &str) -> Result<Value, FmiError> {
        let var = self.variable(name)?;
        self.get_variable(&var)
    }

    /// Read one variable.
    pub fn get_variable(&mut self, var: &Variable) -> Result<Value, FmiError> {
        let vr = [var.value_reference];
        Ok(match var.var_type {
            VarType::Real => {
                let mut v = [0.0];
                self.get_real(&vr, &mut v)?;
                Value::Real(v[0])
            }
            VarType::Integer | VarType::Enumeration => {
                let mut v = [0];
                self.get_integer(&vr, &mut v)?;
                Value::Integer(v[0])
            }
            VarType::Boolean => {
                let mut v = [false];
                self.get_boolean(&vr, &mut v)?;
                Value::Boolean(v[0])
            }
            VarType::String => Value::String(self.get_string(&vr)?.remove(0)),
        })
    }

    /// Read a Real variable by name.
    pub fn get_real_by_name(&mut self, name: &str) -> Result<f64, FmiError> {
        match self.get(name)? {
            Value::Real(v) => Ok(v),
            other => Err(invalid(format!("{name} is not Real (read {other})"))),
        }
    }

    /// Write one variable by name. Integer values widen to Real variables and integral Real values
    /// narrow to Integer ones; other type mixes are refused naming the variable.
    pub fn set(&mut self, name: &str, value: impl Into<Value>) -> Result<(), FmiError> {
        let var = self.variable(name)?;
        self.set_variable(&var, value.into())
    }

    /// Write one variable.
    pub fn set_variable(&mut self, var: &Variable, value: Value) -> Result<(), FmiError> {
        let vr = [var.value_reference];
        match coerce(var, value)? {
            Value::Real(v) => self.set_real(&vr, &[v]),
            Value::Integer(v) => self.set_integer(&vr, &[v]),
            Value::Boolean(v) => self.set_boolean(&vr, &[v]),
            Value::String(v) => self.set_string(&vr, &[v.as_str()]),
        }
    }

    /// The value references of `names`, in order, for repeated typed get/set.
    pub fn value_references(&self, names: &[&str]) -> Result<Vec<u32>, FmiError> {
        names
            .iter()
            .map(|n| self.fmu.description.variable(n).map(|v| v.value_reference))
            .collect()
    }

    /// `fmi2GetFMUstate`: a new snapshot of this instance.
    pub fn get_fmu_state(&mut self) -> Result<FmuState, FmiError> {
        let mut ptr: fmi2FMUstate = core::ptr::null_mut();
        // SAFETY: a NULL state asks the FMU to allocate a new one into `ptr`.
        self.call("fmi2GetFMUstate", |f, c| unsafe {
            (f.get_fmu_state)(c, &mut ptr)
        })?;
        self.states.push(ptr);
        Ok(FmuState { ptr })
    }

    fn owned(&self, state: &FmuState) -> Result<(), FmiError> {
        if self.states.contains(&state.ptr) {
            Ok(())
        } else {
            Err(invalid(format!(
                "the FMU state was not taken from instance {:?}",
                self.name
            )))
        }
    }

    /// `fmi2SetFMUstate`: roll this instance back to `state`.
    pub fn set_fmu_state(&mut self, state: &FmuState) -> Result<(), FmiError> {
        self.owned(state)?;
        let ptr = state.ptr;
        // SAFETY: `ptr` came from this instance and has not been freed (checked above).
        self.call("fmi2SetFMUstate", |f, c| unsafe {
            (f.set_fmu_state)(c, ptr)
        })
    }

    /// `fmi2FreeFMUstate`.
    pub fn free_fmu_state(&mut self, state: FmuState) -> Result<(), FmiError> {
        self.owned(&state)?;
        self.states.retain(|p| *p != state.ptr);
        let mut ptr = state.ptr;
        // SAFETY: `ptr` came from this instance and is freed exactly once (removed from `states`).
        self.call("fmi2FreeFMUstate", |f, c| unsafe {
            (f.free_fmu_state)(c, &mut ptr)
        })
    }

    /// `fmi2SerializedFMUstateSize` + `fmi2SerializeFMUstate`.
    pub fn serialize_fmu_state(&mut self, state: &FmuState) -> Result<Vec<u8>, FmiError> {
        self.owned(state)?;
        let ptr = state.ptr;
        let mut size = 0usize;
        // SAFETY: `ptr` is a live state of this instance; `size` is a valid out pointer.
        self.call("fmi2SerializedFMUstateSize", |f, c| unsafe {
            (f.serialized_fmu_state_size)(c, ptr, &mut size)
        })?;
        let mut bytes = vec![0u8; size];
        // SAFETY: `bytes` holds exactly `size` bytes, as the FMU asked for.
        self.call("fmi2SerializeFMUstate", |f, c| unsafe {
            (f.serialize_fmu_state)(c, ptr, bytes.as_mut_ptr().cast(), size)
        })?;
        Ok(bytes)
    }

    /// `fmi2DeSerializeFMUstate`: a new state of this instance from bytes.
    pub fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> Result<FmuState, FmiError> {
        let mut ptr: fmi2FMUstate = core::ptr::null_mut();
        // SAFETY: `bytes` is valid for its length; a NULL state asks the FMU to allocate one.
        self.call("fmi2DeSerializeFMUstate", |f, c| unsafe {
            (f.de_serialize_fmu_state)(c, bytes.as_ptr().cast(), bytes.len(), &mut ptr)
        })?;
        self.states.push(ptr);
        Ok(FmuState { ptr })
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.fatal {
            return;
        }
        let f = self.fmu.library.functions;
        for mut ptr in std::mem::take(&mut self.states) {
            // SAFETY: each pointer is a live state of this instance, freed once here.
            unsafe { (f.free_fmu_state)(self.component, &mut ptr) };
        }
        // SAFETY: the component is live and freed once; the callbacks and log book it uses are
        // fields of `self`, dropped only after this returns.
        unsafe { (f.free_instance)(self.component) };
    }
}

impl From<f64> for Value {
    fn from(v: f64) -> Value {
        Value::Real(v)
    }
}

impl From<i32> for Value {
    fn from(v: i32) -> Value {
        Value::Integer(v)
    }
}

impl From<bool> for Value {
    fn from(v: bool) -> Value {
        Value::Boolean(v)
    }
}

impl From<&str> for Value {
    fn from(v: &str) -> Value {
        Value::String(v.to_owned())
    }
}
