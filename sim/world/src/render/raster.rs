//! A small z-buffered scanline rasteriser of flat convex polygons, writing into a caller's image.
//!
//! Depth is the inverse camera depth, which is affine in screen space, so it is interpolated
//! exactly by plane gradients. Pixel centres sit at half-integers; a pixel belongs to a triangle when
//! its centre is inside, ties going to the top-left, and each edge's crossing of a row is computed
//! from its endpoints in one canonical order, so triangles sharing an edge leave neither gaps nor
//! overlaps.

use glam::Vec3;

use super::camera::{Camera, NEAR_M};

/// Most vertices a polygon may have after near-plane clipping (an n-gon gains at most one).
const MAX_POLYGON_VERTICES: usize = 24;

/// Where rasterised pixels go: an RGB8 image or a label image, addressed by `y * width + x`.
pub trait Target {
    type Paint: Copy;
    /// Paints the run of pixels from `start` whose inverse depth, `w0` stepping by `dwdx` per
    /// pixel, is nearer than `depth` (the run's depth values), and records the new depth.
    fn span(&mut self, start: usize, depth: &mut [f32], w0: f32, dwdx: f32, paint: Self::Paint);
}

/// The depth-tested inner loop shared by the targets: one pixel of `pixels` per depth value.
#[inline(always)]
fn depth_tested<P>(
    pixels: impl Iterator<Item = P>,
    depth: &mut [f32],
    w0: f32,
    dwdx: f32,
    mut write: impl FnMut(P),
) {
    let mut w = w0;
    for (pixel, d) in pixels.zip(depth) {
        if w > *d {
            *d = w;
            write(pixel);
        }
        w += dwdx;
    }
}

/// An RGB8 image, three bytes a pixel.
pub struct Rgb<'a>(pub &'a mut [u8]);

impl Target for Rgb<'_> {
    type Paint = [u8; 3];

    #[inline(always)]
    fn span(&mut self, start: usize, depth: &mut [f32], w0: f32, dwdx: f32, paint: [u8; 3]) {
        let run = &mut self.0[3 * start..3 * (start + depth.len())];
        depth_tested(run.chunks_exact_mut(3), depth, w0, dwdx, |p| {
            p.copy_from_slice(&paint)
        });
    }
}

/// A label image, one byte a pixel.
pub struct Labels<'a>(pub &'a mut [u8]);

impl Target for Labels<'_> {
    type Paint = u8;

    #[inline(always)]
    fn span(&mut self, start: usize, depth: &mut [f32], w0: f32, dwdx: f32, paint: u8) {
        let run = &mut self.0[start..start + depth.len()];
        depth_tested(run.iter_mut(), depth, w0, dwdx, |p| *p = paint);
    }
}

/// One pass over an image: the target, its depth buffer and the camera it is seen through.
pub struct Raster<'a, T: Target> {
    pub target: T,
    /// Inverse depth per pixel; larger is nearer, 0 is nothing drawn yet.
    depth: &'a mut [f32],
    camera: &'a Camera,
    width_px: usize,
    height_px: usize,
}

impl<'a, T: Target> Raster<'a, T> {
    /// Starts a pass; `depth` must hold `width_px * height_px` values and is cleared here.
    pub fn new(
        target: T,
        depth: &'a mut [f32],
        camera: &'a Camera,
        width_px: usize,
        height_px: usize,
    ) -> Self {
        depth.fill(0.0);
        Raster {
            target,
            depth,
            camera,
            width_px,
            height_px,
        }
    }

    /// Draws a flat convex polygon given in base-frame points, skipping it when seen from behind
    /// (`normal` points out of its front).
    pub fn polygon(&mut self, points_m: &[Vec3], normal: Vec3, paint: T::Paint) {
        if points_m.len() < 3 || normal.dot(self.camera.eye_m - points_m[0]) <= 0.0 {
            return;
        }
        let mut clipped = [Vec3::ZERO; MAX_POLYGON_VERTICES];
        let n = clip_near(
            points_m.iter().map(|&p| self.camera.to_camera(p)),
            &mut clipped,
        );
        if n < 3 {
            return;
        }
        let mut screen = [Vec3::ZERO; MAX_POLYGON_VERTICES];
        for (s, &c) in screen.iter_mut().zip(&clipped[..n]) {
            *s = self.camera.project(c);
        }
        for i in 1..n - 1 {
            self.triangle(screen[0], screen[i], screen[i + 1], paint);
        }
    }

    /// Fills a triangle of screen points (x, y in pixels, z the inverse depth).
    fn triangle(&mut self, a: Vec3, b: Vec3, c: Vec3, paint: T::Paint) {
        let mut v = [a, b, c];
        v.sort_unstable_by(|p, q| p.y.total_cmp(&q.y).then(p.x.total_cmp(&q.x)));
        let [p0, p1, p2] = v;
        let (dx1, dy1, dw1) = (p1.x - p0.x, p1.y - p0.y, p1.z - p0.z);
        let (dx2, dy2, dw2) = (p2.x - p0.x, p2.y - p0.y, p2.z - p0.z);
        let det = dx1 * dy2 - dx2 * dy1;
        if det.abs() < 1e-6 {
            return;
        }
        let dwdx = (dw1 * dy2 - dw2 * dy1) / det;
        let dwdy = (dx1 * dw2 - dx2 * dw1) / det;
        let row_start = first_centre(p0.y).max(0);
        let row_end = first_centre(p2.y).min(self.height_px as i64);
        for y in row_start..row_end {
            let yc = y as f32 + 0.5;
            let long = edge_x(p0, p2, yc);
            let short = if yc < p1.y {
                edge_x(p0, p1, yc)
            } else {
                edge_x(p1, p2, yc)
            };
            let (left, right) = if long < short {
                (long, short)
            } else {
                (short, long)
            };
            let x_start = first_centre(left).max(0);
            let x_end = first_centre(right).min(self.width_px as i64);
            if x_start >= x_end {
                continue;
            }
            let start = y as usize * self.width_px + x_start as usize;
            let end = start + (x_end - x_start) as usize;
            let w0 = p0.z + dwdx * (x_start as f32 + 0.5 - p0.x) + dwdy * (yc - p0.y);
            self.target
                .span(start, &mut self.depth[start..end], w0, dwdx, paint);
        }
    }
}

/// The first pixel index whose centre is at or past `coord`.
#[inline(always)]
fn first_centre(coord: f32) -> i64 {
    (coord - 0.5).ceil() as i64
}

/// Where the edge from `top` to `bottom` (top.y <= bottom.y) crosses the row at `yc`.
#[inline(always)]
fn edge_x(top: Vec3, bottom: Vec3, yc: f32) -> f32 {
    let dy = bottom.y - top.y;
    if dy <= 0.0 {
        top.x.min(bottom.x)
    } else {
        top.x + (yc - top.y) * (bottom.x - top.x) / dy
    }
}

/// Clips a convex polygon of camera-frame points to z >= NEAR_M; returns how many points it wrote.
fn clip_near(
    points: impl Iterator<Item = Vec3> + Clone,
    out: &mut [Vec3; MAX_POLYGON_VERTICES],
) -> usize {
    let mut n = 0;
    let mut push = |p: Vec3| {
        if n < MAX_POLYGON_VERTICES {
            out[n] = p;
            n += 1;
        }
    };
    let Some(last) = points.clone().last() else {
        return 0;
    };
    let mut prev = last;
    for cur in points {
        let (prev_in, cur_in) = (prev.z >= NEAR_M, cur.z >= NEAR_M);
        if prev_in != cur_in {
            let t = (NEAR_M - prev.z) / (cur.z - prev.z);
            push(prev + (cur - prev) * t);
        }
        if cur_in {
            push(cur);
        }
        prev = cur;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 64;
    const H: usize = 48;

    /// A camera straight above the origin looking down, so z = 0 is a flat image plane.
    fn top_down() -> Camera {
        Camera::look_at(
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::ZERO,
            Vec3::NEG_Y,
            1.0,
            W as u32,
            H as u32,
        )
    }

    fn square(half_m: f32, z_m: f32) -> [Vec3; 4] {
        [
            Vec3::new(-half_m, -half_m, z_m),
            Vec3::new(half_m, -half_m, z_m),
            Vec3::new(half_m, half_m, z_m),
            Vec3::new(-half_m, half_m, z_m),
        ]
    }

    #[test]
    fn shared_edges_leave_no_gap_and_no_overlap() {
        // Count writes per pixel: a quad split into two triangles must write each covered pixel once.
        struct Count<'a>(&'a mut [u8]);
        impl Target for Count<'_> {
            type Paint = ();
            fn span(&mut self, start: usize, depth: &mut [f32], w0: f32, dwdx: f32, _: ()) {
                let run = &mut self.0[start..start + depth.len()];
                depth_tested(run.iter_mut(), depth, w0, dwdx, |c| *c += 1);
            }
        }
        let cam = top_down();
        let mut counts = vec![0u8; W * H];
        let mut depth = vec![0.0; W * H];
        let mut raster = Raster::new(Count(&mut counts), &mut depth, &cam, W, H);
        // A skewed quad, so the diagonal is not axis aligned.
        let quad = [
            Vec3::new(-0.3, -0.2, 0.0),
            Vec3::new(0.25, -0.3, 0.0),
            Vec3::new(0.3, 0.25, 0.0),
            Vec3::new(-0.2, 0.3, 0.0),
        ];
        raster.polygon(&quad, Vec3::Z, ());
        assert!(counts.iter().all(|&c| c <= 1), "a pixel was written twice");
        let covered = counts.iter().filter(|&&c| c == 1).count();
        assert!(covered > 300, "only {covered} pixels covered");
        // Inside the quad every row is one contiguous run.
        for row in counts.chunks(W) {
            let first = row.iter().position(|&c| c == 1);
            let last = row.iter().rposition(|&c| c == 1);
            if let (Some(f), Some(l)) = (first, last) {
                assert!(row[f..=l].iter().all(|&c| c == 1), "gap in row {row:?}");
            }
        }
    }

    #[test]
    fn nearer_polygons_win_whatever_the_order() {
        let cam = top_down();
        for near_first in [true, false] {
            let mut image = vec![0u8; W * H];
            let mut depth = vec![0.0; W * H];
            let mut raster = Raster::new(Labels(&mut image), &mut depth, &cam, W, H);
            let (far, near) = (square(0.3, 0.0), square(0.1, 0.1));
            if near_first {
                raster.polygon(&near, Vec3::Z, 2);
                raster.polygon(&far, Vec3::Z, 1);
            } else {
                raster.polygon(&far, Vec3::Z, 1);
                raster.polygon(&near, Vec3::Z, 2);
            }
            assert_eq!(image[(H / 2) * W + W / 2], 2);
            assert_eq!(image[(H / 2) * W + W / 2 + 10], 1);
        }
    }

    #[test]
    fn back_faces_are_skipped_and_polygons_behind_the_camera_clipped() {
        let cam = top_down();
        let mut image = vec![0u8; W * H];
        let mut depth = vec![0.0; W * H];
        let mut raster = Raster::new(Labels(&mut image), &mut depth, &cam, W, H);
        raster.polygon(&square(0.3, 0.0), Vec3::NEG_Z, 1);
        raster.polygon(&square(0.3, 2.0), Vec3::Z, 1);
        assert!(image.iter().all(|&l| l == 0));
        let mut raster = Raster::new(Labels(&mut image), &mut depth, &cam, W, H);
        // A wall through the camera plane is clipped, not smeared across the image.
        let wall = [
            Vec3::new(0.05, -0.1, -0.5),
            Vec3::new(0.05, 0.1, -0.5),
            Vec3::new(0.05, 0.1, 1.5),
            Vec3::new(0.05, -0.1, 1.5),
        ];
        raster.polygon(&wall, Vec3::NEG_X, 3);
        // Its part in front of the camera lies right of the centre; the part behind would
        // project, mirrored, to the left.
        let columns: Vec<usize> = (0..W * H)
            .filter(|&i| image[i] == 3)
            .map(|i| i % W)
            .collect();
        assert!(!columns.is_empty());
        assert!(
            columns.iter().all(|&x| x >= W / 2),
            "wall drawn left of centre"
        );
    }
}
