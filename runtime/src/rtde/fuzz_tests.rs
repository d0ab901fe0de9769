//! Over a million random and mutated packages through the decoder, the recipe decoder and the
//! framer: nothing panics, every failure is a counted typed error, and whatever decodes encodes
//! back to the very same bytes.

use super::*;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PACKAGES: usize = 1_200_000;

fn random_valid(rng: &mut ChaCha8Rng, buf: &mut [u8]) -> usize {
    let names = [
        "timestamp,actual_q",
        "input_int_register_24,",
        "",
        "actual_TCP_pose,robot_mode",
    ];
    let payload: [u8; 64] = std::array::from_fn(|_| rng.random());
    let name = names[rng.random_range(0..names.len())];
    let msg = match rng.random_range(0..15) {
        0 => Message::RequestProtocolVersion {
            version: rng.random(),
        },
        1 => Message::ProtocolVersionReply {
            accepted: rng.random(),
        },
        2 => Message::GetControllerVersion,
        3 => Message::ControllerVersion(ControllerVersion {
            major: rng.random(),
            minor: rng.random(),
            bugfix: rng.random(),
            build: rng.random(),
        }),
        4 => Message::Text {
            message: name,
            source: "fuzz",
            level: rng.random(),
        },
        5 => Message::SetupOutputs {
            frequency_hz: rng.random(),
            names: name,
        },
        6 => Message::SetupOutputsReply {
            recipe_id: rng.random(),
            types: "DOUBLE,VECTOR6D",
        },
        7 => Message::SetupInputs { names: name },
        8 => Message::SetupInputsReply {
            recipe_id: rng.random(),
            types: "INT32,IN_USE",
        },
        9 => Message::Start,
        10 => Message::StartReply {
            accepted: rng.random(),
        },
        11 => Message::Pause,
        12 => Message::PauseReply {
            accepted: rng.random(),
        },
        _ => Message::Data {
            recipe_id: rng.random_range(0..4),
            payload: &payload[..rng.random_range(0..64)],
        },
    };
    encode(&msg, buf).expect("a valid package encodes")
}

fn mutate(rng: &mut ChaCha8Rng, buf: &mut [u8], len: usize) -> usize {
    match rng.random_range(0..5) {
        0 => {
            for _ in 0..rng.random_range(1..4) {
                let i = rng.random_range(0..len);
                buf[i] ^= 1 << rng.random_range(0..8);
            }
            len
        }
        1 => rng.random_range(0..len),
        2 => {
            let extra = rng.random_range(1..16);
            rng.fill_bytes(&mut buf[len..len + extra]);
            len + extra
        }
        3 => {
            buf[..2].copy_from_slice(&rng.random::<u16>().to_be_bytes());
            len
        }
        _ => {
            buf[2] = rng.random();
            len
        }
    }
}

#[test]
fn decoder_survives_a_million_random_and_mutated_packages() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let recipes = [
        Recipe::new(1, vec![FieldType::Double, FieldType::Vector6d]),
        Recipe::new(2, vec![FieldType::Bool, FieldType::Int32, FieldType::Uint8]),
        Recipe::new(
            3,
            vec![
                FieldType::Vector6Int32,
                FieldType::Vector3d,
                FieldType::Uint64,
            ],
        ),
    ];
    let mut counters = DecodeCounters::default();
    let mut ok = 0u64;
    let mut framer = Framer::new();
    let mut buf = [0u8; 256];
    let mut reencoded = [0u8; 256];
    for i in 0..PACKAGES {
        let len = match i % 3 {
            0 => {
                let n = rng.random_range(0..80);
                rng.fill_bytes(&mut buf[..n]);
                if n >= 3 && rng.random() {
                    buf[..2].copy_from_slice(&(n as u16).to_be_bytes());
                }
                n
            }
            1 => random_valid(&mut rng, &mut buf),
            _ => {
                let n = random_valid(&mut rng, &mut buf);
                mutate(&mut rng, &mut buf, n)
            }
        };
        let bytes = &buf[..len];
        for from in [Sender::Client, Sender::Controller] {
            match decode(bytes, from) {
                Ok(msg) => {
                    ok += 1;
                    let n = encode(&msg, &mut reencoded).expect("a decoded package encodes");
                    assert_eq!(&reencoded[..n], bytes, "{msg:?}");
                    if let Message::Data { recipe_id, payload } = msg {
                        for r in &recipes {
                            if let Err(e) = r.decode(recipe_id, payload, |_, v| {
                                std::hint::black_box(v);
                            }) {
                                counters.record(&e);
                            }
                        }
                    }
                }
                Err(e) => counters.record(&e),
            }
        }
        if framer.push(bytes) < len {
            framer.clear();
        }
        loop {
            match framer.next_package() {
                Ok(Some(p)) => {
                    if let Err(e) = decode(p, Sender::Client) {
                        counters.record(&e);
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    assert!(e.breaks_framing());
                    counters.record(&e);
                    break;
                }
            }
        }
    }
    assert!(ok > PACKAGES as u64 / 3, "valid packages must decode: {ok}");
    for kind in [
        DecodeErrorKind::Short,
        DecodeErrorKind::Undersized,
        DecodeErrorKind::Oversized,
        DecodeErrorKind::SizeMismatch,
        DecodeErrorKind::UnknownType,
        DecodeErrorKind::BadBody,
        DecodeErrorKind::NotUtf8,
        DecodeErrorKind::WrongRecipe,
        DecodeErrorKind::DataLength,
        DecodeErrorKind::BadValue,
    ] {
        assert!(
            counters.get(kind) > 0,
            "the fuzzer never produced {kind:?}: {counters:?}"
        );
    }
}
