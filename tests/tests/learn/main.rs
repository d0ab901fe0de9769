//! The offline toolchain as a user runs it: robot and human demos, training (library and CLI)
//! and closed-loop evaluation through the real services.

mod demos_human;
mod demos_robot;
mod eval_rollout;
mod eval_success;
mod label_measure;
mod label_page;
mod label_plugin;
mod record_human;
mod teleop;
mod train_cli;
mod train_models;
