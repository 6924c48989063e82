//! A CiA 301 SDO client for commissioning standard devices: expedited and segmented upload
//! and download over any [`Transport`], each transfer with a timeout, abort codes decoded into
//! CiA 301's words. Frames that are not the server's answer (heartbeats, boot-ups, EMCY) are
//! skipped while waiting.
//!
//! Not real-time: used before the loop starts (commissioning) and after it ends; uploads of
//! segmented objects allocate.

use core::fmt;

use crate::clock::Nanos;
use crate::frame::CanFrame;
use crate::sdo::ObjAddr;
use crate::transport::{Transport, TransportError};

/// Default SDO timeout per request, ns (CiA 301 leaves it to the application; vendor valve
/// electronics answer within a few ms, some take ~100 ms for stored parameters).
pub const DEFAULT_TIMEOUT_NS: Nanos = 500_000_000;

/// Largest object a segmented upload accepts, bytes.
pub const MAX_UPLOAD: usize = 4096;

/// Abort code → CiA 301 meaning.
pub fn abort_message(code: u32) -> &'static str {
    match code {
        0x0503_0000 => "toggle bit not alternated",
        0x0504_0000 => "SDO protocol timed out",
        0x0504_0001 => "client/server command specifier not valid or unknown",
        0x0504_0002 => "invalid block size",
        0x0504_0003 => "invalid sequence number",
        0x0504_0004 => "CRC error",
        0x0504_0005 => "out of memory",
        0x0601_0000 => "unsupported access to an object",
        0x0601_0001 => "attempt to read a write-only object",
        0x0601_0002 => "attempt to write a read-only object",
        0x0602_0000 => "object does not exist in the object dictionary",
        0x0604_0041 => "object cannot be mapped to the PDO",
        0x0604_0042 => {
            "the number and length of the objects to be mapped would exceed the PDO length"
        }
        0x0604_0043 => "general parameter incompatibility",
        0x0604_0047 => "general internal incompatibility in the device",
        0x0606_0000 => "access failed due to a hardware error",
        0x0607_0010 => "data type does not match, length of service parameter does not match",
        0x0607_0012 => "data type does not match, length of service parameter too high",
        0x0607_0013 => "data type does not match, length of service parameter too low",
        0x0609_0011 => "sub-index does not exist",
        0x0609_0030 => "invalid value for parameter (download only)",
        0x0609_0031 => "value of parameter written too high (download only)",
        0x0609_0032 => "value of parameter written too low (download only)",
        0x0609_0036 => "maximum value is less than minimum value",
        0x060A_0023 => "resource not available: SDO connection",
        0x0800_0000 => "general error",
        0x0800_0020 => "data cannot be transferred or stored to the application",
        0x0800_0021 => "data cannot be transferred or stored because of local control",
        0x0800_0022 => "data cannot be transferred or stored in the present device state",
        0x0800_0023 => "object dictionary dynamic generation fails or no object dictionary",
        0x0800_0024 => "no data available",
        _ => "unknown abort code",
    }
}

/// Why an SDO transfer failed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoClientError {
    /// The server did not answer within the timeout.
    Timeout {
        /// Node id.
        node: u8,
        /// Object.
        addr: ObjAddr,
    },
    /// The server (or this client) aborted the transfer.
    Abort {
        /// Node id.
        node: u8,
        /// Object.
        addr: ObjAddr,
        /// CiA 301 abort code.
        code: u32,
    },
    /// The server's answer does not follow the protocol.
    Protocol {
        /// Node id.
        node: u8,
        /// Object.
        addr: ObjAddr,
        /// What was wrong.
        what: &'static str,
    },
    /// The bus failed.
    Transport(TransportError),
}

impl fmt::Display for SdoClientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SdoClientError::Timeout { node, addr } => {
                write!(f, "node {node}, object {addr}: no SDO answer (timeout)")
            }
            SdoClientError::Abort { node, addr, code } => write!(
                f,
                "node {node}, object {addr}: SDO abort 0x{code:08X} ({})",
                abort_message(*code)
            ),
            SdoClientError::Protocol { node, addr, what } => {
                write!(f, "node {node}, object {addr}: SDO protocol error: {what}")
            }
            SdoClientError::Transport(e) => write!(f, "SDO transfer: {e:?}"),
        }
    }
}

impl std::error::Error for SdoClientError {}

impl From<TransportError> for SdoClientError {
    fn from(e: TransportError) -> Self {
        SdoClientError::Transport(e)
    }
}

/// SDO client of one node (default COB-IDs 0x600 + id / 0x580 + id).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoClient {
    /// Server node id.
    pub node: u8,
    /// Timeout per request/answer pair, ns.
    pub timeout_ns: Nanos,
}

fn payload8(f: &CanFrame) -> [u8; 8] {
    let mut d = [0u8; 8];
    for (o, i) in d.iter_mut().zip(f.payload()) {
        *o = *i;
    }
    d
}

impl SdoClient {
    /// The client of node `node` with the default timeout.
    pub const fn new(node: u8) -> SdoClient {
        SdoClient {
            node,
            timeout_ns: DEFAULT_TIMEOUT_NS,
        }
    }

    fn rx_cob(&self) -> u16 {
        0x600 + u16::from(self.node)
    }
    fn tx_cob(&self) -> u16 {
        0x580 + u16::from(self.node)
    }

    fn send<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
        d: [u8; 8],
    ) -> Result<(), SdoClientError> {
        let f = CanFrame::classic(self.rx_cob(), &d).ok_or(SdoClientError::Protocol {
            node: self.node,
            addr,
            what: "node id out of range",
        })?;
        t.send(&f)?;
        Ok(())
    }

    /// Sends `d` and waits for the server's answer (aborts decoded).
    fn exchange<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
        d: [u8; 8],
    ) -> Result<[u8; 8], SdoClientError> {
        self.send(t, addr, d)?;
        let deadline = t.now().saturating_add(self.timeout_ns);
        loop {
            let Some(r) = t.recv(deadline)? else {
                if t.now() >= deadline {
                    // Tell the server, best effort.
                    let _ = self.abort(t, addr, crate::sdo::abort::TIMEOUT);
                    return Err(SdoClientError::Timeout {
                        node: self.node,
                        addr,
                    });
                }
                continue;
            };
            if r.frame.cob_id() != self.tx_cob() {
                continue;
            }
            let a = payload8(&r.frame);
            if a[0] == 0x80 {
                return Err(SdoClientError::Abort {
                    node: self.node,
                    addr,
                    code: u32::from_le_bytes([a[4], a[5], a[6], a[7]]),
                });
            }
            return Ok(a);
        }
    }

    /// Sends an abort for `addr`.
    pub fn abort<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
        code: u32,
    ) -> Result<(), SdoClientError> {
        let i = addr.index.to_le_bytes();
        let c = code.to_le_bytes();
        self.send(
            t,
            addr,
            [0x80, i[0], i[1], addr.sub, c[0], c[1], c[2], c[3]],
        )
    }

    fn check_mux(&self, addr: ObjAddr, a: &[u8; 8]) -> Result<(), SdoClientError> {
        if u16::from_le_bytes([a[1], a[2]]) != addr.index || a[3] != addr.sub {
            return Err(SdoClientError::Protocol {
                node: self.node,
                addr,
                what: "answer for another object",
            });
        }
        Ok(())
    }

    /// Reads an object (expedited or segmented, whichever the server chooses).
    pub fn upload<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
    ) -> Result<Vec<u8>, SdoClientError> {
        let i = addr.index.to_le_bytes();
        let a = self.exchange(t, addr, [0x40, i[0], i[1], addr.sub, 0, 0, 0, 0])?;
        if a[0] & 0xE0 != 0x40 {
            return Err(SdoClientError::Protocol {
                node: self.node,
                addr,
                what: "not an upload response",
            });
        }
        self.check_mux(addr, &a)?;
        let expedited = a[0] & 0x02 != 0;
        let sized = a[0] & 0x01 != 0;
        if expedited {
            let n = if sized {
                4 - usize::from((a[0] >> 2) & 3)
            } else {
                4
            };
            return Ok(a.iter().skip(4).take(n).copied().collect());
        }
        let size = if sized {
            usize::try_from(u32::from_le_bytes([a[4], a[5], a[6], a[7]])).unwrap_or(usize::MAX)
        } else {
            MAX_UPLOAD
        };
        if size > MAX_UPLOAD {
            let _ = self.abort(t, addr, 0x0504_0005);
            return Err(SdoClientError::Protocol {
                node: self.node,
                addr,
                what: "object larger than the client accepts",
            });
        }
        let mut out = Vec::with_capacity(size);
        let mut toggle = 0u8;
        loop {
            let s = self.exchange(t, addr, [0x60 | (toggle << 4), 0, 0, 0, 0, 0, 0, 0])?;
            if s[0] & 0xE0 != 0x00 {
                return Err(SdoClientError::Protocol {
                    node: self.node,
                    addr,
                    what: "not an upload segment",
                });
            }
            if (s[0] >> 4) & 1 != toggle {
                let _ = self.abort(t, addr, 0x0503_0000);
                return Err(SdoClientError::Abort {
                    node: self.node,
                    addr,
                    code: 0x0503_0000,
                });
            }
            let n = 7 - usize::from((s[0] >> 1) & 7);
            out.extend(s.iter().skip(1).take(n));
            if out.len() > MAX_UPLOAD {
                let _ = self.abort(t, addr, 0x0504_0005);
                return Err(SdoClientError::Protocol {
                    node: self.node,
                    addr,
                    what: "object larger than the client accepts",
                });
            }
            if s[0] & 1 != 0 {
                break;
            }
            toggle ^= 1;
        }
        if sized && out.len() != size {
            return Err(SdoClientError::Protocol {
                node: self.node,
                addr,
                what: "segmented upload shorter or longer than announced",
            });
        }
        Ok(out)
    }

    /// Reads an unsigned object of up to 4 bytes, zero-extended.
    pub fn upload_u32<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
    ) -> Result<u32, SdoClientError> {
        let v = self.upload(t, addr)?;
        if v.is_empty() || v.len() > 4 {
            return Err(SdoClientError::Protocol {
                node: self.node,
                addr,
                what: "not a 1..4-byte value",
            });
        }
        let mut b = [0u8; 4];
        for (o, i) in b.iter_mut().zip(&v) {
            *o = *i;
        }
        Ok(u32::from_le_bytes(b))
    }

    /// Writes `data` (expedited up to 4 bytes, segmented above).
    pub fn download<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
        data: &[u8],
    ) -> Result<(), SdoClientError> {
        let i = addr.index.to_le_bytes();
        let check_ack = |a: &[u8; 8]| -> Result<(), SdoClientError> {
            if a[0] != 0x60 {
                return Err(SdoClientError::Protocol {
                    node: self.node,
                    addr,
                    what: "not a download response",
                });
            }
            self.check_mux(addr, a)
        };
        if !data.is_empty() && data.len() <= 4 {
            let n = u8::try_from(4 - data.len()).unwrap_or(0);
            let mut d = [0x23 | (n << 2), i[0], i[1], addr.sub, 0, 0, 0, 0];
            for (o, v) in d.iter_mut().skip(4).zip(data) {
                *o = *v;
            }
            let a = self.exchange(t, addr, d)?;
            return check_ack(&a);
        }
        let size = u32::try_from(data.len()).unwrap_or(u32::MAX).to_le_bytes();
        let a = self.exchange(
            t,
            addr,
            [
                0x21, i[0], i[1], addr.sub, size[0], size[1], size[2], size[3],
            ],
        )?;
        check_ack(&a)?;
        let mut toggle = 0u8;
        let mut chunks = data.chunks(7).peekable();
        while let Some(c) = chunks.next() {
            let last = chunks.peek().is_none();
            let n = u8::try_from(7 - c.len()).unwrap_or(0);
            let mut d = [
                (toggle << 4) | (n << 1) | u8::from(last),
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            ];
            for (o, v) in d.iter_mut().skip(1).zip(c) {
                *o = *v;
            }
            let a = self.exchange(t, addr, d)?;
            if a[0] & 0xE0 != 0x20 || (a[0] >> 4) & 1 != toggle {
                return Err(SdoClientError::Protocol {
                    node: self.node,
                    addr,
                    what: "not a download segment response (or toggle wrong)",
                });
            }
            toggle ^= 1;
        }
        Ok(())
    }

    /// Writes an unsigned value of `size` bytes (1, 2 or 4).
    pub fn download_u32<T: Transport>(
        &self,
        t: &mut T,
        addr: ObjAddr,
        value: u32,
        size: usize,
    ) -> Result<(), SdoClientError> {
        let b = value.to_le_bytes();
        self.download(t, addr, b.get(..size.clamp(1, 4)).unwrap_or(&b))
    }
}
