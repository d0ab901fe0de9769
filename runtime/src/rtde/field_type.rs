//! RTDE field types: their wire names, sizes, and a copyable value to read or write one field.

/// A field type exactly as UR's RTDE table names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FieldType {
    Bool,
    Uint8,
    Uint32,
    Uint64,
    Int32,
    Double,
    Vector3d,
    Vector6d,
    Vector6Int32,
    Vector6Uint32,
}

impl FieldType {
    pub const ALL: [FieldType; 10] = [
        FieldType::Bool,
        FieldType::Uint8,
        FieldType::Uint32,
        FieldType::Uint64,
        FieldType::Int32,
        FieldType::Double,
        FieldType::Vector3d,
        FieldType::Vector6d,
        FieldType::Vector6Int32,
        FieldType::Vector6Uint32,
    ];

    /// The wire spelling in setup replies (`VECTOR6D`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            FieldType::Bool => "BOOL",
            FieldType::Uint8 => "UINT8",
            FieldType::Uint32 => "UINT32",
            FieldType::Uint64 => "UINT64",
            FieldType::Int32 => "INT32",
            FieldType::Double => "DOUBLE",
            FieldType::Vector3d => "VECTOR3D",
            FieldType::Vector6d => "VECTOR6D",
            FieldType::Vector6Int32 => "VECTOR6INT32",
            FieldType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// Bytes on the wire.
    pub const fn size(self) -> usize {
        match self {
            FieldType::Bool | FieldType::Uint8 => 1,
            FieldType::Uint32 | FieldType::Int32 => 4,
            FieldType::Uint64 | FieldType::Double => 8,
            FieldType::Vector3d | FieldType::Vector6Int32 | FieldType::Vector6Uint32 => 24,
            FieldType::Vector6d => 48,
        }
    }

    pub fn parse(name: &str) -> Option<FieldType> {
        FieldType::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// One field's value, `Copy` so reading and writing a data package never allocates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Bool(bool),
    Uint8(u8),
    Uint32(u32),
    Uint64(u64),
    Int32(i32),
    Double(f64),
    Vector3d([f64; 3]),
    Vector6d([f64; 6]),
    Vector6Int32([i32; 6]),
    Vector6Uint32([u32; 6]),
}

impl Value {
    pub const fn field_type(&self) -> FieldType {
        match self {
            Value::Bool(_) => FieldType::Bool,
            Value::Uint8(_) => FieldType::Uint8,
            Value::Uint32(_) => FieldType::Uint32,
            Value::Uint64(_) => FieldType::Uint64,
            Value::Int32(_) => FieldType::Int32,
            Value::Double(_) => FieldType::Double,
            Value::Vector3d(_) => FieldType::Vector3d,
            Value::Vector6d(_) => FieldType::Vector6d,
            Value::Vector6Int32(_) => FieldType::Vector6Int32,
            Value::Vector6Uint32(_) => FieldType::Vector6Uint32,
        }
    }

    /// Big-endian bytes into `out`, which is exactly `field_type().size()` long.
    pub(crate) fn write_be(&self, out: &mut [u8]) {
        match *self {
            Value::Bool(b) => out[0] = b as u8,
            Value::Uint8(v) => out[0] = v,
            Value::Uint32(v) => out.copy_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.copy_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.copy_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.copy_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => write_array(out, &v, f64::to_be_bytes),
            Value::Vector6d(v) => write_array(out, &v, f64::to_be_bytes),
            Value::Vector6Int32(v) => write_array(out, &v, i32::to_be_bytes),
            Value::Vector6Uint32(v) => write_array(out, &v, u32::to_be_bytes),
        }
    }

    /// Reads a value of type `ty` from `bytes`, exactly `ty.size()` long. A BOOL byte other than
    /// 0 or 1 is `None`: the peer sent garbage.
    pub(crate) fn read_be(ty: FieldType, b: &[u8]) -> Option<Value> {
        Some(match ty {
            FieldType::Bool => match b[0] {
                0 => Value::Bool(false),
                1 => Value::Bool(true),
                _ => return None,
            },
            FieldType::Uint8 => Value::Uint8(b[0]),
            FieldType::Uint32 => Value::Uint32(u32::from_be_bytes(b.try_into().ok()?)),
            FieldType::Uint64 => Value::Uint64(u64::from_be_bytes(b.try_into().ok()?)),
            FieldType::Int32 => Value::Int32(i32::from_be_bytes(b.try_into().ok()?)),
            FieldType::Double => Value::Double(f64::from_be_bytes(b.try_into().ok()?)),
            FieldType::Vector3d => Value::Vector3d(read_array(b, f64::from_be_bytes)?),
            FieldType::Vector6d => Value::Vector6d(read_array(b, f64::from_be_bytes)?),
            FieldType::Vector6Int32 => Value::Vector6Int32(read_array(b, i32::from_be_bytes)?),
            FieldType::Vector6Uint32 => Value::Vector6Uint32(read_array(b, u32::from_be_bytes)?),
        })
    }
}

fn write_array<T: Copy, const W: usize>(out: &mut [u8], v: &[T], to_be: fn(T) -> [u8; W]) {
    for (chunk, x) in out.chunks_exact_mut(W).zip(v) {
        chunk.copy_from_slice(&to_be(*x));
    }
}

fn read_array<T: Copy + Default, const N: usize, const W: usize>(
    b: &[u8],
    from_be: fn([u8; W]) -> T,
) -> Option<[T; N]> {
    if b.len() != N * W {
        return None;
    }
    let mut out = [T::default(); N];
    for (x, chunk) in out.iter_mut().zip(b.chunks_exact(W)) {
        *x = from_be(chunk.try_into().ok()?);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_sizes_match_the_table() {
        let sizes = [1, 1, 4, 8, 4, 8, 24, 48, 24, 24];
        for (t, size) in FieldType::ALL.into_iter().zip(sizes) {
            assert_eq!(FieldType::parse(t.name()), Some(t));
            assert_eq!(t.size(), size, "{t:?}");
        }
        assert_eq!(FieldType::parse("VECTOR6"), None);
    }

    #[test]
    fn values_round_trip_big_endian() {
        let values = [
            Value::Bool(true),
            Value::Uint8(7),
            Value::Uint32(0xdead_beef),
            Value::Uint64(u64::MAX - 3),
            Value::Int32(-5),
            Value::Double(-0.125),
            Value::Vector3d([1.0, -2.0, 3.5]),
            Value::Vector6d([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
            Value::Vector6Int32([-1, 2, -3, 4, -5, 6]),
            Value::Vector6Uint32([1, 2, 3, 4, 5, u32::MAX]),
        ];
        for v in values {
            let mut buf = [0u8; 48];
            let bytes = &mut buf[..v.field_type().size()];
            v.write_be(bytes);
            assert_eq!(Value::read_be(v.field_type(), bytes), Some(v));
        }
        let mut be = [0u8; 4];
        Value::Int32(1).write_be(&mut be);
        assert_eq!(be, [0, 0, 0, 1]);
        assert_eq!(Value::read_be(FieldType::Bool, &[2]), None);
    }
}
