//! The plant FMU `two_link_arm`: the arm of `arm_model` behind the FMI 2.0 Co-Simulation interface.
//! Inputs are held over each communication step (zero-order hold) and integrated with fixed RK4
//! substeps; `clearance` is the minimum over the step, found densely in time.
#![forbid(unsafe_code)]

pub mod variables;

use arm_model::obstacle;
use arm_model::{ArmParams, Circle, Convention, Input, State};
use fmi2_cs::{FmuError, Log, LogStatus, Model, Phase, StateReader, StateWriter, ValueRef};
use nalgebra::Vector2;
use variables::*;

pub use variables::GUID;

/// Leading bytes of a saved plant state; a new layout gets a new tag, so that an older state is
/// refused by name.
const STATE_TAG: &[u8] = b"two_link_arm/4";

// Accepted ranges (min, max) of the parameters, declared as min/max in the model description from
// these same constants: beyond them products such as L^2 M omega^2 overflow, or a step would take
// unbounded time. The arm's and the obstacles' are shared with the controller.
const ANGLE: (f64, f64) = (-1e6, 1e6);
const RATE: (f64, f64) = (-1e3, 1e3);
const SUBSTEP: (f64, f64) = (1e-6, 1.0);
const SATURATION: (f64, f64) = (0.0, 1e6);
/// Most RK4 substeps one fmi2DoStep may take (keeps every call bounded in time).
const MAX_SUBSTEPS_PER_STEP: f64 = 1e7;

/// The physical parameters of `arm` (its convention is stored separately).
fn put_arm(w: &mut StateWriter, a: &ArmParams) {
    w.put_f64_slice(&[a.l1, a.l2, a.m1, a.m2, a.g, a.damping1, a.damping2]);
}

fn get_arm(r: &mut StateReader, a: &mut ArmParams) -> Result<(), FmuError> {
    let mut v = [0.0; 7];
    r.get_f64_into(&mut v)?;
    [a.l1, a.l2, a.m1, a.m2, a.g, a.damping1, a.damping2] = v;
    Ok(())
}

fn check_range(name: &str, v: f64, (min, max): (f64, f64)) -> Result<(), String> {
    if (min..=max).contains(&v) {
        Ok(())
    } else {
        Err(format!("{name} must be in [{min}, {max}], was {v}"))
    }
}

/// The plant's parameters as set by the importer (validated at `fmi2ExitInitializationMode`);
/// [`REALS`] and [`INTEGERS`] say which FMU variable each field is.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Parameters {
    arm: ArmParams,
    convention: i32,
    x0: [f64; 4],
    max_substep: f64,
    saturation: [f64; 2],
    obstacle_count: i32,
    /// the obstacle inputs and where each obstacle moves from
    obstacles: obstacle::Tracks,
}

impl Default for Parameters {
    fn default() -> Self {
        let slots = std::array::from_fn(|i| std::array::from_fn(|c| obstacle_start(i, c)));
        let obstacles = obstacle::tracks_at_rest(&slots);
        Parameters {
            arm: ArmParams::default(),
            convention: Convention::Absolute.index(),
            x0: [
                std::f64::consts::FRAC_PI_2,
                0.0,
                std::f64::consts::FRAC_PI_2,
                0.0,
            ],
            max_substep: 5e-4,
            saturation: [1e6, 1e6],
            obstacle_count: 1,
            obstacles,
        }
    }
}

impl Parameters {
    /// Check every parameter; the error names the FMU variable and its value.
    fn validate(&self) -> Result<ArmParams, String> {
        let mut arm = self.arm;
        arm.convention = Convention::from_index(self.convention).ok_or_else(|| {
            format!(
                "convention must be 0 (absolute) or 1 (relative), was {}",
                self.convention
            )
        })?;
        arm.validate().map_err(|e| e.to_string())?;
        for p in REALS {
            let v = *(p.get)(self);
            if p.finite && !v.is_finite() {
                return Err(format!("{} must be finite, was {v}", p.name));
            }
            p.range.map_or(Ok(()), |r| check_range(p.name, v, r))?;
        }
        Ok(arm)
    }

    /// The active obstacles at time `t` with their velocities (every slot, active or not, in its
    /// declared range).
    fn circles_at(&self, t: f64) -> Result<(Vec<Circle>, Vec<Vector2<f64>>), String> {
        obstacle::circles_at(self.obstacle_count, &self.obstacles, t).map_err(|e| e.to_string())
    }

    /// The Real parameter behind `vr` (a row of [`REALS`]) with its FMU name.
    fn real(&mut self, vr: ValueRef) -> Option<(&'static str, &mut f64)> {
        Param::find(REALS, vr).map(|p| (p.name, (p.slot)(self)))
    }

    /// The Integer parameter behind `vr` with its FMU name.
    fn integer(&mut self, vr: ValueRef) -> Option<(&'static str, &mut i32)> {
        if vr == VR_OBSTACLE_COUNT {
            return Some(("obstacle_count", &mut self.obstacle_count));
        }
        Param::find(INTEGERS, vr).map(|p| (p.name, (p.slot)(self)))
    }

    /// Every parameter, in table order (the FMU-state form; `read` reads it back).
    fn write(&self, w: &mut StateWriter) {
        let reals: Vec<f64> = REALS.iter().map(|p| *(p.get)(self)).collect();
        w.put_f64_slice(&reals);
        for p in INTEGERS {
            w.put_i32(*(p.get)(self));
        }
        w.put_i32(self.obstacle_count);
        let mut tracks = Vec::with_capacity(MAX_OBSTACLES * obstacle::TRACK_VALUES);
        obstacle::encode_tracks(&self.obstacles, &mut tracks);
        w.put_f64_slice(&tracks);
    }

    fn read(r: &mut StateReader) -> Result<Parameters, FmuError> {
        let mut p = Parameters::default();
        let mut reals = [0.0; REALS.len()];
        r.get_f64_into(&mut reals)?;
        for (row, v) in REALS.iter().zip(reals) {
            *(row.slot)(&mut p) = v;
        }
        for row in INTEGERS {
            *(row.slot)(&mut p) = r.get_i32()?;
        }
        p.obstacle_count = r.get_i32()?;
        let mut tracks = [0.0; MAX_OBSTACLES * obstacle::TRACK_VALUES];
        r.get_f64_into(&mut tracks)?;
        p.obstacles = obstacle::decode_tracks(&tracks);
        Ok(p)
    }
}

/// One plant instance.
#[derive(Debug, Clone)]
pub struct Plant {
    params: Parameters,
    /// the validated model, built at `fmi2ExitInitializationMode`
    arm: ArmParams,
    circles: Vec<Circle>,
    /// the velocities of `circles` (empty when none moves)
    velocities: Vec<Vector2<f64>>,
    x: State,
    u: Input,
    clearance: f64,
    time: f64,
}

impl Plant {
    fn fresh() -> Self {
        let params = Parameters::default();
        let x = State::from(params.x0);
        Plant {
            arm: params.arm,
            circles: Vec::new(),
            velocities: Vec::new(),
            params,
            x,
            u: Input::zeros(),
            clearance: f64::INFINITY,
            time: 0.0,
        }
    }

    /// The input actually applied: the commanded one clipped to the actuator saturation.
    fn applied_input(&self) -> Input {
        let s = self.params.saturation;
        Input::new(self.u[0].clamp(-s[0], s[0]), self.u[1].clamp(-s[1], s[1]))
    }
}

fn unknown(kind: &str, vr: ValueRef) -> FmuError {
    FmuError::Error(format!("unknown {kind} value reference {vr}"))
}

impl Plant {
    /// Set an obstacle input (position, radius or velocity) at the current communication point.
    fn set_obstacle(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError> {
        // after initialisation an active obstacle needs r > 0 at once (before it, at its end)
        let active = phase == Phase::StepComplete
            && obstacle::component(vr)
                .is_some_and(|(i, _)| (i as i32) < self.params.obstacle_count);
        match obstacle::set_input(&mut self.params.obstacles, vr, value, self.time, active) {
            Some(Err(e)) => Err(FmuError::Error(e.to_string())),
            _ => Ok(()),
        }
    }
}

fn parameter_phase_check(name: &str, phase: Phase) -> Result<(), FmuError> {
    match phase {
        Phase::Instantiated | Phase::InitializationMode => Ok(()),
        _ => Err(FmuError::Error(format!(
            "{name} is a fixed parameter and cannot change after initialisation"
        ))),
    }
}

impl Model for Plant {
    const GUID: &'static str = GUID;
    const LOG_CATEGORIES: &'static [&'static str] =
        &["logEvents", "logStatusWarning", "logStatusError", "logAll"];
    // (kept equal to variables::LOG_CATEGORIES by the model-description test)

    fn instantiate(_instance_name: &str, _resource_location: &str) -> Result<Self, FmuError> {
        Ok(Plant::fresh())
    }

    fn reset(&mut self) -> Result<(), FmuError> {
        *self = Plant::fresh();
        Ok(())
    }

    fn get_real(&self, vr: ValueRef) -> Result<f64, FmuError> {
        let x = &self.x;
        Ok(match vr {
            VR_U1 => self.u[0],
            VR_U2 => self.u[1],
            VR_THETA1 => x[0],
            VR_OMEGA1 => x[1],
            VR_THETA2 => x[2],
            VR_OMEGA2 => x[3],
            VR_ELBOW_X => self.arm.elbow(x)[0],
            VR_ELBOW_Y => self.arm.elbow(x)[1],
            VR_TIP_X => self.arm.tip(x)[0],
            VR_TIP_Y => self.arm.tip(x)[1],
            VR_CLEARANCE => self.clearance,
            VR_ENERGY => self.arm.energy(x),
            _ => match Param::find(REALS, vr) {
                Some(p) => *(p.get)(&self.params),
                None => match position_component(vr) {
                    Some((i, c)) => self.params.obstacles[i].center_at(self.time)[c],
                    None => obstacle::input_value(&self.params.obstacles, vr)
                        .ok_or_else(|| unknown("Real", vr))?,
                },
            },
        })
    }

    fn get_integer(&self, vr: ValueRef) -> Result<i32, FmuError> {
        if vr == VR_OBSTACLE_COUNT {
            return Ok(self.params.obstacle_count);
        }
        Param::find(INTEGERS, vr)
            .map(|p| *(p.get)(&self.params))
            .ok_or_else(|| unknown("Integer", vr))
    }

    fn get_boolean(&self, vr: ValueRef) -> Result<bool, FmuError> {
        Err(unknown("Boolean", vr))
    }

    fn get_string(&self, vr: ValueRef) -> Result<&str, FmuError> {
        Err(unknown("String", vr))
    }

    fn set_real(&mut self, vr: ValueRef, value: f64, phase: Phase) -> Result<(), FmuError> {
        match vr {
            VR_U1 | VR_U2 => {
                let name = if vr == VR_U1 { "u1" } else { "u2" };
                if !value.is_finite() {
                    return Err(FmuError::Error(format!(
                        "{name} must be finite, was {value}"
                    )));
                }
                self.u[(vr - VR_U1) as usize] = value;
                Ok(())
            }
            VR_THETA1 | VR_OMEGA1 | VR_THETA2 | VR_OMEGA2 | VR_ELBOW_X | VR_ELBOW_Y | VR_TIP_X
            | VR_TIP_Y | VR_CLEARANCE | VR_ENERGY => Err(FmuError::Error(format!(
                "value reference {vr} is an output and cannot be set"
            ))),
            _ if position_component(vr).is_some() => Err(FmuError::Error(format!(
                "value reference {vr} is an output and cannot be set"
            ))),
            _ if obstacle::is_input(vr) => self.set_obstacle(vr, value, phase),
            _ => {
                let (name, slot) = self.params.real(vr).ok_or_else(|| unknown("Real", vr))?;
                parameter_phase_check(name, phase)?;
                if value.is_nan() {
                    return Err(FmuError::Error(format!("{name} must not be NaN")));
                }
                *slot = value;
                Ok(())
            }
        }
    }

    fn set_integer(&mut self, vr: ValueRef, value: i32, phase: Phase) -> Result<(), FmuError> {
        let (name, slot) = self
            .params
            .integer(vr)
            .ok_or_else(|| unknown("Integer", vr))?;
        parameter_phase_check(name, phase)?;
        *slot = value;
        Ok(())
    }

    fn set_boolean(&mut self, vr: ValueRef, _value: bool, _phase: Phase) -> Result<(), FmuError> {
        Err(unknown("Boolean", vr))
    }

    fn set_string(&mut self, vr: ValueRef, _value: &str, _phase: Phase) -> Result<(), FmuError> {
        Err(unknown("String", vr))
    }

    fn setup_experiment(
        &mut self,
        start_time: f64,
        _stop_time: Option<f64>,
        _tolerance: Option<f64>,
    ) -> Result<(), FmuError> {
        // The FMI layer has checked the start time; obstacle anchors are measured from it.
        self.time = start_time;
        Ok(())
    }

    fn enter_initialization(&mut self, _log: &mut dyn Log) -> Result<(), FmuError> {
        Ok(())
    }

    fn exit_initialization(&mut self, log: &mut dyn Log) -> Result<(), FmuError> {
        let arm = self.params.validate().map_err(FmuError::Error)?;
        for t in self.params.obstacles.iter_mut() {
            t.start(self.time);
        }
        let (circles, velocities) = self.params.circles_at(self.time).map_err(FmuError::Error)?;
        self.arm = arm;
        self.circles = circles;
        self.velocities = velocities;
        self.x = State::from(self.params.x0);
        self.clearance = arm_model::clearance(&self.arm, &self.x, &self.circles);
        log.log(
            LogStatus::Ok,
            "logEvents",
            &format!(
                "initialised: convention {}, {} obstacle(s), x0 = {:?}, initial clearance {:.6} m",
                self.params.convention,
                self.circles.len(),
                self.params.x0,
                self.clearance
            ),
        );
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64, _log: &mut dyn Log) -> Result<(), FmuError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(FmuError::Error(format!(
                "communicationStepSize must be > 0, was {h}"
            )));
        }
        if !t.is_finite() {
            return Err(FmuError::Error(format!(
                "currentCommunicationPoint must be finite, was {t}"
            )));
        }
        let substeps = (h / self.params.max_substep).ceil();
        if substeps > MAX_SUBSTEPS_PER_STEP {
            return Err(FmuError::Error(format!(
                "communicationStepSize {h} s needs {substeps:e} substeps of max_substep = {} s, \
                 more than {MAX_SUBSTEPS_PER_STEP:e}",
                self.params.max_substep
            )));
        }
        let u = self.applied_input();
        obstacle::retime(&mut self.params.obstacles, self.time, t);
        let (circles, velocities) = self.params.circles_at(t).map_err(FmuError::Error)?;
        let r = arm_model::integrate_interval_moving(
            &self.arm,
            &self.x,
            &u,
            h,
            &circles,
            &velocities,
            self.params.max_substep,
        );
        let outputs_finite = r.x.iter().all(|v| v.is_finite())
            && self.arm.energy(&r.x).is_finite()
            && self.arm.tip(&r.x).iter().all(|v| v.is_finite());
        if !outputs_finite {
            return Err(FmuError::Discard(format!(
                "integration from t = {t} over h = {h} produced a non-finite state or energy; state kept"
            )));
        }
        self.x = r.x;
        self.clearance = r.min_clearance;
        self.circles = circles;
        self.velocities = velocities;
        self.time = t + h;
        Ok(())
    }

    fn save_state(&self) -> Vec<u8> {
        let mut w = StateWriter::new();
        w.put_bytes(STATE_TAG);
        self.params.write(&mut w);
        // the model in use (validated at initialisation; the defaults before it)
        put_arm(&mut w, &self.arm);
        w.put_i32(self.arm.convention.index());
        w.put_u64(self.circles.len() as u64);
        for c in &self.circles {
            w.put_f64_slice(&c.slot());
        }
        w.put_u64(self.velocities.len() as u64);
        for v in &self.velocities {
            w.put_f64_slice(v.as_slice());
        }
        w.put_f64_slice(self.x.as_slice())
            .put_f64_slice(self.u.as_slice());
        w.put_f64(self.clearance).put_f64(self.time);
        w.finish()
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), FmuError> {
        let mut r = StateReader::new(bytes);
        r.expect_bytes(STATE_TAG)?;
        let p = Parameters::read(&mut r)?;
        let mut arm = ArmParams::default();
        get_arm(&mut r, &mut arm)?;
        let convention = r.get_i32()?;
        arm.convention = Convention::from_index(convention).ok_or_else(|| {
            FmuError::Error(format!("FMU state corrupt: convention {convention}"))
        })?;
        let n = r.get_u64()?;
        if n > MAX_OBSTACLES as u64 {
            return Err(FmuError::Error(format!("FMU state corrupt: {n} obstacles")));
        }
        let mut circles = Vec::with_capacity(n as usize);
        for _ in 0..n {
            let mut c = [0.0; 3];
            r.get_f64_into(&mut c)?;
            circles.push(Circle::from_slot(&c));
        }
        let m = r.get_u64()?;
        if m > n {
            return Err(FmuError::Error(format!(
                "FMU state corrupt: {m} velocities for {n} obstacles"
            )));
        }
        let mut velocities = Vec::with_capacity(m as usize);
        for _ in 0..m {
            let mut v = [0.0; 2];
            r.get_f64_into(&mut v)?;
            velocities.push(Vector2::from(v));
        }
        let mut x = [0.0; 4];
        let mut u = [0.0; 2];
        r.get_f64_into(&mut x)?;
        r.get_f64_into(&mut u)?;
        let clearance = r.get_f64()?;
        let time = r.get_f64()?;
        r.finish()?;
        *self = Plant {
            params: p,
            arm,
            circles,
            velocities,
            x: State::from(x),
            u: Input::from(u),
            clearance,
            time,
        };
        Ok(())
    }
}
fmi2_cs::export_fmu!(Plant);
