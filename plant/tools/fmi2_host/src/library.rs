//! The shared library of an FMU and its 34 FMI 2.0 Co-Simulation functions, resolved once at load.
//! A library lacking any of them is refused with all the missing names, as fmpy does.

use std::path::Path;

use crate::error::FmiError;
use crate::ffi;

macro_rules! functions {
    ( ; $($field:ident = $sym:ident : $ty:ident,)*) => {
        /// Every FMI 2.0 Co-Simulation entry point of one loaded library.
        // All 34 are resolved so that an incomplete FMU is refused at load, as other importers
        // would refuse it; the host calls only some of them.
        #[allow(dead_code)]
        #[derive(Debug, Clone, Copy)]
        pub(crate) struct Functions {
            $(pub(crate) $field: ffi::$ty,)*
        }

        /// The names of the 34 functions, in the order of the standard's header.
        pub const CO_SIMULATION_FUNCTIONS: [&str; [$(stringify!($sym)),*].len()] =
            [$(stringify!($sym)),*];

        fn resolve(lib: &libloading::Library) -> Result<Functions, Vec<&'static str>> {
            let mut missing = Vec::new();
            $(
                // SAFETY: the symbol is declared by the FMI 2.0 headers with exactly this
                // signature; the pointer is only used while `lib` stays loaded (both live in
                // `Library`).
                let $field = unsafe { lib.get::<ffi::$ty>(stringify!($sym)) }.ok().map(|s| *s);
                if $field.is_none() {
                    missing.push(stringify!($sym));
                }
            )*
            match ($($field,)*) {
                ($(Some($field),)*) => Ok(Functions { $($field,)* }),
                _ => Err(missing),
            }
        }
    };
}

fmi2_cs::with_cs_functions!([functions]);

/// A dlopen'ed FMU binary with its resolved functions. Dropping it unloads the library, so it is
/// kept behind the `Arc` that every instance holds.
#[derive(Debug)]
pub(crate) struct Library {
    pub(crate) functions: Functions,
    // Declared after `functions` only for clarity; fn pointers have no drop glue.
    _lib: libloading::Library,
}

impl Library {
    pub(crate) fn load(path: &Path) -> Result<Library, FmiError> {
        // SAFETY: loading runs the library's initialisers. An FMU binary is trusted code by the
        // nature of FMI import; the host only loads the file named by the model description.
        let lib = unsafe { libloading::Library::new(path) }.map_err(|e| FmiError::Library {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let functions = resolve(&lib).map_err(|symbols| FmiError::MissingSymbols {
            path: path.to_owned(),
            symbols,
        })?;
        Ok(Library {
            functions,
            _lib: lib,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_has_34_co_simulation_functions() {
        assert_eq!(CO_SIMULATION_FUNCTIONS.len(), 34);
        let mut names = CO_SIMULATION_FUNCTIONS.to_vec();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 34);
    }
}
