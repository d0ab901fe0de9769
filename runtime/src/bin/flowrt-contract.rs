//! Prints the message contract's layout and topic table as JSON, for the Python twin's check.
//!
//! `flowrt-contract` writes one JSON object to stdout: the contract version, every type's type
//! name, size, alignment and field offsets, the wire enums' codes and every topic's settings.

use flowrt_runtime::msg::{CONTRACT_VERSION, layout, topic};
use serde_json::{Value, json};

fn main() {
    let types: Vec<Value> = layout::types()
        .iter()
        .map(|t| {
            let fields: Vec<Value> = t
                .fields
                .iter()
                .map(|f| json!({"name": f.name, "offset": f.offset, "size": f.size}))
                .collect();
            json!({"type_name": t.type_name, "size": t.size, "align": t.align, "fields": fields})
        })
        .collect();
    let enums: serde_json::Map<String, Value> = layout::enums()
        .into_iter()
        .map(|e| {
            let codes: serde_json::Map<String, Value> =
                e.variants.into_iter().map(|(n, c)| (n, json!(c))).collect();
            (e.name.to_owned(), Value::Object(codes))
        })
        .collect();
    let topics: Vec<Value> = topic::ALL
        .iter()
        .map(|t| {
            json!({
                "name": t.name,
                "max_publishers": t.max_publishers,
                "max_subscribers": t.max_subscribers,
                "buffer": t.buffer,
                "history": t.history,
                "max_borrowed": t.max_borrowed,
                "notify": t.notify,
            })
        })
        .collect();
    let out = json!({
        "contract_version": CONTRACT_VERSION,
        "types": types,
        "enums": enums,
        "topics": topics,
    });
    println!("{out:#}");
}
