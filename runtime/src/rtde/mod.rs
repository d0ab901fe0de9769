//! UR's Real-Time Data Exchange (RTDE) protocol v2: codec, field table, recipes and the client.
//!
//! The codec never allocates: packages are encoded into and decoded from caller-owned buffers,
//! and decoded packages borrow them. Setup (names, recipes) allocates once; the data path does
//! not, so the 500 Hz servo can use it every tick.
//!
//! ```
//! use flowrt_runtime::rtde::{Message, Sender, decode, encode};
//! let mut buf = [0u8; 64];
//! let n = encode(&Message::RequestProtocolVersion { version: 2 }, &mut buf).unwrap();
//! assert_eq!(decode(&buf[..n], Sender::Client), Ok(Message::RequestProtocolVersion { version: 2 }));
//! ```

mod client;
pub mod dashboard;
mod error;
mod field_table;
mod field_type;
mod framer;
pub mod modes;
mod package;
mod recipe;
mod sample;

#[cfg(test)]
mod fuzz_tests;

pub use client::{
    Backoff, Client, ClientConfig, ClientCounters, ConnectError, LinkError, SendError,
};
pub use error::{DecodeCounters, DecodeError, DecodeErrorKind, EncodeError};
pub use field_table::{BIT_REGISTERS, MAX_REGISTER, input_type, output_type};
pub use field_type::{FieldType, Value};
pub use framer::Framer;
pub use package::{
    ControllerVersion, HEADER_LEN, MAX_NAMES_LEN, MAX_PACKAGE_LEN, Message, PROTOCOL_VERSION,
    PackageType, Sender, TextLevel, decode, encode, peek_size,
};
pub use recipe::{Recipe, SetupError};
pub use sample::{RobotSample, SAMPLE_FIELDS};
