//! `StateWriter` / `StateReader`: a minimal little-endian byte codec for `Model::save_state` and
//! `Model::restore_state`. Floats are stored as their bit patterns, so a round trip is bit exact
//! (NaN payloads and -0.0 included). Every read checks the remaining length and returns
//! `FmuError::Error` on truncation instead of panicking.
#![forbid(unsafe_code)]

use crate::FmuError;

/// Appends values to a byte vector.
#[derive(Debug, Clone, Default)]
pub struct StateWriter {
    buf: Vec<u8>,
}

impl StateWriter {
    pub fn new() -> StateWriter {
        StateWriter::default()
    }

    /// Raw bytes, no length prefix (for a fixed tag such as a model-specific magic/version).
    pub fn put_bytes(&mut self, bytes: &[u8]) -> &mut Self {
        self.buf.extend_from_slice(bytes);
        self
    }
    pub fn put_u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }
    pub fn put_u32(&mut self, v: u32) -> &mut Self {
        self.put_bytes(&v.to_le_bytes())
    }
    pub fn put_i32(&mut self, v: i32) -> &mut Self {
        self.put_bytes(&v.to_le_bytes())
    }
    pub fn put_u64(&mut self, v: u64) -> &mut Self {
        self.put_bytes(&v.to_le_bytes())
    }
    pub fn put_f64(&mut self, v: f64) -> &mut Self {
        self.put_u64(v.to_bits())
    }
    pub fn put_bool(&mut self, v: bool) -> &mut Self {
        self.put_u8(u8::from(v))
    }
    /// Length-prefixed (u64) slice.
    pub fn put_f64_slice(&mut self, v: &[f64]) -> &mut Self {
        self.put_u64(v.len() as u64);
        v.iter().for_each(|x| {
            self.put_f64(*x);
        });
        self
    }
    /// Length-prefixed (u64) UTF-8 string.
    pub fn put_str(&mut self, v: &str) -> &mut Self {
        self.put_u64(v.len() as u64);
        self.put_bytes(v.as_bytes())
    }
    /// Length-prefixed (u64) byte block.
    pub fn put_block(&mut self, v: &[u8]) -> &mut Self {
        self.put_u64(v.len() as u64);
        self.put_bytes(v)
    }

    pub fn len(&self) -> usize {
        self.buf.len()
    }
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads values written by `StateWriter`, in the same order.
#[derive(Debug, Clone)]
pub struct StateReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

fn truncated(what: &str, need: usize, pos: usize, left: usize) -> FmuError {
    FmuError::Error(format!(
        "FMU state truncated: {what} needs {need} bytes at offset {pos}, {left} left"
    ))
}

impl<'a> StateReader<'a> {
    pub fn new(bytes: &'a [u8]) -> StateReader<'a> {
        StateReader { bytes, pos: 0 }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], FmuError> {
        let left = self.bytes.len() - self.pos;
        if n > left {
            return Err(truncated(what, n, self.pos, left));
        }
        let out = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], FmuError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N, what)?);
        Ok(out)
    }

    /// A length prefix, refused when it claims more elements than bytes remain.
    fn length(&mut self, elem_size: usize, what: &str) -> Result<usize, FmuError> {
        let n = self.get_u64()?;
        let left = self.remaining();
        match usize::try_from(n) {
            Ok(n) if n.checked_mul(elem_size).is_some_and(|b| b <= left) => Ok(n),
            _ => Err(FmuError::Error(format!(
                "FMU state corrupt: {what} claims {n} elements of {elem_size} bytes at offset {}, \
                 {left} bytes left",
                self.pos
            ))),
        }
    }

    pub fn get_u8(&mut self) -> Result<u8, FmuError> {
        Ok(self.array::<1>("u8")?[0])
    }
    pub fn get_u32(&mut self) -> Result<u32, FmuError> {
        self.array("u32").map(u32::from_le_bytes)
    }
    pub fn get_i32(&mut self) -> Result<i32, FmuError> {
        self.array("i32").map(i32::from_le_bytes)
    }
    pub fn get_u64(&mut self) -> Result<u64, FmuError> {
        self.array("u64").map(u64::from_le_bytes)
    }
    pub fn get_f64(&mut self) -> Result<f64, FmuError> {
        self.array("f64")
            .map(|b| f64::from_bits(u64::from_le_bytes(b)))
    }
    /// Refuses any byte other than 0 or 1.
    pub fn get_bool(&mut self) -> Result<bool, FmuError> {
        let at = self.pos;
        match self.get_u8()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(FmuError::Error(format!(
                "FMU state corrupt: bool at offset {at} must be 0 or 1, was {b}"
            ))),
        }
    }
    pub fn get_f64_slice(&mut self) -> Result<Vec<f64>, FmuError> {
        let n = self.length(8, "f64 slice")?;
        (0..n).map(|_| self.get_f64()).collect()
    }
    /// A length-prefixed slice that must have exactly `out.len()` elements.
    pub fn get_f64_into(&mut self, out: &mut [f64]) -> Result<(), FmuError> {
        let at = self.pos;
        let n = self.length(8, "f64 slice")?;
        if n != out.len() {
            return Err(FmuError::Error(format!(
                "FMU state corrupt: f64 slice at offset {at} must have {} elements, had {n}",
                out.len()
            )));
        }
        for x in out.iter_mut() {
            *x = self.get_f64()?;
        }
        Ok(())
    }
    pub fn get_str(&mut self) -> Result<String, FmuError> {
        let at = self.pos;
        let n = self.length(1, "string")?;
        let bytes = self.take(n, "string")?;
        String::from_utf8(bytes.to_vec()).map_err(|_| {
            FmuError::Error(format!(
                "FMU state corrupt: string at offset {at} is not UTF-8"
            ))
        })
    }
    pub fn get_block(&mut self) -> Result<&'a [u8], FmuError> {
        let n = self.length(1, "byte block")?;
        self.take(n, "byte block")
    }
    /// Expect the exact raw bytes `tag` (a model's magic/version written with `put_bytes`).
    pub fn expect_bytes(&mut self, tag: &[u8]) -> Result<(), FmuError> {
        let at = self.pos;
        let got = self.take(tag.len(), "tag")?;
        if got != tag {
            return Err(FmuError::Error(format!(
                "FMU state is not a state of this model and version: tag at offset {at} is {:?}, expected {:?}",
                String::from_utf8_lossy(got),
                String::from_utf8_lossy(tag)
            )));
        }
        Ok(())
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }
    /// Refuse trailing bytes (a longer buffer is a different or corrupt state).
    pub fn finish(self) -> Result<(), FmuError> {
        if self.remaining() != 0 {
            return Err(FmuError::Error(format!(
                "FMU state corrupt: {} trailing bytes after offset {}",
                self.remaining(),
                self.pos
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bit_exact() {
        let mut w = StateWriter::new();
        w.put_bytes(b"TAG1")
            .put_f64(-0.0)
            .put_f64(f64::from_bits(0x7ff8_0000_0000_0123))
            .put_i32(-7)
            .put_u32(7)
            .put_u64(u64::MAX)
            .put_bool(true)
            .put_f64_slice(&[1.5, -2.25])
            .put_str("hé")
            .put_block(&[9, 8]);
        let bytes = w.finish();
        let mut r = StateReader::new(&bytes);
        r.expect_bytes(b"TAG1").unwrap();
        assert_eq!(r.get_f64().unwrap().to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.get_f64().unwrap().to_bits(), 0x7ff8_0000_0000_0123);
        assert_eq!(r.get_i32().unwrap(), -7);
        assert_eq!(r.get_u32().unwrap(), 7);
        assert_eq!(r.get_u64().unwrap(), u64::MAX);
        assert!(r.get_bool().unwrap());
        let mut two = [0.0; 2];
        r.get_f64_into(&mut two).unwrap();
        assert_eq!(two, [1.5, -2.25]);
        assert_eq!(r.get_str().unwrap(), "hé");
        assert_eq!(r.get_block().unwrap(), &[9, 8]);
        r.finish().unwrap();
    }

    #[test]
    fn truncation_and_garbage_are_errors_not_panics() {
        let mut w = StateWriter::new();
        w.put_f64_slice(&[1.0, 2.0, 3.0]);
        let bytes = w.finish();
        for cut in 0..bytes.len() {
            let mut r = StateReader::new(&bytes[..cut]);
            assert!(r.get_f64_slice().is_err(), "cut at {cut}");
        }
        // A huge length prefix must not allocate or overflow.
        let mut w = StateWriter::new();
        w.put_u64(u64::MAX);
        let bytes = w.finish();
        let err = StateReader::new(&bytes).get_f64_slice().unwrap_err();
        assert!(matches!(err, FmuError::Error(m) if m.contains("claims")));
        let err = StateReader::new(&[2]).get_bool().unwrap_err();
        assert!(matches!(err, FmuError::Error(m) if m.contains("was 2")));
        let r = StateReader::new(&[0]);
        assert!(r.finish().is_err());
        let mut r = StateReader::new(b"TAG2");
        assert!(r.expect_bytes(b"TAG1").is_err());
    }
}
