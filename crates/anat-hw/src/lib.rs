#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![cfg_attr(docsrs, feature(doc_cfg))]

pub mod cobs;
pub mod crc;
pub mod decoder;
pub mod drive;
#[cfg(feature = "std")]
pub mod emulator;
pub mod error;
pub mod frame;
#[cfg(feature = "std")]
pub mod hwloop;
pub mod message;
pub mod motor;
#[cfg(feature = "std")]
pub mod plant;
#[cfg(feature = "std")]
pub mod transport;

pub use decoder::{Decoder, DecoderStats};
pub use error::{EncodeError, ErrorKind, FrameError};
pub use frame::{Address, Frame};
pub use message::{
    ChannelConfig, ChannelState, Config, Message, MsgType, Nack, NackCode, Pong, State, Stats,
    Status,
};
