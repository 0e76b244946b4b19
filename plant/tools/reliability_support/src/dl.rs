//! Load a packaged FMU's shared library with `dlopen` (the way an importer does) and resolve its 34
//! functions into an `Api`. Lets one test binary couple the FMU it links in-process with the other
//! FMU's packaged binary: the two cannot be linked together (same C symbols), but a library opened
//! with `RTLD_LOCAL` and looked up with `dlsym` on its own handle keeps its symbols to itself.
#![allow(dead_code)]

use std::ffi::{CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::process::Command;

use fmi2_cs::Phase;

use super::Api;

const RTLD_NOW: c_int = 2;
const RTLD_LOCAL: c_int = 0;

unsafe extern "C" {
    fn dlopen(filename: *const c_char, flags: c_int) -> *mut c_void;
    fn dlsym(handle: *mut c_void, symbol: *const c_char) -> *mut c_void;
    fn dlerror() -> *const c_char;
}

/// The workspace root (the directory holding Cargo.lock), from a crate's manifest dir.
pub fn workspace_root(manifest_dir: &str) -> PathBuf {
    let mut root = PathBuf::from(manifest_dir);
    while !root.join("Cargo.lock").exists() {
        assert!(root.pop(), "no Cargo.lock above {manifest_dir}");
    }
    root
}

/// Unpack `binaries/linux64/<id>.so` of `target/fmu/<id>.fmu` into a fresh directory under the
/// system temp dir and return its path. Panics (a missing FMU fails the test) with how to build it.
pub fn unpack_binary(root: &Path, id: &str) -> PathBuf {
    let fmu = root.join("target").join("fmu").join(format!("{id}.fmu"));
    assert!(
        fmu.exists(),
        "{} is missing: build it with `scripts/build_fmus.py` (scripts/test does)",
        fmu.display()
    );
    let dir = std::env::temp_dir().join(format!("reliability_{id}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let member = format!("binaries/linux64/{id}.so");
    let unzip = Command::new("unzip")
        .args(["-o", "-q"])
        .arg(&fmu)
        .arg(&member)
        .arg("-d")
        .arg(&dir)
        .status();
    if !matches!(unzip, Ok(s) if s.success()) {
        let py = Command::new("python3")
            .args(["-c", "import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extract(sys.argv[2], sys.argv[3])"])
            .arg(&fmu)
            .arg(&member)
            .arg(&dir)
            .status();
        assert!(
            matches!(py, Ok(s) if s.success()),
            "cannot unpack {member} from {}",
            fmu.display()
        );
    }
    dir.join(member)
}

fn no_phase(_c: super::fmi2Component) -> Option<Phase> {
    None
}

/// Open `library` and resolve the 34 FMI 2.0 CS functions. The library stays loaded for the life
/// of the process (never closed: instances may outlive any handle owner).
pub fn load(library: &Path, guid: &'static str) -> Api {
    let path = CString::new(library.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path; dlopen runs the library's initialisers (Rust cdylib: none
    // that matter).
    let handle = unsafe { dlopen(path.as_ptr(), RTLD_NOW | RTLD_LOCAL) };
    if handle.is_null() {
        // SAFETY: dlerror returns a NUL-terminated message after a failed dlopen.
        let why = unsafe { std::ffi::CStr::from_ptr(dlerror()) };
        panic!("dlopen {}: {why:?}", library.display());
    }
    let sym = |name: &str| -> *mut c_void {
        let n = CString::new(name).unwrap();
        // SAFETY: a live handle and a NUL-terminated name.
        let p = unsafe { dlsym(handle, n.as_ptr()) };
        assert!(!p.is_null(), "{} lacks {name}", library.display());
        p
    };
    macro_rules! api {
        ($guid:ident ; $($field:ident = $sym:ident : $ty:ident,)*) => {
            Api {
                guid: $guid,
                $(
                    // SAFETY: the FMI 2.0 standard fixes the signature of each exported function;
                    // `$ty` is that signature (fmi2_cs::ffi).
                    $field: unsafe {
                        std::mem::transmute::<*mut c_void, super::$ty>(sym(stringify!($sym)))
                    },
                )*
                phase: no_phase,
            }
        };
    }
    fmi2_cs::with_cs_functions!([api] guid)
}
