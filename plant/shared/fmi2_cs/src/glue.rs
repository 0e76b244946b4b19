//! The unsafe half of the 34 exported functions: one generic function per FMI 2.0 CS function,
//! called by the forwarders that `export_fmu!` expands in an FMU crate. Each turns the C pointers
//! into references, slices and strings (checking NULL, alignment and length first) and hands them
//! to the safe `Instance` methods. A NULL component returns fmi2Error without logging (there is
//! no logger to reach).
//!
//! These functions can also be called directly from Rust, e.g. to drive a `Model` through the
//! layer in a test without linking the exported symbols.
//!
//! # Safety (for every function here)
//! The caller keeps the FMI 2.0 pointer contracts: a non-NULL `c` is a component returned by
//! `instantiate::<M>` with the same `M` and not yet freed, and it is not used from two threads
//! at once; arrays hold at least the stated number of elements; strings are NUL-terminated; an
//! `fmi2FMUstate` is NULL or one this layer returned and did not free.

#![allow(unsafe_code)]

use std::ffi::CStr;
use std::mem::MaybeUninit;
use std::ptr;

use crate::Model;
use crate::ffi::*;
use crate::instance::{Arg, Instance};
use crate::sequence::Call;
use crate::snapshot::Snapshot;

/// The instance behind `c`.
///
/// # Safety
/// `c` is NULL or a live component of model `M` (module docs).
unsafe fn instance<'a, M: Model>(c: fmi2Component) -> Option<&'a mut Instance<M>> {
    // SAFETY: per the module contract a non-NULL `c` came from `Box::into_raw` of an
    // `Instance<M>` in `instantiate::<M>` and has not been freed; FMI forbids concurrent calls
    // on one instance, so this is the only live reference.
    unsafe { c.cast::<Instance<M>>().as_mut() }
}

fn bad_array<T>(ptr: *const T, n: usize, what: &str) -> Option<String> {
    if ptr.is_null() {
        Some(format!("{what} is NULL but its length is {n}"))
    } else if !ptr.is_aligned() {
        Some(format!("{what} is not aligned for its element type"))
    } else if n > isize::MAX as usize / size_of::<T>().max(1) {
        Some(format!("{what} length {n} is impossibly large"))
    } else {
        None
    }
}

/// # Safety
/// A non-NULL `ptr` points to `n` initialized `T` that outlive `'a` and are not written meanwhile.
unsafe fn in_slice<'a, T>(ptr: *const T, n: usize, what: &str) -> Arg<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    if let Some(why) = bad_array(ptr, n, what) {
        return Err(why);
    }
    // SAFETY: non-NULL, aligned, length fits isize (checked above); the importer guarantees
    // `n` readable elements for the duration of the call.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

/// # Safety
/// A non-NULL `ptr` points to `n` writable `T` that outlive `'a` and are not aliased.
unsafe fn out_slice<'a, T>(ptr: *mut T, n: usize, what: &str) -> Arg<&'a mut [MaybeUninit<T>]> {
    if n == 0 {
        return Ok(&mut []);
    }
    if let Some(why) = bad_array(ptr, n, what) {
        return Err(why);
    }
    // SAFETY: non-NULL, aligned, length fits isize (checked above); the importer provides `n`
    // writable elements, distinct from every input array, for the duration of the call.
    // `MaybeUninit<T>` has the layout of `T` and makes no claim that the memory is initialized.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr.cast::<MaybeUninit<T>>(), n) })
}

/// # Safety
/// A non-NULL `ptr` is writable and aligned for `T` and outlives `'a`.
unsafe fn out_ref<'a, T>(ptr: *mut T, what: &str) -> Arg<&'a mut MaybeUninit<T>> {
    if !ptr.is_aligned() {
        return Err(format!("{what} is not aligned"));
    }
    // SAFETY: aligned (checked); a non-NULL out-pointer from the importer is writable for the
    // duration of the call; `MaybeUninit<T>` has the layout of `T`; `as_mut` maps NULL to None.
    unsafe { ptr.cast::<MaybeUninit<T>>().as_mut() }.ok_or_else(|| format!("{what} is NULL"))
}

/// # Safety
/// A non-NULL `s` is a NUL-terminated string that outlives `'a`.
unsafe fn c_str<'a>(s: fmi2String) -> Arg<&'a str> {
    if s.is_null() {
        return Err("is NULL".into());
    }
    // SAFETY: non-NULL and NUL-terminated per the FMI string contract.
    unsafe { CStr::from_ptr(s) }
        .to_str()
        .map_err(|_| "is not valid UTF-8".into())
}

/// # Safety
/// A non-NULL `state` points to an `fmi2FMUstate` that is NULL or a live snapshot of this layer.
/// The returned box must be given back with `put_slot`.
unsafe fn take_slot(state: *mut fmi2FMUstate) -> Arg<Option<Box<Snapshot>>> {
    if state.is_null() {
        return Err("FMUstate (the fmi2FMUstate* argument) is NULL".into());
    }
    // SAFETY: `state` is non-NULL and points to an fmi2FMUstate the importer owns.
    let inner = unsafe { *state };
    if inner.is_null() {
        return Ok(None);
    }
    // SAFETY: a non-NULL *FMUstate was produced by `Box::into_raw` in `put_slot` and not freed;
    // ownership is taken back only until `put_slot` hands it out again.
    Ok(Some(unsafe { Box::from_raw(inner.cast::<Snapshot>()) }))
}

/// # Safety
/// `state` is the pointer given to `take_slot` (NULL allowed).
unsafe fn put_slot(state: *mut fmi2FMUstate, slot: Option<Box<Snapshot>>) {
    if state.is_null() {
        return;
    }
    let raw = slot.map_or(ptr::null_mut(), |b| Box::into_raw(b).cast());
    // SAFETY: non-NULL and writable (the importer passed it as an out-parameter).
    unsafe { *state = raw };
}

/// Remember a snapshot that `put_slot` just handed out through `state`, so that fmi2FreeInstance
/// frees it if the importer does not.
///
/// # Safety
/// `state` is NULL or the pointer given to `put_slot`.
unsafe fn track<M: Model>(inst: &mut Instance<M>, state: *mut fmi2FMUstate) {
    if state.is_null() {
        return;
    }
    // SAFETY: non-NULL, written by `put_slot`.
    let address = (unsafe { *state }) as usize;
    if address != 0 && !inst.handed_out.contains(&address) {
        inst.handed_out.push(address);
    }
}

/// # Safety
/// `state` is NULL or a live snapshot of this layer.
unsafe fn snapshot<'a>(state: fmi2FMUstate) -> Option<&'a Snapshot> {
    // SAFETY: a non-NULL fmi2FMUstate is a live `Box<Snapshot>` pointer from `put_slot`.
    unsafe { state.cast::<Snapshot>().as_ref() }
}

pub fn get_types_platform() -> fmi2String {
    fmi2TypesPlatform.as_ptr()
}

pub fn get_version() -> fmi2String {
    fmi2Version.as_ptr()
}

/// # Safety
/// See the module docs.
pub unsafe fn set_debug_logging<M: Model>(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n_categories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    // SAFETY: module contract.
    let Some(inst) = (unsafe { instance::<M>(c) }) else {
        return fmi2Error;
    };
    // SAFETY: `categories` holds `n_categories` strings (module contract).
    let cats = unsafe { in_slice(categories, n_categories, "categories") }.and_then(|cs| {
        cs.iter()
            .enumerate()
            // SAFETY: each entry is NULL or a NUL-terminated string (module contract).
            .map(|(i, s)| unsafe { c_str(*s) }.map_err(|why| format!("categories[{i}] {why}")))
            .collect::<Arg<Vec<&str>>>()
    });
    inst.set_debug_logging(logging_on != fmi2False, cats)
}

/// # Safety
/// See the module docs; `functions` is NULL or points to a valid `fmi2CallbackFunctions`.
pub unsafe fn instantiate<M: Model>(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    fmu_guid: fmi2String,
    fmu_resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    // SAFETY: NULL or a valid struct (contract); copied so the importer may free it afterwards.
    let Some(callbacks) = (unsafe { functions.as_ref() }).copied() else {
        return ptr::null_mut();
    };
    // SAFETY: NULL or NUL-terminated strings (contract).
    let (name, guid, resources) = unsafe {
        (
            c_str(instance_name),
            c_str(fmu_guid),
            c_str(fmu_resource_location),
        )
    };
    match Instance::<M>::instantiate(
        &callbacks,
        name,
        fmu_type,
        guid,
        resources.unwrap_or(""),
        logging_on != fmi2False,
    ) {
        Some(b) => Box::into_raw(b).cast(),
        None => ptr::null_mut(),
    }
}

/// # Safety
/// See the module docs; `c` must not be used again.
pub unsafe fn free_instance<M: Model>(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    // SAFETY: `c` came from `Box::into_raw` in `instantiate::<M>` and the importer gives it up.
    let mut inst = unsafe { Box::from_raw(c.cast::<Instance<M>>()) };
    for address in inst.handed_out.drain(..) {
        // SAFETY: every address was produced by `put_slot` (Box::into_raw) for this instance and
        // removed from the list when fmi2FreeFMUstate freed it, so it is live and owned here.
        drop(unsafe { Box::from_raw(address as *mut Snapshot) });
    }
    (*inst).free();
}

macro_rules! forward {
    ($c:ident, $M:ty, |$inst:ident| $body:expr) => {{
        // SAFETY: module contract.
        match unsafe { instance::<$M>($c) } {
            Some($inst) => $body,
            None => fmi2Error,
        }
    }};
}

/// # Safety
/// See the module docs.
pub unsafe fn setup_experiment<M: Model>(
    c: fmi2Component,
    tolerance_defined: fmi2Boolean,
    tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    forward!(c, M, |inst| inst.setup_experiment(
        (tolerance_defined != fmi2False).then_some(tolerance),
        start_time,
        (stop_time_defined != fmi2False).then_some(stop_time),
    ))
}

/// # Safety
/// See the module docs.
pub unsafe fn enter_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    forward!(c, M, |inst| inst.enter_initialization_mode())
}

/// # Safety
/// See the module docs.
pub unsafe fn exit_initialization_mode<M: Model>(c: fmi2Component) -> fmi2Status {
    forward!(c, M, |inst| inst.exit_initialization_mode())
}

/// # Safety
/// See the module docs.
pub unsafe fn terminate<M: Model>(c: fmi2Component) -> fmi2Status {
    forward!(c, M, |inst| inst.terminate())
}

/// # Safety
/// See the module docs.
pub unsafe fn reset<M: Model>(c: fmi2Component) -> fmi2Status {
    forward!(c, M, |inst| inst.reset())
}

macro_rules! getter {
    ($name:ident, $method:ident, $T:ty) => {
        /// # Safety
        /// See the module docs.
        pub unsafe fn $name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *mut $T,
        ) -> fmi2Status {
            forward!(c, M, |inst| {
                // SAFETY: `vr` and `value` hold `nvr` elements (module contract).
                let (vrs, values) = unsafe {
                    (
                        in_slice(vr, nvr, "vr array"),
                        out_slice(value, nvr, "value array"),
                    )
                };
                inst.$method(vrs, values)
            })
        }
    };
}

macro_rules! setter {
    ($name:ident, $method:ident, $T:ty) => {
        /// # Safety
        /// See the module docs.
        pub unsafe fn $name<M: Model>(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            nvr: usize,
            value: *const $T,
        ) -> fmi2Status {
            forward!(c, M, |inst| {
                // SAFETY: `vr` and `value` hold `nvr` elements (module contract).
                let (vrs, values) = unsafe {
                    (
                        in_slice(vr, nvr, "vr array"),
                        in_slice(value, nvr, "value array"),
                    )
                };
                inst.$method(vrs, values)
            })
        }
    };
}

getter!(get_real, get_real, fmi2Real);
getter!(get_integer, get_integer, fmi2Integer);
getter!(get_boolean, get_boolean, fmi2Boolean);
getter!(get_string, get_string, fmi2String);
setter!(set_real, set_real, fmi2Real);
setter!(set_integer, set_integer, fmi2Integer);
setter!(set_boolean, set_boolean, fmi2Boolean);

/// # Safety
/// See the module docs.
pub unsafe fn set_string<M: Model>(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: `vr` and `value` hold `nvr` elements, each value NULL or NUL-terminated.
        let (vrs, values) = unsafe {
            (
                in_slice(vr, nvr, "vr array"),
                in_slice(value, nvr, "value array"),
            )
        };
        let strings: Arg<Vec<Arg<&str>>> =
            // SAFETY: as above.
            values.map(|vs| vs.iter().map(|s| unsafe { c_str(*s) }).collect());
        match strings {
            Ok(s) => inst.set_string(vrs, Ok(&s)),
            Err(why) => inst.set_string(vrs, Err(why)),
        }
    })
}

/// # Safety
/// See the module docs.
pub unsafe fn get_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: `state` is NULL or points to NULL or a live snapshot (module contract).
        let mut slot = unsafe { take_slot(state) };
        let status = inst.get_fmu_state(slot.as_mut().map_err(|e| e.clone()));
        // SAFETY: same pointer as given to take_slot.
        unsafe { put_slot(state, slot.unwrap_or(None)) };
        // SAFETY: `state` was just written by put_slot.
        unsafe { track(inst, state) };
        status
    })
}

/// # Safety
/// See the module docs.
pub unsafe fn set_fmu_state<M: Model>(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    // SAFETY: `state` is NULL or a live snapshot (module contract).
    forward!(c, M, |inst| inst.set_fmu_state(unsafe { snapshot(state) }))
}

/// # Safety
/// See the module docs.
pub unsafe fn free_fmu_state<M: Model>(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: `state` is NULL or points to NULL or a live snapshot (module contract).
        let before = if state.is_null() {
            0
        } else {
            (unsafe { *state }) as usize
        };
        // SAFETY: as above.
        let mut slot = unsafe { take_slot(state) };
        let status = inst.free_fmu_state(slot.as_mut().map_err(|e| e.clone()));
        // SAFETY: same pointer as given to take_slot; NULL is written back once freed.
        unsafe { put_slot(state, slot.unwrap_or(None)) };
        // SAFETY: `state` is NULL or was just written by put_slot.
        if before != 0 && unsafe { (*state).is_null() } {
            inst.handed_out.retain(|&a| a != before);
        }
        status
    })
}

/// # Safety
/// See the module docs.
pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: `state` is NULL or a live snapshot; `size` NULL or writable (module contract).
        let (snap, size) = unsafe { (snapshot(state), out_ref(size, "size")) };
        inst.serialized_fmu_state_size(snap, size)
    })
}

/// # Safety
/// See the module docs.
pub unsafe fn serialize_fmu_state<M: Model>(
    c: fmi2Component,
    state: fmi2FMUstate,
    serialized_state: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: `state` is NULL or a live snapshot; the buffer holds `size` writable bytes;
        // fmi2Byte is c_char, same size and alignment as u8.
        let (snap, buffer) = unsafe {
            (
                snapshot(state),
                out_slice(serialized_state.cast::<u8>(), size, "serializedState"),
            )
        };
        inst.serialize_fmu_state(snap, buffer)
    })
}

/// # Safety
/// See the module docs.
pub unsafe fn de_serialize_fmu_state<M: Model>(
    c: fmi2Component,
    serialized_state: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    forward!(c, M, |inst| {
        // SAFETY: the buffer holds `size` readable bytes (c_char has the layout of u8); `state`
        // is NULL or points to NULL or a live snapshot (module contract).
        let (bytes, mut slot) = unsafe {
            (
                in_slice(serialized_state.cast::<u8>(), size, "serializedState"),
                take_slot(state),
            )
        };
        let status = inst.de_serialize_fmu_state(bytes, slot.as_mut().map_err(|e| e.clone()));
        // SAFETY: same pointer as given to take_slot.
        unsafe { put_slot(state, slot.unwrap_or(None)) };
        // SAFETY: `state` was just written by put_slot.
        unsafe { track(inst, state) };
        status
    })
}

/// # Safety
/// See the module docs (no pointer is dereferenced: the function is unsupported).
pub unsafe fn get_directional_derivative<M: Model>(
    c: fmi2Component,
    _v_unknown_ref: *const fmi2ValueReference,
    _n_unknown: usize,
    _v_known_ref: *const fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const fmi2Real,
    _dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    forward!(c, M, |inst| inst.unsupported(
        Call::GetDirectionalDerivative,
        "providesDirectionalDerivative=false"
    ))
}

/// # Safety
/// See the module docs (no pointer is dereferenced: the function is unsupported).
pub unsafe fn set_real_input_derivatives<M: Model>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    forward!(c, M, |inst| inst.unsupported(
        Call::SetRealInputDerivatives,
        "canInterpolateInputs=false"
    ))
}

/// # Safety
/// See the module docs (no pointer is dereferenced: the function is unsupported).
pub unsafe fn get_real_output_derivatives<M: Model>(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    forward!(c, M, |inst| inst.unsupported(
        Call::GetRealOutputDerivatives,
        "maxOutputDerivativeOrder=0"
    ))
}

/// # Safety
/// See the module docs.
pub unsafe fn do_step<M: Model>(
    c: fmi2Component,
    current_communication_point: fmi2Real,
    communication_step_size: fmi2Real,
    no_set_fmu_state_prior_to_current_point: fmi2Boolean,
) -> fmi2Status {
    forward!(c, M, |inst| inst.do_step(
        current_communication_point,
        communication_step_size,
        no_set_fmu_state_prior_to_current_point != fmi2False,
    ))
}

/// # Safety
/// See the module docs.
pub unsafe fn cancel_step<M: Model>(c: fmi2Component) -> fmi2Status {
    forward!(c, M, |inst| inst.cancel_step())
}

macro_rules! status_query {
    ($name:ident, $method:ident, $T:ty) => {
        /// # Safety
        /// See the module docs.
        pub unsafe fn $name<M: Model>(
            c: fmi2Component,
            s: fmi2StatusKind,
            value: *mut $T,
        ) -> fmi2Status {
            forward!(c, M, |inst| {
                // SAFETY: `value` is NULL or writable (module contract).
                let value = unsafe { out_ref(value, "value") };
                inst.$method(s, value)
            })
        }
    };
}

status_query!(get_status, get_status, fmi2Status);
status_query!(get_real_status, get_real_status, fmi2Real);
status_query!(get_integer_status, get_integer_status, fmi2Integer);
status_query!(get_boolean_status, get_boolean_status, fmi2Boolean);
status_query!(get_string_status, get_string_status, fmi2String);

/// The current phase of `c` (for tests and diagnostics); `None` for a NULL component.
///
/// # Safety
/// See the module docs.
pub unsafe fn phase<M: Model>(c: fmi2Component) -> Option<crate::Phase> {
    // SAFETY: module contract.
    unsafe { instance::<M>(c) }.map(|i| i.phase())
}
