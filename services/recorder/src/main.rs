//! flowrt-recorder: records every topic of a deployment into MCAP episodes (see
//! `flowrt_recorder`).

use std::process::ExitCode;

use flowrt_runtime::lifecycle::{self, Service};

fn main() -> ExitCode {
    let service = Service::new("flowrt-recorder", "recorder")
        .about("flowrt's recorder: every topic into one MCAP file per episode");
    lifecycle::main(service, flowrt_recorder::run)
}
