//! The real-time binaries must not link candle (DESIGN: "The servo binary must not link candle"):
//! flowrt-servo and flowrt-ursim live in the package whose library also holds the inference
//! services, so this reads their symbol tables (`nm`) and fails on any `candle` symbol. The
//! linker's dead-code elimination is what keeps them out; this catches a servo-side `use` that
//! pulls model code in. Identical functions are folded into one, so a tiny drop glue of candle's
//! (`Shape`, a `Vec<usize>`) can alias the servo's own drop of a `Vec`: a candle name counts only
//! at an address that no other name shares.

use std::collections::HashSet;
use std::process::Command;

use flowrt_tests::bin;

fn candle_symbols(name: &str) -> Option<Vec<String>> {
    // flowrt-ursim always exists in a release build; the servo may not be built yet.
    let path = bin("flowrt-ursim").with_file_name(name);
    if !path.exists() {
        eprintln!("{} is not built: skipped", path.display());
        return None;
    }
    let out = match Command::new("nm").arg("--demangle").arg(&path).output() {
        Ok(out) if out.status.success() => out,
        other => {
            eprintln!("nm cannot read {}: {other:?}; skipped", path.display());
            return None;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.lines().count() > 1000,
        "{name} has a symbol table (not stripped)"
    );
    // `ADDRESS TYPE NAME` per defined symbol.
    let symbols: Vec<(&str, &str)> = text
        .lines()
        .filter_map(|l| {
            let (addr, rest) = l.split_once(' ')?;
            Some((addr, rest.split_once(' ')?.1))
        })
        .collect();
    let elsewhere: HashSet<&str> = symbols
        .iter()
        .filter(|(_, n)| !n.contains("candle"))
        .map(|(a, _)| *a)
        .collect();
    Some(
        symbols
            .iter()
            .filter(|(a, n)| n.contains("candle") && !elsewhere.contains(a))
            .take(5)
            .map(|(a, n)| format!("{a} {n}"))
            .collect(),
    )
}

#[test]
fn real_time_binaries_link_no_candle() {
    for name in ["flowrt-servo", "flowrt-ursim"] {
        if let Some(found) = candle_symbols(name) {
            assert!(found.is_empty(), "{name} links candle: {found:#?}");
        }
    }
}

#[test]
fn the_symbol_check_sees_candle_where_it_is_linked() {
    let found = candle_symbols("flowrt-policy").expect("flowrt-policy is built and nm works");
    assert!(
        !found.is_empty(),
        "nm finds candle in the policy, so an empty result means absent"
    );
}
