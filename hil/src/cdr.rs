//! OMG CDR (XCDR1, "plain CDR"), as ROS 2 serializes its messages through Fast-CDR and
//! rmw_zenoh puts them on the wire: a 4-byte encapsulation header (`00 01 00 00`: CDR,
//! little-endian), then every primitive aligned to its own size counted from the end of that
//! header, strings as a `u32` length that includes the terminating NUL, sequences as a `u32`
//! count then their elements.
//!
//! Written by hand because it is small and because the reader must stand hostile input: every
//! read is bounds-checked, lengths are checked against what is left before anything is
//! allocated, and a bad payload is an error, never a panic.

use thiserror::Error;

/// The encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of big-endian plain CDR (`CDR_BE`), accepted on reading.
pub const CDR_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why a payload could not be read.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum CdrError {
    /// It ended before a field did.
    #[error("truncated: {what} needs {need} bytes at offset {at}, {left} left")]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Offset in the payload (after the header).
        at: usize,
        /// Bytes the field needs.
        need: usize,
        /// Bytes left.
        left: usize,
    },
    /// The first 4 bytes are not a plain-CDR encapsulation header.
    #[error("encapsulation header {0:02x?} is not plain CDR (00 01 00 00 or 00 00 00 00)")]
    Encapsulation([u8; 4]),
    /// A string without its terminating NUL, with a NUL inside, or not UTF-8.
    #[error("bad string at offset {at}: {why}")]
    BadString {
        /// Offset of its length.
        at: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// A bool byte other than 0 or 1.
    #[error("bad bool {value} at offset {at}")]
    BadBool {
        /// Offset.
        at: usize,
        /// The byte.
        value: u8,
    },
    /// Bytes left over after the message (a different type on the key, or garbage).
    #[error("{0} bytes left over after the message")]
    Trailing(usize),
    /// A field decoded but its value is not allowed (a non-finite number, a wrong size).
    #[error("invalid {field}: {why}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong.
        why: String,
    },
}

/// Writes one message.
#[derive(Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A payload starting with the little-endian encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// As [`new`](Self::new), with room for `bytes`.
    pub fn with_capacity(bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(bytes + 4);
        buf.extend_from_slice(&CDR_LE);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let off = self.buf.len() - 4;
        let pad = (n - off % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// `uint8`, `char`, `byte`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// `string`: length with its NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// `string[]`.
    pub fn strings(&mut self, v: &[String]) {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
    }

    /// `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }

    /// `float64[N]` (no count).
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    /// `uint8[]`.
    pub fn bytes(&mut self, v: &[u8]) {
        self.u32(v.len() as u32);
        self.buf.extend_from_slice(v);
    }

    /// The payload.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one message.
#[derive(Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    at: usize,
    big_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// A reader over `payload` (header included).
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let header: [u8; 4] =
            payload
                .get(..4)
                .and_then(|h| h.try_into().ok())
                .ok_or(CdrError::Truncated {
                    what: "encapsulation header",
                    at: 0,
                    need: 4,
                    left: payload.len(),
                })?;
        let big_endian = match header {
            CDR_LE => false,
            CDR_BE => true,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Self {
            body: &payload[4..],
            at: 0,
            big_endian,
        })
    }

    fn take(
        &mut self,
        what: &'static str,
        align: usize,
        need: usize,
    ) -> Result<&'a [u8], CdrError> {
        let pad = (align - self.at % align) % align;
        let start = self.at + pad;
        let left = self.body.len().saturating_sub(start);
        if start > self.body.len() || need > left {
            return Err(CdrError::Truncated {
                what,
                at: start,
                need,
                left,
            });
        }
        self.at = start + need;
        Ok(&self.body[start..start + need])
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        let mut b: [u8; N] = self.take(what, N, N)?.try_into().expect("N bytes taken");
        if self.big_endian {
            b.reverse();
        }
        Ok(b)
    }

    /// `uint8`.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(what, 1, 1)?[0])
    }

    /// `bool`.
    pub fn bool(&mut self, what: &'static str) -> Result<bool, CdrError> {
        let at = self.at;
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            value => Err(CdrError::BadBool { at, value }),
        }
    }

    /// `uint32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    /// `int32`.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array(what)?))
    }

    /// `float64`.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    /// A sequence's count of elements of at least `elem` bytes each, checked against what is left so that a forged count
    /// cannot make the reader allocate.
    pub fn count(&mut self, what: &'static str, elem: usize) -> Result<usize, CdrError> {
        let at = self.at;
        let n = self.u32(what)? as usize;
        let left = self.body.len() - self.at;
        if n.saturating_mul(elem) > left {
            return Err(CdrError::Truncated {
                what,
                at,
                need: n.saturating_mul(elem),
                left,
            });
        }
        Ok(n)
    }

    /// `string`.
    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let at = self.at;
        let n = self.count(what, 1)?;
        if n == 0 {
            return Err(CdrError::BadString {
                at,
                why: "length 0 (no NUL)",
            });
        }
        let raw = self.take(what, 1, n)?;
        let (text, nul) = raw.split_at(n - 1);
        if nul != [0] {
            return Err(CdrError::BadString {
                at,
                why: "not NUL-terminated",
            });
        }
        if text.contains(&0) {
            return Err(CdrError::BadString {
                at,
                why: "NUL inside",
            });
        }
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString {
            at,
            why: "not UTF-8",
        })
    }

    /// `string[]`.
    pub fn strings(&mut self, what: &'static str) -> Result<Vec<String>, CdrError> {
        // Each element takes at least its 4-byte length and one NUL.
        let n = self.count(what, 5)?;
        (0..n).map(|_| self.string(what)).collect()
    }

    /// `float64[]`.
    pub fn f64_seq(&mut self, what: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.count(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, what: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(what)?;
        }
        Ok(out)
    }

    /// `uint8[]`.
    pub fn bytes(&mut self, what: &'static str) -> Result<Vec<u8>, CdrError> {
        let n = self.count(what, 1)?;
        Ok(self.take(what, 1, n)?.to_vec())
    }

    /// The end of the message: at most 7 bytes of padding may follow (Fast-CDR pads a
    /// message to its alignment), nothing else.
    pub fn finish(self) -> Result<(), CdrError> {
        let left = self.body.len() - self.at;
        if left >= 8 || self.body[self.at..].iter().any(|&b| b != 0) {
            return Err(CdrError::Trailing(left));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.0);
        let b = w.finish();
        // header, one byte, 7 bytes padding, 8 bytes of 1.0
        assert_eq!(b.len(), 4 + 1 + 7 + 8);
        assert_eq!(&b[4..12], &[7, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&b[12..], &1.0f64.to_le_bytes());
    }

    #[test]
    fn a_forged_count_is_an_error_not_an_allocation() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let b = w.finish();
        let mut r = CdrReader::new(&b).unwrap();
        assert!(matches!(r.f64_seq("x"), Err(CdrError::Truncated { .. })));
        let mut r = CdrReader::new(&b).unwrap();
        assert!(matches!(r.bytes("x"), Err(CdrError::Truncated { .. })));
        let mut r = CdrReader::new(&b).unwrap();
        assert!(matches!(r.strings("x"), Err(CdrError::Truncated { .. })));
    }

    #[test]
    fn strings_must_end_in_one_nul_and_be_utf8() {
        for (body, ok) in [
            (&[3u8, 0, 0, 0, b'a', b'b', 0][..], true),
            (&[2, 0, 0, 0, b'a', b'b'][..], false),
            (&[3, 0, 0, 0, b'a', 0, 0][..], false),
            (&[0, 0, 0, 0][..], false),
            (&[3, 0, 0, 0, 0xff, 0xfe, 0][..], false),
        ] {
            let payload = [&CDR_LE[..], body].concat();
            let mut r = CdrReader::new(&payload).unwrap();
            assert_eq!(r.string("s").is_ok(), ok, "{body:?}");
        }
    }

    #[test]
    fn big_endian_payloads_read_as_written() {
        let payload = [&CDR_BE[..], &[0, 0, 0, 5]].concat();
        assert_eq!(CdrReader::new(&payload).unwrap().u32("n").unwrap(), 5);
        assert!(matches!(
            CdrReader::new(&[0, 2, 0, 0]),
            Err(CdrError::Encapsulation(_))
        ));
    }
}
