//! FMU state snapshots (`fmi2GetFMUstate` and friends) and their serialized form.
//!
//! A snapshot is the model's `save_state()` bytes plus the layer's own state (phase, start/stop
//! time, last successful communication point, last DoStep status). The serialized form is
//!
//! ```text
//! magic "FMI2CSst" | format u32 | GUID (u64 length + bytes) | phase u8 | last step status i32
//! | start f64 | stop defined bool | stop f64 | last successful time f64
//! | model bytes (u64 length + bytes) | FNV-1a 64 of everything before, u64
//! ```
//!
//! all little endian, so a buffer from another FMU, another format version, or one that was cut or
//! altered is refused with a message instead of being handed to the model.
#![forbid(unsafe_code)]

use crate::ffi::fmi2Status;
use crate::state_codec::{StateReader, StateWriter};
use crate::{FmuError, Phase};

const MAGIC: &[u8; 8] = b"FMI2CSst";
const FORMAT_VERSION: u32 = 1;

/// The layer's part of an instance's state that a snapshot carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LayerState {
    pub phase: Phase,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    /// t + h of the last successful fmi2DoStep, or the start time.
    pub last_successful_time: f64,
    pub last_step_status: fmi2Status,
}

impl LayerState {
    pub fn new() -> LayerState {
        LayerState {
            phase: Phase::Instantiated,
            start_time: 0.0,
            stop_time: None,
            last_successful_time: 0.0,
            last_step_status: crate::ffi::fmi2OK,
        }
    }
}

/// What an `fmi2FMUstate` points to.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Hash of the GUID of the FMU that made it, to refuse a pointer from another FMU's layer.
    pub(crate) guid_hash: u64,
    pub(crate) model: Vec<u8>,
    pub(crate) layer: LayerState,
}

pub(crate) fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn phase_code(p: Phase) -> u8 {
    match p {
        Phase::Instantiated => 0,
        Phase::InitializationMode => 1,
        Phase::StepComplete => 2,
        Phase::StepFailed => 3,
        Phase::Terminated => 4,
        Phase::Error => 5,
    }
}

fn phase_from(code: u8) -> Result<Phase, FmuError> {
    Ok(match code {
        0 => Phase::Instantiated,
        1 => Phase::InitializationMode,
        2 => Phase::StepComplete,
        3 => Phase::StepFailed,
        4 => Phase::Terminated,
        5 => Phase::Error,
        c => {
            return Err(FmuError::Error(format!(
                "serialized FMU state corrupt: phase code must be 0..=5, was {c}"
            )));
        }
    })
}

impl Snapshot {
    pub(crate) fn serialize(&self, guid: &str) -> Vec<u8> {
        let mut w = StateWriter::new();
        w.put_bytes(MAGIC)
            .put_u32(FORMAT_VERSION)
            .put_str(guid)
            .put_u8(phase_code(self.layer.phase))
            .put_i32(self.layer.last_step_status)
            .put_f64(self.layer.start_time)
            .put_bool(self.layer.stop_time.is_some())
            .put_f64(self.layer.stop_time.unwrap_or(0.0))
            .put_f64(self.layer.last_successful_time)
            .put_block(&self.model);
        let mut bytes = w.finish();
        let sum = fnv1a64(&bytes);
        bytes.extend_from_slice(&sum.to_le_bytes());
        bytes
    }

    pub(crate) fn deserialize(bytes: &[u8], guid: &str) -> Result<Snapshot, FmuError> {
        let refuse = |why: String| FmuError::Error(format!("serialized FMU state refused: {why}"));
        if bytes.len() < MAGIC.len() + 4 + 8 {
            return Err(refuse(format!("{} bytes is too short", bytes.len())));
        }
        if &bytes[..MAGIC.len()] != MAGIC {
            return Err(refuse("not an fmi2_cs FMU state (bad magic bytes)".into()));
        }
        let (body, sum) = bytes.split_at(bytes.len() - 8);
        let mut r = StateReader::new(body);
        r.expect_bytes(MAGIC)?;
        let version = r.get_u32()?;
        if version != FORMAT_VERSION {
            return Err(refuse(format!(
                "format version must be {FORMAT_VERSION}, was {version}"
            )));
        }
        let mut sum_bytes = [0u8; 8];
        sum_bytes.copy_from_slice(sum);
        if fnv1a64(body) != u64::from_le_bytes(sum_bytes) {
            return Err(refuse("checksum mismatch (truncated or corrupt)".into()));
        }
        let got_guid = r.get_str()?;
        if got_guid != guid {
            return Err(refuse(format!(
                "GUID mismatch: expected {guid}, got {got_guid}"
            )));
        }
        let phase = phase_from(r.get_u8()?)?;
        let last_step_status = r.get_i32()?;
        let start_time = r.get_f64()?;
        let stop_defined = r.get_bool()?;
        let stop = r.get_f64()?;
        let last_successful_time = r.get_f64()?;
        let model = r.get_block()?.to_vec();
        r.finish()?;
        Ok(Snapshot {
            guid_hash: fnv1a64(guid.as_bytes()),
            model,
            layer: LayerState {
                phase,
                start_time,
                stop_time: stop_defined.then_some(stop),
                last_successful_time,
                last_step_status,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Snapshot {
        Snapshot {
            guid_hash: fnv1a64(b"{g}"),
            model: vec![1, 2, 3, 255],
            layer: LayerState {
                phase: Phase::StepComplete,
                start_time: 0.5,
                stop_time: Some(10.0),
                last_successful_time: 1.25,
                last_step_status: 0,
            },
        }
    }

    #[test]
    fn round_trip() {
        let s = sample();
        let bytes = s.serialize("{g}");
        assert_eq!(Snapshot::deserialize(&bytes, "{g}").unwrap(), s);
    }

    #[test]
    fn every_truncation_and_every_single_byte_flip_is_refused() {
        let bytes = sample().serialize("{g}");
        for cut in 0..bytes.len() {
            assert!(
                Snapshot::deserialize(&bytes[..cut], "{g}").is_err(),
                "cut {cut}"
            );
        }
        for i in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[i] ^= 0x10;
            assert!(Snapshot::deserialize(&bad, "{g}").is_err(), "flip {i}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(Snapshot::deserialize(&longer, "{g}").is_err());
    }

    #[test]
    fn other_guid_is_refused_by_name() {
        let bytes = sample().serialize("{g}");
        let err = Snapshot::deserialize(&bytes, "{h}").unwrap_err();
        assert!(matches!(err, FmuError::Error(m) if m.contains("GUID mismatch")));
    }
}
