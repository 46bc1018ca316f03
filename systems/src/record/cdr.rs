//! CDR (OMG XCDR1, little endian), the wire format of ROS 2 messages, as rosbag2 stores them.
//!
//! A message starts with the 4-byte encapsulation header `00 01 00 00` (CDR, little endian);
//! every primitive is aligned to its own size, counted from the first byte **after** the header.
//! Strings are a `u32` length that counts the terminating NUL, the bytes, then the NUL;
//! sequences are a `u32` element count, then the elements; fixed arrays have no count.

use thiserror::Error;

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one CDR message into a reusable buffer.
#[derive(Clone, Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// A writer whose buffer holds just the encapsulation header.
    pub fn new() -> Self {
        let mut w = Self {
            buf: Vec::with_capacity(256),
        };
        w.reset();
        w
    }

    /// Clears the buffer for the next message (keeps its allocation).
    pub fn reset(&mut self) {
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_LE_HEADER);
    }

    /// The encoded message, header included.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }

    /// Takes the encoded message out, leaving an empty writer (call `reset` before reuse).
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, size: usize) {
        let offset = self.buf.len() - CDR_LE_HEADER.len();
        let pad = (size - offset % size) % size;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8` / `byte` / `char`.
    pub fn u8(&mut self, value: u8) {
        self.buf.push(value);
    }

    /// An `int8`.
    pub fn i8(&mut self, value: i8) {
        self.buf.push(value as u8);
    }

    /// A `bool`.
    pub fn bool(&mut self, value: bool) {
        self.buf.push(u8::from(value));
    }

    /// A `uint32`.
    pub fn u32(&mut self, value: u32) {
        self.align(4);
        self.buf.extend_from_slice(&value.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, value: i32) {
        self.align(4);
        self.buf.extend_from_slice(&value.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, value: f32) {
        self.align(4);
        self.buf.extend_from_slice(&value.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, value: f64) {
        self.align(8);
        self.buf.extend_from_slice(&value.to_le_bytes());
    }

    /// A `string`: length including the NUL, bytes, NUL.
    pub fn string(&mut self, value: &str) {
        self.u32(value.len() as u32 + 1);
        self.buf.extend_from_slice(value.as_bytes());
        self.buf.push(0);
    }

    /// The element count of a sequence; the caller writes the elements next.
    pub fn sequence_len(&mut self, len: usize) {
        self.u32(len as u32);
    }

    /// A `float32[]` sequence.
    pub fn f32_sequence(&mut self, values: &[f32]) {
        self.sequence_len(values.len());
        if !values.is_empty() {
            self.align(4);
        }
        self.buf.reserve(values.len() * 4);
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// An `int8[]` sequence.
    pub fn i8_sequence(&mut self, values: &[i8]) {
        self.sequence_len(values.len());
        self.buf.extend(values.iter().map(|v| *v as u8));
    }
}

/// Why a CDR message could not be decoded.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum CdrError {
    /// The message ended before a field did.
    #[error(
        "CDR message truncated: needed {needed} bytes at offset {offset}, {len} in the message"
    )]
    Truncated {
        /// Offset of the field, from the start of the message.
        offset: usize,
        /// Bytes the field needed.
        needed: usize,
        /// Length of the message.
        len: usize,
    },
    /// The encapsulation header is missing or not little-endian plain CDR.
    #[error("CDR encapsulation header {0:02x?} is not little-endian CDR (00 01 00 00)")]
    Header(Vec<u8>),
    /// A string was not NUL terminated or not UTF-8.
    #[error("bad CDR string at offset {0}")]
    BadString(usize),
}

/// Reads one little-endian CDR message.
#[derive(Clone, Debug)]
pub struct CdrReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader over a whole message, header included; checks the header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        // Accept both plain CDR LE (00 01) and XCDR2-style PL_CDR LE headers only when little endian.
        match bytes.get(..4) {
            Some([0x00, 0x01, _, _]) => Ok(Self { bytes, pos: 4 }),
            Some(h) => Err(CdrError::Header(h.to_vec())),
            None => Err(CdrError::Header(bytes.to_vec())),
        }
    }

    fn align(&mut self, size: usize) {
        let offset = self.pos - CDR_LE_HEADER.len();
        self.pos += (size - offset % size) % size;
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CdrError> {
        if self.pos + n > self.bytes.len() {
            return Err(CdrError::Truncated {
                offset: self.pos,
                needed: n,
                len: self.bytes.len(),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        self.align(N);
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    /// A `uint8`.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1)?[0])
    }

    /// An `int8`.
    pub fn i8(&mut self) -> Result<i8, CdrError> {
        Ok(self.take(1)?[0] as i8)
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array()?))
    }

    /// A `float32`.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.array()?))
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array()?))
    }

    /// A `string`.
    pub fn string(&mut self) -> Result<String, CdrError> {
        self.str().map(str::to_string)
    }

    /// A `string`, borrowed from the message.
    pub fn str(&mut self) -> Result<&'a str, CdrError> {
        let at = self.pos;
        let len = self.u32()? as usize;
        if len == 0 {
            return Ok("");
        }
        let raw = self.take(len)?;
        let (last, text) = raw.split_last().ok_or(CdrError::BadString(at))?;
        if *last != 0 {
            return Err(CdrError::BadString(at));
        }
        std::str::from_utf8(text).map_err(|_| CdrError::BadString(at))
    }

    /// The element count of a sequence.
    pub fn sequence_len(&mut self) -> Result<usize, CdrError> {
        let at = self.pos;
        let n = self.u32()? as usize;
        // A count larger than the bytes left cannot be honest: fail before allocating.
        if n > self.bytes.len().saturating_sub(self.pos) {
            return Err(CdrError::Truncated {
                offset: at,
                needed: n,
                len: self.bytes.len(),
            });
        }
        Ok(n)
    }

    /// A `float32[]` sequence.
    pub fn f32_sequence(&mut self) -> Result<Vec<f32>, CdrError> {
        let n = self.sequence_len()?;
        if n == 0 {
            return Ok(Vec::new());
        }
        // (All at once: the elements follow each other, aligned as the first.)
        self.align(4);
        let raw = self.take(4 * n)?;
        Ok(raw
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// An `int8[]` sequence.
    pub fn i8_sequence(&mut self) -> Result<Vec<i8>, CdrError> {
        let n = self.sequence_len()?;
        Ok(self.take(n)?.iter().map(|b| *b as i8).collect())
    }

    /// A `float64[N]` fixed array.
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64()?;
        }
        Ok(a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.f32_sequence(&[2.0]);
        let b = w.bytes();
        assert_eq!(&b[..4], &CDR_LE_HEADER);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0; 7], "f64 aligned to 8 after the header");
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(
            &b[20..24],
            &3u32.to_le_bytes(),
            "string length counts the NUL"
        );
        assert_eq!(&b[24..27], b"ab\0");
        let mut r = CdrReader::new(b).expect("header");
        assert_eq!(r.u8(), Ok(7));
        assert_eq!(r.f64(), Ok(1.5));
        assert_eq!(r.string().as_deref(), Ok("ab"));
        assert_eq!(r.f32_sequence(), Ok(vec![2.0]));
    }

    #[test]
    fn truncated_messages_are_errors_not_panics() {
        let mut w = CdrWriter::new();
        w.f32_sequence(&[1.0, 2.0, 3.0]);
        let b = &w.bytes()[..w.bytes().len() - 2];
        let mut r = CdrReader::new(b).expect("header");
        assert!(matches!(r.f32_sequence(), Err(CdrError::Truncated { .. })));
        assert!(CdrReader::new(&[1, 0]).is_err());
    }
}
