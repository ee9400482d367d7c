#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(docsrs, feature(doc_cfg))]

/// The wire protocol: the `anat-protocol` crate (its modules are also
/// re-exported below, so `anat_hw::frame::MAX_WIRE` and the like keep working).
pub use anat_protocol as protocol;
pub use anat_protocol::{cobs, crc, decoder, error, frame, message};

pub mod drive;
#[cfg(feature = "std")]
pub mod emulator;
#[cfg(feature = "std")]
pub mod hwloop;
#[cfg(feature = "std")]
pub mod lockstep;
pub mod motor;
#[cfg(feature = "std")]
pub mod plant;
#[cfg(feature = "std")]
pub mod transport;

pub use anat_protocol::{Address, Frame};
pub use anat_protocol::{
    ChannelConfig, ChannelState, Config, Message, MsgType, Nack, NackCode, Pong, State, Stats,
    Status,
};
pub use anat_protocol::{Decoder, DecoderStats};
pub use anat_protocol::{EncodeError, ErrorKind, FrameError};
