//! Software rendering of the two camera views and the agent view's label image into caller buffers.

pub mod camera;
pub mod raster;
pub mod scene;

use crate::WorldError;
use crate::objects::ObjectState;
use crate::tool::ToolPose;
use camera::Camera;
use raster::{Labels, Raster, Rgb, Target};
use scene::{FLOOR_RGB, Scene};

/// The renderer's own scratch: the depth buffer and the polygon list, reused every frame.
#[derive(Debug)]
pub struct Renderer {
    width_px: u32,
    height_px: u32,
    depth: Vec<f32>,
    /// One row of floor colour, copied into each row of an RGB view to clear it.
    floor_row: Vec<u8>,
    scene: Scene,
}

impl Renderer {
    pub fn new(width_px: u32, height_px: u32) -> Self {
        let pixels = width_px as usize * height_px as usize;
        Renderer {
            width_px,
            height_px,
            depth: vec![0.0; pixels],
            floor_row: FLOOR_RGB.repeat(width_px as usize),
            scene: Scene::default(),
        }
    }

    /// Draws the scene through `camera` into `rgb` (RGB8, row-major, no padding).
    pub fn rgb(
        &mut self,
        camera: &Camera,
        objects: &[ObjectState],
        tool: &ToolPose,
        rgb: &mut [u8],
    ) -> Result<(), WorldError> {
        self.check("RGB view", rgb.len(), self.depth.len() * 3)?;
        for row in rgb.chunks_exact_mut(self.floor_row.len()) {
            row.copy_from_slice(&self.floor_row);
        }
        self.draw(camera, objects, tool, Rgb(rgb), |face| face.rgb);
        Ok(())
    }

    /// Draws each pixel's object label (0 background) through `camera` into `labels`.
    pub fn labels(
        &mut self,
        camera: &Camera,
        objects: &[ObjectState],
        tool: &ToolPose,
        labels: &mut [u8],
    ) -> Result<(), WorldError> {
        self.check("label image", labels.len(), self.depth.len())?;
        labels.fill(0);
        self.draw(camera, objects, tool, Labels(labels), |face| face.label);
        Ok(())
    }

    fn draw<T: Target>(
        &mut self,
        camera: &Camera,
        objects: &[ObjectState],
        tool: &ToolPose,
        target: T,
        paint: impl Fn(&scene::Face) -> T::Paint,
    ) {
        self.scene.build(objects, tool);
        let (w, h) = (self.width_px as usize, self.height_px as usize);
        let mut raster = Raster::new(target, &mut self.depth, camera, w, h);
        for (face, points) in self.scene.faces() {
            raster.polygon(points, face.normal, paint(face));
        }
    }

    fn check(&self, what: &'static str, got: usize, expected: usize) -> Result<(), WorldError> {
        if got == expected {
            return Ok(());
        }
        Err(WorldError::BufferSize {
            what,
            expected,
            got,
            width_px: self.width_px,
            height_px: self.height_px,
        })
    }
}
