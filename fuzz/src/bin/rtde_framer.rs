//! The RTDE byte stream: the input, cut into reads whose sizes the first byte picks, goes through
//! `Framer::push`/`next_package`; every package it hands out, and the whole input as one package,
//! is decoded as sent by the controller and by a client; whatever decodes must encode back to the
//! very same bytes, and a data package goes on through a few recipes.

use flowrt_runtime::rtde::{
    FieldType, Framer, HEADER_LEN, MAX_PACKAGE_LEN, Message, Recipe, SAMPLE_FIELDS, Sender, decode,
    encode, output_type, peek_size,
};

fn recipes() -> Vec<Recipe> {
    vec![
        Recipe::new(
            1,
            SAMPLE_FIELDS
                .iter()
                .map(|n| output_type(n).expect("a sample field"))
                .collect(),
        ),
        Recipe::new(2, vec![FieldType::Bool, FieldType::Int32, FieldType::Uint8]),
        Recipe::new(
            3,
            vec![
                FieldType::Vector6Int32,
                FieldType::Vector3d,
                FieldType::Uint64,
                FieldType::Vector6Uint32,
            ],
        ),
    ]
}

/// Decodes `pkg` both ways; checks the round trip and runs a data package through the recipes.
fn check_package(pkg: &[u8], recipes: &[Recipe], reencoded: &mut [u8]) {
    for from in [Sender::Controller, Sender::Client] {
        let Ok(msg) = decode(pkg, from) else {
            continue;
        };
        let n = encode(&msg, reencoded)
            .unwrap_or_else(|e| panic!("{msg:?} decoded from {pkg:02x?} does not encode: {e}"));
        assert_eq!(&reencoded[..n], pkg, "{msg:?} does not encode back");
        if let Message::Data { recipe_id, payload } = msg {
            for r in recipes {
                let mut fields = 0;
                let ok = r
                    .decode(recipe_id, payload, |i, v| {
                        assert_eq!(i, fields, "fields out of order");
                        assert_eq!(v.field_type(), r.types()[i]);
                        fields += 1;
                    })
                    .is_ok();
                assert_eq!(fields, if ok { r.types().len() } else { 0 });
            }
        }
    }
}

fn main() {
    let recipes = recipes();
    let mut framer = Framer::new();
    let mut reencoded = vec![0u8; MAX_PACKAGE_LEN + 64];
    afl::fuzz!(|data: &[u8]| {
        let Some((&cut, stream)) = data.split_first() else {
            return;
        };
        check_package(stream, &recipes, &mut reencoded);

        framer.clear();
        let read = usize::from(cut) + 1;
        let mut handed_out = 0usize;
        for part in stream.chunks(read) {
            let before = framer.pending_len();
            let taken = framer.push(part);
            assert!(taken <= part.len());
            assert_eq!(framer.pending_len(), before + taken);
            if taken < part.len() {
                // Full: the caller (the client) drops the stream.
                framer.clear();
                continue;
            }
            loop {
                let pending = framer.pending_len();
                match framer.next_package() {
                    Ok(Some(p)) => {
                        let size = peek_size(p)
                            .expect("a handed-out package has a valid size")
                            .expect("and a whole header");
                        assert_eq!(size, p.len(), "a package is exactly its declared size");
                        assert!((HEADER_LEN..=MAX_PACKAGE_LEN).contains(&p.len()));
                        let p = p.to_vec();
                        assert_eq!(framer.pending_len(), pending - p.len());
                        handed_out += p.len();
                        check_package(&p, &recipes, &mut reencoded);
                    }
                    Ok(None) => {
                        assert_eq!(framer.pending_len(), pending);
                        break;
                    }
                    Err(e) => {
                        assert!(e.breaks_framing(), "{e:?} from the framer");
                        assert_eq!(framer.pending_len(), 0, "a broken stream is dropped");
                        break;
                    }
                }
            }
        }
        assert!(handed_out <= stream.len());
    });
}
