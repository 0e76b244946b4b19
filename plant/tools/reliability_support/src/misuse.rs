//! Seeded random misuse of one FMU through its exported C functions: random call sequences (legal
//! and illegal), value references (valid and invalid), values (NaN, +-inf, huge, tiny, negative,
//! zero, plausible), step sizes and pointers (NULL, misaligned), against an oracle.
//!
//! The oracle is written from the FMI 2.0 Co-Simulation call table (standard section 4.2.4), not
//! from the layer's code, plus the layer's documented phase policy
//! (plant/shared/fmi2_cs/src/instance.rs):
//! - a call not allowed in the phase returns fmi2Error, logs "Illegal call sequence" and moves to
//!   Error, where only getters, status queries, FMU-state calls, Reset and FreeInstance are legal;
//! - fmi2Error from a transition (Enter/Exit initialisation, DoStep, Terminate, Reset,
//!   SetFMUstate) moves to Error; a refused Get/Set/query changes nothing; fmi2Discard from DoStep
//!   moves to StepFailed; Reset always returns to Instantiated;
//! - every fmi2Discard / fmi2Error carries at least one log line of that status, fmi2OK carries
//!   none of Warning or worse, no call ever returns fmi2Fatal or fmi2Pending, no model panics;
//! - calls that must succeed do (a Get of valid vrs in a legal phase, a finite input, Reset, a
//!   legal DoStep of the right size for the controller at the FMU's time, FMU state round trips),
//!   and a value set is read back bit for bit.
//!
//! A DoStep is at the FMU's time when its point is the last successful time (the start time, the
//! previous point plus its step, or a restored state's time), within max(1e-12 |t|, 1e-9 h).
//!
//! After every call the layer's phase (`fmi2_cs::glue::phase`) must equal the oracle's.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::ffi::CString;
use std::ptr;
use std::time::Instant;

use fmi2_cs::Phase;
use fmi2_cs::description::{Causality, Start, Variability, Variable};

use super::*;

/// A value for a Set call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(i32),
}

/// What the misuse run needs to know about one FMU.
#[derive(Debug)]
pub struct Target {
    pub api: Api,
    pub vars: Vec<Variable>,
    pub categories: &'static [&'static str],
    /// Real vr whose value is the only accepted step size (the controller's `dt`); `None`: any
    /// h > 0 is accepted (the plant).
    pub step_vr: Option<u32>,
    /// Valid step sizes tried when `step_vr` is None.
    pub plain_steps: &'static [f64],
    /// Maps a value that would make the FMU do unbounded work (a known bug, tested separately in
    /// the `reliability_known_bugs` tests) to a bounded one; returns the value to use.
    pub bounded: fn(&Variable, Value) -> Value,
    /// Checks the outputs after a successful DoStep (e.g. no NaN, status in range).
    pub check_after_step: fn(&Fmu, &[Variable]) -> Result<(), String>,
    /// Real vrs whose NaN is a known, reported bug: counted in `Stats::tolerated_nan`, not failed.
    pub tolerated_nan: &'static [u32],
    /// Successful DoSteps allowed per instance life (instantiate/reset to free/reset).
    pub max_good_steps_per_life: usize,
    /// Successful DoSteps and successful initialisations/state restores allowed in the whole run
    /// (keeps the controller's NMPC solves within the time budget).
    pub max_good_steps: usize,
    pub max_expensive: usize,
}

/// Counts of what the run did, for the assertions on coverage and the report.
#[derive(Debug, Default, Clone)]
pub struct Stats {
    pub calls: usize,
    /// (function, returned status) -> count
    pub by_status: BTreeMap<(&'static str, i32), usize>,
    pub illegal: usize,
    pub good_steps: usize,
    pub discarded_steps: usize,
    pub refused_steps: usize,
    pub budget_blocked_steps: usize,
    pub expensive: usize,
    pub instantiated: usize,
    pub freed: usize,
    pub bounded_values: usize,
    pub resets_from_error: usize,
    pub state_restores: usize,
    pub max_call_seconds: f64,
    pub max_call_name: &'static str,
    pub log_lines: usize,
    /// fmi2GetReal returning NaN in InitializationMode (known plant bug, see the report).
    pub nan_in_initialization: usize,
    /// NaN read from a `Target::tolerated_nan` vr.
    pub tolerated_nan: usize,
}

impl Stats {
    pub fn count(&self, f: &str, status: i32) -> usize {
        self.by_status
            .iter()
            .filter(|((g, s), _)| *g == f && *s == status)
            .map(|(_, n)| *n)
            .sum()
    }

    /// The end of a run's summary: the slowest call and the table of statuses by function.
    pub fn slowest_and_table(&self) -> String {
        format!(
            "slowest call {:.1} ms ({})\n{}",
            self.max_call_seconds * 1e3,
            self.max_call_name,
            self.table()
        )
    }

    /// Panics with `summary` unless every function of `functions` both returned fmi2OK and
    /// fmi2Error at least once: a run that never reached one of them proves little about it.
    pub fn assert_succeeded_and_refused(&self, functions: &[&str], summary: &str) {
        for f in functions {
            assert!(
                self.count(f, fmi2OK) > 0 && self.count(f, fmi2Error) > 0,
                "{f}: {summary}"
            );
        }
    }

    /// Print `summary` and keep it as `target/results/reliability/<file>`.
    pub fn report(file: &str, summary: &str) {
        eprintln!("{summary}");
        write_result(env!("CARGO_MANIFEST_DIR"), file, summary);
    }

    pub fn table(&self) -> String {
        let mut by_fn: BTreeMap<&str, [usize; 6]> = BTreeMap::new();
        for ((f, s), n) in &self.by_status {
            by_fn.entry(f).or_default()[(*s).clamp(0, 5) as usize] += n;
        }
        let mut out = String::from("function                      OK  Warning  Discard    Error\n");
        for (f, c) in by_fn {
            out += &format!("{f:<26} {:>6} {:>8} {:>8} {:>8}\n", c[0], c[1], c[2], c[3]);
        }
        out
    }
}

/// One FMU state the run holds, with what restoring it must give.
#[derive(Debug, Clone, Copy)]
struct Held {
    ptr: fmi2FMUstate,
    layer: Layer,
}

/// The part of the layer's state the oracle tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layer {
    phase: Phase,
    last_step_status: fmi2Status,
    last_successful_time: f64,
}

impl Layer {
    fn fresh() -> Layer {
        Layer {
            phase: Phase::Instantiated,
            last_step_status: fmi2OK,
            last_successful_time: 0.0,
        }
    }
}

#[derive(Debug)]
struct Slot {
    fmu: Fmu,
    layer: Layer,
    good_steps: usize,
    states: Vec<Held>,
    serialized: Vec<(Vec<u8>, Layer)>,
    /// Every call on this instance since it was instantiated or reset, for the failure report.
    history: Vec<String>,
    /// An FMU state was restored since the last successful initialisation or reset.
    restored: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Platform,
    Version,
    SetDebugLogging,
    Instantiate,
    FreeInstance,
    SetupExperiment,
    Enter,
    Exit,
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
    GetFmuState,
    SetFmuState,
    FreeFmuState,
    SerializedSize,
    Serialize,
    DeSerialize,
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

const ALL_OPS: &[Op] = &[
    Op::Platform,
    Op::Version,
    Op::SetDebugLogging,
    Op::Instantiate,
    Op::FreeInstance,
    Op::SetupExperiment,
    Op::Enter,
    Op::Exit,
    Op::Terminate,
    Op::Reset,
    Op::GetReal,
    Op::GetInteger,
    Op::GetBoolean,
    Op::GetString,
    Op::SetReal,
    Op::SetInteger,
    Op::SetBoolean,
    Op::SetString,
    Op::GetFmuState,
    Op::SetFmuState,
    Op::FreeFmuState,
    Op::SerializedSize,
    Op::Serialize,
    Op::DeSerialize,
    Op::GetDirectionalDerivative,
    Op::SetRealInputDerivatives,
    Op::GetRealOutputDerivatives,
    Op::DoStep,
    Op::CancelStep,
    Op::GetStatus,
    Op::GetRealStatus,
    Op::GetIntegerStatus,
    Op::GetBooleanStatus,
    Op::GetStringStatus,
];

impl Op {
    fn name(self) -> &'static str {
        match self {
            Op::Platform => "fmi2GetTypesPlatform",
            Op::Version => "fmi2GetVersion",
            Op::SetDebugLogging => "fmi2SetDebugLogging",
            Op::Instantiate => "fmi2Instantiate",
            Op::FreeInstance => "fmi2FreeInstance",
            Op::SetupExperiment => "fmi2SetupExperiment",
            Op::Enter => "fmi2EnterInitializationMode",
            Op::Exit => "fmi2ExitInitializationMode",
            Op::Terminate => "fmi2Terminate",
            Op::Reset => "fmi2Reset",
            Op::GetReal => "fmi2GetReal",
            Op::GetInteger => "fmi2GetInteger",
            Op::GetBoolean => "fmi2GetBoolean",
            Op::GetString => "fmi2GetString",
            Op::SetReal => "fmi2SetReal",
            Op::SetInteger => "fmi2SetInteger",
            Op::SetBoolean => "fmi2SetBoolean",
            Op::SetString => "fmi2SetString",
            Op::GetFmuState => "fmi2GetFMUstate",
            Op::SetFmuState => "fmi2SetFMUstate",
            Op::FreeFmuState => "fmi2FreeFMUstate",
            Op::SerializedSize => "fmi2SerializedFMUstateSize",
            Op::Serialize => "fmi2SerializeFMUstate",
            Op::DeSerialize => "fmi2DeSerializeFMUstate",
            Op::GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            Op::SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            Op::GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            Op::DoStep => "fmi2DoStep",
            Op::CancelStep => "fmi2CancelStep",
            Op::GetStatus => "fmi2GetStatus",
            Op::GetRealStatus => "fmi2GetRealStatus",
            Op::GetIntegerStatus => "fmi2GetIntegerStatus",
            Op::GetBooleanStatus => "fmi2GetBooleanStatus",
            Op::GetStringStatus => "fmi2GetStringStatus",
        }
    }

    /// FMI 2.0 CS call table (standard section 4.2.4), for a slave that never returns
    /// fmi2Pending (no stepInProgress / stepCanceled), with the layer's one documented widening:
    /// status queries also in Error.
    fn allowed_in(self, p: Phase) -> bool {
        use Phase::*;
        match self {
            Op::Platform | Op::Version | Op::Instantiate => true,
            Op::SetDebugLogging
            | Op::FreeInstance
            | Op::Reset
            | Op::GetFmuState
            | Op::SetFmuState
            | Op::FreeFmuState
            | Op::SerializedSize
            | Op::Serialize
            | Op::DeSerialize => true,
            Op::SetupExperiment | Op::Enter => p == Instantiated,
            Op::Exit => p == InitializationMode,
            Op::Terminate => matches!(p, StepComplete | StepFailed),
            Op::GetReal
            | Op::GetInteger
            | Op::GetBoolean
            | Op::GetString
            | Op::GetDirectionalDerivative => p != Instantiated,
            Op::SetReal
            | Op::SetInteger
            | Op::SetBoolean
            | Op::SetString
            | Op::SetRealInputDerivatives => {
                matches!(p, Instantiated | InitializationMode | StepComplete)
            }
            Op::GetRealOutputDerivatives => {
                matches!(p, StepComplete | StepFailed | Terminated | Error)
            }
            Op::DoStep => p == StepComplete,
            Op::CancelStep => false,
            Op::GetStatus
            | Op::GetRealStatus
            | Op::GetIntegerStatus
            | Op::GetBooleanStatus
            | Op::GetStringStatus => matches!(p, StepComplete | StepFailed | Terminated | Error),
        }
    }

    /// Does an fmi2Error from this call (when legal) move to Error?
    fn is_transition(self) -> bool {
        matches!(
            self,
            Op::Enter | Op::Exit | Op::DoStep | Op::Terminate | Op::Reset | Op::SetFmuState
        )
    }
}

fn kind_of(v: &Variable) -> u8 {
    match v.start {
        Start::Real(_) => 0,
        Start::Integer(_) => 1,
        Start::Boolean(_) => 2,
    }
}

fn start_f64(v: &Variable) -> f64 {
    match v.start {
        Start::Real(s) => s.unwrap_or(0.0),
        Start::Integer(s) => f64::from(s.unwrap_or(0)),
        Start::Boolean(s) => f64::from(u8::from(s.unwrap_or(false))),
    }
}

const SPECIAL_REALS: &[f64] = &[
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    1e-300,
    f64::MIN_POSITIVE,
    5e-324,
    0.0,
    -0.0,
    -1.0,
    1e6,
];

/// A step or time value that is not a valid step size.
const BAD_STEPS: &[f64] = &[
    0.0,
    -0.0,
    -0.1,
    -1e300,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
];

/// The run. Panics (with the call, the arguments and the log) on the first violation.
#[derive(Debug)]
pub struct Run<'t> {
    t: &'t Target,
    rng: Rng,
    slots: Vec<Slot>,
    pub stats: Stats,
    trace: Vec<String>,
    total_calls: usize,
}

impl<'t> Run<'t> {
    /// A run of `calls` calls from `seed`, done; with its wall time [s].
    pub fn timed(target: &'t Target, seed: u64, calls: usize) -> (Run<'t>, f64) {
        let started = Instant::now();
        let mut run = Run::new(target, seed);
        run.run(calls);
        (run, started.elapsed().as_secs_f64())
    }

    pub fn new(target: &'t Target, seed: u64) -> Run<'t> {
        Run {
            t: target,
            rng: Rng::new(seed),
            slots: Vec::new(),
            stats: Stats::default(),
            trace: Vec::new(),
            total_calls: 1,
        }
    }

    fn note(&mut self, s: String) {
        if self.trace.len() >= 20 {
            self.trace.remove(0);
        }
        self.trace.push(s);
    }

    /// Keep the last call in the history of slot `i` (cleared on a successful Reset).
    fn remember(&mut self, i: usize, op: Op, status: fmi2Status) {
        let last = self.trace.last().cloned().unwrap_or_default();
        let h = &mut self.slots[i].history;
        if op == Op::Reset && status == fmi2OK {
            h.clear();
        }
        if h.len() >= 400 {
            h.drain(..100);
        }
        h.push(format!("{last} -> {status}"));
    }

    fn fail(&self, slot: Option<usize>, why: String) -> ! {
        let log = slot
            .and_then(|i| self.slots.get(i))
            .map(|s| s.fmu.log_text())
            .unwrap_or_default();
        let history = slot
            .and_then(|i| self.slots.get(i))
            .map(|s| s.history.join("\n  "))
            .unwrap_or_default();
        panic!(
            "misuse oracle violated after {} calls: {why}\nlast calls (all instances):\n  {}\n\
             this instance since its last reset:\n  {history}\nlog of this call:\n{log}",
            self.stats.calls,
            self.trace.join("\n  ")
        );
    }

    /// Run `calls` random calls, then free everything.
    pub fn run(&mut self, calls: usize) {
        self.total_calls = calls.max(1);
        while self.stats.calls < calls {
            self.one();
        }
        while !self.slots.is_empty() {
            self.free_slot(0);
        }
    }

    /// The part of a whole-run budget available so far (spent evenly over the run).
    fn paced(&self, budget: usize) -> usize {
        if budget == usize::MAX {
            return budget;
        }
        let share = budget as f64 * self.stats.calls as f64 / self.total_calls as f64;
        share as usize + 5
    }

    fn one(&mut self) {
        if self.slots.is_empty() || (self.slots.len() < 3 && self.rng.chance(0.01)) {
            self.instantiate();
            return;
        }
        let i = self.rng.below(self.slots.len());
        let phase = self.slots[i].layer.phase;
        // A stepping instance is worth keeping (its initialisation is the expensive part).
        let p_legal = if phase == Phase::StepComplete {
            0.95
        } else {
            0.8
        };
        let op = if self.rng.chance(p_legal) {
            self.legal_op(phase)
        } else {
            *self.rng.pick(ALL_OPS)
        };
        // Expensive legal calls over budget become a Reset (the budget caps NMPC builds).
        let expensive = matches!(op, Op::Exit | Op::SetFmuState) && op.allowed_in(phase);
        let op = if expensive && self.stats.expensive >= self.paced(self.t.max_expensive) {
            Op::Reset
        } else {
            op
        };
        match op {
            Op::Instantiate => self.instantiate(),
            Op::FreeInstance => {
                if self.rng.chance(0.2) {
                    self.free_slot(i)
                }
            }
            Op::Platform | Op::Version => self.platform(op),
            _ => self.call(i, op),
        }
    }

    /// An op legal in `phase`, weighted towards making progress through the state machine.
    fn legal_op(&mut self, phase: Phase) -> Op {
        use Op::*;
        let table: &[(Op, u32)] = match phase {
            Phase::Instantiated => &[
                (SetReal, 30),
                (SetInteger, 8),
                (SetBoolean, 4),
                (SetupExperiment, 6),
                (Enter, 15),
                (GetFmuState, 2),
                (SetDebugLogging, 2),
                (Reset, 1),
                (SetString, 1),
                (SetRealInputDerivatives, 1),
            ],
            Phase::InitializationMode => &[
                (SetReal, 25),
                (SetInteger, 6),
                (SetBoolean, 3),
                (GetReal, 10),
                (GetInteger, 4),
                (GetBoolean, 2),
                (Exit, 20),
                (GetFmuState, 2),
                (GetString, 1),
                (Reset, 1),
                (GetDirectionalDerivative, 1),
            ],
            Phase::StepComplete => &[
                (DoStep, 30),
                (SetReal, 25),
                (SetInteger, 4),
                (SetBoolean, 2),
                (GetReal, 20),
                (GetInteger, 6),
                (GetBoolean, 2),
                (GetStatus, 3),
                (GetRealStatus, 3),
                (GetBooleanStatus, 1),
                (GetStringStatus, 1),
                (GetIntegerStatus, 1),
                (GetFmuState, 3),
                (SetFmuState, 3),
                (FreeFmuState, 2),
                (Serialize, 2),
                (SerializedSize, 1),
                (DeSerialize, 2),
                (Terminate, 2),
                (Reset, 2),
                (GetRealOutputDerivatives, 1),
                (SetDebugLogging, 1),
            ],
            Phase::StepFailed | Phase::Terminated | Phase::Error => &[
                (GetReal, 10),
                (GetInteger, 3),
                (GetStatus, 3),
                (GetRealStatus, 3),
                (GetFmuState, 2),
                (SetFmuState, 5),
                (FreeFmuState, 2),
                (Serialize, 1),
                (DeSerialize, 1),
                (Reset, 12),
                (Terminate, 2),
                (FreeInstance, 2),
            ],
        };
        let total: u32 = table.iter().map(|(_, w)| w).sum();
        let mut r = (self.rng.next_u64() % u64::from(total)) as u32;
        for (op, w) in table {
            if r < *w {
                return *op;
            }
            r -= w;
        }
        table[0].0
    }

    fn platform(&mut self, op: Op) {
        self.stats.calls += 1;
        // SAFETY: no arguments; the returned strings are static.
        let s = unsafe {
            if op == Op::Platform {
                CStr::from_ptr((self.t.api.get_types_platform)())
            } else {
                CStr::from_ptr((self.t.api.get_version)())
            }
        };
        let want: &CStr = if op == Op::Platform {
            c"default"
        } else {
            c"2.0"
        };
        if s != want {
            self.fail(None, format!("{} returned {s:?}", op.name()));
        }
    }

    fn instantiate(&mut self) {
        self.stats.calls += 1;
        let variant = if self.rng.chance(0.85) {
            0
        } else {
            1 + self.rng.below(6)
        };
        let rec = Box::new(Recorder::default());
        let mut cb = callbacks(&rec);
        let name = CString::new(format!("inst{}", self.stats.instantiated)).unwrap();
        let guid = CString::new(self.t.api.guid).unwrap();
        let bad_guid = c"{00000000-0000-0000-0000-000000000000}";
        let logging = if self.rng.chance(0.5) {
            fmi2True
        } else {
            fmi2False
        };
        let (name_p, ty, guid_p, with_cb): (fmi2String, fmi2Type, fmi2String, bool) = match variant
        {
            0 => (name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), true),
            1 => (name.as_ptr(), fmi2ModelExchange, guid.as_ptr(), true),
            2 => (name.as_ptr(), fmi2CoSimulation, bad_guid.as_ptr(), true),
            3 => (c"".as_ptr(), fmi2CoSimulation, guid.as_ptr(), true),
            4 => (ptr::null(), fmi2CoSimulation, guid.as_ptr(), true),
            5 => (name.as_ptr(), 7, ptr::null(), true),
            _ => {
                cb.logger = None;
                (name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), false)
            }
        };
        let resources = if self.rng.chance(0.5) {
            ptr::null()
        } else {
            c"file:///tmp".as_ptr()
        };
        self.note(format!("fmi2Instantiate(variant {variant})"));
        // SAFETY: strings are NULL or NUL-terminated; the callbacks live for the call (copied).
        let c = unsafe {
            (self.t.api.instantiate)(name_p, ty, guid_p, resources, &cb, fmi2False, logging)
        };
        if variant == 0 {
            if c.is_null() {
                self.fail(
                    None,
                    format!("valid fmi2Instantiate refused: {:?}", rec.lines),
                );
            }
            self.stats.instantiated += 1;
            let fmu = Fmu {
                api: self.t.api,
                c,
                rec,
            };
            if fmu.phase() != Phase::Instantiated {
                self.fail(None, format!("new instance in phase {:?}", fmu.phase()));
            }
            self.slots.push(Slot {
                fmu,
                layer: Layer::fresh(),
                good_steps: 0,
                states: Vec::new(),
                serialized: Vec::new(),
                history: Vec::new(),
                restored: false,
            });
        } else {
            if !c.is_null() {
                self.fail(
                    None,
                    format!("fmi2Instantiate variant {variant} was accepted"),
                );
            }
            let lines = rec.lines.lock().unwrap();
            let errors = lines.iter().filter(|l| l.status == fmi2Error).count();
            if with_cb && errors == 0 {
                drop(lines);
                self.fail(
                    None,
                    format!("refused fmi2Instantiate variant {variant} logged nothing"),
                );
            }
        }
    }

    fn free_slot(&mut self, i: usize) {
        self.stats.calls += 1;
        let slot = self.slots.remove(i);
        for h in &slot.states {
            let mut p = h.ptr;
            // SAFETY: a live state of this FMU; freeing is legal in every phase.
            let s = unsafe { (self.t.api.free_fmu_state)(slot.fmu.c, &mut p) };
            assert_eq!(
                s, fmi2OK,
                "freeing a held FMU state before fmi2FreeInstance"
            );
            assert!(p.is_null());
        }
        self.note("fmi2FreeInstance".into());
        self.stats.freed += 1;
        drop(slot);
    }

    fn vars_of(&self, kind: u8) -> Vec<&Variable> {
        self.t.vars.iter().filter(|v| kind_of(v) == kind).collect()
    }

    /// A value reference for a Get/Set of `kind`: mostly valid, sometimes unknown or of another type.
    fn pick_vr(&mut self, kind: u8) -> u32 {
        let vars: Vec<u32> = self.vars_of(kind).iter().map(|v| v.vr).collect();
        match self.rng.below(10) {
            0 => self.rng.next_u64() as u32,
            1 => *self.rng.pick(&[u32::MAX, 0, 999, 1_000_000]),
            2 => {
                let k = self.rng.below(self.t.vars.len());
                let other = self.t.vars[k].vr;
                other.wrapping_add(self.rng.below(3) as u32)
            }
            _ if vars.is_empty() => self.rng.next_u64() as u32,
            _ => *self.rng.pick(&vars),
        }
    }

    fn var(&self, kind: u8, vr: u32) -> Option<&Variable> {
        self.t
            .vars
            .iter()
            .find(|v| kind_of(v) == kind && v.vr == vr)
    }

    fn real_value(&mut self, var: Option<&Variable>) -> f64 {
        let start = var.map_or(1.0, start_f64);
        match self.rng.below(10) {
            0..=2 => *self.rng.pick(SPECIAL_REALS),
            3 => -start,
            4 => self.rng.range(-10.0, 10.0),
            _ if start == 0.0 => self.rng.range(-1.0, 1.0),
            _ => start * self.rng.range(0.5, 1.5),
        }
    }

    fn integer_value(&mut self, var: Option<&Variable>) -> i32 {
        let start = var.map_or(1, |v| start_f64(v) as i32);
        match self.rng.below(10) {
            0 => *self.rng.pick(&[i32::MIN, i32::MAX, -1, 1_000_000]),
            1 => -start,
            2..=4 => self.rng.below(4) as i32,
            5 => start + 1,
            _ => start,
        }
    }

    fn bounded(&mut self, var: Option<&Variable>, v: Value) -> Value {
        match var {
            Some(var) => {
                let b = (self.t.bounded)(var, v);
                if b != v
                    && !(matches!((b, v), (Value::Real(x), Value::Real(y)) if x.is_nan() && y.is_nan()))
                {
                    self.stats.bounded_values += 1;
                }
                b
            }
            None => v,
        }
    }

    /// The controller's current `dt` (read through GetReal, legal in StepComplete, changes nothing).
    fn current_dt(&mut self, i: usize) -> f64 {
        let vr = self.t.step_vr.expect("controller");
        let mut h = f64::NAN;
        // SAFETY: live component, one element.
        let s = unsafe { (self.t.api.get_real)(self.slots[i].fmu.c, &vr, 1, &mut h) };
        assert_eq!(s, fmi2OK, "reading dt");
        self.slots[i].fmu.take_lines();
        h
    }

    fn call(&mut self, i: usize, op: Op) {
        self.stats.calls += 1;
        let before = self.slots[i].layer;
        let legal = op.allowed_in(before.phase);
        self.slots[i].fmu.take_lines();
        let started = Instant::now();
        let (status, after) = self.perform(i, op, legal);
        let secs = started.elapsed().as_secs_f64();
        if secs > self.stats.max_call_seconds {
            self.stats.max_call_seconds = secs;
            self.stats.max_call_name = op.name();
        }
        *self.stats.by_status.entry((op.name(), status)).or_default() += 1;
        self.remember(i, op, status);
        self.check_common(i, op, legal, status);
        let expected = if !legal {
            self.stats.illegal += 1;
            Layer {
                phase: Phase::Error,
                ..before
            }
        } else {
            after.unwrap_or_else(|| match status {
                s if s == fmi2Error && op.is_transition() => Layer {
                    phase: Phase::Error,
                    ..before
                },
                _ => before,
            })
        };
        let actual = self.slots[i].fmu.phase();
        if actual != expected.phase {
            self.fail(
                Some(i),
                format!(
                    "{} (legal: {legal}) returned {status} in phase {:?}: phase is {actual:?}, \
                     expected {:?}",
                    op.name(),
                    before.phase,
                    expected.phase
                ),
            );
        }
        if before.phase == Phase::Error && op == Op::Reset && status == fmi2OK {
            self.stats.resets_from_error += 1;
        }
        self.slots[i].layer = expected;
        let n = self.slots[i]
            .fmu
            .rec
            .count
            .swap(0, std::sync::atomic::Ordering::Relaxed);
        self.stats.log_lines += n;
    }

    /// Checks every call must pass: statuses and their log lines.
    fn check_common(&mut self, i: usize, op: Op, legal: bool, status: fmi2Status) {
        let lines = self.slots[i].fmu.rec.lines.lock().unwrap().clone();
        let has = |st: fmi2Status| lines.iter().any(|l| l.status == st);
        let illegal_logged = lines
            .iter()
            .any(|l| l.status == fmi2Error && l.message.contains("Illegal call sequence"));
        let why = if !(fmi2OK..=fmi2Error).contains(&status) {
            Some(format!("{} returned status {status}", op.name()))
        } else if lines.iter().any(|l| l.message.contains("panic")) {
            Some(format!("{}: the model panicked", op.name()))
        } else if !legal && (status != fmi2Error || !illegal_logged) {
            Some(format!(
                "illegal {} not refused with a logged fmi2Error",
                op.name()
            ))
        } else if status == fmi2Error && !has(fmi2Error) {
            Some(format!(
                "{} returned fmi2Error without an Error log line",
                op.name()
            ))
        } else if status == fmi2Discard && !has(fmi2Discard) {
            Some(format!(
                "{} returned fmi2Discard without a Discard log line",
                op.name()
            ))
        } else if status == fmi2Warning && !has(fmi2Warning) {
            Some(format!(
                "{} returned fmi2Warning without a Warning log line",
                op.name()
            ))
        } else if status == fmi2OK && lines.iter().any(|l| l.status != fmi2OK) {
            Some(format!(
                "{} returned fmi2OK but logged a non-OK line",
                op.name()
            ))
        } else {
            None
        };
        if let Some(why) = why {
            self.fail(Some(i), why);
        }
    }

    /// Perform `op` on slot `i`; returns the status and, when the oracle knows it exactly, the
    /// layer state after the call (otherwise the generic rule applies).
    fn perform(&mut self, i: usize, op: Op, legal: bool) -> (fmi2Status, Option<Layer>) {
        let c = self.slots[i].fmu.c;
        let api = self.t.api;
        let before = self.slots[i].layer;
        let must = |run: &Run, ok: bool, status: fmi2Status, what: &str| {
            if legal && ok && status != fmi2OK {
                run.fail(
                    Some(i),
                    format!("{} must succeed ({what}) but returned {status}", op.name()),
                );
            }
        };
        match op {
            Op::SetDebugLogging => {
                let cats = self.t.categories;
                let variant = self.rng.below(4);
                let unknown = c"noSuchCategory";
                let mut owned: Vec<CString> = Vec::new();
                if variant == 1 {
                    for _ in 0..1 + self.rng.below(3) {
                        owned.push(CString::new(*self.rng.pick(cats)).unwrap());
                    }
                }
                let mut names: Vec<fmi2String> = owned.iter().map(|s| s.as_ptr()).collect();
                let n = match variant {
                    0 => 0,
                    1 => names.len(),
                    2 => {
                        names.push(unknown.as_ptr());
                        1
                    }
                    _ => 2,
                };
                let arr = if variant == 3 {
                    ptr::null()
                } else {
                    names.as_ptr()
                };
                let on = if self.rng.chance(0.5) {
                    fmi2True
                } else {
                    fmi2False
                };
                self.note(format!("fmi2SetDebugLogging(on {on}, variant {variant})"));
                // SAFETY: `arr` is NULL (with n = 2, must be refused) or holds n valid strings.
                let s = unsafe { (api.set_debug_logging)(c, on, n, arr) };
                if legal && (variant >= 2) == (s == fmi2OK) {
                    self.fail(
                        Some(i),
                        format!("fmi2SetDebugLogging variant {variant} returned {s}"),
                    );
                }
                (s, None)
            }
            Op::SetupExperiment => {
                let start = if self.rng.chance(0.8) {
                    self.rng.range(-5.0, 5.0)
                } else {
                    *self.rng.pick(SPECIAL_REALS)
                };
                let stop_defined = self.rng.chance(0.5);
                let stop = if self.rng.chance(0.8) {
                    start + self.rng.range(0.0, 100.0)
                } else {
                    *self.rng.pick(SPECIAL_REALS)
                };
                let tol_defined = self.rng.chance(0.3);
                let tol = *self.rng.pick(&[1e-6, 0.0, -1.0, f64::NAN]);
                self.note(format!(
                    "fmi2SetupExperiment(start {start}, stop {stop_defined} {stop})"
                ));
                // SAFETY: live component; plain values.
                let s = unsafe {
                    (api.setup_experiment)(
                        c,
                        if tol_defined { fmi2True } else { fmi2False },
                        tol,
                        start,
                        if stop_defined { fmi2True } else { fmi2False },
                        stop,
                    )
                };
                let valid =
                    start.is_finite() && (!stop_defined || (!stop.is_nan() && stop >= start));
                if legal && valid != (s == fmi2OK) {
                    self.fail(
                        Some(i),
                        format!("fmi2SetupExperiment(start {start}, stop {stop}) returned {s}"),
                    );
                }
                let after = (legal && s == fmi2OK).then_some(Layer {
                    last_successful_time: start,
                    ..before
                });
                (s, after)
            }
            Op::Enter => {
                self.note("fmi2EnterInitializationMode".into());
                // SAFETY: live component.
                let s = unsafe { (api.enter_initialization_mode)(c) };
                must(self, true, s, "legal");
                (
                    s,
                    (legal && s == fmi2OK).then_some(Layer {
                        phase: Phase::InitializationMode,
                        ..before
                    }),
                )
            }
            Op::Exit => {
                self.note("fmi2ExitInitializationMode".into());
                // SAFETY: live component.
                let s = unsafe { (api.exit_initialization_mode)(c) };
                if legal && s <= fmi2Warning {
                    self.stats.expensive += 1;
                    self.slots[i].good_steps = 0;
                    self.slots[i].restored = false;
                }
                if legal && s == fmi2Discard {
                    self.fail(
                        Some(i),
                        "fmi2ExitInitializationMode returned fmi2Discard".into(),
                    );
                }
                (
                    s,
                    (legal && s <= fmi2Warning).then_some(Layer {
                        phase: Phase::StepComplete,
                        ..before
                    }),
                )
            }
            Op::Terminate => {
                self.note("fmi2Terminate".into());
                // SAFETY: live component.
                let s = unsafe { (api.terminate)(c) };
                must(self, true, s, "legal");
                (
                    s,
                    (legal && s == fmi2OK).then_some(Layer {
                        phase: Phase::Terminated,
                        ..before
                    }),
                )
            }
            Op::Reset => {
                self.note("fmi2Reset".into());
                // SAFETY: live component.
                let s = unsafe { (api.reset)(c) };
                must(self, true, s, "legal");
                (s, Some(self.after_reset(i)))
            }
            Op::GetReal | Op::GetInteger | Op::GetBoolean => self.get_values(i, op, legal),
            Op::GetString => {
                let n = self.rng.below(3);
                let vrs: Vec<u32> = (0..n).map(|_| self.rng.next_u64() as u32).collect();
                let mut out: Vec<fmi2String> = vec![ptr::null(); n];
                self.note(format!("fmi2GetString({vrs:?})"));
                // SAFETY: arrays of n elements.
                let s = unsafe { (api.get_string)(c, vrs.as_ptr(), n, out.as_mut_ptr()) };
                // Neither FMU has String variables.
                if legal && (n == 0) != (s == fmi2OK) {
                    self.fail(
                        Some(i),
                        format!("fmi2GetString of {n} unknown vrs returned {s}"),
                    );
                }
                (s, None)
            }
            Op::SetReal | Op::SetInteger | Op::SetBoolean => self.set_values(i, op, legal),
            Op::SetString => {
                let n = self.rng.below(3);
                let vrs: Vec<u32> = (0..n).map(|_| self.rng.below(300) as u32).collect();
                let bad = [0xffu8, 0xfe, 0];
                let vals: Vec<fmi2String> = (0..n)
                    .map(|k| match k % 3 {
                        0 => c"text".as_ptr(),
                        1 => ptr::null(),
                        _ => bad.as_ptr().cast(),
                    })
                    .collect();
                self.note(format!("fmi2SetString({vrs:?})"));
                // SAFETY: arrays of n elements; strings NULL or NUL-terminated.
                let s = unsafe { (api.set_string)(c, vrs.as_ptr(), n, vals.as_ptr()) };
                if legal && (n == 0) != (s == fmi2OK) {
                    self.fail(Some(i), format!("fmi2SetString of {n} values returned {s}"));
                }
                (s, None)
            }
            Op::GetFmuState => {
                let reuse = !self.slots[i].states.is_empty() && self.rng.chance(0.2);
                let null_arg = self.rng.chance(0.05);
                let k = if reuse {
                    self.rng.below(self.slots[i].states.len())
                } else {
                    0
                };
                let mut p: fmi2FMUstate = if reuse {
                    self.slots[i].states[k].ptr
                } else {
                    ptr::null_mut()
                };
                self.note(format!("fmi2GetFMUstate(reuse {reuse}, null {null_arg})"));
                let arg: *mut fmi2FMUstate = if null_arg { ptr::null_mut() } else { &mut p };
                // SAFETY: `arg` is NULL or points to NULL or a live state of this FMU.
                let s = unsafe { (api.get_fmu_state)(c, arg) };
                if null_arg {
                    if s != fmi2Error {
                        self.fail(Some(i), format!("fmi2GetFMUstate(NULL) returned {s}"));
                    }
                    return (s, None);
                }
                must(self, true, s, "valid slot");
                if s == fmi2OK {
                    if reuse {
                        if p != self.slots[i].states[k].ptr {
                            self.fail(Some(i), "fmi2GetFMUstate moved an existing state".into());
                        }
                        self.slots[i].states[k].layer = before;
                    } else {
                        self.slots[i].states.push(Held {
                            ptr: p,
                            layer: before,
                        });
                    }
                }
                (s, None)
            }
            Op::SetFmuState => {
                let n = self.slots[i].states.len();
                let choice = if n == 0 || self.rng.chance(0.05) {
                    None
                } else {
                    Some(self.rng.below(n))
                };
                let p = choice.map_or(ptr::null_mut(), |k| self.slots[i].states[k].ptr);
                self.note(format!("fmi2SetFMUstate({choice:?})"));
                // SAFETY: NULL or a live state of this FMU.
                let s = unsafe { (api.set_fmu_state)(c, p) };
                match choice {
                    None => {
                        if s != fmi2Error {
                            self.fail(Some(i), format!("fmi2SetFMUstate(NULL) returned {s}"));
                        }
                        (s, None)
                    }
                    Some(k) => {
                        self.stats.expensive += 1;
                        must(self, true, s, "own state");
                        self.stats.state_restores += 1;
                        self.slots[i].restored = true;
                        let layer = self.slots[i].states[k].layer;
                        self.slots[i].good_steps = 0;
                        (s, (legal && s == fmi2OK).then_some(layer))
                    }
                }
            }
            Op::FreeFmuState => {
                let n = self.slots[i].states.len();
                let variant = if n > 0 && self.rng.chance(0.8) {
                    0
                } else {
                    1 + self.rng.below(2)
                };
                self.note(format!("fmi2FreeFMUstate(variant {variant})"));
                match variant {
                    0 => {
                        let k = self.rng.below(n);
                        let mut p = self.slots[i].states[k].ptr;
                        // SAFETY: a live state of this FMU.
                        let s = unsafe { (api.free_fmu_state)(c, &mut p) };
                        must(self, true, s, "live state");
                        if s == fmi2OK {
                            if !p.is_null() {
                                self.fail(Some(i), "fmi2FreeFMUstate left *state non-NULL".into());
                            }
                            self.slots[i].states.remove(k);
                        }
                        (s, None)
                    }
                    1 => {
                        let mut p: fmi2FMUstate = ptr::null_mut();
                        // SAFETY: points to NULL: nothing to free.
                        let s = unsafe { (api.free_fmu_state)(c, &mut p) };
                        must(self, true, s, "*state NULL frees nothing");
                        (s, None)
                    }
                    _ => {
                        // SAFETY: NULL pointer argument, which the layer must refuse.
                        let s = unsafe { (api.free_fmu_state)(c, ptr::null_mut()) };
                        if s != fmi2Error {
                            self.fail(Some(i), format!("fmi2FreeFMUstate(NULL) returned {s}"));
                        }
                        (s, None)
                    }
                }
            }
            Op::SerializedSize | Op::Serialize => self.serialize(i, op, legal),
            Op::DeSerialize => self.deserialize(i, legal),
            Op::GetDirectionalDerivative => {
                let vr = 1u32;
                let dv = 1.0;
                let mut out = 0.0;
                self.note(op.name().into());
                // SAFETY: one-element arrays.
                let s =
                    unsafe { (api.get_directional_derivative)(c, &vr, 1, &vr, 1, &dv, &mut out) };
                if legal && s != fmi2Error {
                    self.fail(Some(i), format!("unsupported {} returned {s}", op.name()));
                }
                (s, None)
            }
            Op::SetRealInputDerivatives => {
                let vr = 1u32;
                let order = 1;
                let v = 1.0;
                self.note(op.name().into());
                // SAFETY: one-element arrays.
                let s = unsafe { (api.set_real_input_derivatives)(c, &vr, 1, &order, &v) };
                if legal && s != fmi2Error {
                    self.fail(Some(i), format!("unsupported {} returned {s}", op.name()));
                }
                (s, None)
            }
            Op::GetRealOutputDerivatives => {
                let vr = 1u32;
                let order = 1;
                let mut v = 0.0;
                self.note(op.name().into());
                // SAFETY: one-element arrays.
                let s = unsafe { (api.get_real_output_derivatives)(c, &vr, 1, &order, &mut v) };
                if legal && s != fmi2Error {
                    self.fail(Some(i), format!("unsupported {} returned {s}", op.name()));
                }
                (s, None)
            }
            Op::DoStep => self.do_step(i, legal),
            Op::CancelStep => {
                self.note("fmi2CancelStep".into());
                // SAFETY: live component.
                let s = unsafe { (api.cancel_step)(c) };
                (s, None)
            }
            Op::GetStatus
            | Op::GetRealStatus
            | Op::GetIntegerStatus
            | Op::GetBooleanStatus
            | Op::GetStringStatus => self.status_query(i, op, legal),
            Op::Platform | Op::Version | Op::Instantiate | Op::FreeInstance => unreachable!(),
        }
    }

    fn after_reset(&mut self, i: usize) -> Layer {
        self.slots[i].good_steps = 0;
        self.slots[i].restored = false;
        Layer::fresh()
    }

    fn get_values(&mut self, i: usize, op: Op, legal: bool) -> (fmi2Status, Option<Layer>) {
        let kind = match op {
            Op::GetReal => 0,
            Op::GetInteger => 1,
            _ => 2,
        };
        let c = self.slots[i].fmu.c;
        let n = self.rng.below(5);
        let vrs: Vec<u32> = (0..n).map(|_| self.pick_vr(kind)).collect();
        let all_valid = vrs.iter().all(|vr| self.var(kind, *vr).is_some());
        let pointer = self.rng.below(20);
        self.note(format!("{}({vrs:?}, pointer variant {pointer})", op.name()));
        // Space for a misaligned view: one extra element, then offset by one byte.
        let mut buf = vec![0u64; n + 1];
        let base = buf.as_mut_ptr().cast::<u8>();
        // SAFETY: live component; arrays hold n elements, or are NULL (refused before use), or
        // misaligned (refused before use: the layer checks alignment first).
        let s = unsafe {
            let (vr_p, out_p): (*const u32, *mut u8) = match pointer {
                0 if n > 0 => (ptr::null(), base),
                1 if n > 0 => (vrs.as_ptr(), ptr::null_mut()),
                2 if n > 0 => (vrs.as_ptr(), base.add(1)),
                _ => (vrs.as_ptr(), base),
            };
            match kind {
                0 => (self.t.api.get_real)(c, vr_p, n, out_p.cast()),
                1 => (self.t.api.get_integer)(c, vr_p, n, out_p.cast()),
                _ => (self.t.api.get_boolean)(c, vr_p, n, out_p.cast()),
            }
        };
        let bad_pointer = n > 0 && pointer <= 2;
        if legal {
            if bad_pointer && s != fmi2Error {
                self.fail(
                    Some(i),
                    format!("{} with a bad pointer returned {s}", op.name()),
                );
            }
            if !bad_pointer && all_valid && s != fmi2OK {
                self.fail(
                    Some(i),
                    format!("{} of valid vrs {vrs:?} returned {s}", op.name()),
                );
            }
            if !bad_pointer && !all_valid && s != fmi2Error {
                self.fail(
                    Some(i),
                    format!("{} of unknown vrs {vrs:?} returned {s}", op.name()),
                );
            }
            if !bad_pointer && !all_valid {
                let first_bad = *vrs
                    .iter()
                    .find(|vr| self.var(kind, **vr).is_none())
                    .unwrap();
                let named = self.slots[i]
                    .fmu
                    .rec
                    .lines
                    .lock()
                    .unwrap()
                    .iter()
                    .any(|l| l.message.contains(&format!("vr {first_bad}")));
                if !named {
                    self.fail(
                        Some(i),
                        format!("refusal of vr {first_bad} does not name it"),
                    );
                }
            }
            if s == fmi2OK && kind == 0 {
                // SAFETY: n f64 were written into the aligned buffer.
                let vals = unsafe { std::slice::from_raw_parts(base.cast::<f64>(), n) };
                for (vr, v) in vrs.iter().zip(vals) {
                    if v.is_nan() && self.t.tolerated_nan.contains(vr) {
                        self.stats.tolerated_nan += 1;
                    } else if v.is_nan() {
                        // Known bug (plant): after fmi2SetFMUstate of a state whose parameters
                        // never validated, the outputs use them; counted and reported.
                        let phase = self.slots[i].layer.phase;
                        if self.slots[i].restored
                            && matches!(phase, Phase::InitializationMode | Phase::Error)
                        {
                            self.stats.nan_in_initialization += 1;
                        } else {
                            self.fail(Some(i), format!("fmi2GetReal vr {vr} returned NaN"));
                        }
                    }
                }
            }
        }
        drop(buf);
        (s, None)
    }

    fn set_values(&mut self, i: usize, op: Op, legal: bool) -> (fmi2Status, Option<Layer>) {
        let kind = match op {
            Op::SetReal => 0,
            Op::SetInteger => 1,
            _ => 2,
        };
        let c = self.slots[i].fmu.c;
        let phase = self.slots[i].layer.phase;
        let n = if self.rng.chance(0.7) {
            1
        } else {
            self.rng.below(4)
        };
        let mut vrs = Vec::with_capacity(n);
        let mut vals = Vec::with_capacity(n);
        for _ in 0..n {
            let vr = self.pick_vr(kind);
            let var = self.var(kind, vr).cloned();
            let v = match kind {
                0 => Value::Real(self.real_value(var.as_ref())),
                1 => Value::Integer(self.integer_value(var.as_ref())),
                _ => Value::Boolean(*self.rng.pick(&[0, 1, 1, 2, -1])),
            };
            let v = self.bounded(var.as_ref(), v);
            vrs.push(vr);
            vals.push(v);
        }
        // Predict: must fail (unknown vr, output, NaN, fixed parameter after initialisation),
        // must succeed (a finite input), or either.
        let mut must_fail = false;
        let mut must_succeed = true;
        for (vr, v) in vrs.iter().zip(&vals) {
            match self.var(kind, *vr) {
                None => must_fail = true,
                Some(var) => {
                    let nan = matches!(v, Value::Real(x) if x.is_nan());
                    let fixed_late = var.causality == Causality::Parameter
                        && var.variability == Variability::Fixed
                        && phase == Phase::StepComplete;
                    if var.causality == Causality::Output || nan || fixed_late {
                        must_fail = true;
                    }
                    // an input outside its declared [min, max] may be refused (FMI 2.0, 2.2.7)
                    let declared =
                        |x: f64| var.min.is_none_or(|m| x >= m) && var.max.is_none_or(|m| x <= m);
                    let finite_input = var.causality == Causality::Input
                        && matches!(v, Value::Real(x) if x.is_finite() && declared(*x));
                    if !finite_input {
                        must_succeed = false;
                    }
                }
            }
        }
        let pointer = self.rng.below(25);
        let bad_pointer = n > 0 && pointer <= 1;
        self.note(format!(
            "{}({vrs:?}, {vals:?}, pointer variant {pointer})",
            op.name()
        ));
        let reals: Vec<f64> = vals
            .iter()
            .map(|v| if let Value::Real(x) = v { *x } else { 0.0 })
            .collect();
        let ints: Vec<i32> = vals
            .iter()
            .map(|v| match v {
                Value::Integer(x) | Value::Boolean(x) => *x,
                Value::Real(_) => 0,
            })
            .collect();
        // SAFETY: live component; arrays hold n elements or are NULL (refused before use).
        let s = unsafe {
            let vr_p = if n > 0 && pointer == 0 {
                ptr::null()
            } else {
                vrs.as_ptr()
            };
            match kind {
                0 => {
                    let p = if n > 0 && pointer == 1 {
                        ptr::null()
                    } else {
                        reals.as_ptr()
                    };
                    (self.t.api.set_real)(c, vr_p, n, p)
                }
                1 => {
                    let p = if n > 0 && pointer == 1 {
                        ptr::null()
                    } else {
                        ints.as_ptr()
                    };
                    (self.t.api.set_integer)(c, vr_p, n, p)
                }
                _ => {
                    let p = if n > 0 && pointer == 1 {
                        ptr::null()
                    } else {
                        ints.as_ptr()
                    };
                    (self.t.api.set_boolean)(c, vr_p, n, p)
                }
            }
        };
        if legal {
            if (bad_pointer || must_fail) && s != fmi2Error {
                self.fail(
                    Some(i),
                    format!("{} must be refused but returned {s}", op.name()),
                );
            }
            if !bad_pointer && must_succeed && !must_fail && s != fmi2OK {
                self.fail(
                    Some(i),
                    format!("{} of finite inputs returned {s}", op.name()),
                );
            }
            if s == fmi2OK && n > 0 && phase != Phase::Instantiated {
                self.read_back(i, kind, &vrs, &vals);
            }
        }
        (s, None)
    }

    /// A value set with fmi2OK reads back bit for bit (the last write of a vr wins).
    fn read_back(&mut self, i: usize, kind: u8, vrs: &[u32], vals: &[Value]) {
        let c = self.slots[i].fmu.c;
        for (k, vr) in vrs.iter().enumerate() {
            if vrs[k + 1..].contains(vr) {
                continue;
            }
            let (s, got) = match kind {
                0 => {
                    let mut v = f64::NAN;
                    // SAFETY: one element.
                    let s = unsafe { (self.t.api.get_real)(c, vr, 1, &mut v) };
                    (s, Value::Real(v))
                }
                1 => {
                    let mut v = 0;
                    // SAFETY: one element.
                    let s = unsafe { (self.t.api.get_integer)(c, vr, 1, &mut v) };
                    (s, Value::Integer(v))
                }
                _ => {
                    let mut v = 0;
                    // SAFETY: one element.
                    let s = unsafe { (self.t.api.get_boolean)(c, vr, 1, &mut v) };
                    (s, Value::Boolean(v))
                }
            };
            let want = match vals[k] {
                Value::Boolean(b) => Value::Boolean(i32::from(b != 0)),
                v => v,
            };
            let same = match (got, want) {
                (Value::Real(a), Value::Real(b)) => a.to_bits() == b.to_bits(),
                (a, b) => a == b,
            };
            if s != fmi2OK || !same {
                self.fail(
                    Some(i),
                    format!("vr {vr} set to {want:?} reads back {got:?} (status {s})"),
                );
            }
        }
    }

    fn do_step(&mut self, i: usize, legal: bool) -> (fmi2Status, Option<Layer>) {
        let c = self.slots[i].fmu.c;
        let before = self.slots[i].layer;
        // The controller accepts only h = dt (relative tolerance 1e-9); the plant any finite h > 0.
        let dt = if legal && self.t.step_vr.is_some() {
            Some(self.current_dt(i))
        } else {
            None
        };
        // Mostly valid: a refused step ends the instance's stepping (phase Error).
        let mut h = match (self.rng.below(20), dt) {
            (0..=17, Some(dt)) => {
                if self.rng.chance(0.1) {
                    dt * (1.0 + 1e-12)
                } else {
                    dt
                }
            }
            (0..=17, None) if !self.t.plain_steps.is_empty() => *self.rng.pick(self.t.plain_steps),
            (0..=17, None) => 0.1,
            (18, Some(dt)) => dt * *self.rng.pick(&[1.01, 0.5, 2.0, 1.0 + 1e-6, -1.0]),
            _ => *self.rng.pick(BAD_STEPS),
        };
        let t = if self.rng.chance(0.85) {
            before.last_successful_time
        } else {
            *self
                .rng
                .pick(&[0.0, -1.0, 1e300, f64::NAN, f64::INFINITY, 12.5])
        };
        let size_ok = |h: f64| match dt {
            Some(dt) => h.is_finite() && (h - dt).abs() <= 1e-9 * dt,
            None => h.is_finite() && h > 0.0,
        };
        // The layer's documented time rule: t must be the last successful time, within
        // max(1e-12 |time|, 1e-9 h).
        let on_time = (t - before.last_successful_time).abs()
            <= (1e-12 * before.last_successful_time.abs()).max(1e-9 * h);
        let mut accepted = legal && t.is_finite() && on_time && size_ok(h);
        let over_budget = self.slots[i].good_steps >= self.t.max_good_steps_per_life
            || self.stats.good_steps >= self.paced(self.t.max_good_steps);
        if accepted && over_budget {
            self.stats.budget_blocked_steps += 1;
            h = -1.0;
            accepted = false;
        }
        self.note(format!("fmi2DoStep(t {t}, h {h})"));
        // SAFETY: live component.
        let s = unsafe { (self.t.api.do_step)(c, t, h, fmi2True) };
        if !legal {
            return (s, None);
        }
        let controller = self.t.step_vr.is_some();
        if accepted != (s <= fmi2Discard) || (controller && s == fmi2Discard) {
            self.fail(
                Some(i),
                format!("fmi2DoStep(t {t}, h {h}) (accepted: {accepted}) returned {s}"),
            );
        }
        match s {
            x if x <= fmi2Warning => {
                self.stats.good_steps += 1;
                self.slots[i].good_steps += 1;
                // The check calls the FMU too; keep this call's lines for `check_common`.
                let own = self.slots[i].fmu.take_lines();
                let vars: Vec<Variable> = self
                    .t
                    .vars
                    .iter()
                    .filter(|v| !self.t.tolerated_nan.contains(&v.vr))
                    .cloned()
                    .collect();
                if let Err(why) = (self.t.check_after_step)(&self.slots[i].fmu, &vars) {
                    self.fail(Some(i), format!("after fmi2DoStep(t {t}, h {h}): {why}"));
                }
                self.slots[i].fmu.take_lines();
                *self.slots[i].fmu.rec.lines.lock().unwrap() = own;
                let after = Layer {
                    phase: Phase::StepComplete,
                    last_step_status: s,
                    last_successful_time: t + h,
                };
                (s, Some(after))
            }
            x if x == fmi2Discard => {
                self.stats.discarded_steps += 1;
                let after = Layer {
                    phase: Phase::StepFailed,
                    last_step_status: s,
                    ..before
                };
                (s, Some(after))
            }
            _ => {
                self.stats.refused_steps += 1;
                let after = Layer {
                    phase: Phase::Error,
                    last_step_status: s,
                    ..before
                };
                (s, Some(after))
            }
        }
    }

    fn status_query(&mut self, i: usize, op: Op, legal: bool) -> (fmi2Status, Option<Layer>) {
        let c = self.slots[i].fmu.c;
        let layer = self.slots[i].layer;
        let kind = *self.rng.pick(&[0, 1, 2, 3, 0, 2, -1, 99]);
        let null = self.rng.chance(0.05);
        self.note(format!("{}(kind {kind}, null {null})", op.name()));
        let mut buf = [0u64; 2];
        let out: *mut u64 = if null {
            ptr::null_mut()
        } else {
            buf.as_mut_ptr()
        };
        // SAFETY: live component; `out` is NULL or 16 writable aligned bytes.
        let s = unsafe {
            match op {
                Op::GetStatus => (self.t.api.get_status)(c, kind, out.cast()),
                Op::GetRealStatus => (self.t.api.get_real_status)(c, kind, out.cast()),
                Op::GetIntegerStatus => (self.t.api.get_integer_status)(c, kind, out.cast()),
                Op::GetBooleanStatus => (self.t.api.get_boolean_status)(c, kind, out.cast()),
                _ => (self.t.api.get_string_status)(c, kind, out.cast()),
            }
        };
        if !legal {
            return (s, None);
        }
        if null {
            if s != fmi2Error {
                self.fail(
                    Some(i),
                    format!("{} with a NULL value returned {s}", op.name()),
                );
            }
            return (s, None);
        }
        let answered = matches!(
            (op, kind),
            (Op::GetStatus, 0) | (Op::GetRealStatus, 2) | (Op::GetBooleanStatus, 3)
        );
        if answered != (s == fmi2OK) {
            self.fail(Some(i), format!("{}(kind {kind}) returned {s}", op.name()));
        }
        if !answered && (0..=3).contains(&kind) && s != fmi2Discard {
            self.fail(
                Some(i),
                format!(
                    "{}(unanswered kind {kind}) returned {s}, not fmi2Discard",
                    op.name()
                ),
            );
        }
        if s == fmi2OK {
            match op {
                Op::GetStatus => {
                    let v = buf[0] as u32 as i32;
                    if v != layer.last_step_status {
                        self.fail(
                            Some(i),
                            format!(
                                "fmi2DoStepStatus is {v}, last DoStep returned {}",
                                layer.last_step_status
                            ),
                        );
                    }
                }
                Op::GetRealStatus => {
                    let v = f64::from_bits(buf[0]);
                    if v.to_bits() != layer.last_successful_time.to_bits() {
                        self.fail(
                            Some(i),
                            format!(
                                "fmi2LastSuccessfulTime is {v}, expected {}",
                                layer.last_successful_time
                            ),
                        );
                    }
                }
                _ => {}
            }
        }
        (s, None)
    }

    fn serialize(&mut self, i: usize, op: Op, legal: bool) -> (fmi2Status, Option<Layer>) {
        let c = self.slots[i].fmu.c;
        let n = self.slots[i].states.len();
        let k = (n > 0 && self.rng.chance(0.9)).then(|| self.rng.below(n));
        let p = k.map_or(ptr::null_mut(), |k| self.slots[i].states[k].ptr);
        let mut size = 0usize;
        self.note(format!("{}(state {k:?})", op.name()));
        // SAFETY: `p` is NULL or a live state; `size` is writable.
        let s = unsafe { (self.t.api.serialized_fmu_state_size)(c, p, &mut size) };
        if op == Op::SerializedSize || !legal || s != fmi2OK {
            if legal && k.is_some() != (s == fmi2OK) {
                self.fail(
                    Some(i),
                    format!("fmi2SerializedFMUstateSize(state {k:?}) returned {s}"),
                );
            }
            return (s, None);
        }
        // A second call on the same instance, checked by the same frame afterwards.
        self.slots[i].fmu.take_lines();
        let short = self.rng.chance(0.1);
        let len = if short { size / 2 } else { size };
        let mut bytes = vec![0u8; len.max(1)];
        // SAFETY: the buffer holds `len` writable bytes.
        let s = unsafe { (self.t.api.serialize_fmu_state)(c, p, bytes.as_mut_ptr().cast(), len) };
        if short != (s == fmi2Error) || (!short && s != fmi2OK) {
            self.fail(
                Some(i),
                format!("fmi2SerializeFMUstate(size {len} of {size}) returned {s}"),
            );
        }
        if s == fmi2OK {
            bytes.truncate(len);
            let layer = self.slots[i].states[k.unwrap()].layer;
            if self.slots[i].serialized.len() >= 4 {
                self.slots[i].serialized.remove(0);
            }
            self.slots[i].serialized.push((bytes, layer));
        }
        (s, None)
    }

    fn deserialize(&mut self, i: usize, legal: bool) -> (fmi2Status, Option<Layer>) {
        let c = self.slots[i].fmu.c;
        let n = self.slots[i].serialized.len();
        let (mut bytes, layer) = if n > 0 {
            self.slots[i].serialized[self.rng.below(n)].clone()
        } else {
            (vec![1, 2, 3], Layer::fresh())
        };
        let corrupt = n == 0 || self.rng.chance(0.3);
        if n > 0 && corrupt {
            if self.rng.chance(0.5) {
                let k = self.rng.below(bytes.len());
                bytes[k] ^= 1 << self.rng.below(8);
            } else {
                let keep = self.rng.below(bytes.len());
                bytes.truncate(keep);
            }
        }
        let mut p: fmi2FMUstate = ptr::null_mut();
        self.note(format!(
            "fmi2DeSerializeFMUstate({} bytes, corrupt {corrupt})",
            bytes.len()
        ));
        // SAFETY: `bytes` holds bytes.len() readable bytes; `p` is NULL.
        let s = unsafe {
            (self.t.api.de_serialize_fmu_state)(c, bytes.as_ptr().cast(), bytes.len(), &mut p)
        };
        if legal && corrupt != (s == fmi2Error) {
            self.fail(
                Some(i),
                format!("fmi2DeSerializeFMUstate(corrupt {corrupt}) returned {s}"),
            );
        }
        if s == fmi2OK {
            if p.is_null() {
                self.fail(
                    Some(i),
                    "fmi2DeSerializeFMUstate returned OK and a NULL state".into(),
                );
            }
            self.slots[i].states.push(Held { ptr: p, layer });
        }
        (s, None)
    }
}

use std::ffi::CStr;

/// The standard post-step check: no Real output is NaN.
pub fn outputs_not_nan(f: &Fmu, vars: &[Variable]) -> Result<(), String> {
    for v in vars
        .iter()
        .filter(|v| v.causality == Causality::Output && kind_of(v) == 0)
    {
        let mut x = f64::NAN;
        // SAFETY: one element; GetReal is legal after a successful step.
        let s = unsafe { (f.api.get_real)(f.c, &v.vr, 1, &mut x) };
        if s != fmi2OK || x.is_nan() {
            return Err(format!("output {} is {x} (status {s})", v.name));
        }
    }
    Ok(())
}
