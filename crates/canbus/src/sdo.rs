//! SDO (CiA 301 expedited transfers): the client the controller commissions nodes with and the
//! server the device side answers with. Commissioning runs outside the control cycle.

use core::fmt;

use crate::frame::CanFrame;
use crate::node::NodeRole;

/// SDO abort codes used here.
pub mod abort {
    /// Command specifier not valid or unknown.
    pub const UNKNOWN_COMMAND: u32 = 0x0504_0001;
    /// SDO protocol timed out.
    pub const TIMEOUT: u32 = 0x0504_0000;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Object does not exist.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Object cannot be mapped to the PDO.
    pub const CANNOT_MAP: u32 = 0x0604_0041;
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const MAP_LEN: u32 = 0x0604_0042;
    /// Data type/length does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range exceeded.
    pub const RANGE: u32 = 0x0609_0030;
    /// Data cannot be transferred in the present device state.
    pub const STATE: u32 = 0x0800_0022;
}

/// An object dictionary address.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjAddr {
    /// Index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl fmt::Display for ObjAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "0x{:04X}:{:02X}", self.index, self.sub)
    }
}

/// A decoded SDO request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoRequest {
    /// Expedited upload (read).
    Upload(ObjAddr),
    /// Expedited download (write) of `size` bytes (1, 2 or 4).
    Download {
        /// Where.
        addr: ObjAddr,
        /// Value, little-endian, zero-extended.
        value: u32,
        /// Bytes.
        size: u8,
    },
    /// Anything this server does not support (segmented/block transfers).
    Unsupported(ObjAddr),
}

/// A decoded SDO response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoResponse {
    /// Upload result.
    Uploaded {
        /// Where.
        addr: ObjAddr,
        /// Value.
        value: u32,
        /// Bytes (0 if the server did not say).
        size: u8,
    },
    /// Download acknowledged.
    Downloaded(ObjAddr),
    /// Transfer aborted.
    Abort {
        /// Where.
        addr: ObjAddr,
        /// Abort code.
        code: u32,
    },
}

fn addr(d: &[u8; 8]) -> ObjAddr {
    ObjAddr {
        index: u16::from_le_bytes([d[1], d[2]]),
        sub: d[3],
    }
}

fn value(d: &[u8; 8]) -> u32 {
    u32::from_le_bytes([d[4], d[5], d[6], d[7]])
}

fn frame(cob: u16, cs: u8, a: ObjAddr, v: u32) -> CanFrame {
    let i = a.index.to_le_bytes();
    let v = v.to_le_bytes();
    CanFrame::classic_masked(cob, &[cs, i[0], i[1], a.sub, v[0], v[1], v[2], v[3]])
}

fn size_bits(size: u8) -> u8 {
    (4u8.saturating_sub(size.clamp(1, 4)) & 3) << 2
}

/// Upload request frame.
pub fn upload_request(sdo_rx_cob: u16, a: ObjAddr) -> CanFrame {
    frame(sdo_rx_cob, 0x40, a, 0)
}

/// Expedited download request frame (size 1, 2 or 4).
pub fn download_request(sdo_rx_cob: u16, a: ObjAddr, v: u32, size: u8) -> CanFrame {
    frame(sdo_rx_cob, 0x23 | size_bits(size), a, v)
}

/// Parses a request payload.
pub fn parse_request(d: &[u8; 8]) -> SdoRequest {
    let a = addr(d);
    let cs = d[0];
    match cs >> 5 {
        2 => SdoRequest::Upload(a),
        1 if cs & 0x02 != 0 => {
            let size = if cs & 0x01 != 0 {
                4 - ((cs >> 2) & 3)
            } else {
                4
            };
            let mask = if size >= 4 {
                u32::MAX
            } else {
                (1u32 << (8 * u32::from(size))) - 1
            };
            SdoRequest::Download {
                addr: a,
                value: value(d) & mask,
                size,
            }
        }
        _ => SdoRequest::Unsupported(a),
    }
}

/// Builds a response frame.
pub fn response_frame(sdo_tx_cob: u16, r: &SdoResponse) -> CanFrame {
    match *r {
        SdoResponse::Uploaded { addr, value, size } => {
            frame(sdo_tx_cob, 0x43 | size_bits(size), addr, value)
        }
        SdoResponse::Downloaded(a) => frame(sdo_tx_cob, 0x60, a, 0),
        SdoResponse::Abort { addr, code } => frame(sdo_tx_cob, 0x80, addr, code),
    }
}

/// Parses a response payload; `None` for command specifiers this client never provokes.
pub fn parse_response(d: &[u8; 8]) -> Option<SdoResponse> {
    let a = addr(d);
    let cs = d[0];
    match cs >> 5 {
        2 if cs & 0x02 != 0 => {
            let size = if cs & 0x01 != 0 {
                4 - ((cs >> 2) & 3)
            } else {
                0
            };
            let mask = if size == 0 || size >= 4 {
                u32::MAX
            } else {
                (1u32 << (8 * u32::from(size))) - 1
            };
            Some(SdoResponse::Uploaded {
                addr: a,
                value: value(d) & mask,
                size,
            })
        }
        3 => Some(SdoResponse::Downloaded(a)),
        4 => Some(SdoResponse::Abort {
            addr: a,
            code: value(d),
        }),
        _ => None,
    }
}

/// Why an SDO transfer or commissioning step failed. Names node and object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoError {
    /// The server aborted.
    Abort {
        /// Node.
        node: NodeRole,
        /// Object.
        addr: ObjAddr,
        /// Abort code.
        code: u32,
    },
    /// No response before the deadline.
    Timeout {
        /// Node.
        node: NodeRole,
        /// Object.
        addr: ObjAddr,
    },
    /// Read-back differs from what was written, or identity differs from the expected one.
    Mismatch {
        /// Node.
        node: NodeRole,
        /// Object.
        addr: ObjAddr,
        /// Expected value.
        expected: u32,
        /// Value read.
        got: u32,
    },
    /// The transport failed.
    Transport {
        /// Node.
        node: NodeRole,
        /// What failed.
        kind: crate::transport::TransportErrorKind,
    },
}

impl fmt::Display for SdoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SdoError::Abort { node, addr, code } => {
                write!(f, "node {node}, object {addr}: SDO abort 0x{code:08X}")
            }
            SdoError::Timeout { node, addr } => {
                write!(f, "node {node}, object {addr}: SDO timeout")
            }
            SdoError::Mismatch {
                node,
                addr,
                expected,
                got,
            } => {
                write!(
                    f,
                    "node {node}, object {addr}: read back 0x{got:X}, expected 0x{expected:X}"
                )
            }
            SdoError::Transport { node, kind } => {
                write!(f, "node {node}: transport error during SDO: {kind}")
            }
        }
    }
}

impl std::error::Error for SdoError {}
