//! [`CanFrame`]: one classic or CAN FD data frame with an 11-bit id, stored inline (64 bytes).
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use embedded_can::{Id, StandardId};

/// Largest CAN FD payload.
pub const MAX_FD_LEN: usize = 64;

/// Payload lengths a CAN FD frame can have (its DLC codes 0..15).
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Smallest CAN FD payload length that holds `n` bytes, `None` above 64.
pub const fn fd_len_for(n: usize) -> Option<usize> {
    let mut rest: &[usize] = &FD_LENGTHS;
    while let [len, tail @ ..] = rest {
        if *len >= n {
            return Some(*len);
        }
        rest = tail;
    }
    None
}

/// A data frame as CANopen uses it: standard (11-bit) id, classic (≤ 8 bytes) or CAN FD
/// (a length from [`FD_LENGTHS`], bit-rate switch on). Copy, fixed size, allocation-free.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    id: u16,
    len: u8,
    fd: bool,
    brs: bool,
    data: [u8; MAX_FD_LEN],
}

impl CanFrame {
    /// A classic frame; `None` if `id > 0x7FF` or `data.len() > 8`.
    pub fn classic(id: u16, data: &[u8]) -> Option<CanFrame> {
        if id > 0x7FF || data.len() > 8 {
            return None;
        }
        let mut f = CanFrame {
            id,
            len: data.len() as u8,
            fd: false,
            brs: false,
            data: [0; MAX_FD_LEN],
        };
        f.data.get_mut(..data.len())?.copy_from_slice(data);
        Some(f)
    }

    /// A CAN FD frame with bit-rate switch; `data` is zero-padded up to the next valid FD length.
    /// `None` if `id > 0x7FF` or `data.len() > 64`.
    pub fn fd(id: u16, data: &[u8]) -> Option<CanFrame> {
        let len = fd_len_for(data.len())?;
        if id > 0x7FF {
            return None;
        }
        let mut f = CanFrame {
            id,
            len: len as u8,
            fd: true,
            brs: true,
            data: [0; MAX_FD_LEN],
        };
        f.data.get_mut(..data.len())?.copy_from_slice(data);
        Some(f)
    }

    /// A classic frame from a COB-ID known to be valid; the id is masked to 11 bits and the
    /// data cut to 8 bytes, so this cannot fail (the service frames use it).
    pub(crate) fn classic_masked(id: u16, data: &[u8]) -> CanFrame {
        let data = data.get(..8).unwrap_or(data);
        let mut f = CanFrame {
            id: id & 0x7FF,
            len: data.len() as u8,
            fd: false,
            brs: false,
            data: [0; MAX_FD_LEN],
        };
        for (d, s) in f.data.iter_mut().zip(data) {
            *d = *s;
        }
        f
    }

    /// Classic if it fits 8 bytes and `fd` is false, else CAN FD.
    pub fn new_for_bus(id: u16, data: &[u8], fd: bool) -> Option<CanFrame> {
        if fd {
            CanFrame::fd(id, data)
        } else {
            CanFrame::classic(id, data)
        }
    }

    /// The 11-bit identifier (the COB-ID).
    pub const fn cob_id(&self) -> u16 {
        self.id
    }

    /// Payload bytes.
    pub fn payload(&self) -> &[u8] {
        // The constructors keep `len <= MAX_FD_LEN`, so the fallback is never taken.
        self.data.get(..usize::from(self.len)).unwrap_or_default()
    }

    /// Mutable payload bytes (tests and fault injection corrupt frames through this).
    pub fn payload_mut(&mut self) -> &mut [u8] {
        // The constructors keep `len <= MAX_FD_LEN`, so the fallback is never taken.
        self.data
            .get_mut(..usize::from(self.len))
            .unwrap_or_default()
    }

    /// Payload length in bytes.
    pub const fn len(&self) -> usize {
        self.len as usize
    }

    /// True for a zero-length payload (SYNC, for instance).
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True for a CAN FD frame.
    pub const fn is_fd(&self) -> bool {
        self.fd
    }

    /// True if the data phase runs at the data bit rate (CAN FD BRS).
    pub const fn is_brs(&self) -> bool {
        self.brs
    }
}

impl core::fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:03X}{}", self.id, if self.fd { "##" } else { "#" })?;
        for b in self.payload() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

impl embedded_can::Frame for CanFrame {
    /// Classic frames only (CANopen uses 11-bit ids); CAN FD frames come from [`CanFrame::fd`].
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(s) => CanFrame::classic(s.as_raw(), data),
            Id::Extended(_) => None,
        }
    }

    /// Remote frames are not used by this profile (CiA 301 discourages RTR).
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> Id {
        // The constructors keep `id <= 0x7FF`, so the fallback is never taken.
        Id::Standard(StandardId::new(self.id).unwrap_or(StandardId::ZERO))
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    fn data(&self) -> &[u8] {
        self.payload()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fd_lengths_round_up() {
        assert_eq!(fd_len_for(0), Some(0));
        assert_eq!(fd_len_for(9), Some(12));
        assert_eq!(fd_len_for(14), Some(16));
        assert_eq!(fd_len_for(33), Some(48));
        assert_eq!(fd_len_for(65), None);
    }

    #[test]
    fn classic_rejects_long_and_wide_ids() {
        assert!(CanFrame::classic(0x800, &[]).is_none());
        assert!(CanFrame::classic(0x100, &[0; 9]).is_none());
        let f = CanFrame::fd(0x181, &[1; 14]).unwrap();
        assert_eq!(f.len(), 16);
        assert_eq!(&f.payload()[14..], &[0, 0]);
    }
}
