//! Training samples from demo steps: which steps an observation and its future cover, the
//! held-out split, and the seeded order batches are drawn in.
//!
//! As at deployment (`infer::window`), an observation at step t holds steps t-h_o+1..=t, the
//! first one repeated at an episode's start; the flow that follows it is the masks of steps
//! t+1..=t+h_f, the last one repeated past the end (the objects rest once the demo is done).

use rand::Rng;
use rand::seq::SliceRandom;

use crate::Episode;

/// Step `t` of episode `episode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct At {
    pub episode: usize,
    pub t: usize,
}

/// Every step of `episodes` (those listed in `which`) as a sample.
pub fn every_step(episodes: &[Episode], which: &[usize]) -> Vec<At> {
    which
        .iter()
        .flat_map(|&e| (0..episodes[e].steps.len()).map(move |t| At { episode: e, t }))
        .collect()
}

/// The steps of `episodes` (those listed in `which`) the expert planned a chunk from: the
/// policy's samples.
pub fn planned_steps(episodes: &[Episode], which: &[usize]) -> Vec<At> {
    every_step(episodes, which)
        .into_iter()
        .filter(|a| episodes[a.episode].steps[a.t].chunk.is_some())
        .collect()
}

/// The h_o observed steps ending at `t`, oldest first.
pub fn observed(t: usize, h_o: usize) -> impl Iterator<Item = usize> {
    (0..h_o).map(move |k| (t + k + 1).saturating_sub(h_o))
}

/// The h_f steps after `t` in an episode of `len` steps.
pub fn future(t: usize, h_f: usize, len: usize) -> impl Iterator<Item = usize> {
    (1..=h_f).map(move |k| (t + k).min(len - 1))
}

/// Episode indices split into (training, held out): `held_out` of them chosen by `rng`, but
/// never all of them.
pub fn split<R: Rng + ?Sized>(n: usize, held_out: usize, rng: &mut R) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(rng);
    let held = held_out.min(n.saturating_sub(1));
    let (mut held, mut train) = (order[..held].to_vec(), order[held..].to_vec());
    held.sort_unstable();
    train.sort_unstable();
    (train, held)
}

/// Draws batches from `samples` in epochs, each a fresh shuffle.
pub struct Batches {
    samples: Vec<At>,
    next: usize,
}

impl Batches {
    pub fn new(samples: Vec<At>) -> Self {
        let next = samples.len();
        Self { samples, next }
    }

    pub fn next<R: Rng + ?Sized>(&mut self, size: usize, rng: &mut R) -> Vec<At> {
        let mut batch = Vec::with_capacity(size);
        while batch.len() < size && !self.samples.is_empty() {
            if self.next == self.samples.len() {
                self.samples.shuffle(rng);
                self.next = 0;
            }
            batch.push(self.samples[self.next]);
            self.next += 1;
        }
        batch
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn windows_repeat_the_first_and_the_last_step() {
        assert_eq!(observed(0, 3).collect::<Vec<_>>(), [0, 0, 0]);
        assert_eq!(observed(5, 3).collect::<Vec<_>>(), [3, 4, 5]);
        assert_eq!(future(2, 4, 5).collect::<Vec<_>>(), [3, 4, 4, 4]);
    }

    #[test]
    fn the_split_keeps_one_episode_for_training_and_is_seeded() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (train, held) = split(10, 2, &mut rng);
        assert_eq!((train.len(), held.len()), (8, 2));
        assert!(held.iter().all(|h| !train.contains(h)));
        let mut again = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert_eq!(split(10, 2, &mut again).1, held);
        assert_eq!(split(1, 1, &mut rng), (vec![0], vec![]));
    }
}
