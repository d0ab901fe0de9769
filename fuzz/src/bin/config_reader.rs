//! The configuration reader: `Config::from_toml_str` (TOML parse, every section read with its
//! ranges, then `validate::check`) on any UTF-8 text. It must never panic; errors are fine but
//! must render. An accepted configuration must round-trip through `to_toml` (what `flowrt up`
//! hands its services) to an equal one, and the scheduler must take it.

use flowrt_runtime::schedule::ScheduleConfig;
use rt_config::Config;

fn main() {
    afl::fuzz!(|data: &[u8]| {
        let Ok(text) = std::str::from_utf8(data) else {
            return;
        };
        match Config::from_toml_str(text, "fuzz.toml") {
            Ok(cfg) => {
                let toml = cfg.to_toml();
                match Config::from_toml_str(&toml, "effective.toml") {
                    Ok(again) => assert_eq!(again, cfg, "the effective config does not round-trip"),
                    Err(e) => {
                        panic!("the effective config of an accepted one is refused: {e}\n{toml}")
                    }
                }
                let sc = ScheduleConfig::from_config(&cfg);
                let _ = std::hint::black_box(sc.history_len());
                let _ = std::hint::black_box((cfg.cadence.action_dt_ns(), cfg.servo.period_ns()));
                let _ = std::hint::black_box((cfg.servo.translation(), cfg.servo.rotation()));
                let _ = std::hint::black_box(cfg.ursim.controller_version_for(cfg.robot.model));
                for (name, _) in cfg.rt.others() {
                    assert!(cfg.rt.service(name).is_some());
                }
                assert!(cfg.rt.service("servo").is_some());
            }
            Err(e) => {
                assert!(!e.problems.is_empty(), "an error names no problem");
                let _ = std::hint::black_box(e.to_string());
            }
        }
    });
}
