//! COB-IDs: the CiA 301 predefined connection set and per-node overrides.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use crate::node::NodeId;

/// NMT command COB-ID (master → all nodes).
pub const NMT: u16 = 0x000;
/// Default SYNC COB-ID.
pub const SYNC_DEFAULT: u16 = 0x080;

/// The identifiers one node uses, from the controller's point of view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeCobIds {
    /// EMCY, node → master.
    pub emcy: u16,
    /// TPDO1..4, node → master.
    pub tpdo: [u16; 4],
    /// RPDO1..4, master → node.
    pub rpdo: [u16; 4],
    /// SDO server → client (responses).
    pub sdo_tx: u16,
    /// SDO client → server (requests).
    pub sdo_rx: u16,
    /// Heartbeat / boot-up, node → master.
    pub heartbeat: u16,
}

impl NodeCobIds {
    /// The predefined connection set: EMCY 0x080+id, TPDO 0x180/0x280/0x380/0x480+id,
    /// RPDO 0x200/0x300/0x400/0x500+id, SDO 0x580/0x600+id, heartbeat 0x700+id.
    pub const fn predefined(node: NodeId) -> NodeCobIds {
        let id = node.get() as u16;
        NodeCobIds {
            emcy: 0x080 + id,
            tpdo: [0x180 + id, 0x280 + id, 0x380 + id, 0x480 + id],
            rpdo: [0x200 + id, 0x300 + id, 0x400 + id, 0x500 + id],
            sdo_tx: 0x580 + id,
            sdo_rx: 0x600 + id,
            heartbeat: 0x700 + id,
        }
    }

    /// Every identifier of this node with its name, for collision checks and kernel filters.
    pub fn all(&self) -> [(&'static str, u16); 12] {
        [
            ("emcy", self.emcy),
            ("tpdo1", self.tpdo[0]),
            ("tpdo2", self.tpdo[1]),
            ("tpdo3", self.tpdo[2]),
            ("tpdo4", self.tpdo[3]),
            ("rpdo1", self.rpdo[0]),
            ("rpdo2", self.rpdo[1]),
            ("rpdo3", self.rpdo[2]),
            ("rpdo4", self.rpdo[3]),
            ("sdo_tx", self.sdo_tx),
            ("sdo_rx", self.sdo_rx),
            ("heartbeat", self.heartbeat),
        ]
    }
}
