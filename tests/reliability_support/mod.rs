//! Shared harness of the reliability tests of both FMUs: a seeded generator, the importer's logger
//! (recording every line), the 34 exported functions of one FMU as a table of C function pointers
//! (`Api`, filled by `fmu_api!` from the crate's own `#[no_mangle]` symbols), one instance with its
//! log (`Fmu`), a counting global allocator, and glibc's whole-process heap counter.
//!
//! Used from `tests/reliability_*.rs` (controller) and, through `#[path]`, from
//! `plant/tests/reliability_*.rs` (plant): the two FMU crates cannot be linked into one binary, so
//! each binary fills its `Api` from the one crate it links.
//!
//! The logger trick (as in `plant/fmi2_cs/tests/c_api.rs`): stable Rust cannot define a C-variadic
//! function, so the logger is an `extern "C"` function taking the one vararg the layer passes
//! (`"%s"`, then `char*`) as a sixth fixed parameter, transmuted to the variadic type. On x86_64
//! System V and aarch64 Linux the first six integer/pointer arguments of a variadic call travel in
//! the same registers as those of a fixed call, so this reads the vararg correctly there.
#![allow(dead_code, clippy::missing_safety_doc)]

pub mod coupled;
pub mod dl;
pub mod misuse;

use std::alloc::{GlobalAlloc, Layout, System};
use std::ffi::{CStr, CString, c_char, c_void};
use std::sync::Mutex;
use std::sync::atomic::{AtomicIsize, AtomicUsize, Ordering};

use fmi2_cs::Phase;
pub use fmi2_cs::ffi::*;

// ---------------------------------------------------------------- seeded generator

/// SplitMix64: tiny, seeded, good enough to drive tests (no crate needed).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9e37_79b9_7f4a_7c15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
    /// Standard normal (Box-Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `name` from the environment as a number, or `default`.
pub fn env_usize(name: &str, default: usize) -> usize {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name} must be a non-negative integer, was {v:?}")),
        Err(_) => default,
    }
}

// ---------------------------------------------------------------- the importer's logger

/// One line the FMU logged.
#[derive(Debug, Clone)]
pub struct Line {
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

/// Where one instance's logger writes. `keep = false` only counts (long runs).
#[derive(Debug, Default)]
pub struct Recorder {
    pub lines: Mutex<Vec<Line>>,
    pub count: AtomicUsize,
    pub bad_format: AtomicUsize,
    pub drop_lines: std::sync::atomic::AtomicBool,
}

fn text(p: *const c_char) -> String {
    if p.is_null() {
        return "<NULL>".into();
    }
    // SAFETY: the layer passes NUL-terminated strings alive for the call.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

extern "C" fn test_logger(
    env: fmi2ComponentEnvironment,
    _instance_name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    arg: *const c_char,
) {
    // SAFETY: `env` is the boxed Recorder the harness put in componentEnvironment; it outlives the
    // instance (freed after fmi2FreeInstance).
    let rec = unsafe { &*(env as *const Recorder) };
    rec.count.fetch_add(1, Ordering::Relaxed);
    // SAFETY: the layer passes a NUL-terminated format.
    if format.is_null() || unsafe { CStr::from_ptr(format) } != c"%s" {
        rec.bad_format.fetch_add(1, Ordering::Relaxed);
    }
    if rec.drop_lines.load(Ordering::Relaxed) && status == fmi2OK {
        return;
    }
    rec.lines
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(Line {
            status,
            category: text(category),
            message: text(arg),
        });
}

type FixedLogger = extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    *const c_char,
);

/// Callbacks whose logger writes to `rec`.
pub fn callbacks(rec: &Recorder) -> fmi2CallbackFunctions {
    // SAFETY: see the module docs: on the targets these tests run on, a variadic call with one
    // pointer vararg reaches a function with that pointer as a sixth fixed parameter unchanged.
    let logger = unsafe {
        std::mem::transmute::<
            FixedLogger,
            unsafe extern "C" fn(
                fmi2ComponentEnvironment,
                fmi2String,
                fmi2Status,
                fmi2String,
                fmi2String,
                ...
            ),
        >(test_logger)
    };
    fmi2CallbackFunctions {
        logger: Some(logger),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: rec as *const Recorder as *mut c_void,
    }
}

// ---------------------------------------------------------------- the exported functions

/// The exported functions of one FMU, as an importer would resolve them, plus the layer's phase
/// query for the same model.
#[derive(Clone, Copy)]
pub struct Api {
    pub guid: &'static str,
    pub get_types_platform: fmi2GetTypesPlatformTYPE,
    pub get_version: fmi2GetVersionTYPE,
    pub set_debug_logging: fmi2SetDebugLoggingTYPE,
    pub instantiate: fmi2InstantiateTYPE,
    pub free_instance: fmi2FreeInstanceTYPE,
    pub setup_experiment: fmi2SetupExperimentTYPE,
    pub enter_initialization_mode: fmi2EnterInitializationModeTYPE,
    pub exit_initialization_mode: fmi2ExitInitializationModeTYPE,
    pub terminate: fmi2TerminateTYPE,
    pub reset: fmi2ResetTYPE,
    pub get_real: fmi2GetRealTYPE,
    pub get_integer: fmi2GetIntegerTYPE,
    pub get_boolean: fmi2GetBooleanTYPE,
    pub get_string: fmi2GetStringTYPE,
    pub set_real: fmi2SetRealTYPE,
    pub set_integer: fmi2SetIntegerTYPE,
    pub set_boolean: fmi2SetBooleanTYPE,
    pub set_string: fmi2SetStringTYPE,
    pub get_fmu_state: fmi2GetFMUstateTYPE,
    pub set_fmu_state: fmi2SetFMUstateTYPE,
    pub free_fmu_state: fmi2FreeFMUstateTYPE,
    pub serialized_fmu_state_size: fmi2SerializedFMUstateSizeTYPE,
    pub serialize_fmu_state: fmi2SerializeFMUstateTYPE,
    pub de_serialize_fmu_state: fmi2DeSerializeFMUstateTYPE,
    pub get_directional_derivative: fmi2GetDirectionalDerivativeTYPE,
    pub set_real_input_derivatives: fmi2SetRealInputDerivativesTYPE,
    pub get_real_output_derivatives: fmi2GetRealOutputDerivativesTYPE,
    pub do_step: fmi2DoStepTYPE,
    pub cancel_step: fmi2CancelStepTYPE,
    pub get_status: fmi2GetStatusTYPE,
    pub get_real_status: fmi2GetRealStatusTYPE,
    pub get_integer_status: fmi2GetIntegerStatusTYPE,
    pub get_boolean_status: fmi2GetBooleanStatusTYPE,
    pub get_string_status: fmi2GetStringStatusTYPE,
    pub phase: unsafe fn(fmi2Component) -> Option<Phase>,
}

/// `fmu_api!(two_link_arm; two_link_arm::Plant)`: the `Api` of the symbols exported at that path.
#[allow(unused_macros)]
macro_rules! fmu_api {
    ($($p:ident)::+ ; $model:ty) => {
        $crate::reliability_support::Api {
            guid: <$model as fmi2_cs::Model>::GUID,
            get_types_platform: $($p)::+::fmi2GetTypesPlatform,
            get_version: $($p)::+::fmi2GetVersion,
            set_debug_logging: $($p)::+::fmi2SetDebugLogging,
            instantiate: $($p)::+::fmi2Instantiate,
            free_instance: $($p)::+::fmi2FreeInstance,
            setup_experiment: $($p)::+::fmi2SetupExperiment,
            enter_initialization_mode: $($p)::+::fmi2EnterInitializationMode,
            exit_initialization_mode: $($p)::+::fmi2ExitInitializationMode,
            terminate: $($p)::+::fmi2Terminate,
            reset: $($p)::+::fmi2Reset,
            get_real: $($p)::+::fmi2GetReal,
            get_integer: $($p)::+::fmi2GetInteger,
            get_boolean: $($p)::+::fmi2GetBoolean,
            get_string: $($p)::+::fmi2GetString,
            set_real: $($p)::+::fmi2SetReal,
            set_integer: $($p)::+::fmi2SetInteger,
            set_boolean: $($p)::+::fmi2SetBoolean,
            set_string: $($p)::+::fmi2SetString,
            get_fmu_state: $($p)::+::fmi2GetFMUstate,
            set_fmu_state: $($p)::+::fmi2SetFMUstate,
            free_fmu_state: $($p)::+::fmi2FreeFMUstate,
            serialized_fmu_state_size: $($p)::+::fmi2SerializedFMUstateSize,
            serialize_fmu_state: $($p)::+::fmi2SerializeFMUstate,
            de_serialize_fmu_state: $($p)::+::fmi2DeSerializeFMUstate,
            get_directional_derivative: $($p)::+::fmi2GetDirectionalDerivative,
            set_real_input_derivatives: $($p)::+::fmi2SetRealInputDerivatives,
            get_real_output_derivatives: $($p)::+::fmi2GetRealOutputDerivatives,
            do_step: $($p)::+::fmi2DoStep,
            cancel_step: $($p)::+::fmi2CancelStep,
            get_status: $($p)::+::fmi2GetStatus,
            get_real_status: $($p)::+::fmi2GetRealStatus,
            get_integer_status: $($p)::+::fmi2GetIntegerStatus,
            get_boolean_status: $($p)::+::fmi2GetBooleanStatus,
            get_string_status: $($p)::+::fmi2GetStringStatus,
            phase: fmi2_cs::glue::phase::<$model>,
        }
    };
}
#[allow(unused_imports)]
pub(crate) use fmu_api;

// ---------------------------------------------------------------- one instance

/// One live instance and the recorder its logger writes to. Not `Send` by itself (raw pointer);
/// create it on the thread that uses it.
pub struct Fmu {
    pub api: Api,
    pub c: fmi2Component,
    pub rec: Box<Recorder>,
}

impl Fmu {
    /// Instantiate (Co-Simulation, right GUID); panics with the log when refused.
    pub fn new(api: Api, name: &str, logging_on: bool) -> Fmu {
        let rec = Box::new(Recorder::default());
        let cb = callbacks(&rec);
        let name_c = CString::new(name).unwrap();
        let guid = CString::new(api.guid).unwrap();
        // SAFETY: valid NUL-terminated strings and callbacks; the layer copies the callbacks.
        let c = unsafe {
            (api.instantiate)(
                name_c.as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                c"file:///nonexistent/resources".as_ptr(),
                &cb,
                fmi2False,
                if logging_on { fmi2True } else { fmi2False },
            )
        };
        assert!(
            !c.is_null(),
            "fmi2Instantiate refused: {:?}",
            rec.lines.lock().unwrap()
        );
        Fmu { api, c, rec }
    }

    pub fn phase(&self) -> Phase {
        // SAFETY: `c` is live and of this Api's model.
        unsafe { (self.api.phase)(self.c) }.expect("non-NULL component")
    }

    pub fn take_lines(&self) -> Vec<Line> {
        std::mem::take(&mut *self.rec.lines.lock().unwrap())
    }

    pub fn log_text(&self) -> String {
        let lines = self.rec.lines.lock().unwrap();
        lines
            .iter()
            .map(|l| format!("[{}] {}: {}", l.status, l.category, l.message))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Setup at t0, enter and exit initialisation; panics with the log on failure.
    pub fn init(&self, t0: f64) {
        // SAFETY: live component.
        unsafe {
            let s = (self.api.setup_experiment)(self.c, fmi2False, 0.0, t0, fmi2False, 0.0);
            assert_eq!(s, fmi2OK, "{}", self.log_text());
            let s = (self.api.enter_initialization_mode)(self.c);
            assert_eq!(s, fmi2OK, "{}", self.log_text());
        }
    }

    pub fn exit_init(&self) -> fmi2Status {
        // SAFETY: live component.
        unsafe { (self.api.exit_initialization_mode)(self.c) }
    }

    pub fn set_real(&self, vr: u32, v: f64) -> fmi2Status {
        // SAFETY: live component, one element each.
        unsafe { (self.api.set_real)(self.c, &vr, 1, &v) }
    }

    pub fn set_reals(&self, vrs: &[u32], vs: &[f64]) -> fmi2Status {
        assert_eq!(vrs.len(), vs.len());
        // SAFETY: live component, equal lengths.
        unsafe { (self.api.set_real)(self.c, vrs.as_ptr(), vrs.len(), vs.as_ptr()) }
    }

    pub fn set_integer(&self, vr: u32, v: i32) -> fmi2Status {
        // SAFETY: live component, one element each.
        unsafe { (self.api.set_integer)(self.c, &vr, 1, &v) }
    }

    pub fn set_boolean(&self, vr: u32, v: bool) -> fmi2Status {
        let b = if v { fmi2True } else { fmi2False };
        // SAFETY: live component, one element each.
        unsafe { (self.api.set_boolean)(self.c, &vr, 1, &b) }
    }

    pub fn get_reals(&self, vrs: &[u32], out: &mut [f64]) -> fmi2Status {
        assert_eq!(vrs.len(), out.len());
        // SAFETY: live component, equal lengths.
        unsafe { (self.api.get_real)(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) }
    }

    pub fn get_real(&self, vr: u32) -> f64 {
        let mut v = f64::NAN;
        // SAFETY: live component, one element each.
        let s = unsafe { (self.api.get_real)(self.c, &vr, 1, &mut v) };
        assert_eq!(s, fmi2OK, "get_real({vr}): {}", self.log_text());
        v
    }

    pub fn get_integer(&self, vr: u32) -> i32 {
        let mut v = -1;
        // SAFETY: live component, one element each.
        let s = unsafe { (self.api.get_integer)(self.c, &vr, 1, &mut v) };
        assert_eq!(s, fmi2OK, "get_integer({vr}): {}", self.log_text());
        v
    }

    pub fn do_step(&self, t: f64, h: f64) -> fmi2Status {
        // SAFETY: live component.
        unsafe { (self.api.do_step)(self.c, t, h, fmi2True) }
    }

    pub fn terminate(&self) -> fmi2Status {
        // SAFETY: live component.
        unsafe { (self.api.terminate)(self.c) }
    }

    pub fn reset(&self) -> fmi2Status {
        // SAFETY: live component.
        unsafe { (self.api.reset)(self.c) }
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: `c` is live and not used again; the recorder is dropped after this.
        unsafe { (self.api.free_instance)(self.c) };
        let bad = self.rec.bad_format.load(Ordering::Relaxed);
        if !std::thread::panicking() {
            assert_eq!(bad, 0, "log lines with a format other than \"%s\"");
        }
    }
}

// ---------------------------------------------------------------- memory accounting

/// Live bytes and live allocations of everything allocated through the Rust global allocator of
/// the test binary (the FMU linked in-process, the harness, the test framework).
pub static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);
pub static LIVE_ALLOCS: AtomicIsize = AtomicIsize::new(0);
pub static TOTAL_ALLOCS: AtomicUsize = AtomicUsize::new(0);

/// A global allocator over `System` that counts; install with
/// `#[global_allocator] static A: CountingAlloc = CountingAlloc;`.
pub struct CountingAlloc;

// SAFETY: forwards every call to `System` unchanged; the counters are atomics.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(layout.size() as isize, Ordering::Relaxed);
            LIVE_ALLOCS.fetch_add(1, Ordering::Relaxed);
            TOTAL_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(layout.size() as isize, Ordering::Relaxed);
            LIVE_ALLOCS.fetch_add(1, Ordering::Relaxed);
            TOTAL_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) };
        LIVE_BYTES.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        LIVE_ALLOCS.fetch_sub(1, Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(
                new_size as isize - layout.size() as isize,
                Ordering::Relaxed,
            );
            TOTAL_ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        p
    }
}

/// (live bytes, live allocations) of the Rust global allocator.
pub fn live() -> (isize, isize) {
    (
        LIVE_BYTES.load(Ordering::SeqCst),
        LIVE_ALLOCS.load(Ordering::SeqCst),
    )
}

#[repr(C)]
#[derive(Default)]
struct Mallinfo2 {
    arena: usize,
    ordblks: usize,
    smblks: usize,
    hblks: usize,
    hblkhd: usize,
    usmblks: usize,
    fsmblks: usize,
    uordblks: usize,
    fordblks: usize,
    keepcost: usize,
}

unsafe extern "C" {
    fn mallinfo2() -> Mallinfo2;
}

/// Bytes in use in glibc's heap, whole process (also what a dlopen'ed FMU allocated with its own
/// `System` allocator): `uordblks + hblkhd` of `mallinfo2`.
pub fn malloc_in_use() -> usize {
    // SAFETY: glibc >= 2.33 provides mallinfo2; it only reads allocator statistics.
    let m = unsafe { mallinfo2() };
    m.uordblks + m.hblkhd
}

/// Resident set size of this process [bytes] (from /proc/self/statm).
pub fn rss_bytes() -> usize {
    let s = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: usize = s
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    pages * 4096
}

/// Write `text` to `target/results/reliability/<name>` (for the summary); the workspace root is
/// found from this crate's manifest dir.
pub fn write_result(manifest_dir: &str, name: &str, text: &str) {
    let mut root = std::path::PathBuf::from(manifest_dir);
    while !root.join("Cargo.lock").exists() {
        if !root.pop() {
            return;
        }
    }
    let dir = root.join("target").join("results").join("reliability");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join(name), text);
}

/// `attribute="..."` of the element of `xml` that has `name="<name>"` (or of the root element when
/// `name` is None): enough for the generated model descriptions of this project.
pub fn xml_attribute(xml: &str, name: Option<&str>, attribute: &str) -> String {
    let start = match name {
        Some(n) => xml
            .find(&format!("name=\"{n}\""))
            .unwrap_or_else(|| panic!("no variable {n}")),
        None => xml
            .find("<fmiModelDescription")
            .expect("a model description"),
    };
    let rest = &xml[start..];
    let end = rest.find('>').unwrap();
    let key = format!("{attribute}=\"");
    let at = rest[..end]
        .find(&key)
        .unwrap_or_else(|| panic!("no {attribute} on {name:?}"));
    let value = &rest[at + key.len()..];
    value[..value.find('"').unwrap()].to_string()
}
