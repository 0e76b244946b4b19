//! A toy Co-Simulation model for the layer's tests: an integrator `x' = k u` with a step counter,
//! and variables of every type, one of which panics.

use fmi2_cs::{FmuError, Log, LogStatus, Model, Phase, StateReader, StateWriter, ValueRef};

pub const GUID: &str = "{0b7e9a3c-toy0-4c1d-9a55-000000000001}";

/// Real parameter, fixed after initialization.
pub const VR_K: ValueRef = 0;
/// Real input.
pub const VR_U: ValueRef = 1;
/// Real output: the integrated state.
pub const VR_X: ValueRef = 2;
/// Integer output: DoStep count.
pub const VR_STEPS: ValueRef = 3;
/// Integer input: how the next DoStep fails (0 none, 1 Error, 2 Fatal, 3 panic).
pub const VR_FAIL_MODE: ValueRef = 4;
/// Boolean input (tunable): the next DoStep is discarded.
pub const VR_DISCARD_NEXT: ValueRef = 5;
/// String parameter.
pub const VR_LABEL: ValueRef = 6;
/// Real input whose set and get panic.
pub const VR_PANIC: ValueRef = 9;

#[derive(Debug, Clone, PartialEq)]
pub struct Toy {
    k: f64,
    u: f64,
    x: f64,
    steps: i32,
    fail_mode: i32,
    discard_next: bool,
    label: String,
}

impl Toy {
    fn start() -> Toy {
        Toy {
            k: 1.0,
            u: 0.0,
            x: 0.0,
            steps: 0,
            fail_mode: 0,
            discard_next: false,
            label: "toy".into(),
        }
    }
}

fn unknown(vr: ValueRef) -> FmuError {
    FmuError::Error(format!("unknown value reference {vr}"))
}

fn finite(name: &str, v: f64) -> Result<f64, FmuError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(FmuError::Error(format!("{name} must be finite, was {v}")))
    }
}

fn parameter_phase(name: &str, phase: Phase) -> Result<(), FmuError> {
    match phase {
        Phase::Instantiated | Phase::InitializationMode => Ok(()),
        p => Err(FmuError::Error(format!(
            "{name} is a fixed parameter and cannot be set in phase {p:?}"
        ))),
    }
}

impl Model for Toy {
    const GUID: &'static str = GUID;
    const LOG_CATEGORIES: &'static [&'static str] = &[
        "logEvents",
        fmi2_cs::LOG_STATUS_WARNING,
        fmi2_cs::LOG_STATUS_DISCARD,
        fmi2_cs::LOG_STATUS_ERROR,
        fmi2_cs::LOG_STATUS_FATAL,
        fmi2_cs::LOG_FMI_CALLS,
    ];

    fn instantiate(_instance_name: &str, _resource_location: &str) -> Result<Self, FmuError> {
        Ok(Toy::start())
    }

    fn reset(&mut self) -> Result<(), FmuError> {
        *self = Toy::start();
        Ok(())
    }

    fn get_real(&self, vr: ValueRef) -> Result<f64, FmuError> {
        match vr {
            VR_K => Ok(self.k),
            VR_U => Ok(self.u),
            VR_X => Ok(self.x),
            VR_PANIC => panic!("toy panics on get of vr {vr}"),
            _ => Err(unknown(vr)),
        }
    }

    fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError> {
        match vr {
            VR_STEPS => Ok(self.steps),
            VR_FAIL_MODE => Ok(self.fail_mode),
            _ => Err(unknown(vr)),
        }
    }

    fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError> {
        match vr {
            VR_DISCARD_NEXT => Ok(self.discard_next),
            _ => Err(unknown(vr)),
        }
    }

    fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError> {
        match vr {
            VR_LABEL => Ok(&self.label),
            _ => Err(unknown(vr)),
        }
    }

    fn set_real(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_K => {
                parameter_phase("k", phase)?;
                self.k = finite("k", value)?;
            }
            VR_U => self.u = finite("u", value)?,
            VR_X => return Err(FmuError::Error("x is an output and cannot be set".into())),
            VR_PANIC => panic!("toy panics on set of vr {vr} to {value}"),
            _ => return Err(unknown(vr)),
        }
        Ok(())
    }

    fn set_integer(&mut self, vr: ValueRef, value: i32, _phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_STEPS => Err(FmuError::Error(
                "steps is an output and cannot be set".into(),
            )),
            VR_FAIL_MODE if (0..=3).contains(&value) => {
                self.fail_mode = value;
                Ok(())
            }
            VR_FAIL_MODE => Err(FmuError::Error(format!(
                "fail_mode must be 0..=3, was {value}"
            ))),
            _ => Err(unknown(vr)),
        }
    }

    fn set_boolean(&mut self, vr: ValueRef, value: bool, _phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_DISCARD_NEXT => {
                self.discard_next = value;
                Ok(())
            }
            _ => Err(unknown(vr)),
        }
    }

    fn set_string(&mut self, vr: ValueRef, value: &str, phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_LABEL => {
                parameter_phase("label", phase)?;
                self.label = value.to_owned();
                Ok(())
            }
            _ => Err(unknown(vr)),
        }
    }

    fn enter_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError> {
        log.log(LogStatus::Ok, "logEvents", "entering initialization");
        Ok(())
    }

    fn exit_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> {
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, log: &mut dyn Log) -> Result<(), FmuError> {
        if self.discard_next {
            self.discard_next = false;
            return Err(FmuError::Discard(format!(
                "discard_next was set: step from t = {t} refused"
            )));
        }
        match self.fail_mode {
            1 => return Err(FmuError::Error("fail_mode 1: step error".into())),
            2 => return Err(FmuError::Fatal("fail_mode 2: model broken".into())),
            3 => panic!("fail_mode 3: panic in do_step at t = {t}"),
            _ => {}
        }
        if self.u.abs() > 100.0 {
            log.log(
                LogStatus::Warning,
                fmi2_cs::LOG_STATUS_WARNING,
                &format!("u = {} is large", self.u),
            );
        }
        if log.enabled("logEvents") {
            log.log(
                LogStatus::Ok,
                "logEvents",
                &format!("step t = {t}, h = {h}"),
            );
        }
        // A value that is not exactly representable keeps the bit-exact checks honest.
        self.x += self.k * self.u * h + 1e-17 * t;
        self.steps += 1;
        Ok(())
    }

    fn save_state(&self) -> Vec<u8> {
        let mut w = StateWriter::new();
        w.put_bytes(b"TOY1")
            .put_f64(self.k)
            .put_f64(self.u)
            .put_f64(self.x)
            .put_i32(self.steps)
            .put_i32(self.fail_mode)
            .put_bool(self.discard_next)
            .put_str(&self.label);
        w.finish()
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), FmuError> {
        let mut r = StateReader::new(bytes);
        r.expect_bytes(b"TOY1")?;
        let s = Toy {
            k: r.get_f64()?,
            u: r.get_f64()?,
            x: r.get_f64()?,
            steps: r.get_i32()?,
            fail_mode: r.get_i32()?,
            discard_next: r.get_bool()?,
            label: r.get_str()?,
        };
        r.finish()?;
        *self = s;
        Ok(())
    }
}
