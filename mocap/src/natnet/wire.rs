//! Little-endian primitives: a bounds-checked reader that reports what and where, a writer
//! that patches lengths afterwards, and [`Name`], the borrowed NUL-terminated string.
//!
//! Every read goes through [`Reader`], so no index into a packet can panic; counts are checked
//! against the bytes left before any loop runs, so hostile counts cost nothing.

use std::borrow::Cow;
use std::fmt;

use super::error::{DecodeError, EncodeError};

/// A NUL-terminated name borrowed from a packet, without its NUL.
///
/// Motive names are ASCII in practice, but the wire does not promise UTF-8, so the bytes are
/// kept as sent; [`Name::to_str`] and [`Name::to_string_lossy`] convert when needed.
#[derive(Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct Name<'a>(&'a [u8]);

impl<'a> Name<'a> {
    /// A name over raw bytes (which should not contain NUL if it is to be encoded).
    pub const fn from_bytes(bytes: &'a [u8]) -> Self {
        Name(bytes)
    }
    pub const fn as_bytes(&self) -> &'a [u8] {
        self.0
    }
    pub fn to_str(&self) -> std::result::Result<&'a str, std::str::Utf8Error> {
        std::str::from_utf8(self.0)
    }
    pub fn to_string_lossy(&self) -> Cow<'a, str> {
        String::from_utf8_lossy(self.0)
    }
    pub const fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    pub const fn len(&self) -> usize {
        self.0.len()
    }
}

impl<'a> From<&'a str> for Name<'a> {
    fn from(s: &'a str) -> Self {
        Name(s.as_bytes())
    }
}

impl PartialEq<str> for Name<'_> {
    fn eq(&self, other: &str) -> bool {
        self.0 == other.as_bytes()
    }
}

impl PartialEq<&str> for Name<'_> {
    fn eq(&self, other: &&str) -> bool {
        self.0 == other.as_bytes()
    }
}

impl fmt::Display for Name<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_string_lossy())
    }
}

impl fmt::Debug for Name<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.to_string_lossy())
    }
}

/// Bounds-checked little-endian reader over one region of a packet.
#[derive(Clone)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Absolute offset of `buf[0]` in the packet, for error messages.
    base: usize,
    message: &'static str,
}

pub type Result<T> = std::result::Result<T, DecodeError>;

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8], base: usize, message: &'static str) -> Self {
        Reader {
            buf,
            pos: 0,
            base,
            message,
        }
    }

    /// A reader over an already-validated region; errors there cannot happen, and if they
    /// did the iterators using it just stop.
    pub(crate) fn validated(buf: &'a [u8]) -> Self {
        Reader::new(buf, 0, "")
    }

    pub(crate) fn message(&self) -> &'static str {
        self.message
    }

    /// Absolute offset of the next byte.
    pub(crate) fn offset(&self) -> usize {
        self.base + self.pos
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.remaining() == 0
    }

    fn truncated(&self, field: &'static str, needed: usize) -> DecodeError {
        DecodeError::Truncated {
            message: self.message,
            field,
            offset: self.offset(),
            needed,
            available: self.remaining(),
        }
    }

    pub(crate) fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&end| end <= self.buf.len())
            .ok_or_else(|| self.truncated(field, n))?;
        let out = &self.buf[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    pub(crate) fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N]> {
        let b = self.bytes(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        Ok(out)
    }

    pub(crate) fn skip(&mut self, n: usize, field: &'static str) -> Result<()> {
        self.bytes(n, field).map(|_| ())
    }

    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8> {
        Ok(self.array::<1>(field)?[0])
    }
    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16> {
        self.array(field).map(u16::from_le_bytes)
    }
    pub(crate) fn i16(&mut self, field: &'static str) -> Result<i16> {
        self.array(field).map(i16::from_le_bytes)
    }
    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32> {
        self.array(field).map(i32::from_le_bytes)
    }
    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32> {
        self.array(field).map(u32::from_le_bytes)
    }
    pub(crate) fn u64(&mut self, field: &'static str) -> Result<u64> {
        self.array(field).map(u64::from_le_bytes)
    }
    pub(crate) fn f32(&mut self, field: &'static str) -> Result<f32> {
        self.array(field).map(f32::from_le_bytes)
    }
    pub(crate) fn f64(&mut self, field: &'static str) -> Result<f64> {
        self.array(field).map(f64::from_le_bytes)
    }
    pub(crate) fn vec3(&mut self, field: &'static str) -> Result<[f32; 3]> {
        let b: [u8; 12] = self.array(field)?;
        Ok(floats(&b))
    }
    pub(crate) fn quat(&mut self, field: &'static str) -> Result<[f32; 4]> {
        let b: [u8; 16] = self.array(field)?;
        Ok(floats(&b))
    }

    /// An i32 item count, checked to be non-negative and to fit the bytes left when every
    /// item takes at least `min_item_size` bytes (which must be ≥ 1). This bounds the work
    /// any hostile count can cause by the packet length.
    pub(crate) fn count(&mut self, field: &'static str, min_item_size: usize) -> Result<usize> {
        let offset = self.offset();
        let value = self.i32(field)?;
        let available = self.remaining();
        usize::try_from(value)
            .ok()
            .filter(|&n| n.saturating_mul(min_item_size.max(1)) <= available)
            .ok_or(DecodeError::BadCount {
                message: self.message,
                field,
                offset,
                value: i64::from(value),
                available,
            })
    }

    /// An i32 byte size, checked to be non-negative and to fit the bytes left.
    pub(crate) fn size(&mut self, field: &'static str) -> Result<usize> {
        self.count(field, 1)
    }

    /// A NUL-terminated string; the NUL is consumed but not returned.
    pub(crate) fn cstr(&mut self, field: &'static str) -> Result<Name<'a>> {
        let rest = &self.buf[self.pos..];
        match rest.iter().position(|&b| b == 0) {
            Some(n) => {
                let name = Name(&rest[..n]);
                self.pos += n + 1;
                Ok(name)
            }
            None => Err(DecodeError::MissingNul {
                message: self.message,
                field,
                offset: self.offset(),
                limit: rest.len(),
            }),
        }
    }

    /// A fixed-width string field (like SERVERINFO's name[256]): the name ends at the first
    /// NUL, and the bytes after it are ignored (Motive leaves stale memory there).
    pub(crate) fn fixed_cstr(&mut self, width: usize, field: &'static str) -> Result<Name<'a>> {
        let offset = self.offset();
        let b = self.bytes(width, field)?;
        match b.iter().position(|&c| c == 0) {
            Some(n) => Ok(Name(&b[..n])),
            None => Err(DecodeError::MissingNul {
                message: self.message,
                field,
                offset,
                limit: width,
            }),
        }
    }

    /// Splits off the next `n` bytes as their own reader (keeping absolute offsets).
    pub(crate) fn sub(&mut self, n: usize, field: &'static str) -> Result<Reader<'a>> {
        let base = self.offset();
        let buf = self.bytes(n, field)?;
        Ok(Reader::new(buf, base, self.message))
    }

    /// The bytes consumed since `start` (a value of [`Reader::mark`]).
    pub(crate) fn since(&self, start: usize) -> &'a [u8] {
        self.buf.get(start..self.pos).unwrap_or(&[])
    }

    /// Position within this reader's region, for [`Reader::since`].
    pub(crate) fn mark(&self) -> usize {
        self.pos
    }

    /// Errors unless the region was consumed exactly.
    pub(crate) fn finish(&self, declared: usize) -> Result<()> {
        if self.is_empty() {
            Ok(())
        } else {
            Err(DecodeError::TrailingBytes {
                message: self.message,
                offset: self.offset(),
                unused: self.remaining(),
                declared,
            })
        }
    }
}

/// Little-endian f32s from a byte array whose length is 4 × N.
pub(crate) fn floats<const N: usize>(b: &[u8]) -> [f32; N] {
    let mut out = [0f32; N];
    for (o, c) in out.iter_mut().zip(b.chunks_exact(4)) {
        *o = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    }
    out
}

/// Little-endian writer helpers over a `Vec<u8>`.
pub(crate) struct Writer<'v> {
    pub(crate) out: &'v mut Vec<u8>,
    start: usize,
    message: &'static str,
}

impl<'v> Writer<'v> {
    /// Starts a packet: message id, and a length that [`Writer::finish`] patches.
    pub(crate) fn begin(out: &'v mut Vec<u8>, id: u16, message: &'static str) -> Self {
        let start = out.len();
        out.extend_from_slice(&id.to_le_bytes());
        out.extend_from_slice(&[0, 0]);
        Writer {
            out,
            start,
            message,
        }
    }

    /// Patches the payload length; on error the partial packet is removed again.
    pub(crate) fn finish(self) -> std::result::Result<(), EncodeError> {
        let len = self.out.len() - self.start - 4;
        match u16::try_from(len) {
            Ok(n) => {
                self.out[self.start + 2..self.start + 4].copy_from_slice(&n.to_le_bytes());
                Ok(())
            }
            Err(_) => {
                self.out.truncate(self.start);
                Err(EncodeError::PayloadTooLarge {
                    message: self.message,
                    len,
                })
            }
        }
    }

    /// Drops the partial packet (after an error midway).
    pub(crate) fn abandon(self) {
        self.out.truncate(self.start);
    }

    pub(crate) fn bytes(&mut self, b: &[u8]) {
        self.out.extend_from_slice(b);
    }
    pub(crate) fn u8(&mut self, v: u8) {
        self.out.push(v);
    }
    pub(crate) fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }
    pub(crate) fn floats(&mut self, v: &[f32]) {
        for x in v {
            self.f32(*x);
        }
    }

    /// A count as i32. Any count that does not fit an i32 makes the payload far larger than
    /// 65535 bytes anyway, so it is clamped here and rejected by [`Writer::finish`].
    pub(crate) fn count(&mut self, n: usize) {
        self.i32(i32::try_from(n).unwrap_or(i32::MAX));
    }

    /// A NUL-terminated string.
    pub(crate) fn cstr(
        &mut self,
        s: &[u8],
        field: &'static str,
    ) -> std::result::Result<(), EncodeError> {
        if s.contains(&0) {
            return Err(EncodeError::NulInString {
                message: self.message,
                field,
            });
        }
        self.bytes(s);
        self.u8(0);
        Ok(())
    }

    /// A fixed-width, NUL-padded string field (at most `width - 1` bytes of text).
    pub(crate) fn fixed_cstr(
        &mut self,
        s: &[u8],
        width: usize,
        field: &'static str,
    ) -> std::result::Result<(), EncodeError> {
        if s.contains(&0) {
            return Err(EncodeError::NulInString {
                message: self.message,
                field,
            });
        }
        if s.len() >= width {
            return Err(EncodeError::StringTooLong {
                message: self.message,
                field,
                len: s.len(),
                max: width - 1,
            });
        }
        self.bytes(s);
        self.out.resize(self.out.len() + (width - s.len()), 0);
        Ok(())
    }

    /// Starts an i32 byte-size field (4.1+ [S] prefixes, MODELDEF dataset sizes) if `present`;
    /// returns where to patch it with [`Writer::end_size`].
    pub(crate) fn begin_size(&mut self, present: bool) -> Option<usize> {
        present.then(|| {
            let at = self.out.len();
            self.i32(0);
            at
        })
    }

    pub(crate) fn end_size(&mut self, at: Option<usize>) {
        if let Some(at) = at {
            let n = self.out.len() - at - 4;
            let n = i32::try_from(n).unwrap_or(i32::MAX);
            self.out[at..at + 4].copy_from_slice(&n.to_le_bytes());
        }
    }
}
