//! Opening an FMU archive: unzip to a temporary folder, read modelDescription.xml, check that the
//! binary it names exists, dlopen it and resolve the Co-Simulation functions. An [`Fmu`] is a cheap
//! handle; the unpacked folder and the library stay until the last handle and instance are gone.

use std::ffi::{CStr, CString};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::description::ModelDescription;
use crate::error::FmiError;
use crate::instance::{Instance, InstanceOptions};
use crate::library::Library;

/// The platform folder under `binaries/` this host loads from (FMI 2.0 section 2.1.1).
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
pub const PLATFORM: &str = "linux64";
/// The platform folder under `binaries/` this host loads from (FMI 2.0 section 2.1.1).
#[cfg(all(target_os = "windows", target_pointer_width = "64"))]
pub const PLATFORM: &str = "win64";
/// The platform folder under `binaries/` this host loads from (FMI 2.0 section 2.1.1).
#[cfg(all(target_os = "macos", target_pointer_width = "64"))]
pub const PLATFORM: &str = "darwin64";
#[cfg(not(all(
    any(target_os = "linux", target_os = "windows", target_os = "macos"),
    target_pointer_width = "64"
)))]
compile_error!("fmi2_host knows the FMI 2.0 platform folder of linux64, win64 and darwin64 only");

/// The file extension of an FMU binary on this host: `so`, `dll` or `dylib`.
pub const LIBRARY_EXTENSION: &str = std::env::consts::DLL_EXTENSION;

/// What every instance shares. Field order is drop order: the library is unloaded before the
/// folder it was loaded from is removed.
#[derive(Debug)]
pub(crate) struct Loaded {
    pub(crate) library: Library,
    pub(crate) description: ModelDescription,
    pub(crate) archive: PathBuf,
    pub(crate) library_path: PathBuf,
    pub(crate) resource_uri: CString,
    pub(crate) guid: CString,
    dir: tempfile::TempDir,
}

/// A loaded FMU (archive unpacked, description parsed, library loaded).
#[derive(Debug, Clone)]
pub struct Fmu {
    pub(crate) inner: Arc<Loaded>,
}

fn archive_error(path: &Path, message: String) -> FmiError {
    FmiError::Archive {
        path: path.to_owned(),
        message,
    }
}

/// `file://` URI of a local folder, percent-encoding everything outside the unreserved set.
fn file_uri(dir: &Path) -> String {
    file_uri_of(dir.as_os_str().as_encoded_bytes(), cfg!(windows))
}

/// The URI of the path `bytes`; a Windows path `C:\a\b` becomes `file:///C:/a/b` (RFC 8089).
fn file_uri_of(bytes: &[u8], windows: bool) -> String {
    let mut uri = String::from("file://");
    let drive = windows && bytes.len() >= 2 && bytes[0].is_ascii_alphabetic() && bytes[1] == b':';
    if drive {
        uri.push('/');
    }
    for (i, b) in bytes.iter().enumerate() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => {
                uri.push(char::from(*b))
            }
            b'\\' if windows => uri.push('/'),
            b':' if drive && i == 1 => uri.push(':'),
            _ => uri.push_str(&format!("%{b:02X}")),
        }
    }
    uri
}

impl Fmu {
    /// Unpack and load the FMU at `path`. Refuses (naming the problem): a file that is not a zip,
    /// an archive without modelDescription.xml, a description that is not FMI 2.0 Co-Simulation, a
    /// missing `binaries/<PLATFORM>/<modelIdentifier>.<LIBRARY_EXTENSION>` (`binaries/linux64/
    /// <modelIdentifier>.so` on Linux), and a library lacking any of the 34
    /// Co-Simulation functions.
    pub fn open(path: impl AsRef<Path>) -> Result<Fmu, FmiError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|source| FmiError::Io {
            path: path.to_owned(),
            what: "cannot open FMU",
            source,
        })?;
        let mut zip = zip::ZipArchive::new(file)
            .map_err(|e| archive_error(path, format!("not a zip archive: {e}")))?;
        let names: Vec<String> = zip
            .file_names()
            .filter_map(|n| n.ok())
            .map(|n| n.into_owned())
            .collect();
        if !names.iter().any(|n| n == "modelDescription.xml") {
            return Err(archive_error(
                path,
                "the archive has no modelDescription.xml at its root".into(),
            ));
        }
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "fmu".into());
        let dir = tempfile::Builder::new()
            .prefix(&format!("{stem}_"))
            .tempdir()
            .map_err(|source| FmiError::Io {
                path: std::env::temp_dir(),
                what: "cannot create a temporary folder in",
                source,
            })?;
        zip.extract(dir.path())
            .map_err(|e| archive_error(path, format!("cannot unpack: {e}")))?;

        let xml_path = dir.path().join("modelDescription.xml");
        let xml = std::fs::read_to_string(&xml_path).map_err(|source| FmiError::Io {
            path: xml_path.clone(),
            what: "cannot read",
            source,
        })?;
        let description = ModelDescription::parse(&xml)?;

        let rel = format!(
            "binaries/{PLATFORM}/{}.{LIBRARY_EXTENSION}",
            description.model_identifier
        );
        let library_path = dir.path().join(&rel);
        if !library_path.is_file() {
            let prefix = format!("binaries/{PLATFORM}/");
            let present: Vec<&str> = names
                .iter()
                .filter(|n| n.starts_with(&prefix) && n.len() > prefix.len())
                .map(String::as_str)
                .collect();
            let holds = if present.is_empty() {
                format!("the archive has nothing under {prefix}")
            } else {
                format!("the archive holds {}", present.join(", "))
            };
            return Err(archive_error(
                path,
                format!(
                    "modelIdentifier is {:?}, so the binary must be {rel}, but it is missing ({holds})",
                    description.model_identifier
                ),
            ));
        }
        let library = Library::load(&library_path)?;
        let resource_uri = CString::new(file_uri(&dir.path().join("resources")))
            .map_err(|_| archive_error(path, "temporary folder path contains NUL".into()))?;
        let guid = CString::new(description.guid.clone()).map_err(|_| FmiError::Description {
            message: "guid contains NUL".into(),
        })?;
        Ok(Fmu {
            inner: Arc::new(Loaded {
                library,
                description,
                archive: path.to_owned(),
                library_path,
                resource_uri,
                guid,
                dir,
            }),
        })
    }

    /// The parsed model description.
    pub fn description(&self) -> &ModelDescription {
        &self.inner.description
    }

    /// The archive this was opened from.
    pub fn archive(&self) -> &Path {
        &self.inner.archive
    }

    /// The folder the archive was unpacked to (removed when the last handle goes).
    pub fn unpacked(&self) -> &Path {
        self.inner.dir.path()
    }

    /// The loaded shared library.
    pub fn library_path(&self) -> &Path {
        &self.inner.library_path
    }

    fn c_text(p: *const core::ffi::c_char) -> String {
        if p.is_null() {
            return String::from("(null)");
        }
        // SAFETY: fmi2GetTypesPlatform / fmi2GetVersion return static NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }

    /// `fmi2GetTypesPlatform()` ("default" for standard FMUs).
    pub fn types_platform(&self) -> String {
        // SAFETY: no arguments; resolved from the loaded library, which `self` keeps loaded.
        Self::c_text(unsafe { (self.inner.library.functions.get_types_platform)() })
    }

    /// `fmi2GetVersion()` ("2.0").
    pub fn version(&self) -> String {
        // SAFETY: as for types_platform.
        Self::c_text(unsafe { (self.inner.library.functions.get_version)() })
    }

    /// Create a Co-Simulation instance (fmi2Instantiate with this host's logger and memory
    /// callbacks). A NULL result is an error carrying what the FMU logged.
    pub fn instantiate(&self, name: &str, options: InstanceOptions) -> Result<Instance, FmiError> {
        Instance::new(self.inner.clone(), name, options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_uri_escapes_reserved_bytes() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/c%d")),
            "file:///tmp/a%20b/c%25d"
        );
    }

    #[test]
    fn file_uri_of_a_windows_path_has_a_drive_and_slashes() {
        assert_eq!(
            file_uri_of(br"C:\Users\a b\Temp\x:y", true),
            "file:///C:/Users/a%20b/Temp/x%3Ay"
        );
        assert_eq!(
            file_uri_of(br"C:\a", false),
            "file://C%3A%5Ca",
            "a backslash is a plain byte in a Unix path"
        );
    }

    #[test]
    fn the_platform_folder_matches_the_library_extension() {
        let want = match PLATFORM {
            "linux64" => "so",
            "win64" => "dll",
            "darwin64" => "dylib",
            other => panic!("unexpected platform folder {other}"),
        };
        assert_eq!(LIBRARY_EXTENSION, want);
    }
}
