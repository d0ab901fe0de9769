//! The RTDE server: one session per client, with setup replies, input recipes written into the
//! registers, input ownership across clients (IN_USE), and garbage answered and counted.

use super::outputs::Source;
use super::session::{
    Input, InputRecipe, Outgoing, OutputRecipe, Session, SessionState, write_loop,
};
use super::state::Sim;
use flowrt_runtime::rtde::{
    DecodeError, Framer, MAX_PACKAGE_LEN, Message, PROTOCOL_VERSION, Recipe, Sender, TextLevel,
    decode, input_type,
};
use std::net::{Shutdown, TcpStream};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

/// Serves one accepted connection until it closes.
pub fn serve(sim: Arc<Sim>, stream: TcpStream) {
    let id = sim.next_session_id();
    let peer = stream.peer_addr().ok();
    let (Ok(reader), Ok(writer)) = (stream.try_clone(), stream.try_clone()) else {
        tracing::warn!(
            ?peer,
            "cannot clone an RTDE socket; dropping the connection"
        );
        return;
    };
    let _ = stream.set_nodelay(true);
    // A client that stops reading must not hold its writer (and the session's cleanup) forever.
    let _ = writer.set_write_timeout(Some(std::time::Duration::from_secs(1)));
    let closer = stream.try_clone().ok();
    let (tx, rx) = mpsc::channel::<Outgoing>();
    let session = Arc::new(Session {
        id,
        stream,
        tx: Mutex::new(tx),
        state: Mutex::new(SessionState::default()),
    });
    sim.add_session(session.clone());
    tracing::info!(session = id, ?peer, "RTDE client connected");
    let writer_thread = std::thread::spawn(move || write_loop(writer, rx));
    read_loop(&sim, &session, reader);
    sim.remove_session(id);
    // The writer sends what is queued (a last error message, say) once every sender is gone.
    drop(session);
    let _ = writer_thread.join();
    if let Some(s) = closer {
        let _ = s.shutdown(Shutdown::Both);
    }
    tracing::info!(session = id, ?peer, "RTDE client gone");
}

fn read_loop(sim: &Sim, session: &Session, mut stream: TcpStream) {
    let mut framer = Framer::new();
    loop {
        match framer.fill(&mut stream) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(_) => return,
        }
        loop {
            match framer.next_package() {
                Ok(Some(package)) => match decode(package, Sender::Client) {
                    Ok(msg) => handle(sim, session, &msg),
                    Err(e) => garbage(sim, session, &e),
                },
                Ok(None) => break,
                Err(e) => {
                    // The stream cannot be split any more: say why, then hang up on this client only.
                    garbage(sim, session, &e);
                    return;
                }
            }
        }
    }
}

fn garbage(sim: &Sim, session: &Session, e: &DecodeError) {
    sim.counters.garbage.fetch_add(1, Ordering::Relaxed);
    tracing::warn!(session = session.id, error = %e, "malformed RTDE package");
    session.text_message(sim, TextLevel::Error, &e.to_string());
}

/// Splits a setup name list, tolerating the trailing comma some clients send.
fn split_names(names: &str) -> Vec<&str> {
    let mut v: Vec<&str> = names.split(',').map(str::trim).collect();
    if v.last() == Some(&"") {
        v.pop();
    }
    v
}

fn handle(sim: &Sim, session: &Session, msg: &Message<'_>) {
    let Ok(mut state) = session.state.lock() else {
        return;
    };
    match *msg {
        Message::RequestProtocolVersion { version } => {
            session.reply(
                sim,
                &Message::ProtocolVersionReply {
                    accepted: version == PROTOCOL_VERSION,
                },
            );
        }
        Message::GetControllerVersion => {
            session.reply(sim, &Message::ControllerVersion(sim.version()));
        }
        Message::Text {
            message,
            source,
            level,
        } => {
            tracing::info!(
                session = session.id,
                message,
                source,
                level,
                "RTDE client message"
            );
        }
        Message::SetupOutputs {
            frequency_hz,
            names,
        } => {
            let names = split_names(names);
            let resolved: Vec<_> = names.iter().map(|n| Source::resolve(n)).collect();
            let types = type_list(
                resolved
                    .iter()
                    .map(|r| r.map(|(_, t)| t.name()).unwrap_or("NOT_FOUND")),
            );
            let max_hz = sim.version().max_frequency_hz();
            let recipe_id = (state.outputs.len() as u8).wrapping_add(1); // 0 only when refused below
            let (sources, field_types): (Vec<_>, Vec<_>) =
                resolved.iter().flatten().copied().unzip();
            let recipe = Recipe::new(recipe_id, field_types);
            // Exactly one reply per request: a refusal is recipe id 0, its reason goes to the log.
            let refusal = if names.is_empty() {
                Some("no field names".to_string())
            } else if sources.len() < names.len() {
                Some("unknown field names (NOT_FOUND)".to_string())
            } else if !(frequency_hz > 0.0 && frequency_hz <= max_hz) {
                Some(format!(
                    "output frequency {frequency_hz} Hz is outside (0, {max_hz}]"
                ))
            } else if recipe.package_len() > MAX_PACKAGE_LEN {
                Some(format!(
                    "{}-byte data packages, over {MAX_PACKAGE_LEN}",
                    recipe.package_len()
                ))
            } else if state.outputs.len() >= 255 {
                Some("255 output recipes already".to_string())
            } else {
                None
            };
            if let Some(why) = refusal {
                tracing::warn!(session = session.id, why, "output setup refused");
                session.reply(
                    sim,
                    &Message::SetupOutputsReply {
                        recipe_id: 0,
                        types: &types,
                    },
                );
                return;
            }
            let every_ticks = ((max_hz / frequency_hz).round() as u64).max(1);
            state.outputs.push(OutputRecipe {
                recipe,
                sources,
                every_ticks,
            });
            session.reply(
                sim,
                &Message::SetupOutputsReply {
                    recipe_id,
                    types: &types,
                },
            );
        }
        Message::SetupInputs { names } => {
            let names = split_names(names);
            let answers: Vec<_> = names
                .iter()
                .map(|n| match input_type(n) {
                    None => Err("NOT_FOUND"),
                    Some(_) if !sim.may_claim(n, session.id) => Err("IN_USE"),
                    Some(t) => Ok(t),
                })
                .collect();
            let types = type_list(
                answers
                    .iter()
                    .map(|a| a.map(|t| t.name()).unwrap_or_else(|e| e)),
            );
            if names.is_empty() || answers.iter().any(Result::is_err) || state.inputs.len() >= 255 {
                session.reply(
                    sim,
                    &Message::SetupInputsReply {
                        recipe_id: 0,
                        types: &types,
                    },
                );
                return;
            }
            for n in &names {
                sim.claim(n, session.id);
            }
            let recipe_id = state.inputs.len() as u8 + 1;
            let targets = names.iter().map(|n| Input::resolve(n)).collect();
            let recipe = Recipe::new(recipe_id, answers.into_iter().flatten().collect());
            state.inputs.push(InputRecipe { recipe, targets });
            session.reply(
                sim,
                &Message::SetupInputsReply {
                    recipe_id,
                    types: &types,
                },
            );
        }
        Message::Start => {
            state.started = true;
            session.reply(sim, &Message::StartReply { accepted: true });
        }
        Message::Pause => {
            state.started = false;
            session.reply(sim, &Message::PauseReply { accepted: true });
        }
        Message::Data { recipe_id, payload } => {
            let Some(input) = state.inputs.get(usize::from(recipe_id).wrapping_sub(1)) else {
                sim.counters.garbage.fetch_add(1, Ordering::Relaxed);
                session.text_message(
                    sim,
                    TextLevel::Error,
                    &format!("data package for unknown input recipe {recipe_id}"),
                );
                return;
            };
            let mut values = Vec::with_capacity(input.targets.len());
            match input
                .recipe
                .decode(recipe_id, payload, |i, v| values.push((i, v)))
            {
                Ok(()) => sim.write_inputs(
                    values
                        .into_iter()
                        .filter_map(|(i, v)| input.targets[i].map(|r| (r, v))),
                ),
                Err(e) => garbage(sim, session, &e),
            }
        }
        // Reply packages make no sense from a client; the decoder only yields them for the controller.
        _ => {
            sim.counters.garbage.fetch_add(1, Ordering::Relaxed);
            session.text_message(sim, TextLevel::Error, "unexpected package from a client");
        }
    }
}

fn type_list<'a>(types: impl Iterator<Item = &'a str>) -> String {
    types.collect::<Vec<_>>().join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trailing_commas_and_spaces_are_tolerated() {
        assert_eq!(
            split_names("timestamp,actual_q,"),
            ["timestamp", "actual_q"]
        );
        assert_eq!(
            split_names("timestamp, actual_q"),
            ["timestamp", "actual_q"]
        );
        assert!(split_names("").is_empty());
    }
}
