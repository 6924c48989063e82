//! The standard profile: CANopen devices bought from a vendor — CiA 408 valve electronics,
//! CiA 406 position sensors, CiA 401 I/O and CiA 404 measuring modules — described by their
//! EDS files and configured by SDO from the deployment. Beside the project's own drive profile
//! (`profile`, `master`, `device`), not on top of it: no object of the project's own range
//! (0x2000–0x5FFF) is used, and nothing here depends on a sequence byte.
//!
//! - [`cia`]: the device profiles' objects and the CiA 408 state machine as code;
//! - [`eds`]: CiA 306 electronic data sheets;
//! - [`plan`]: the standard deployment validated against the EDS files, PDO layouts, bus load;
//! - [`sdo_client`]: expedited and segmented SDO transfers for commissioning;
//! - [`master`]: the real-time bus side (SYNC, heartbeats, EMCY, PDOs, freshness);
//! - [`slave`]: a generic CiA 301 slave on an EDS-built object dictionary (the simulated
//!   standard devices).

pub mod cia;
pub mod eds;
pub mod master;
pub mod plan;
pub mod sdo_client;
pub mod slave;
