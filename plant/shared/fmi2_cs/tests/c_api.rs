//! The exported C API of `export_fmu!(Toy)`, called in-process the way an importer would, through
//! the test importer `fmi2_cs::testing` (whose logger reads the one vararg as a fixed parameter:
//! hence the targets this file is limited to).
#![cfg(all(
    target_os = "linux",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]

mod toy;

use std::ffi::{CStr, CString};
use std::ptr;

use fmi2_cs::ffi::*;
use fmi2_cs::testing::{Fmu, Recorder, callbacks, instantiate};
use toy::*;

fmi2_cs::export_fmu!(toy::Toy);

fn api() -> fmi2_cs::testing::Api {
    fmi2_cs::fmu_api!(crate; toy::Toy)
}

#[test]
fn platform_and_version_strings() {
    unsafe {
        assert_eq!(CStr::from_ptr(fmi2GetTypesPlatform()), c"default");
        assert_eq!(CStr::from_ptr(fmi2GetVersion()), c"2.0");
    }
}

#[test]
fn instantiate_refuses_wrong_guid_with_log_line() {
    let (c, rec) = instantiate(&api(), "a", fmi2CoSimulation, "{not-the-guid}", false);
    assert!(c.is_null());
    let lines = rec.lines.lock().unwrap();
    assert_eq!(lines.len(), 1);
    assert_eq!(lines[0].status, fmi2Error);
    assert!(lines[0].message.contains("GUID mismatch"), "{:?}", lines[0]);
    assert!(lines[0].message.contains(GUID) && lines[0].message.contains("{not-the-guid}"));
}

#[test]
fn instantiate_refuses_model_exchange_and_empty_name() {
    let (c, rec) = instantiate(&api(), "a", fmi2ModelExchange, GUID, false);
    assert!(c.is_null());
    assert!(
        rec.lines.lock().unwrap()[0]
            .message
            .contains("fmuType must be fmi2CoSimulation")
    );
    let (c, rec) = instantiate(&api(), "", fmi2CoSimulation, GUID, false);
    assert!(c.is_null());
    assert!(
        rec.lines.lock().unwrap()[0]
            .message
            .contains("instanceName")
    );
}

#[test]
fn instantiate_with_null_pointers_returns_null_without_crashing() {
    let rec = Recorder::default();
    let cb = callbacks(&rec);
    unsafe {
        let c = fmi2Instantiate(
            ptr::null(),
            fmi2CoSimulation,
            c"x".as_ptr(),
            ptr::null(),
            &cb,
            0,
            0,
        );
        assert!(c.is_null());
        let c = fmi2Instantiate(
            c"a".as_ptr(),
            fmi2CoSimulation,
            GUID.as_ptr().cast(),
            ptr::null(),
            ptr::null(),
            0,
            0,
        );
        assert!(c.is_null());
        let no_logger = fmi2CallbackFunctions { logger: None, ..cb };
        let guid = CString::new(GUID).unwrap();
        let c = fmi2Instantiate(
            c"a".as_ptr(),
            fmi2CoSimulation,
            guid.as_ptr(),
            ptr::null(),
            &no_logger,
            0,
            0,
        );
        assert!(c.is_null());
    }
    assert!(
        rec.lines.lock().unwrap()[0]
            .message
            .contains("instanceName is NULL")
    );
}

#[test]
fn null_component_is_an_error_everywhere() {
    let c = ptr::null_mut();
    let vr = 0;
    let mut x = 0.0;
    let mut st = fmi2OK;
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Error);
        assert_eq!(fmi2GetReal(c, &vr, 1, &mut x), fmi2Error);
        assert_eq!(fmi2SetReal(c, &vr, 1, &x), fmi2Error);
        assert_eq!(fmi2Reset(c), fmi2Error);
        assert_eq!(fmi2GetStatus(c, fmi2DoStepStatus, &mut st), fmi2Error);
        assert_eq!(fmi2SetDebugLogging(c, 1, 0, ptr::null()), fmi2Error);
        fmi2FreeInstance(c);
    }
}

#[test]
fn do_step_before_init_is_illegal_and_moves_to_error_until_reset() {
    let f = Fmu::new(api(), "seq", false);
    assert_eq!(f.do_step(0.0, 0.1), fmi2Error);
    assert!(f.logged("Illegal call sequence: fmi2DoStep is not allowed in phase Instantiated"));
    assert_eq!(f.phase(), fmi2_cs::Phase::Error);
    f.clear_log();
    assert_eq!(f.do_step(0.0, 0.1), fmi2Error);
    assert!(f.logged("Illegal call sequence: fmi2DoStep is not allowed in phase Error"));
    unsafe {
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2Error);
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        assert_eq!(f.phase(), fmi2_cs::Phase::Instantiated);
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
    }
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
}

#[test]
fn phases_follow_the_cs_state_machine() {
    use fmi2_cs::Phase::*;
    let f = Fmu::new(api(), "sm", false);
    unsafe {
        let mut x = 0.0;
        let vr = VR_X;
        // GetReal is not allowed before initialization mode.
        assert_eq!(fmi2GetReal(f.c, &vr, 1, &mut x), fmi2Error);
        assert_eq!(f.phase(), Error);
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        assert_eq!(
            fmi2SetupExperiment(f.c, fmi2True, 1e-6, 0.0, fmi2True, 1.0),
            fmi2OK
        );
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!(f.phase(), InitializationMode);
        assert_eq!(fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 0, 0.0), fmi2Error);
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
        assert_eq!(f.phase(), StepComplete);
        assert_eq!(fmi2Terminate(f.c), fmi2OK);
        assert_eq!(f.phase(), Terminated);
        assert_eq!(fmi2GetReal(f.c, &vr, 1, &mut x), fmi2OK);
        assert_eq!(f.do_step(0.0, 0.1), fmi2Error);
        assert_eq!(f.phase(), Error);
    }
}

#[test]
fn cancel_step_is_an_illegal_call() {
    let f = Fmu::ready(api(), "cancel", 0.0);
    assert_eq!(unsafe { fmi2CancelStep(f.c) }, fmi2Error);
    assert!(f.logged("Illegal call sequence: fmi2CancelStep is not allowed in phase StepComplete"));
    assert_eq!(f.phase(), fmi2_cs::Phase::Error);
}

#[test]
fn model_refusal_names_function_vr_and_value_and_keeps_phase() {
    let f = Fmu::ready(api(), "nan", 0.0);
    assert_eq!(f.set_real(VR_U, f64::NAN), fmi2Error);
    let lines = f.lines();
    let last = lines.last().unwrap();
    assert_eq!(last.message, "fmi2SetReal: vr 1: u must be finite, was NaN");
    assert_eq!(last.status, fmi2Error);
    assert_eq!(last.category, fmi2_cs::LOG_STATUS_ERROR);
    assert_eq!(f.phase(), fmi2_cs::Phase::StepComplete);
    // A parameter after initialization is the model's call too.
    assert_eq!(f.set_real(VR_K, 2.0), fmi2Error);
    assert!(f.logged(
        "fmi2SetReal: vr 0: k is a fixed parameter and cannot be set in phase StepComplete"
    ));
    assert_eq!(f.set_real(VR_U, 2.0), fmi2OK);
}

#[test]
fn first_failing_vr_stops_the_array() {
    let f = Fmu::new(api(), "array", false);
    let vrs = [VR_K, 77, VR_U];
    let vals = [3.0, 1.0, 4.0];
    assert_eq!(
        unsafe { fmi2SetReal(f.c, vrs.as_ptr(), 3, vals.as_ptr()) },
        fmi2Error
    );
    assert!(f.logged("fmi2SetReal: vr 77: unknown value reference 77"));
    unsafe { fmi2EnterInitializationMode(f.c) };
    assert_eq!(f.get_real(VR_K), 3.0);
    assert_eq!(
        f.get_real(VR_U),
        0.0,
        "elements after the failing vr must not be set"
    );
}

#[test]
fn null_arrays_with_nonzero_length_are_refused() {
    let f = Fmu::ready(api(), "nullarr", 0.0);
    let vr = VR_X;
    let mut x = 0.0;
    unsafe {
        assert_eq!(fmi2GetReal(f.c, ptr::null(), 1, &mut x), fmi2Error);
        assert_eq!(fmi2GetReal(f.c, &vr, 1, ptr::null_mut()), fmi2Error);
        assert_eq!(fmi2SetReal(f.c, &vr, 1, ptr::null()), fmi2Error);
        assert_eq!(fmi2GetReal(f.c, ptr::null(), 0, ptr::null_mut()), fmi2OK);
        let s: fmi2String = ptr::null();
        let vl = VR_LABEL;
        fmi2Reset(f.c);
        assert_eq!(fmi2SetString(f.c, &vl, 1, &s), fmi2Error);
    }
    assert!(f.logged("fmi2GetReal: vr array is NULL but its length is 1"));
    assert!(f.logged("fmi2GetReal: value array is NULL but its length is 1"));
    assert!(f.logged("fmi2SetString: vr 6: value is NULL"));
}

#[test]
fn panic_in_model_becomes_error_with_message_and_no_abort() {
    let f = Fmu::ready(api(), "panic", 0.0);
    assert_eq!(f.set_real(VR_PANIC, 1.5), fmi2Error);
    let last = f.lines().last().unwrap().clone();
    assert_eq!(last.status, fmi2Error);
    assert_eq!(
        last.message,
        "fmi2SetReal: vr 9: panic in model: toy panics on set of vr 9 to 1.5"
    );
    assert_eq!(f.phase(), fmi2_cs::Phase::Error);
    let mut v = 0.0;
    let vr = VR_PANIC;
    assert_eq!(unsafe { fmi2GetReal(f.c, &vr, 1, &mut v) }, fmi2Error);
    assert!(f.logged("fmi2GetReal: vr 9: panic in model: toy panics on get of vr 9"));
    assert_eq!(unsafe { fmi2Reset(f.c) }, fmi2OK);
}

#[test]
fn get_set_step_and_values_of_every_type() {
    let f = Fmu::new(api(), "types", false);
    unsafe {
        let (vl, vd) = (VR_LABEL, VR_DISCARD_NEXT);
        let label = c"hello\u{e9}".as_ptr();
        assert_eq!(fmi2SetString(f.c, &vl, 1, &label), fmi2OK);
        assert_eq!(f.set_real(VR_K, 2.0), fmi2OK);
        assert_eq!(fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
        assert_eq!(f.set_real(VR_U, 0.5), fmi2OK);
        for i in 0..4 {
            assert_eq!(f.do_step(i as f64 * 0.25, 0.25), fmi2OK);
        }
        assert_eq!(f.get_integer(VR_STEPS), 4);
        let expected = (0..4).fold(0.0, |x, i| {
            x + (2.0 * 0.5 * 0.25 + 1e-17 * (i as f64 * 0.25))
        });
        assert_eq!(f.get_real(VR_X).to_bits(), expected.to_bits());
        let mut b = -7;
        assert_eq!(fmi2GetBoolean(f.c, &vd, 1, &mut b), fmi2OK);
        assert_eq!(b, fmi2False);
        let two = 2; // any nonzero fmi2Boolean is true
        assert_eq!(fmi2SetBoolean(f.c, &vd, 1, &two), fmi2OK);
        assert_eq!(fmi2GetBoolean(f.c, &vd, 1, &mut b), fmi2OK);
        assert_eq!(b, fmi2True);
        let mut s: fmi2String = ptr::null();
        assert_eq!(fmi2GetString(f.c, &vl, 1, &mut s), fmi2OK);
        assert_eq!(CStr::from_ptr(s), c"hello\u{e9}");
        let steps = VR_STEPS;
        let three = 3;
        assert_eq!(fmi2SetInteger(f.c, &steps, 1, &three), fmi2Error);
        assert!(f.logged("fmi2SetInteger: vr 3: steps is an output and cannot be set"));
    }
}

#[test]
fn get_string_pointer_is_stable_until_the_next_get_string() {
    let f = Fmu::ready(api(), "strings", 0.0);
    let vrs = [VR_LABEL, VR_LABEL];
    let mut out: [fmi2String; 2] = [ptr::null(); 2];
    unsafe {
        assert_eq!(
            fmi2GetString(f.c, vrs.as_ptr(), 2, out.as_mut_ptr()),
            fmi2OK
        );
        let first = out[0];
        // Other calls in between must not invalidate it.
        assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
        let _ = f.get_real(VR_X);
        assert_eq!(CStr::from_ptr(first), c"toy");
        assert_eq!(CStr::from_ptr(out[1]), c"toy");
        assert_ne!(out[0], out[1]);
        let mut again: fmi2String = ptr::null();
        assert_eq!(fmi2GetString(f.c, vrs.as_ptr(), 1, &mut again), fmi2OK);
        assert_eq!(CStr::from_ptr(again), c"toy");
    }
}

#[test]
fn discard_in_do_step_goes_to_step_failed_and_status_queries_report_it() {
    let f = Fmu::ready(api(), "discard", 1.0);
    let vd = VR_DISCARD_NEXT;
    unsafe {
        assert_eq!(f.do_step(1.0, 0.5), fmi2OK);
        let mut t = 0.0;
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(t, 1.5);
        assert_eq!(fmi2SetBoolean(f.c, &vd, 1, &fmi2True), fmi2OK);
        assert_eq!(f.do_step(1.5, 0.5), fmi2Discard);
        assert_eq!(f.phase(), fmi2_cs::Phase::StepFailed);
        let last = f.lines().last().unwrap().clone();
        assert_eq!(last.status, fmi2Discard);
        assert!(
            last.message.starts_with("fmi2DoStep: discard_next was set"),
            "{last:?}"
        );
        let mut st = fmi2OK;
        assert_eq!(fmi2GetStatus(f.c, fmi2DoStepStatus, &mut st), fmi2OK);
        assert_eq!(st, fmi2Discard);
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(
            t, 1.5,
            "a discarded step does not advance the last successful time"
        );
        let mut term = fmi2True;
        assert_eq!(fmi2GetBooleanStatus(f.c, fmi2Terminated, &mut term), fmi2OK);
        assert_eq!(term, fmi2False);
        let mut s: fmi2String = ptr::null();
        assert_eq!(
            fmi2GetStringStatus(f.c, fmi2PendingStatus, &mut s),
            fmi2Discard
        );
        assert_eq!(CStr::from_ptr(s), c"");
        let mut i = 0;
        assert_eq!(
            fmi2GetIntegerStatus(f.c, fmi2DoStepStatus, &mut i),
            fmi2Discard
        );
        assert_eq!(
            fmi2GetStatus(f.c, fmi2LastSuccessfulTime, &mut st),
            fmi2Discard
        );
        assert_eq!(fmi2GetStatus(f.c, 42, &mut st), fmi2Error);
        // From StepFailed DoStep is illegal, Terminate is allowed.
        assert_eq!(f.do_step(1.5, 0.5), fmi2Error);
        assert_eq!(fmi2Reset(f.c), fmi2OK);
    }
}

#[test]
fn warning_logged_by_model_makes_the_call_return_warning() {
    let f = Fmu::ready(api(), "warn", 0.0);
    assert_eq!(f.set_real(VR_U, 1000.0), fmi2OK);
    assert_eq!(f.do_step(0.0, 0.1), fmi2Warning);
    let last = f.lines().last().unwrap().clone();
    assert_eq!(last.status, fmi2Warning);
    assert_eq!(last.message, "u = 1000 is large");
    assert_eq!(f.do_step(0.1, 0.1), fmi2Warning);
    assert_eq!(f.set_real(VR_U, 1.0), fmi2OK);
    assert_eq!(f.do_step(0.2, 0.1), fmi2OK);
}

#[test]
fn ok_lines_only_when_logging_is_on_for_their_category() {
    let f = Fmu::ready(api(), "quiet", 0.0);
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    assert!(f.lines().is_empty(), "logging is off: {:?}", f.lines());
    unsafe {
        let cats = [c"logEvents".as_ptr()];
        assert_eq!(fmi2SetDebugLogging(f.c, fmi2True, 1, cats.as_ptr()), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
        assert_eq!(f.lines().len(), 1);
        assert_eq!(f.lines()[0].message, "step t = 0.1, h = 0.1");
        assert_eq!(f.lines()[0].category, "logEvents");
        assert_eq!(f.lines()[0].status, fmi2OK);
        // All categories: the call trace appears too.
        f.clear_log();
        assert_eq!(fmi2SetDebugLogging(f.c, fmi2True, 0, ptr::null()), fmi2OK);
        assert_eq!(f.do_step(0.2, 0.1), fmi2OK);
        assert!(
            f.lines()
                .iter()
                .any(|l| l.category == fmi2_cs::LOG_FMI_CALLS
                    && l.message.starts_with("fmi2DoStep("))
        );
        f.clear_log();
        assert_eq!(fmi2SetDebugLogging(f.c, fmi2False, 0, ptr::null()), fmi2OK);
        // That call itself was still traced; nothing after it is.
        f.clear_log();
        assert_eq!(f.do_step(0.3, 0.1), fmi2OK);
        assert!(f.lines().is_empty());
        // Errors are delivered with logging off.
        assert_eq!(f.set_real(VR_U, f64::INFINITY), fmi2Error);
        assert_eq!(f.lines().len(), 1);
    }
}

#[test]
fn instantiate_with_logging_on_enables_all_categories() {
    let f = Fmu::new(api(), "loud", true);
    unsafe {
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
    }
    assert!(f.logged("entering initialization"));
}

#[test]
fn set_debug_logging_refuses_unknown_category_and_changes_nothing() {
    let f = Fmu::ready(api(), "cats", 0.0);
    unsafe {
        let cats = [c"logEvents".as_ptr(), c"logNoSuchThing".as_ptr()];
        assert_eq!(
            fmi2SetDebugLogging(f.c, fmi2True, 2, cats.as_ptr()),
            fmi2Error
        );
        assert_eq!(
            fmi2SetDebugLogging(f.c, fmi2True, 2, ptr::null()),
            fmi2Error
        );
    }
    assert!(f.logged("fmi2SetDebugLogging: unknown log category \"logNoSuchThing\""));
    assert!(f.logged("categories is NULL"));
    assert_eq!(f.phase(), fmi2_cs::Phase::StepComplete);
    f.clear_log();
    assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
    assert!(
        f.lines().is_empty(),
        "logEvents must not have been enabled: {:?}",
        f.lines()
    );
}

#[test]
fn directional_derivatives_are_refused_not_crashing() {
    let f = Fmu::ready(api(), "dd", 0.0);
    unsafe {
        assert_eq!(
            fmi2GetDirectionalDerivative(
                f.c,
                ptr::null(),
                3,
                ptr::null(),
                3,
                ptr::null(),
                ptr::null_mut()
            ),
            fmi2Error
        );
        assert_eq!(
            fmi2SetRealInputDerivatives(f.c, ptr::null(), 1, ptr::null(), ptr::null()),
            fmi2Error
        );
        assert_eq!(
            fmi2GetRealOutputDerivatives(f.c, ptr::null(), 1, ptr::null(), ptr::null_mut()),
            fmi2Error
        );
    }
    assert!(f.logged(
        "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative=false)"
    ));
    assert!(f.logged("fmi2SetRealInputDerivatives: not supported"));
    assert!(f.logged("fmi2GetRealOutputDerivatives: not supported"));
}

fn observe(f: &Fmu) -> (u64, i32) {
    (f.get_real(VR_X).to_bits(), f.get_integer(VR_STEPS))
}

#[test]
fn fmu_state_get_set_reproduces_bit_for_bit() {
    let f = Fmu::ready(api(), "state", 0.0);
    unsafe {
        assert_eq!(f.set_real(VR_U, 0.3), fmi2OK);
        assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
        let mut s: fmi2FMUstate = ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
        assert!(!s.is_null());
        let run = |t0: f64| {
            for i in 0..5 {
                assert_eq!(f.do_step(t0 + i as f64 * 0.1, 0.1), fmi2OK);
            }
            observe(&f)
        };
        let first = run(0.1);
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(observe(&f).1, 1);
        let mut t = 0.0;
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(t, 0.1);
        assert_eq!(run(0.1), first);
        // Overwrite in place: same pointer, new content.
        let before = s;
        assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
        assert_eq!(s, before);
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(observe(&f), first);
        // SetFMUstate recovers from the Error phase.
        assert_eq!(fmi2CancelStep(f.c), fmi2Error);
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(f.phase(), fmi2_cs::Phase::StepComplete);
        assert_eq!(fmi2FreeFMUstate(f.c, &mut s), fmi2OK);
        assert!(s.is_null());
        assert_eq!(
            fmi2FreeFMUstate(f.c, &mut s),
            fmi2OK,
            "freeing NULL is a no-op"
        );
        assert_eq!(fmi2SetFMUstate(f.c, ptr::null_mut()), fmi2Error);
    }
}

fn serialized(f: &Fmu, s: fmi2FMUstate) -> Vec<u8> {
    let mut size = 0usize;
    unsafe {
        assert_eq!(fmi2SerializedFMUstateSize(f.c, s, &mut size), fmi2OK);
        let mut buf = vec![0 as fmi2Byte; size];
        assert_eq!(
            fmi2SerializeFMUstate(f.c, s, buf.as_mut_ptr(), size),
            fmi2OK
        );
        if size > 0 {
            assert_eq!(
                fmi2SerializeFMUstate(f.c, s, buf.as_mut_ptr(), size - 1),
                fmi2Error
            );
        }
        buf.into_iter().map(|b| b as u8).collect()
    }
}

#[test]
fn serialized_state_restores_into_a_fresh_instance() {
    let a = Fmu::ready(api(), "a", 0.0);
    unsafe {
        assert_eq!(a.set_real(VR_U, -0.7), fmi2OK);
        for i in 0..3 {
            assert_eq!(a.do_step(i as f64 * 0.2, 0.2), fmi2OK);
        }
        let mut s: fmi2FMUstate = ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(a.c, &mut s), fmi2OK);
        let bytes = serialized(&a, s);
        assert_eq!(fmi2FreeFMUstate(a.c, &mut s), fmi2OK);
        for i in 3..6 {
            assert_eq!(a.do_step(i as f64 * 0.2, 0.2), fmi2OK);
        }

        let b = Fmu::new(api(), "b", false);
        let mut sb: fmi2FMUstate = ptr::null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(b.c, bytes.as_ptr().cast(), bytes.len(), &mut sb),
            fmi2OK
        );
        assert_eq!(fmi2SetFMUstate(b.c, sb), fmi2OK);
        assert_eq!(b.phase(), fmi2_cs::Phase::StepComplete);
        let mut t = 0.0;
        assert_eq!(
            fmi2GetRealStatus(b.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(t.to_bits(), (0.4f64 + 0.2).to_bits());
        for i in 3..6 {
            assert_eq!(b.do_step(i as f64 * 0.2, 0.2), fmi2OK);
        }
        assert_eq!(observe(&b), observe(&a));
        assert_eq!(fmi2FreeFMUstate(b.c, &mut sb), fmi2OK);
    }
}

#[test]
fn truncated_or_corrupt_serialized_state_is_refused() {
    let f = Fmu::ready(api(), "corrupt", 0.0);
    unsafe {
        let mut s: fmi2FMUstate = ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
        let bytes = serialized(&f, s);
        assert_eq!(fmi2FreeFMUstate(f.c, &mut s), fmi2OK);
        let mut out: fmi2FMUstate = ptr::null_mut();
        for cut in [0, 1, 8, bytes.len() / 2, bytes.len() - 1] {
            assert_eq!(
                fmi2DeSerializeFMUstate(f.c, bytes.as_ptr().cast(), cut, &mut out),
                fmi2Error,
                "cut {cut}"
            );
            assert!(out.is_null());
        }
        for i in [0, 9, 20, bytes.len() - 12, bytes.len() - 1] {
            let mut bad = bytes.clone();
            bad[i] ^= 0x55;
            assert_eq!(
                fmi2DeSerializeFMUstate(f.c, bad.as_ptr().cast(), bad.len(), &mut out),
                fmi2Error,
                "flip {i}"
            );
            assert!(out.is_null());
        }
        let junk = vec![0x41u8; bytes.len()];
        assert_eq!(
            fmi2DeSerializeFMUstate(f.c, junk.as_ptr().cast(), junk.len(), &mut out),
            fmi2Error
        );
        assert_eq!(
            fmi2DeSerializeFMUstate(f.c, ptr::null(), 10, &mut out),
            fmi2Error
        );
        assert!(out.is_null());
    }
    assert!(f.logged("checksum mismatch"));
    assert!(f.logged("bad magic bytes"));
    assert_eq!(
        f.phase(),
        fmi2_cs::Phase::StepComplete,
        "a refused buffer changes nothing"
    );
}

#[test]
fn two_instances_on_two_threads_do_not_interfere() {
    let run = |k: f64, u: f64, name: &'static str| {
        std::thread::spawn(move || {
            let f = Fmu::new(api(), name, false);
            assert_eq!(f.set_real(VR_K, k), fmi2OK);
            unsafe {
                assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
                assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
            }
            assert_eq!(f.set_real(VR_U, u), fmi2OK);
            for i in 0..2000 {
                assert_eq!(f.do_step(i as f64 * 1e-3, 1e-3), fmi2OK);
            }
            (f.get_real(VR_X).to_bits(), f.lines().len())
        })
    };
    let reference =
        |k: f64, u: f64| (0..2000).fold(0.0, |x, i| x + (k * u * 1e-3 + 1e-17 * (i as f64 * 1e-3)));
    let t1 = run(2.0, 1.0, "one");
    let t2 = run(-3.0, 0.5, "two");
    let (x1, n1) = t1.join().unwrap();
    let (x2, n2) = t2.join().unwrap();
    assert_eq!(x1, reference(2.0, 1.0).to_bits());
    assert_eq!(x2, reference(-3.0, 0.5).to_bits());
    assert_eq!((n1, n2), (0, 0));
}

#[test]
fn error_fatal_and_panic_in_do_step() {
    use fmi2_cs::Phase;
    let f = Fmu::ready(api(), "fail", 0.0);
    let vm = VR_FAIL_MODE;
    let mut st = fmi2OK;
    unsafe {
        assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
        let mut s: fmi2FMUstate = ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);

        assert_eq!(fmi2SetInteger(f.c, &vm, 1, &1), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2Error);
        assert_eq!(f.phase(), Phase::Error);
        assert!(f.logged("fmi2DoStep: fail_mode 1: step error"));
        assert_eq!(fmi2GetStatus(f.c, fmi2DoStepStatus, &mut st), fmi2OK);
        assert_eq!(st, fmi2Error);
        let mut t = 0.0;
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(t, 0.1);

        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(fmi2SetInteger(f.c, &vm, 1, &2), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2Fatal);
        assert_eq!(f.phase(), Phase::Error);
        let last = f.lines().last().unwrap().clone();
        assert_eq!(
            (last.status, last.category.as_str()),
            (fmi2Fatal, fmi2_cs::LOG_STATUS_FATAL)
        );

        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(fmi2SetInteger(f.c, &vm, 1, &3), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2Error);
        assert_eq!(f.phase(), Phase::Error);
        assert!(f.logged("fmi2DoStep: panic in model: fail_mode 3: panic in do_step at t = 0.1"));

        // The snapshot predates fail_mode: restoring it and stepping works again.
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
        assert_eq!(f.get_integer(VR_STEPS), 2);
        assert_eq!(fmi2FreeFMUstate(f.c, &mut s), fmi2OK);
        assert_eq!(fmi2SetInteger(f.c, &vm, 1, &7), fmi2Error);
        assert!(f.logged("fmi2SetInteger: vr 4: fail_mode must be 0..=3, was 7"));
    }
}

#[test]
fn reset_restores_start_values_and_time() {
    let f = Fmu::ready(api(), "reset", 2.0);
    unsafe {
        let mut t = 0.0;
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(
            t, 2.0,
            "before any step the last successful time is the start time"
        );
        assert_eq!(f.set_real(VR_U, 1.0), fmi2OK);
        assert_eq!(f.do_step(2.0, 0.5), fmi2OK);
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!((f.get_real(VR_X), f.get_integer(VR_STEPS)), (0.0, 0));
        assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
        assert_eq!(
            fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t),
            fmi2OK
        );
        assert_eq!(t, 0.0);
    }
}

#[test]
fn setup_experiment_and_do_step_refuse_bad_times() {
    let f = Fmu::new(api(), "times", false);
    unsafe {
        assert_eq!(
            fmi2SetupExperiment(f.c, 0, 0.0, 1.0, fmi2True, 0.5),
            fmi2Error
        );
        assert!(f.logged("fmi2SetupExperiment: stopTime must be >= startTime (1), was 0.5"));
        assert_eq!(
            fmi2SetupExperiment(f.c, 0, 0.0, f64::NAN, 0, 0.0),
            fmi2Error
        );
        assert_eq!(fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
        assert_eq!(fmi2EnterInitializationMode(f.c), fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(f.c), fmi2OK);
    }
    assert_eq!(f.do_step(0.0, -0.1), fmi2Error);
    assert!(f.logged("fmi2DoStep: communicationStepSize must be finite and >= 0, was -0.1"));
}

#[test]
fn call_trace_names_do_step_arguments() {
    let f = Fmu::ready(api(), "trace", 0.5);
    unsafe {
        let cats = [c"logFmiCalls".as_ptr()];
        assert_eq!(fmi2SetDebugLogging(f.c, fmi2True, 1, cats.as_ptr()), fmi2OK);
    }
    assert_eq!(f.do_step(0.5, 0.25), fmi2OK);
    let last = f.lines().last().unwrap().clone();
    assert_eq!(
        last.message,
        "fmi2DoStep(currentCommunicationPoint=0.5, communicationStepSize=0.25)"
    );
}

/// The last line is the refusal of a DoStep at `given` where `expected` was due.
fn refused_time(f: &Fmu, expected: &str, given: &str) {
    let last = f.lines().last().unwrap().clone();
    assert_eq!(last.status, fmi2Error);
    assert!(
        last.message.starts_with(&format!(
            "fmi2DoStep: currentCommunicationPoint must be {expected} ("
        )),
        "{last:?}"
    );
    assert!(last.message.contains(&format!("was {given}:")), "{last:?}");
    assert_eq!(f.phase(), fmi2_cs::Phase::Error);
}

#[test]
fn do_step_at_a_gap_an_overlap_or_a_repeated_point_is_refused_naming_both_times() {
    for (t, why) in [
        (0.5, "skip"),
        (0.2 + 1e-6, "skip"),
        (0.15, "repeat"),
        (0.1, "repeat"),
    ] {
        let f = Fmu::ready(api(), "gap", 0.0);
        assert_eq!(f.set_real(VR_U, 1.0), fmi2OK);
        assert_eq!(f.do_step(0.0, 0.1), fmi2OK);
        assert_eq!(f.do_step(0.1, 0.1), fmi2OK);
        let x = f.get_real(VR_X);
        assert_eq!(f.do_step(t, 0.1), fmi2Error, "t {t}");
        refused_time(&f, "0.2", &t.to_string());
        assert!(f.logged("the end of the previous step, 0.1 + 0.1"));
        assert!(f.logged(&format!("it would {why}")), "{}", f.log_text());
        // Nothing was integrated, and only a reset or a state restore continues.
        assert_eq!((f.get_real(VR_X), f.get_integer(VR_STEPS)), (x, 2));
        assert_eq!(f.do_step(0.2, 0.1), fmi2Error);
        assert!(f.logged("Illegal call sequence: fmi2DoStep is not allowed in phase Error"));
    }
}

#[test]
fn first_do_step_must_start_at_the_start_time() {
    let f = Fmu::ready(api(), "start", 2.0);
    assert_eq!(f.do_step(0.0, 0.5), fmi2Error);
    refused_time(&f, "2", "0");
    assert!(f.logged("the startTime of fmi2SetupExperiment"));
    let g = Fmu::ready(api(), "start", 2.0);
    assert_eq!(g.do_step(2.0, 0.5), fmi2OK);
    // Without fmi2SetupExperiment the start time is 0.
    let h = Fmu::new(api(), "nosetup", false);
    unsafe {
        assert_eq!(fmi2EnterInitializationMode(h.c), fmi2OK);
        assert_eq!(fmi2ExitInitializationMode(h.c), fmi2OK);
    }
    assert_eq!(h.do_step(1.0, 0.5), fmi2Error);
    refused_time(&h, "0", "1");
}

#[test]
fn masters_computing_t_as_k_times_h_or_by_summing_h_are_accepted() {
    for (t0, h) in [
        (0.0, 0.1),
        (0.0, 1e-3),
        (1234.5, 0.1),
        (-3.0, 1.0 / 3.0),
        (0.1, 0.7),
    ] {
        let product = Fmu::ready(api(), "product", t0);
        let sum = Fmu::ready(api(), "sum", t0);
        let mut t = t0;
        for k in 0..500 {
            let s = product.do_step(t0 + k as f64 * h, h);
            assert_eq!(s, fmi2OK, "t0 {t0} h {h} k {k}: {}", product.log_text());
            assert_eq!(
                sum.do_step(t, h),
                fmi2OK,
                "t0 {t0} h {h} k {k}: {}",
                sum.log_text()
            );
            t += h;
        }
        assert_eq!(product.get_integer(VR_STEPS), 500);
        assert_eq!(sum.get_integer(VR_STEPS), 500);
    }
}

#[test]
fn after_reset_or_a_restored_state_the_new_time_is_accepted() {
    let f = Fmu::ready(api(), "again", 0.0);
    unsafe {
        assert_eq!(f.do_step(0.0, 0.25), fmi2OK);
        let mut s: fmi2FMUstate = ptr::null_mut();
        assert_eq!(fmi2GetFMUstate(f.c, &mut s), fmi2OK);
        for k in 1..4 {
            assert_eq!(f.do_step(k as f64 * 0.25, 0.25), fmi2OK);
        }
        // Back to 0.25 through the state, from StepComplete and from Error.
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(f.do_step(1.0, 0.25), fmi2Error);
        refused_time(&f, "0.25", "1");
        assert!(f.logged("the time of the FMU state restored by fmi2SetFMUstate"));
        assert_eq!(fmi2SetFMUstate(f.c, s), fmi2OK);
        assert_eq!(f.do_step(0.25, 0.25), fmi2OK, "{}", f.log_text());
        assert_eq!(f.do_step(0.5, 0.25), fmi2OK);
        // A serialized state carries its time into a fresh instance.
        let bytes = serialized(&f, s);
        let g = Fmu::new(api(), "copy", false);
        let mut sg: fmi2FMUstate = ptr::null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(g.c, bytes.as_ptr().cast(), bytes.len(), &mut sg),
            fmi2OK
        );
        assert_eq!(fmi2SetFMUstate(g.c, sg), fmi2OK);
        assert_eq!(g.do_step(0.25, 0.25), fmi2OK, "{}", g.log_text());
        assert_eq!(fmi2FreeFMUstate(g.c, &mut sg), fmi2OK);
        assert_eq!(fmi2FreeFMUstate(f.c, &mut s), fmi2OK);
        // Reset: a new experiment at another start time.
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        f.init(10.0);
        assert_eq!(f.exit_init(), fmi2OK);
        assert_eq!(f.do_step(0.75, 0.25), fmi2Error);
        refused_time(&f, "10", "0.75");
        assert_eq!(fmi2Reset(f.c), fmi2OK);
        f.init(10.0);
        assert_eq!(f.exit_init(), fmi2OK);
        for k in 0..300 {
            assert_eq!(f.do_step(10.0 + k as f64 * 0.25, 0.25), fmi2OK, "k {k}");
        }
    }
}
