//! Typed decode and encode errors: what went wrong, in which message, at which byte.
//!
//! Offsets count from the start of the UDP packet (the 4-byte header included), so they can be
//! matched against a hex dump of the datagram.

use super::Version;

/// Why a NatNet packet could not be decoded. Never a panic: every malformed input ends here.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("packet of {len} bytes is shorter than the 4-byte NatNet header")]
    ShortHeader { len: usize },

    #[error("{message}: header declares {declared} payload bytes but the packet carries {actual}")]
    PayloadLength {
        message: &'static str,
        declared: usize,
        actual: usize,
    },

    #[error(
        "{message}: truncated at byte {offset} reading {field} (needs {needed} bytes, {available} left)"
    )]
    Truncated {
        message: &'static str,
        field: &'static str,
        offset: usize,
        needed: usize,
        available: usize,
    },

    #[error(
        "{message}: {field} at byte {offset} is {value}: negative, or more items than the {available} bytes left can hold"
    )]
    BadCount {
        message: &'static str,
        field: &'static str,
        offset: usize,
        value: i64,
        available: usize,
    },

    #[error("{message}: {field} at byte {offset} has no NUL terminator within {limit} bytes")]
    MissingNul {
        message: &'static str,
        field: &'static str,
        offset: usize,
        limit: usize,
    },

    #[error(
        "{message}: {field} at byte {offset} declares {declared} bytes but its contents take {actual}"
    )]
    SizeMismatch {
        message: &'static str,
        field: &'static str,
        offset: usize,
        declared: i64,
        actual: usize,
    },

    #[error(
        "{message}: dataset {index} at byte {offset} has type {kind}, which cannot be skipped in NatNet {version} (no size prefix before 4.1)"
    )]
    UnknownDataset {
        message: &'static str,
        index: usize,
        offset: usize,
        kind: i32,
        version: Version,
    },

    #[error("{message}: end-of-data tag at byte {offset} is {value:#x}, expected 0")]
    EndOfData {
        message: &'static str,
        offset: usize,
        value: i32,
    },

    #[error(
        "{message}: {unused} bytes left over at byte {offset} after decoding a {declared}-byte payload"
    )]
    TrailingBytes {
        message: &'static str,
        offset: usize,
        unused: usize,
        declared: usize,
    },

    #[error("expected a {expected} packet (id {expected_id}) but got message id {found}")]
    WrongMessage {
        expected: &'static str,
        expected_id: u16,
        found: u16,
    },

    #[error("NatNet bitstream {version} is not supported (this codec reads 2.5 … 4.x)")]
    UnsupportedVersion { version: Version },
}

/// Why a message could not be encoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("{message}: payload of {len} bytes exceeds the 65535 a NatNet header can declare")]
    PayloadTooLarge { message: &'static str, len: usize },

    #[error("{message}: {field} contains a NUL byte, which would end the string on the wire")]
    NulInString {
        message: &'static str,
        field: &'static str,
    },

    #[error("{message}: {field} is {len} bytes; the wire field holds at most {max}")]
    StringTooLong {
        message: &'static str,
        field: &'static str,
        len: usize,
        max: usize,
    },

    #[error("{message}: {field} is required by NatNet {version}")]
    Missing {
        message: &'static str,
        field: &'static str,
        version: Version,
    },

    #[error("NatNet bitstream {version} is not supported (this codec writes 2.5 … 4.x)")]
    UnsupportedVersion { version: Version },
}
