#![doc = include_str!("../README.md")]
#![no_std]
#![deny(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod cobs;
pub mod crc;
pub mod decoder;
pub mod error;
pub mod frame;
pub mod line;
pub mod message;

pub use decoder::{Decoder, DecoderStats};
pub use error::{EncodeError, ErrorKind, FrameError};
pub use frame::{Address, Frame};
pub use message::{
    ChannelConfig, ChannelState, Config, Message, MsgType, Nack, NackCode, Pong, State, Stats,
    Status, GROUP_ENTRY, MAX_GROUP,
};
