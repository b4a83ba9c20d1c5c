//! The cell around the arm: its cameras and its operator (who sets scenes up and counts what
//! reached the bin). The scripted controller run reaches the cell only through [`Cell`], so the
//! same run drives the simulated world in this process ([`SimCell`]) or a plant process over
//! the link (`hil::cell::LinkCell`), where the controller holds no world of its own.

use std::sync::Arc;

use crate::config::Config;
use crate::control::Robot;
use crate::error::{Error, Result};
use crate::perception::camera::Camera;
use crate::perception::{images, raster};
use crate::plant::{BodyFrame, SimPlant};
use crate::rng::Seeds;
use crate::sim::scene::{self, Drop};
use crate::sim::{RemovalReason, ShapeSet, World};

/// A frame in flight: taken at the request tick on the loop's thread, developed into the
/// image anywhere (inline, or on the decision worker).
pub trait Develop: Send {
    fn develop(self) -> Result<raster::RgbdImage>;
}

/// What a controller run may ask of the cell.
pub trait Cell<R: Robot> {
    type Frame: Develop;
    /// Triggers the camera now (the request tick).
    fn capture(&mut self, robot: &R) -> Result<Self::Frame>;
    /// Objects on the table now.
    fn objects(&mut self, robot: &mut R) -> Result<usize>;
    /// Drops object `index` of the seeded control scene `scene` of `objects` test-set objects
    /// (the operator's hand; the arm holds meanwhile).
    fn drop_object(
        &mut self,
        robot: &mut R,
        scene: u64,
        index: usize,
        objects: usize,
    ) -> Result<()>;
    /// Clears the table (a new scene follows).
    fn clear(&mut self, robot: &mut R) -> Result<()>;
    /// Objects that reached the bin so far.
    fn binned(&mut self, robot: &mut R) -> Result<usize>;
    /// The simulated world, where the cell is in this process (for the viewer).
    fn world<'a>(&self, _robot: &'a R) -> Option<&'a World> {
        None
    }
    /// The body frames the plant recorded since the last call (for the viewer).
    fn take_frames(&mut self, _robot: &mut R) -> Vec<BodyFrame> {
        Vec::new()
    }
}

/// Camera `index`'s frame of the geometry captured at `tick`, as the sensor delivers it:
/// rendered, with the configured depth noise (seeded by the master seed, the tick and the
/// camera, so either process draws the same) and whole depth units.
pub fn camera_frame(
    camera: &Camera,
    index: usize,
    items: &[raster::Item],
    cfg: &Config,
    tick: u64,
) -> raster::RgbdImage {
    let mut img = raster::render(camera, items);
    if let Some(n) = camera.noise {
        let seeds = Seeds::new(cfg.seed)
            .child("cell_frame", tick)
            .child("camera", index as u64);
        n.apply(&mut img.depth, &mut seeds.stream("depth_noise"));
    }
    images::quantize_depth(&mut img.depth, cfg.perception.depth_unit_m);
    img
}

/// The operator's scene work on a world: the seeded control scenes, one object at a time.
#[derive(Default)]
pub struct SceneOps {
    /// The drops of the scene being set up: (scene, objects, drops).
    plan: Option<(u64, usize, Vec<Drop>)>,
}

impl SceneOps {
    /// Drops object `index` of control scene `scene` (`objects` test-set objects).
    pub fn drop_object(
        &mut self,
        world: &mut World,
        cfg: &Config,
        scene: u64,
        index: usize,
        objects: usize,
    ) -> Result<()> {
        if !matches!(&self.plan, Some((s, n, _)) if (*s, *n) == (scene, objects)) {
            let seeds = Seeds::new(cfg.seed).child("control_scene", scene);
            let drops = scene::plan_drops(ShapeSet::Test, objects, &seeds, cfg)?;
            self.plan = Some((scene, objects, drops));
        }
        let drops = &self.plan.as_ref().expect("planned above").2;
        let d = drops.get(index).ok_or_else(|| {
            Error::invalid(
                "cell drop",
                format!("object {index} of a {objects}-object scene"),
            )
        })?;
        scene::add_drop(world, d, cfg)?;
        Ok(())
    }
}

/// The cell of the simulated plant in this process, seen through its first camera.
pub struct SimCell {
    camera: Camera,
    cfg: Arc<Config>,
    ops: SceneOps,
}

impl SimCell {
    /// The cell seen by `camera` (the configuration's first).
    pub fn new(camera: Camera, cfg: &Config) -> Self {
        Self {
            camera,
            cfg: Arc::new(cfg.clone()),
            ops: SceneOps::default(),
        }
    }
}

/// The world's geometry at the request tick, rendered when developed.
pub struct SimFrame {
    items: Vec<raster::Item>,
    camera: Camera,
    cfg: Arc<Config>,
    tick: u64,
}

impl Develop for SimFrame {
    fn develop(self) -> Result<raster::RgbdImage> {
        Ok(camera_frame(
            &self.camera,
            0,
            &self.items,
            &self.cfg,
            self.tick,
        ))
    }
}

impl Cell<SimPlant> for SimCell {
    type Frame = SimFrame;

    fn capture(&mut self, robot: &SimPlant) -> Result<SimFrame> {
        Ok(SimFrame {
            items: raster::world_items(&robot.world)?,
            camera: self.camera,
            cfg: self.cfg.clone(),
            tick: robot.world.tick(),
        })
    }

    fn objects(&mut self, robot: &mut SimPlant) -> Result<usize> {
        Ok(robot.world.len())
    }

    fn drop_object(
        &mut self,
        robot: &mut SimPlant,
        scene: u64,
        index: usize,
        objects: usize,
    ) -> Result<()> {
        self.ops
            .drop_object(&mut robot.world, &self.cfg, scene, index, objects)
    }

    fn clear(&mut self, robot: &mut SimPlant) -> Result<()> {
        robot.world.clear(RemovalReason::SceneReset)
    }

    fn binned(&mut self, robot: &mut SimPlant) -> Result<usize> {
        Ok(robot.binned.len())
    }

    fn world<'a>(&self, robot: &'a SimPlant) -> Option<&'a World> {
        Some(&robot.world)
    }

    fn take_frames(&mut self, robot: &mut SimPlant) -> Vec<BodyFrame> {
        std::mem::take(&mut robot.frames)
    }
}
