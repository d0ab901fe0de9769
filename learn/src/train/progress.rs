//! Training progress: an indicatif bar with the smoothed loss and the ETA on a terminal, and a
//! plain line every few percent otherwise (a log file under nohup gets the same numbers).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress {
    bar: ProgressBar,
    what: &'static str,
    total: usize,
    smoothed: Option<f64>,
    started: Instant,
    log_every: Option<usize>,
    losses: Vec<f64>,
}

impl Progress {
    pub fn new(what: &'static str, total: usize) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let bar = if terminal {
            ProgressBar::new(total as u64)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} {wide_bar} {pos}/{len} loss {msg} [{elapsed_precise}, ETA {eta}]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_prefix(what);
        Self {
            bar,
            what,
            total,
            smoothed: None,
            started: Instant::now(),
            log_every: (!terminal).then(|| (total / 50).max(1)),
            losses: Vec::with_capacity(total),
        }
    }

    /// Step `step` (0-based) finished with `loss`; a non-finite loss ends the training.
    pub fn step(&mut self, step: usize, loss: f64, lr: f64) -> Result<(), super::TrainError> {
        if !loss.is_finite() {
            return Err(super::TrainError::Data(format!(
                "the {}'s loss became {loss} at step {step}: lower --lr",
                self.what
            )));
        }
        self.losses.push(loss);
        let s = self.smoothed.map_or(loss, |s| 0.95 * s + 0.05 * loss);
        self.smoothed = Some(s);
        self.bar.set_message(format!("{s:.4}"));
        self.bar.inc(1);
        let done = step + 1;
        if self
            .log_every
            .is_some_and(|n| done % n == 0 || done == self.total)
        {
            let elapsed = self.started.elapsed().as_secs_f64();
            let eta = elapsed / done as f64 * (self.total - done) as f64;
            eprintln!(
                "{} step {done}/{}: loss {s:.4} (last {loss:.4}), lr {lr:.2e}, {:.2} s/step, ETA {eta:.0} s",
                self.what,
                self.total,
                elapsed / done as f64
            );
        }
        Ok(())
    }

    /// Where step `step`'s checkpoint goes when one is due every `every` steps (0: never).
    pub fn checkpoint(&self, step: usize, every: usize, out: &Path) -> Option<PathBuf> {
        (every > 0 && (step + 1) % every == 0)
            .then(|| super::sibling(out, &format!(".step{}.safetensors", step + 1)))
    }

    /// Every step's loss so far.
    pub fn losses(&self) -> &[f64] {
        &self.losses
    }

    /// Prints a line without breaking the bar.
    pub fn note(&self, line: &str) {
        self.bar.suspend(|| eprintln!("{line}"));
    }

    /// The smoothed loss so far.
    pub fn loss(&self) -> Option<f64> {
        self.smoothed
    }

    pub fn finish(&self) {
        self.bar.finish();
    }
}
