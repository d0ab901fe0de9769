//! The few protobuf wire-format writers the hand-encoded foxglove messages need.
//!
//! Hand encoding writes large payloads (pixels, JPEG, H.264) straight into a reused buffer,
//! where foxglove's prost types would hold them in `Bytes` and cost a copy per frame. Tests
//! decode every hand-encoded message with foxglove's own prost type.

/// Appends `v` as a base-128 varint.
pub(crate) fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Appends the key of `field` with wire type `wire`.
pub(crate) fn tag(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, (u64::from(field) << 3) | u64::from(wire));
}

/// A `fixed32` field.
pub(crate) fn fixed32(out: &mut Vec<u8>, field: u32, v: u32) {
    tag(out, field, 5);
    out.extend_from_slice(&v.to_le_bytes());
}

/// A length-delimited field (`bytes`, `string` or an encoded message).
pub(crate) fn bytes(out: &mut Vec<u8>, field: u32, b: &[u8]) {
    tag(out, field, 2);
    varint(out, b.len() as u64);
    out.extend_from_slice(b);
}

/// A `google.protobuf.Timestamp`-like field `{uint32 sec = 1; uint32 nsec = 2}` of Unix ns.
pub(crate) fn timestamp(out: &mut Vec<u8>, field: u32, unix_ns: u64) {
    let mut ts = [0u8; 16];
    let mut n = 0;
    let mut put = |v: u64, key: u8| {
        ts[n] = key;
        n += 1;
        let mut v = v;
        while v >= 0x80 {
            ts[n] = (v as u8) | 0x80;
            v >>= 7;
            n += 1;
        }
        ts[n] = v as u8;
        n += 1;
    };
    put(unix_ns / 1_000_000_000, 1 << 3);
    put(unix_ns % 1_000_000_000, 2 << 3);
    bytes(out, field, &ts[..n]);
}

/// The schema record of a foxglove message type: (name, encoding, descriptor bytes).
pub(crate) fn schema_of<T: foxglove::Encode>() -> (String, String, std::borrow::Cow<'static, [u8]>)
{
    let s = T::get_schema().expect("foxglove's well-known messages have a schema");
    (s.name, s.encoding, s.data)
}
