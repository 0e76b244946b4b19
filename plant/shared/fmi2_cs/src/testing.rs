//! The in-process importer of the tests (feature `test-support`, never in an FMU build): the test
//! logger (recording every line), the exported functions of one FMU as a table of C function
//! pointers ([`Api`], filled by [`fmu_api!`](crate::fmu_api) from the symbols `export_fmu!`
//! expanded in the test binary), one instance with its log ([`Fmu`]), a counting global allocator
//! and glibc's whole-process heap counter. Used by this crate's C API test and by the reliability
//! tests of both FMUs, so that the importer the tests stand in for is written once.
//!
//! The logger trick: stable Rust cannot define a C-variadic function, so the logger is an
//! `extern "C"` function taking the one vararg the layer passes (`"%s"`, then `char*`) as a sixth
//! fixed parameter, transmuted to the variadic type. On x86_64 System V a variadic call puts its
//! first six integer/pointer arguments in rdi, rsi, rdx, rcx, r8, r9 exactly as a fixed call does
//! (the extra `al` vector-register count is ignored by a non-variadic callee); on aarch64 Linux
//! (AAPCS64, unlike Apple's ABI) anonymous arguments also go in x0..x7. So reading the vararg as a
//! fixed sixth parameter is correct there, and the module exists only on those targets.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::ffi::{CStr, CString, c_char, c_void};
use std::ptr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicIsize, AtomicUsize, Ordering};

use crate::Phase;
use crate::ffi::*;

// ---------------------------------------------------------------- the importer's logger

/// One line the FMU logged.
#[derive(Debug, Clone)]
pub struct Line {
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

/// Where one instance's logger writes. `drop_lines` keeps only the non-OK lines (long runs);
/// `count` counts every line.
#[derive(Debug, Default)]
pub struct Recorder {
    pub lines: Mutex<Vec<Line>>,
    pub count: AtomicUsize,
    pub bad_format: AtomicUsize,
    pub drop_lines: AtomicBool,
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
    // SAFETY: `env` is the Recorder the caller of `callbacks` put in componentEnvironment; it
    // outlives the instance (an `Fmu` frees the instance before its recorder).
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

/// Callbacks whose logger writes to `rec`; `rec` must outlive every instance given them.
pub fn callbacks(rec: &Recorder) -> fmi2CallbackFunctions {
    // SAFETY: see the module docs: on the targets this module is built for, a variadic call with
    // one pointer vararg reaches a function with that pointer as a sixth fixed parameter unchanged.
    // Both are `Option` of a function pointer, so the transmute keeps `Some`.
    let logger = unsafe {
        std::mem::transmute::<Option<FixedLogger>, fmi2CallbackLogger>(Some(test_logger))
    };
    fmi2CallbackFunctions {
        logger,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: rec as *const Recorder as *mut c_void,
    }
}

// ---------------------------------------------------------------- the exported functions

macro_rules! api_struct {
    ( ; $($field:ident = $sym:ident : $ty:ident,)*) => {
        /// The exported functions of one FMU, as an importer would resolve them, plus the layer's
        /// phase query for the same model.
        #[derive(Debug, Clone, Copy)]
        pub struct Api {
            pub guid: &'static str,
            $(pub $field: $ty,)*
            pub phase: unsafe fn(fmi2Component) -> Option<Phase>,
        }
    };
}
crate::with_cs_functions!([api_struct]);

/// `fmu_api!(two_link_arm; two_link_arm::Plant)`: the [`Api`](crate::testing::Api) of the symbols
/// `export_fmu!` expanded at that path (`crate` for the test binary's own root).
#[macro_export]
macro_rules! fmu_api {
    ($($p:ident)::+ ; $model:ty) => {{
        use $($p)::+ as exports;
        $crate::with_cs_functions!([$crate::__fmu_api_fields] exports, $model)
    }};
}

/// The expansion of `fmu_api!` over the list of `with_cs_functions!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmu_api_fields {
    ($exports:ident, $model:ty ; $($field:ident = $sym:ident : $ty:ident,)*) => {
        $crate::testing::Api {
            guid: <$model as $crate::Model>::GUID,
            $($field: $exports::$sym,)*
            phase: $crate::glue::phase::<$model>,
        }
    };
}

// ---------------------------------------------------------------- one instance

/// fmi2Instantiate with these arguments and fresh callbacks; the component (NULL when refused)
/// and the recorder its logger writes to. The callbacks struct dies on return: the layer must
/// have copied it.
pub fn instantiate(
    api: &Api,
    name: &str,
    fmu_type: fmi2Type,
    guid: &str,
    logging_on: bool,
) -> (fmi2Component, Box<Recorder>) {
    let rec = Box::new(Recorder::default());
    let cb = callbacks(&rec);
    let name = CString::new(name).unwrap();
    let guid = CString::new(guid).unwrap();
    // SAFETY: valid NUL-terminated strings and callbacks whose recorder the caller keeps.
    let c = unsafe {
        (api.instantiate)(
            name.as_ptr(),
            fmu_type,
            guid.as_ptr(),
            c"file:///nonexistent/resources".as_ptr(),
            &cb,
            fmi2False,
            if logging_on { fmi2True } else { fmi2False },
        )
    };
    (c, rec)
}

/// One live instance and the recorder its logger writes to. Not `Send` by itself (raw pointer);
/// create it on the thread that uses it. Dropping it frees the instance and asserts that every
/// log line used the format `"%s"`.
#[derive(Debug)]
pub struct Fmu {
    pub api: Api,
    pub c: fmi2Component,
    pub rec: Box<Recorder>,
}

impl Fmu {
    /// Instantiate (Co-Simulation, right GUID); panics with the log when refused.
    pub fn new(api: Api, name: &str, logging_on: bool) -> Fmu {
        let (c, rec) = instantiate(&api, name, fmi2CoSimulation, api.guid, logging_on);
        assert!(
            !c.is_null(),
            "fmi2Instantiate refused: {:?}",
            rec.lines.lock().unwrap()
        );
        Fmu { api, c, rec }
    }

    /// Instantiated, set up at t0 and initialized (phase StepComplete); panics with the log on
    /// failure.
    pub fn ready(api: Api, name: &str, t0: f64) -> Fmu {
        let f = Fmu::new(api, name, false);
        f.init(t0);
        assert_eq!(f.exit_init(), fmi2OK, "{}", f.log_text());
        f
    }

    pub fn phase(&self) -> Phase {
        // SAFETY: `c` is live and of this Api's model.
        unsafe { (self.api.phase)(self.c) }.expect("non-NULL component")
    }

    /// A copy of the lines logged so far.
    pub fn lines(&self) -> Vec<Line> {
        self.rec.lines.lock().unwrap().clone()
    }

    pub fn take_lines(&self) -> Vec<Line> {
        std::mem::take(&mut *self.rec.lines.lock().unwrap())
    }

    pub fn clear_log(&self) {
        self.rec.lines.lock().unwrap().clear();
    }

    /// Whether a logged message contains `needle`.
    pub fn logged(&self, needle: &str) -> bool {
        self.rec
            .lines
            .lock()
            .unwrap()
            .iter()
            .any(|l| l.message.contains(needle))
    }

    pub fn log_text(&self) -> String {
        let lines = self.rec.lines.lock().unwrap();
        lines
            .iter()
            .map(|l| format!("[{}] {}: {}", l.status, l.category, l.message))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Setup at t0, enter initialisation; panics with the log on failure.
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

    /// The value of `vr`; panics with the log unless fmi2OK.
    pub fn get_real(&self, vr: u32) -> f64 {
        let mut v = f64::NAN;
        // SAFETY: live component, one element each.
        let s = unsafe { (self.api.get_real)(self.c, &vr, 1, &mut v) };
        assert_eq!(s, fmi2OK, "get_real({vr}): {}", self.log_text());
        v
    }

    /// The value of `vr`; panics with the log unless fmi2OK.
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

    /// A new FMU state of the current one; panics with the log unless fmi2OK.
    pub fn get_state(&self) -> fmi2FMUstate {
        let mut state: fmi2FMUstate = ptr::null_mut();
        // SAFETY: live component; `state` is NULL before, a live state after.
        let s = unsafe { (self.api.get_fmu_state)(self.c, &mut state) };
        assert_eq!(s, fmi2OK, "fmi2GetFMUstate: {}", self.log_text());
        state
    }

    /// fmi2SetFMUstate.
    ///
    /// # Safety
    /// `state` is NULL or a live state of this instance's FMU.
    pub unsafe fn set_state(&self, state: fmi2FMUstate) -> fmi2Status {
        // SAFETY: live component; `state` as the caller promised.
        unsafe { (self.api.set_fmu_state)(self.c, state) }
    }

    /// fmi2FreeFMUstate (sets `state` to NULL on success).
    ///
    /// # Safety
    /// `state` is NULL or a live state of this instance's FMU.
    pub unsafe fn free_state(&self, state: &mut fmi2FMUstate) -> fmi2Status {
        // SAFETY: live component; `state` as the caller promised.
        unsafe { (self.api.free_fmu_state)(self.c, state) }
    }

    /// Serialize `state`, deserialize the bytes into a second state and free that one, asserting
    /// fmi2OK at each call (the allocating path of the FMU-state functions).
    ///
    /// # Safety
    /// `state` is a live state of this instance's FMU.
    pub unsafe fn serialize_round_trip(&self, state: fmi2FMUstate) {
        let mut size = 0;
        let mut copy: fmi2FMUstate = ptr::null_mut();
        // SAFETY: live component, `state` as the caller promised; the buffers have the sizes
        // passed, and `copy` is a new state of this FMU.
        unsafe {
            let s = (self.api.serialized_fmu_state_size)(self.c, state, &mut size);
            assert_eq!(s, fmi2OK, "{}", self.log_text());
            let mut bytes = vec![0u8; size];
            let s = (self.api.serialize_fmu_state)(self.c, state, bytes.as_mut_ptr().cast(), size);
            assert_eq!(s, fmi2OK, "{}", self.log_text());
            let s =
                (self.api.de_serialize_fmu_state)(self.c, bytes.as_ptr().cast(), size, &mut copy);
            assert_eq!(s, fmi2OK, "{}", self.log_text());
            assert_eq!(self.free_state(&mut copy), fmi2OK, "{}", self.log_text());
        }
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

/// Live bytes, live allocations and all allocations so far of everything allocated through the
/// Rust global allocator of the test binary (the FMU linked in-process, the harness, the test
/// framework), while [`CountingAlloc`] is installed.
pub static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);
pub static LIVE_ALLOCS: AtomicIsize = AtomicIsize::new(0);
pub static TOTAL_ALLOCS: AtomicUsize = AtomicUsize::new(0);

/// A global allocator over `System` that counts; install with
/// `#[global_allocator] static A: CountingAlloc = CountingAlloc;`.
#[derive(Debug)]
pub struct CountingAlloc;

fn count_alloc(p: *mut u8, size: usize) {
    if !p.is_null() {
        LIVE_BYTES.fetch_add(size as isize, Ordering::Relaxed);
        LIVE_ALLOCS.fetch_add(1, Ordering::Relaxed);
        TOTAL_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call to `System` unchanged; the counters are atomics.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc(layout) };
        count_alloc(p, layout.size());
        p
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let p = unsafe { System.alloc_zeroed(layout) };
        count_alloc(p, layout.size());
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

// Every field is written by glibc; only two are read.
#[allow(dead_code)]
#[repr(C)]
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
