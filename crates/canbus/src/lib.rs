//! shaketable-canbus: the CAN drive link of the shaking table.
#![doc = include_str!("../README.md")]

pub mod budget;
pub mod cob;
pub mod config;
pub mod device;
pub mod error;
pub mod frame;
pub mod interop;
pub mod master;
pub mod message;
pub mod node;
pub mod profile;

pub use embedded_can;
pub use error::{DecodeError, EncodeError};
pub use frame::CanFrame;
pub use node::{Actuator, NodeId, NodeRole};
pub mod clock;
pub mod codec;
pub mod od;
pub mod sdo;
pub mod standard;
pub mod transport;
