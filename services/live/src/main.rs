//! flowrt-live: serves a running deployment to Foxglove (see `flowrt_live`).

use std::process::ExitCode;

use flowrt_runtime::lifecycle::{self, Service};

fn main() -> ExitCode {
    let service = Service::new("flowrt-live", "live")
        .about("flowrt's live view: the recorder's channels over Foxglove's WebSocket protocol");
    lifecycle::main(service, flowrt_live::run)
}
