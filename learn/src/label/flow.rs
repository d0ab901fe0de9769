//! Dense optical flow between two frames: pyramidal Lucas-Kanade, solved at every pixel with
//! box-filtered structure tensors, coarse to fine.
//!
//! Dense LK rather than Farnebäck: the per-pixel 2x2 solves need only box filters, a few
//! milliseconds at 320x240. Where a window sees no texture (a flat box face) the damped solve
//! keeps the flow the coarser level found, which saw the face's edges.

/// A grey image, row-major.
#[derive(Debug, Clone)]
pub struct Grey {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// Settings of [`flow`].
#[derive(Debug, Clone)]
pub struct FlowOptions {
    /// Pyramid levels at most (each halves the size; a level under 16 pixels a side is skipped).
    pub levels: usize,
    /// Half width of each of the two box passes of the LK window, pixels at each level.
    pub window_radius: usize,
    /// Gauss-Newton updates per level.
    pub iterations: usize,
    /// Damping of the 2x2 solve, grey levels squared per pixel: keeps textureless windows from
    /// amplifying noise.
    pub damping: f32,
}

impl Default for FlowOptions {
    fn default() -> Self {
        Self {
            levels: 5,
            window_radius: 2,
            iterations: 4,
            damping: 20.0,
        }
    }
}

impl Grey {
    /// Luma of interleaved RGB (0-255).
    pub fn from_rgb(width: usize, height: usize, rgb: &[[f32; 3]]) -> Self {
        let data = rgb
            .iter()
            .map(|c| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2])
            .collect();
        Self {
            width,
            height,
            data,
        }
    }

    fn half(&self) -> Self {
        let (w, h) = (self.width / 2, self.height / 2);
        let mut data = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = 2 * y * self.width + 2 * x;
                data[y * w + x] = 0.25
                    * (self.data[i]
                        + self.data[i + 1]
                        + self.data[i + self.width]
                        + self.data[i + self.width + 1]);
            }
        }
        Self {
            width: w,
            height: h,
            data,
        }
    }

    /// Bilinear sample at (x, y), clamped to the image.
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        sample(&self.data, self.width, self.height, x, y)
    }
}

/// Bilinear sample of a `width x height` grid at (x, y), clamped at the edges.
pub fn sample(data: &[f32], width: usize, height: usize, x: f32, y: f32) -> f32 {
    let x = x.clamp(0.0, (width - 1) as f32);
    let y = y.clamp(0.0, (height - 1) as f32);
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(width - 1), (y0 + 1).min(height - 1));
    let (tx, ty) = (x - x0 as f32, y - y0 as f32);
    let at = |xx: usize, yy: usize| data[yy * width + xx];
    let top = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
    let bottom = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
    top * (1.0 - ty) + bottom * ty
}

/// Mean over a `(2r+1)^2` window (clipped at the edges), by running sums along rows then columns.
fn box_mean(src: &[f32], width: usize, height: usize, r: usize) -> Vec<f32> {
    let pass = |src: &[f32], len: usize, count: usize, stride: usize, step: usize| {
        let mut out = vec![0.0f32; src.len()];
        for line in 0..count {
            let at = |k: usize| src[line * stride + k * step];
            let mut sum = 0.0f32;
            for k in 0..r.min(len) {
                sum += at(k);
            }
            for k in 0..len {
                if k + r < len {
                    sum += at(k + r);
                }
                if k > r {
                    sum -= at(k - r - 1);
                }
                let n = (k + r).min(len - 1) + 1 - k.saturating_sub(r);
                out[line * stride + k * step] = sum / n as f32;
            }
        }
        out
    };
    let rows = pass(src, width, height, width, 1);
    pass(&rows, height, width, 1, width)
}

/// The LK window: a box mean twice over, i.e. a triangle of half width `2 r`. Every pixel's
/// update uses its neighbours' residuals at their own flows, so the iteration is a filter on the
/// flow error; a box's negative frequency lobes would grow that error, a triangle's spectrum
/// (sinc squared) is non-negative and only shrinks it.
fn window(src: &[f32], width: usize, height: usize, r: usize) -> Vec<f32> {
    box_mean(&box_mean(src, width, height, r), width, height, r)
}

/// The flow `(u, v)` per pixel of `to` such that `to(x) ~ from(x + (u, v))`, pixels.
pub fn flow(to: &Grey, from: &Grey, o: &FlowOptions) -> (Vec<f32>, Vec<f32>) {
    let mut pyramid = vec![(to.clone(), from.clone())];
    while pyramid.len() < o.levels.max(1) {
        let (a, b) = &pyramid[pyramid.len() - 1];
        if a.width / 2 < 16 || a.height / 2 < 16 {
            break;
        }
        let next = (a.half(), b.half());
        pyramid.push(next);
    }
    let (mut u, mut v) = (Vec::new(), Vec::new());
    let mut prev_w = 0;
    for (level, (a, b)) in pyramid.iter().enumerate().rev() {
        let (w, h) = (a.width, a.height);
        // The coarser level's flow, doubled, at this level's pixels.
        let (mut fu, mut fv) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
        if level + 1 < pyramid.len() {
            let ph = u.len() / prev_w;
            for y in 0..h {
                for x in 0..w {
                    let (sx, sy) = ((x as f32 - 0.5) / 2.0, (y as f32 - 0.5) / 2.0);
                    fu[y * w + x] = 2.0 * sample(&u, prev_w, ph, sx, sy);
                    fv[y * w + x] = 2.0 * sample(&v, prev_w, ph, sx, sy);
                }
            }
        }
        let mut ix = vec![0.0f32; w * h];
        let mut iy = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let at = |xx: usize, yy: usize| a.data[yy * w + xx];
                ix[y * w + x] = 0.5 * (at((x + 1).min(w - 1), y) - at(x.saturating_sub(1), y));
                iy[y * w + x] = 0.5 * (at(x, (y + 1).min(h - 1)) - at(x, y.saturating_sub(1)));
            }
        }
        let r = o.window_radius;
        let prod = |p: &[f32], q: &[f32]| p.iter().zip(q).map(|(a, b)| a * b).collect::<Vec<_>>();
        let gxx = window(&prod(&ix, &ix), w, h, r);
        let gxy = window(&prod(&ix, &iy), w, h, r);
        let gyy = window(&prod(&iy, &iy), w, h, r);
        for _ in 0..o.iterations {
            let mut it = vec![0.0f32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    it[i] = b.sample(x as f32 + fu[i], y as f32 + fv[i]) - a.data[i];
                }
            }
            let bx = window(&prod(&ix, &it), w, h, r);
            let by = window(&prod(&iy, &it), w, h, r);
            for i in 0..w * h {
                let (a11, a12, a22) = (gxx[i] + o.damping, gxy[i], gyy[i] + o.damping);
                let det = a11 * a22 - a12 * a12;
                fu[i] -= (a22 * bx[i] - a12 * by[i]) / det;
                fv[i] -= (a11 * by[i] - a12 * bx[i]) / det;
            }
        }
        u = fu;
        v = fv;
        prev_w = w;
    }
    (u, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured image, shifted by (dx, dy) pixels.
    fn pattern(w: usize, h: usize, dx: f32, dy: f32) -> Grey {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 - dx, (i / w) as f32 - dy);
                128.0 + 60.0 * (x * 0.21).sin() * (y * 0.17).cos() + 40.0 * ((x + y) * 0.05).sin()
            })
            .collect();
        Grey {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn a_shift_of_several_pixels_is_recovered_to_a_tenth_of_a_pixel() {
        let (w, h) = (120, 90);
        let from = pattern(w, h, 0.0, 0.0);
        let to = pattern(w, h, 6.5, -3.0);
        let (u, v) = flow(&to, &from, &FlowOptions::default());
        // Away from the borders, where the shifted pattern has no source.
        let (mut eu, mut ev, mut n) = (0.0, 0.0, 0.0);
        for y in 15..h - 15 {
            for x in 15..w - 15 {
                eu += (u[y * w + x] + 6.5).abs();
                ev += (v[y * w + x] - 3.0).abs();
                n += 1.0;
            }
        }
        assert!(
            eu / n < 0.1 && ev / n < 0.1,
            "mean error {} {}",
            eu / n,
            ev / n
        );
    }
}
