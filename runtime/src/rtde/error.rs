//! Typed RTDE codec errors and the counters every malformed package lands in.

use super::{FieldType, PackageType};

/// Why bytes from the peer are not a valid package. `Copy`, so counting one never allocates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("RTDE package of {len} bytes is shorter than its 3-byte header")]
    Short { len: usize },
    #[error(
        "RTDE header announces {declared} bytes, less than the header itself: the stream is out of sync, reconnect"
    )]
    Undersized { declared: usize },
    #[error("RTDE header announces {declared} bytes, more than the {max} flowrt accepts: the stream is out of sync or not RTDE, reconnect", max = super::MAX_PACKAGE_LEN)]
    Oversized { declared: usize },
    #[error("RTDE header announces {declared} bytes but the package has {actual}")]
    SizeMismatch { declared: usize, actual: usize },
    #[error("RTDE package type byte {type_byte:#04x} is not one of V v M O I S P U")]
    UnknownType { type_byte: u8 },
    #[error(
        "RTDE {package:?} package has a body of {len} bytes, which that package type cannot have"
    )]
    BadBody { package: PackageType, len: usize },
    #[error("RTDE {package:?} package carries text that is not UTF-8")]
    NotUtf8 { package: PackageType },
    #[error(
        "RTDE setup name list is {len} bytes, over UR's limit of 2048: set up fewer fields per recipe"
    )]
    NamesTooLong { len: usize },
    #[error("RTDE data package for recipe {got}, expected recipe {expected}")]
    WrongRecipe { expected: u8, got: u8 },
    #[error(
        "RTDE data package for recipe {recipe} has {got} payload bytes, its recipe needs {expected}"
    )]
    DataLength {
        recipe: u8,
        expected: usize,
        got: usize,
    },
    #[error("RTDE data package field {field} ({ty:?}) holds an invalid value")]
    BadValue { field: usize, ty: FieldType },
}

/// The kinds of [`DecodeError`], as counter indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeErrorKind {
    Short,
    Undersized,
    Oversized,
    SizeMismatch,
    UnknownType,
    BadBody,
    NotUtf8,
    NamesTooLong,
    WrongRecipe,
    DataLength,
    BadValue,
}

impl DecodeErrorKind {
    pub const COUNT: usize = 11;
}

impl DecodeError {
    pub const fn kind(&self) -> DecodeErrorKind {
        match self {
            DecodeError::Short { .. } => DecodeErrorKind::Short,
            DecodeError::Undersized { .. } => DecodeErrorKind::Undersized,
            DecodeError::Oversized { .. } => DecodeErrorKind::Oversized,
            DecodeError::SizeMismatch { .. } => DecodeErrorKind::SizeMismatch,
            DecodeError::UnknownType { .. } => DecodeErrorKind::UnknownType,
            DecodeError::BadBody { .. } => DecodeErrorKind::BadBody,
            DecodeError::NotUtf8 { .. } => DecodeErrorKind::NotUtf8,
            DecodeError::NamesTooLong { .. } => DecodeErrorKind::NamesTooLong,
            DecodeError::WrongRecipe { .. } => DecodeErrorKind::WrongRecipe,
            DecodeError::DataLength { .. } => DecodeErrorKind::DataLength,
            DecodeError::BadValue { .. } => DecodeErrorKind::BadValue,
        }
    }

    /// Whether the byte stream can no longer be split into packages (the link must be reopened).
    pub const fn breaks_framing(&self) -> bool {
        matches!(
            self,
            DecodeError::Undersized { .. } | DecodeError::Oversized { .. }
        )
    }
}

/// Why a package could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error(
        "RTDE package needs {needed} bytes, the buffer holds {capacity}: allocate MAX_PACKAGE_LEN"
    )]
    BufferTooSmall { needed: usize, capacity: usize },
    #[error("RTDE package of {len} bytes is over the {max}-byte limit", max = super::MAX_PACKAGE_LEN)]
    TooLarge { len: usize },
    #[error("RTDE text of {len} bytes is over the 255-byte limit of a text message")]
    TextTooLong { len: usize },
    #[error("RTDE setup name list is {len} bytes, over UR's limit of 2048: split the recipe")]
    NamesTooLong { len: usize },
    #[error("RTDE recipe field {field} is {expected:?}, the value given is {got:?}")]
    WrongType {
        field: usize,
        expected: FieldType,
        got: FieldType,
    },
}

/// How many packages failed to decode, per kind of error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DecodeCounters {
    counts: [u64; DecodeErrorKind::COUNT],
}

impl DecodeCounters {
    pub fn record(&mut self, e: &DecodeError) {
        self.counts[e.kind() as usize] += 1;
    }

    pub fn get(&self, kind: DecodeErrorKind) -> u64 {
        self.counts[kind as usize]
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }
}
