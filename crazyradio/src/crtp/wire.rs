//! Little-endian byte writing and reading for CRTP payloads, and the unit conversions between
//! the typed (SI) API and the firmware's wire units. Every conversion checks the wire's range:
//! a value that does not fit is an error, never a silent wrap.

use super::CrtpError;
use crate::packet::{MAX_PAYLOAD, Packet, Port};

/// Builds one payload in place (no allocation). Writing past 30 bytes is remembered and
/// reported by [`Writer::finish`], so encoders cannot produce a truncated packet.
pub(crate) struct Writer {
    buf: [u8; MAX_PAYLOAD],
    len: usize,
    overflow: usize,
}

impl Writer {
    pub(crate) fn new() -> Self {
        Self {
            buf: [0; MAX_PAYLOAD],
            len: 0,
            overflow: 0,
        }
    }

    pub(crate) fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        let end = self.len + bytes.len();
        if self.overflow > 0 || end > MAX_PAYLOAD {
            self.overflow = self.overflow.max(end);
        } else {
            self.buf[self.len..end].copy_from_slice(bytes);
            self.len = end;
        }
        self
    }

    pub(crate) fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes(&[v])
    }

    pub(crate) fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }

    pub(crate) fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub(crate) fn i16(&mut self, v: i16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub(crate) fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub(crate) fn i32(&mut self, v: i32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub(crate) fn f32(&mut self, v: f32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    pub(crate) fn finish(&self, port: impl Into<Port>, channel: u8) -> Result<Packet, CrtpError> {
        if self.overflow > 0 {
            return Err(CrtpError::PayloadTooLong(self.overflow));
        }
        Ok(Packet::new(port.into(), channel, &self.buf[..self.len])?)
    }
}

/// Reads one payload front to back; running short is a typed error naming the message.
pub(crate) struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(what: &'static str, data: &'a [u8]) -> Self {
        Self { data, pos: 0, what }
    }

    /// A reader that first insists on exactly `len` bytes, as the firmware's decoders do.
    pub(crate) fn exact(what: &'static str, data: &'a [u8], len: usize) -> Result<Self, CrtpError> {
        if data.len() != len {
            return Err(CrtpError::Length {
                what,
                expected: len,
                got: data.len(),
            });
        }
        Ok(Self::new(what, data))
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], CrtpError> {
        let end = self.pos + n;
        let slice = self.data.get(self.pos..end).ok_or(CrtpError::Length {
            what: self.what,
            expected: end,
            got: self.data.len(),
        })?;
        self.pos = end;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], CrtpError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    pub(crate) fn u8(&mut self) -> Result<u8, CrtpError> {
        Ok(self.array::<1>()?[0])
    }

    pub(crate) fn u16(&mut self) -> Result<u16, CrtpError> {
        self.array().map(u16::from_le_bytes)
    }

    pub(crate) fn i16(&mut self) -> Result<i16, CrtpError> {
        self.array().map(i16::from_le_bytes)
    }

    pub(crate) fn u32(&mut self) -> Result<u32, CrtpError> {
        self.array().map(u32::from_le_bytes)
    }

    pub(crate) fn i32(&mut self) -> Result<i32, CrtpError> {
        self.array().map(i32::from_le_bytes)
    }

    pub(crate) fn f32(&mut self) -> Result<f32, CrtpError> {
        self.array().map(f32::from_le_bytes)
    }

    /// An f32 field as f64, refusing NaN and infinities (the firmware would fly them).
    pub(crate) fn finite(&mut self, field: &'static str) -> Result<f64, CrtpError> {
        let v = self.f32()?;
        if v.is_finite() {
            Ok(f64::from(v))
        } else {
            Err(CrtpError::NotFinite { field })
        }
    }

    pub(crate) fn finite3(&mut self, fields: [&'static str; 3]) -> Result<[f64; 3], CrtpError> {
        Ok([
            self.finite(fields[0])?,
            self.finite(fields[1])?,
            self.finite(fields[2])?,
        ])
    }

    /// The bytes not yet read.
    pub(crate) fn rest(&mut self) -> &'a [u8] {
        let rest = &self.data[self.pos.min(self.data.len())..];
        self.pos = self.data.len();
        rest
    }
}

/// An SI value as an f32 field: finite and within f32's range.
pub(crate) fn to_f32(field: &'static str, v: f64) -> Result<f32, CrtpError> {
    if !v.is_finite() {
        return Err(CrtpError::NotFinite { field });
    }
    let out = v as f32;
    if !out.is_finite() {
        return Err(CrtpError::OutOfRange {
            field,
            value: v,
            min: f64::from(f32::MIN),
            max: f64::from(f32::MAX),
        });
    }
    Ok(out)
}

/// An SI value times 1000 in an i16 (mm, mm/s, mm/s², mrad/s). Truncates toward zero as
/// cflib's `int(v * 1000)` and Crazyswarm's float-to-int16 assignment do, so our bytes match
/// theirs; the range check comes after truncation, on the value actually sent.
pub(crate) fn to_milli_i16(field: &'static str, v: f64) -> Result<i16, CrtpError> {
    if !v.is_finite() {
        return Err(CrtpError::NotFinite { field });
    }
    let milli = (v * 1000.0).trunc();
    if milli < f64::from(i16::MIN) || milli > f64::from(i16::MAX) {
        return Err(CrtpError::OutOfRange {
            field,
            value: v,
            min: f64::from(i16::MIN) / 1000.0,
            max: f64::from(i16::MAX) / 1000.0,
        });
    }
    Ok(milli as i16)
}

pub(crate) fn from_milli_i16(v: i16) -> f64 {
    f64::from(v) / 1000.0
}

pub(crate) fn to_milli_i16_3(
    fields: [&'static str; 3],
    v: [f64; 3],
) -> Result<[i16; 3], CrtpError> {
    Ok([
        to_milli_i16(fields[0], v[0])?,
        to_milli_i16(fields[1], v[1])?,
        to_milli_i16(fields[2], v[2])?,
    ])
}

pub(crate) fn to_f32_3(fields: [&'static str; 3], v: [f64; 3]) -> Result<[f32; 3], CrtpError> {
    Ok([
        to_f32(fields[0], v[0])?,
        to_f32(fields[1], v[1])?,
        to_f32(fields[2], v[2])?,
    ])
}
