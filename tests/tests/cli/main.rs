//! The `flowrt` tool and its deployment as a user meets them: `config check`, `flowrt up`
//! on the embedded default, the recorder and the episode tools, the systemd units, the e2e and IPC
//! harnesses, and the dependency rule of the workspace.

mod config;
mod dependency_rule;
mod e2e_harness;
mod help;
mod ipc_bench;
mod live;
mod recorder;
mod recording_formats;
mod systemd_units;
mod up;
