//! The energy both the segmenter and the tracker minimise: colour and prior costs per cell of
//! the working grid, a contrast-sensitive cost between neighbours, solved by [`super::maxflow`].

use super::colour::ColourModel;
use super::maxflow::GridCut;
use super::raster::Small;

/// A hard-labelled cell: far above any colour cost.
const HARD_COST: f32 = 1e6;

/// One cut's inputs on the working grid.
pub(crate) struct Energy<'a> {
    pub small: &'a Small,
    pub object: &'a ColourModel,
    pub background: &'a ColourModel,
    /// Log-odds in favour of the object per cell (0: no opinion).
    pub prior: &'a [f32],
    /// 1 object, -1 background, 0 free, per cell.
    pub hard: &'a [i8],
    pub smoothness: f32,
}

/// The minimum-energy labelling (1 = object) of `e`: colour and prior costs per cell, and a cut
/// cost between neighbours that falls off with their colour difference.
pub(crate) fn cut(e: &Energy<'_>) -> Vec<u8> {
    let (w, h) = (e.small.width, e.small.height);
    let rgb = &e.small.rgb;
    let diff = |a: [f32; 3], b: [f32; 3]| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>();
    let (mut sum, mut n) = (0.0f64, 0usize);
    for i in 0..w * h {
        if i % w + 1 < w {
            sum += f64::from(diff(rgb[i], rgb[i + 1]));
            n += 1;
        }
        if i + w < w * h {
            sum += f64::from(diff(rgb[i], rgb[i + w]));
            n += 1;
        }
    }
    let beta = if sum > 0.0 {
        (n as f64 / (2.0 * sum)) as f32
    } else {
        0.0
    };
    let mut g = GridCut::new(w, h);
    for i in 0..w * h {
        let (obj, bg) = match e.hard[i] {
            1 => (0.0, HARD_COST),
            -1 => (HARD_COST, 0.0),
            _ => {
                let half = 0.5 * e.prior[i];
                (
                    e.object.cost(rgb[i]) - half,
                    e.background.cost(rgb[i]) + half,
                )
            }
        };
        g.set_unary(i, obj, bg);
        if i % w + 1 < w {
            g.set_pairwise(
                i,
                0,
                e.smoothness * (-beta * diff(rgb[i], rgb[i + 1])).exp(),
            );
        }
        if i + w < w * h {
            g.set_pairwise(
                i,
                1,
                e.smoothness * (-beta * diff(rgb[i], rgb[i + w])).exp(),
            );
        }
    }
    g.solve()
}
