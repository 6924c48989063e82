//! Error types: small `Copy` kinds that name the node, message and field, plus `std` wrappers.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use core::fmt;

use crate::message::MessageKind;
use crate::node::NodeRole;

/// Why a received frame was rejected. Every variant names what it is about; none allocates.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// No configured node or service uses this COB-ID on this bus.
    UnknownCobId {
        /// The identifier received.
        cob_id: u16,
    },
    /// The payload length does not match the message layout.
    WrongLength {
        /// Node the COB-ID belongs to.
        node: NodeRole,
        /// Which message.
        message: MessageKind,
        /// Length the layout needs.
        expected: usize,
        /// Length received.
        got: usize,
    },
    /// Classic frame where CAN FD was configured, or the other way round.
    WrongFormat {
        /// Node the COB-ID belongs to.
        node: NodeRole,
        /// Which message.
        message: MessageKind,
        /// True if the bus is configured for CAN FD.
        expected_fd: bool,
    },
    /// A field holds a value outside its documented range.
    OutOfRange {
        /// Node the COB-ID belongs to.
        node: NodeRole,
        /// Which field, as named in docs/can-protocol.md and the DBC.
        field: &'static str,
        /// The raw value received.
        value: i64,
    },
    /// Reserved bits or padding bytes are not zero.
    Reserved {
        /// Node the COB-ID belongs to.
        node: NodeRole,
        /// Which field.
        field: &'static str,
        /// The raw value received.
        value: u32,
    },
    /// A field is valid for the layout but differs from what the deployment configures for the
    /// node (the sensor/I/O node's specimen channel count).
    NotAsConfigured {
        /// Node the frame came from.
        node: NodeRole,
        /// Which field.
        field: &'static str,
        /// The value the deployment configures.
        configured: i64,
        /// The value received.
        got: i64,
    },
    /// The sequence counter did not advance: a repeated or stale frame.
    StaleSequence {
        /// Node the frame came from.
        node: NodeRole,
        /// Which message.
        message: MessageKind,
        /// Last sequence number accepted.
        last: u8,
        /// Sequence number received.
        got: u8,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DecodeError::UnknownCobId { cob_id } => {
                write!(f, "COB-ID 0x{cob_id:03X}: no configured node uses it")
            }
            DecodeError::WrongLength {
                node,
                message,
                expected,
                got,
            } => write!(
                f,
                "node {node}, {message}: payload is {got} bytes, the layout needs {expected}"
            ),
            DecodeError::WrongFormat {
                node,
                message,
                expected_fd,
            } => write!(
                f,
                "node {node}, {message}: expected a {} frame",
                if expected_fd { "CAN FD" } else { "classic CAN" }
            ),
            DecodeError::OutOfRange { node, field, value } => {
                write!(
                    f,
                    "node {node}, field {field}: value {value} is out of range"
                )
            }
            DecodeError::Reserved { node, field, value } => write!(
                f,
                "node {node}, field {field}: reserved bits set (0x{value:X})"
            ),
            DecodeError::NotAsConfigured {
                node,
                field,
                configured,
                got,
            } => write!(
                f,
                "node {node}, field {field}: value {got}, the deployment configures {configured}"
            ),
            DecodeError::StaleSequence {
                node,
                message,
                last,
                got,
            } => write!(
                f,
                "node {node}, {message}: stale sequence {got} (last accepted {last})"
            ),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Why a value could not be encoded.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EncodeError {
    /// A field's value is outside its range or not finite.
    OutOfRange {
        /// Node the message is for.
        node: NodeRole,
        /// Which field.
        field: &'static str,
        /// The value given, in SI units or raw.
        value: f64,
    },
    /// The message does not fit the frame format of the bus (sensor/IO node on classic CAN).
    DoesNotFit {
        /// Node the message is for.
        node: NodeRole,
        /// Which message.
        message: MessageKind,
        /// Payload length.
        len: usize,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EncodeError::OutOfRange { node, field, value } => {
                write!(f, "node {node}, field {field}: {value} is out of range")
            }
            EncodeError::DoesNotFit { node, message, len } => write!(
                f,
                "node {node}, {message}: {len} bytes do not fit a classic CAN frame"
            ),
        }
    }
}

impl std::error::Error for EncodeError {}
