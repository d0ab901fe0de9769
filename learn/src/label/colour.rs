//! Colour likelihoods of object and background: smoothed RGB histograms, the unary terms of the
//! graph cut.
//!
//! A histogram rather than GrabCut's Gaussian mixtures: it is built in one pass, needs no EM, and
//! with a one-bin blur generalises well enough from the few hundred pixels round a click.

/// Bins per channel: 16 levels of 16 grey values each.
const LEVELS: usize = 16;
const BINS: usize = LEVELS * LEVELS * LEVELS;

/// A probability over colour bins, from weighted samples.
#[derive(Debug, Clone)]
pub struct ColourModel {
    /// Negative log probability per bin.
    cost: Vec<f32>,
}

/// Accumulates weighted colour samples from several sources that each get a share of the model.
#[derive(Debug, Clone)]
pub struct Samples {
    hist: Vec<f32>,
}

fn bin(c: [f32; 3]) -> usize {
    let q = |v: f32| ((v.clamp(0.0, 255.0) as usize) * LEVELS / 256).min(LEVELS - 1);
    (q(c[0]) * LEVELS + q(c[1])) * LEVELS + q(c[2])
}

impl Default for Samples {
    fn default() -> Self {
        Self {
            hist: vec![0.0; BINS],
        }
    }
}

impl Samples {
    /// Adds the colours of `cells` of `rgb` so that together they weigh `share` (nothing when
    /// there are none): each source counts for its share whatever its size, so a click's disc
    /// is not drowned by a whole image.
    pub fn add<I: IntoIterator<Item = usize>>(&mut self, rgb: &[[f32; 3]], cells: I, share: f32) {
        let bins: Vec<usize> = cells.into_iter().map(|i| bin(rgb[i])).collect();
        if bins.is_empty() {
            return;
        }
        let w = share / bins.len() as f32;
        for b in bins {
            self.hist[b] += w;
        }
    }

    /// The model: the histogram blurred by one bin along each axis, with a floor so that unseen
    /// colours cost a finite amount.
    pub fn model(&self) -> ColourModel {
        let mut h = self.hist.clone();
        for stride in [1, LEVELS, LEVELS * LEVELS] {
            let src = h.clone();
            for (i, v) in h.iter_mut().enumerate() {
                let level = (i / stride) % LEVELS;
                let mut sum = 2.0 * src[i];
                let mut weight = 2.0;
                if level > 0 {
                    sum += src[i - stride];
                    weight += 1.0;
                }
                if level + 1 < LEVELS {
                    sum += src[i + stride];
                    weight += 1.0;
                }
                *v = sum / weight;
            }
        }
        let total: f32 = h.iter().sum::<f32>().max(f32::MIN_POSITIVE);
        let floor = 1e-3 / BINS as f32;
        ColourModel {
            cost: h.iter().map(|v| -(v / total + floor).ln()).collect(),
        }
    }
}

impl ColourModel {
    /// Negative log likelihood of colour `c`.
    pub fn cost(&self, c: [f32; 3]) -> f32 {
        self.cost[bin(c)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_colour_seen_in_a_small_share_still_beats_an_unseen_one() {
        let rgb = [
            [200.0, 30.0, 30.0],
            [20.0, 20.0, 200.0],
            [100.0, 100.0, 100.0],
        ];
        let mut s = Samples::default();
        s.add(&rgb, [0], 0.1);
        s.add(&rgb, [1, 1, 1, 1], 0.9);
        let m = s.model();
        assert!(m.cost(rgb[1]) < m.cost(rgb[0]));
        assert!(m.cost(rgb[0]) + 3.0 < m.cost(rgb[2]));
        // A neighbouring bin shares some of the probability (the blur).
        assert!(m.cost([210.0, 45.0, 30.0]) < m.cost(rgb[2]));
    }
}
