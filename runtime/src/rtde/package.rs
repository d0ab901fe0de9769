//! RTDE v2 packages: the header, every package type in both directions, and their encoding into
//! and decoding from caller-owned buffers (no allocation: decoded packages borrow the buffer).

use super::error::{DecodeError, EncodeError};

/// `u16` size (including these 3 bytes) and `u8` type, big-endian.
pub const HEADER_LEN: usize = 3;
/// Largest package flowrt accepts; a header announcing more is garbage, not a package.
pub const MAX_PACKAGE_LEN: usize = 8192;
/// UR's limit on a setup request's comma-separated name list.
pub const MAX_NAMES_LEN: usize = 2048;
/// The protocol version flowrt speaks.
pub const PROTOCOL_VERSION: u16 = 2;

/// The package type byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum PackageType {
    RequestProtocolVersion = b'V',
    GetControllerVersion = b'v',
    TextMessage = b'M',
    SetupOutputs = b'O',
    SetupInputs = b'I',
    Start = b'S',
    Pause = b'P',
    Data = b'U',
}

impl PackageType {
    pub const fn from_byte(b: u8) -> Option<PackageType> {
        Some(match b {
            b'V' => PackageType::RequestProtocolVersion,
            b'v' => PackageType::GetControllerVersion,
            b'M' => PackageType::TextMessage,
            b'O' => PackageType::SetupOutputs,
            b'I' => PackageType::SetupInputs,
            b'S' => PackageType::Start,
            b'P' => PackageType::Pause,
            b'U' => PackageType::Data,
            _ => return None,
        })
    }
}

/// Which side sent a package: a type byte means a request from a client and a reply from the
/// controller, with different bodies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sender {
    Client,
    Controller,
}

/// `major.minor.bugfix.build` as the controller reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControllerVersion {
    pub major: u32,
    pub minor: u32,
    pub bugfix: u32,
    pub build: u32,
}

impl ControllerVersion {
    /// e-Series controllers (major >= 5) stream at 500 Hz, CB3 at 125 Hz.
    pub const fn max_frequency_hz(&self) -> f64 {
        if self.major >= 5 { 500.0 } else { 125.0 }
    }
}

/// Text message severity, as the controller numbers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum TextLevel {
    Exception = 0,
    Error = 1,
    Warning = 2,
    Info = 3,
}

/// One package, borrowing strings and data from the buffer it was decoded from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message<'a> {
    RequestProtocolVersion {
        version: u16,
    },
    ProtocolVersionReply {
        accepted: bool,
    },
    GetControllerVersion,
    ControllerVersion(ControllerVersion),
    Text {
        message: &'a str,
        source: &'a str,
        level: u8,
    },
    SetupOutputs {
        frequency_hz: f64,
        names: &'a str,
    },
    SetupOutputsReply {
        recipe_id: u8,
        types: &'a str,
    },
    SetupInputs {
        names: &'a str,
    },
    SetupInputsReply {
        recipe_id: u8,
        types: &'a str,
    },
    Start,
    StartReply {
        accepted: bool,
    },
    Pause,
    PauseReply {
        accepted: bool,
    },
    /// Fields in recipe order; decode them with [`super::Recipe`].
    Data {
        recipe_id: u8,
        payload: &'a [u8],
    },
}

impl Message<'_> {
    pub const fn package_type(&self) -> PackageType {
        match self {
            Message::RequestProtocolVersion { .. } | Message::ProtocolVersionReply { .. } => {
                PackageType::RequestProtocolVersion
            }
            Message::GetControllerVersion | Message::ControllerVersion(_) => {
                PackageType::GetControllerVersion
            }
            Message::Text { .. } => PackageType::TextMessage,
            Message::SetupOutputs { .. } | Message::SetupOutputsReply { .. } => {
                PackageType::SetupOutputs
            }
            Message::SetupInputs { .. } | Message::SetupInputsReply { .. } => {
                PackageType::SetupInputs
            }
            Message::Start | Message::StartReply { .. } => PackageType::Start,
            Message::Pause | Message::PauseReply { .. } => PackageType::Pause,
            Message::Data { .. } => PackageType::Data,
        }
    }
}

/// The size a header announces, checked against the limits. `Ok(None)`: fewer than 3 bytes yet.
pub fn peek_size(buf: &[u8]) -> Result<Option<usize>, DecodeError> {
    if buf.len() < HEADER_LEN {
        return Ok(None);
    }
    let size = u16::from_be_bytes([buf[0], buf[1]]) as usize;
    if size < HEADER_LEN {
        return Err(DecodeError::Undersized { declared: size });
    }
    if size > MAX_PACKAGE_LEN {
        return Err(DecodeError::Oversized { declared: size });
    }
    Ok(Some(size))
}

/// Decodes one whole package (`buf` is exactly the package, header included).
pub fn decode(buf: &[u8], from: Sender) -> Result<Message<'_>, DecodeError> {
    let Some(size) = peek_size(buf)? else {
        return Err(DecodeError::Short { len: buf.len() });
    };
    if size != buf.len() {
        return Err(DecodeError::SizeMismatch {
            declared: size,
            actual: buf.len(),
        });
    }
    let ty =
        PackageType::from_byte(buf[2]).ok_or(DecodeError::UnknownType { type_byte: buf[2] })?;
    let body = &buf[HEADER_LEN..];
    let bad_len = || DecodeError::BadBody {
        package: ty,
        len: body.len(),
    };
    let accepted = |body: &[u8]| match body {
        [0] => Ok(false),
        [1] => Ok(true),
        _ => Err(bad_len()),
    };
    Ok(match (ty, from) {
        (PackageType::RequestProtocolVersion, Sender::Client) => {
            let v: [u8; 2] = body.try_into().map_err(|_| bad_len())?;
            Message::RequestProtocolVersion {
                version: u16::from_be_bytes(v),
            }
        }
        (PackageType::RequestProtocolVersion, Sender::Controller) => {
            Message::ProtocolVersionReply {
                accepted: accepted(body)?,
            }
        }
        (PackageType::GetControllerVersion, Sender::Client) => {
            if !body.is_empty() {
                return Err(bad_len());
            }
            Message::GetControllerVersion
        }
        (PackageType::GetControllerVersion, Sender::Controller) => {
            if body.len() != 16 {
                return Err(bad_len());
            }
            let word =
                |i: usize| u32::from_be_bytes([body[i], body[i + 1], body[i + 2], body[i + 3]]);
            Message::ControllerVersion(ControllerVersion {
                major: word(0),
                minor: word(4),
                bugfix: word(8),
                build: word(12),
            })
        }
        (PackageType::TextMessage, _) => {
            let (message, rest) = short_string(body, ty)?;
            let (source, rest) = short_string(rest, ty)?;
            let [level] = rest else { return Err(bad_len()) };
            Message::Text {
                message,
                source,
                level: *level,
            }
        }
        (PackageType::SetupOutputs, Sender::Client) => {
            if body.len() < 8 {
                return Err(bad_len());
            }
            let (freq, names) = body.split_at(8);
            let frequency_hz = f64::from_be_bytes(freq.try_into().map_err(|_| bad_len())?);
            Message::SetupOutputs {
                frequency_hz,
                names: names_str(names, ty)?,
            }
        }
        (PackageType::SetupInputs, Sender::Client) => Message::SetupInputs {
            names: names_str(body, ty)?,
        },
        (PackageType::SetupOutputs | PackageType::SetupInputs, Sender::Controller) => {
            let [recipe_id, types @ ..] = body else {
                return Err(bad_len());
            };
            let types =
                std::str::from_utf8(types).map_err(|_| DecodeError::NotUtf8 { package: ty })?;
            if ty == PackageType::SetupOutputs {
                Message::SetupOutputsReply {
                    recipe_id: *recipe_id,
                    types,
                }
            } else {
                Message::SetupInputsReply {
                    recipe_id: *recipe_id,
                    types,
                }
            }
        }
        (PackageType::Start | PackageType::Pause, Sender::Client) => {
            if !body.is_empty() {
                return Err(bad_len());
            }
            if ty == PackageType::Start {
                Message::Start
            } else {
                Message::Pause
            }
        }
        (PackageType::Start, Sender::Controller) => Message::StartReply {
            accepted: accepted(body)?,
        },
        (PackageType::Pause, Sender::Controller) => Message::PauseReply {
            accepted: accepted(body)?,
        },
        (PackageType::Data, _) => {
            let [recipe_id, payload @ ..] = body else {
                return Err(bad_len());
            };
            Message::Data {
                recipe_id: *recipe_id,
                payload,
            }
        }
    })
}

fn short_string(body: &[u8], package: PackageType) -> Result<(&str, &[u8]), DecodeError> {
    let [len, rest @ ..] = body else {
        return Err(DecodeError::BadBody {
            package,
            len: body.len(),
        });
    };
    let len = *len as usize;
    if rest.len() < len {
        return Err(DecodeError::BadBody {
            package,
            len: body.len(),
        });
    }
    let (s, rest) = rest.split_at(len);
    Ok((
        std::str::from_utf8(s).map_err(|_| DecodeError::NotUtf8 { package })?,
        rest,
    ))
}

fn names_str(names: &[u8], package: PackageType) -> Result<&str, DecodeError> {
    if names.len() > MAX_NAMES_LEN {
        return Err(DecodeError::NamesTooLong { len: names.len() });
    }
    std::str::from_utf8(names).map_err(|_| DecodeError::NotUtf8 { package })
}

/// Encodes `msg` into `out`, returning the package length. Never allocates.
pub fn encode(msg: &Message<'_>, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut w = Writer {
        out,
        len: HEADER_LEN,
    };
    match *msg {
        Message::RequestProtocolVersion { version } => w.put(&version.to_be_bytes())?,
        Message::ProtocolVersionReply { accepted }
        | Message::StartReply { accepted }
        | Message::PauseReply { accepted } => w.put(&[accepted as u8])?,
        Message::GetControllerVersion | Message::Start | Message::Pause => {}
        Message::ControllerVersion(v) => {
            for word in [v.major, v.minor, v.bugfix, v.build] {
                w.put(&word.to_be_bytes())?;
            }
        }
        Message::Text {
            message,
            source,
            level,
        } => {
            w.short_string(message)?;
            w.short_string(source)?;
            w.put(&[level])?;
        }
        Message::SetupOutputs {
            frequency_hz,
            names,
        } => {
            w.put(&frequency_hz.to_be_bytes())?;
            w.names(names)?;
        }
        Message::SetupInputs { names } => w.names(names)?,
        Message::SetupOutputsReply { recipe_id, types }
        | Message::SetupInputsReply { recipe_id, types } => {
            w.put(&[recipe_id])?;
            w.put(types.as_bytes())?;
        }
        Message::Data { recipe_id, payload } => {
            w.put(&[recipe_id])?;
            w.put(payload)?;
        }
    }
    let len = w.len;
    write_header(out, len, msg.package_type())?;
    Ok(len)
}

/// Writes the 3 header bytes for a package of `len` bytes.
pub(crate) fn write_header(out: &mut [u8], len: usize, ty: PackageType) -> Result<(), EncodeError> {
    if len > MAX_PACKAGE_LEN {
        return Err(EncodeError::TooLarge { len });
    }
    if out.len() < HEADER_LEN {
        return Err(EncodeError::BufferTooSmall {
            needed: HEADER_LEN,
            capacity: out.len(),
        });
    }
    out[..2].copy_from_slice(&(len as u16).to_be_bytes());
    out[2] = ty as u8;
    Ok(())
}

struct Writer<'o> {
    out: &'o mut [u8],
    len: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) -> Result<(), EncodeError> {
        let end = self.len + bytes.len();
        if end > MAX_PACKAGE_LEN {
            return Err(EncodeError::TooLarge { len: end });
        }
        let capacity = self.out.len();
        let dst = self
            .out
            .get_mut(self.len..end)
            .ok_or(EncodeError::BufferTooSmall {
                needed: end,
                capacity,
            })?;
        dst.copy_from_slice(bytes);
        self.len = end;
        Ok(())
    }

    fn short_string(&mut self, s: &str) -> Result<(), EncodeError> {
        let len = u8::try_from(s.len()).map_err(|_| EncodeError::TextTooLong { len: s.len() })?;
        self.put(&[len])?;
        self.put(s.as_bytes())
    }

    fn names(&mut self, names: &str) -> Result<(), EncodeError> {
        if names.len() > MAX_NAMES_LEN {
            return Err(EncodeError::NamesTooLong { len: names.len() });
        }
        self.put(names.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(msg: Message<'_>, from: Sender) {
        let mut buf = [0u8; 256];
        let n = encode(&msg, &mut buf).expect("encode");
        assert_eq!(u16::from_be_bytes([buf[0], buf[1]]) as usize, n);
        assert_eq!(decode(&buf[..n], from), Ok(msg));
    }

    #[test]
    fn every_package_round_trips() {
        use Sender::*;
        let version = ControllerVersion {
            major: 5,
            minor: 11,
            bugfix: 2,
            build: 1234,
        };
        round_trip(Message::RequestProtocolVersion { version: 2 }, Client);
        round_trip(Message::ProtocolVersionReply { accepted: true }, Controller);
        round_trip(Message::GetControllerVersion, Client);
        round_trip(Message::ControllerVersion(version), Controller);
        round_trip(
            Message::Text {
                message: "hi",
                source: "flowrt",
                level: 3,
            },
            Client,
        );
        round_trip(
            Message::Text {
                message: "",
                source: "",
                level: 1,
            },
            Controller,
        );
        round_trip(
            Message::SetupOutputs {
                frequency_hz: 500.0,
                names: "timestamp,actual_q",
            },
            Client,
        );
        round_trip(
            Message::SetupOutputsReply {
                recipe_id: 1,
                types: "DOUBLE,VECTOR6D",
            },
            Controller,
        );
        round_trip(
            Message::SetupInputs {
                names: "input_int_register_24",
            },
            Client,
        );
        round_trip(
            Message::SetupInputsReply {
                recipe_id: 2,
                types: "IN_USE",
            },
            Controller,
        );
        round_trip(Message::Start, Client);
        round_trip(Message::StartReply { accepted: false }, Controller);
        round_trip(Message::Pause, Client);
        round_trip(Message::PauseReply { accepted: true }, Controller);
        round_trip(
            Message::Data {
                recipe_id: 1,
                payload: &[1, 2, 3],
            },
            Controller,
        );
    }

    #[test]
    fn wire_bytes_match_the_rtde_guide() {
        let mut buf = [0u8; 16];
        let n = encode(&Message::RequestProtocolVersion { version: 2 }, &mut buf).unwrap();
        assert_eq!(&buf[..n], &[0, 5, b'V', 0, 2]);
        let n = encode(&Message::Start, &mut buf).unwrap();
        assert_eq!(&buf[..n], &[0, 3, b'S']);
    }

    #[test]
    fn malformed_packages_are_typed_errors() {
        use Sender::*;
        assert_eq!(decode(&[0, 3], Client), Err(DecodeError::Short { len: 2 }));
        assert_eq!(
            decode(&[0, 2, b'S'], Client),
            Err(DecodeError::Undersized { declared: 2 })
        );
        assert_eq!(
            decode(&[0xff, 0xff, b'S'], Client),
            Err(DecodeError::Oversized { declared: 0xffff })
        );
        assert_eq!(
            decode(&[0, 4, b'S'], Client),
            Err(DecodeError::SizeMismatch {
                declared: 4,
                actual: 3
            })
        );
        assert_eq!(
            decode(&[0, 3, b'x'], Client),
            Err(DecodeError::UnknownType { type_byte: b'x' })
        );
        assert_eq!(
            decode(&[0, 4, b'V', 2], Client),
            Err(DecodeError::BadBody {
                package: PackageType::RequestProtocolVersion,
                len: 1
            })
        );
        assert_eq!(
            decode(&[0, 4, b'S', 7], Controller),
            Err(DecodeError::BadBody {
                package: PackageType::Start,
                len: 1
            })
        );
        assert_eq!(
            decode(&[0, 5, b'I', 0xc3, 0x28], Client),
            Err(DecodeError::NotUtf8 {
                package: PackageType::SetupInputs
            })
        );
        assert_eq!(
            decode(&[0, 6, b'M', 5, b'a', b'b'], Controller),
            Err(DecodeError::BadBody {
                package: PackageType::TextMessage,
                len: 3
            })
        );
    }

    #[test]
    fn encode_refuses_small_buffers_and_long_texts() {
        let mut buf = [0u8; 4];
        assert_eq!(
            encode(&Message::RequestProtocolVersion { version: 2 }, &mut buf),
            Err(EncodeError::BufferTooSmall {
                needed: 5,
                capacity: 4
            })
        );
        let long = "x".repeat(300);
        let mut big = [0u8; 1024];
        assert_eq!(
            encode(
                &Message::Text {
                    message: &long,
                    source: "",
                    level: 0
                },
                &mut big
            ),
            Err(EncodeError::TextTooLong { len: 300 })
        );
    }
}
