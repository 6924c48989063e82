//! Bus-load budget: worst-case frame times with bit stuffing, classic CAN and CAN FD.
//!
//! Classic CAN, 11-bit id, `n` data bytes (Davis et al., "CAN schedulability analysis
//! refuted, revisited and revised"): `C(n) = 8n + 47 + ⌊(34 + 8n − 1)/4⌋` bits, 3-bit
//! interframe space included.
//!
//! CAN FD, 11-bit id, bit-rate switch on, `n` ∈ [`crate::frame::FD_LENGTHS`]:
//! - arbitration phase at the nominal rate: SOF, 11-bit id, RRS, IDE, FDF, res, BRS = 17 bits
//!   plus at most ⌊(17 − 1)/4⌋ = 4 dynamic stuff bits; after the CRC delimiter the ACK slot,
//!   ACK delimiter, EOF (7) and interframe space (3) = 12 bits. Nominal: 33 bits.
//! - data phase at the data rate: ESI, DLC (4), 8n data bits, the rest of the dynamic stuff
//!   bits over SOF…data (⌊(22 + 8n − 1)/4⌋ − 4), the stuff count (4), the CRC (17 bits up to
//!   16 bytes, 21 above), its fixed stuff bits (one per 4 bits of stuff count + CRC:
//!   6 for CRC-17, 7 for CRC-21) and the CRC delimiter.

/// Worst-case bits of a classic data frame with `n` ≤ 8 data bytes (11-bit id).
pub const fn classic_frame_bits(n: usize) -> u32 {
    let n = n as u32;
    8 * n + 47 + (34 + 8 * n - 1) / 4
}

/// Worst-case bits of a CAN FD frame, split by the bit rate they are sent at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FdBits {
    /// Bits at the nominal (arbitration) rate.
    pub nominal: u32,
    /// Bits at the data rate.
    pub data: u32,
}

/// Worst-case bits of a CAN FD frame with payload length `n` (rounded up to a valid FD length).
pub const fn fd_frame_bits(n: usize) -> FdBits {
    let n = match crate::frame::fd_len_for(n) {
        Some(l) => l as u32,
        None => 64,
    };
    let dynamic_stuff = (22 + 8 * n - 1) / 4;
    let (crc, fixed_stuff) = if n <= 16 { (17, 6) } else { (21, 7) };
    FdBits {
        nominal: 17 + 4 + 12,
        data: 1 + 4 + 8 * n + (dynamic_stuff - 4) + 4 + crc + fixed_stuff + 1,
    }
}

/// Classic or FD frame on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireFrame {
    /// Classic data frame of `n` bytes.
    Classic(usize),
    /// CAN FD frame of `n` bytes with bit-rate switch.
    Fd(usize),
}

impl WireFrame {
    /// Worst-case duration in seconds at the given nominal and data bit rates.
    pub fn seconds(self, nominal_bps: u32, data_bps: u32) -> f64 {
        match self {
            WireFrame::Classic(n) => f64::from(classic_frame_bits(n)) / f64::from(nominal_bps),
            WireFrame::Fd(n) => {
                let b = fd_frame_bits(n);
                f64::from(b.nominal) / f64::from(nominal_bps)
                    + f64::from(b.data) / f64::from(data_bps)
            }
        }
    }

    /// Payload bytes.
    pub const fn payload(self) -> usize {
        match self {
            WireFrame::Classic(n) | WireFrame::Fd(n) => n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_numbers_from_the_issue() {
        assert_eq!(classic_frame_bits(8), 135);
        assert_eq!(classic_frame_bits(0), 55);
        // Six drives, one 8-byte RPDO and TPDO each, plus SYNC, 1 Mbit/s.
        assert_eq!(12 * classic_frame_bits(8) + classic_frame_bits(0), 1675);
        // Three drives: 865 bits = 86.5 % at 1 kHz.
        assert_eq!(6 * classic_frame_bits(8) + classic_frame_bits(0), 865);
    }

    #[test]
    fn fd_frame_bits_grow_with_payload_and_switch_crc() {
        let b8 = fd_frame_bits(8);
        let b16 = fd_frame_bits(16);
        let b20 = fd_frame_bits(20);
        assert_eq!(b8.nominal, 33);
        assert_eq!(b16.data, 1 + 4 + 128 + 33 + 4 + 17 + 6 + 1);
        assert!(b20.data > b16.data + 32);
        let t = WireFrame::Fd(16).seconds(1_000_000, 5_000_000);
        assert!((t - (33e-6 + 194.0 / 5e6)).abs() < 1e-12);
    }
}
