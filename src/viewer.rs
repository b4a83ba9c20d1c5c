//! The viewer log (`--rerun FILE.rrd` on `eval`, `demo`, `control` and `train`): a recording
//! for the rerun viewer with the bodies and the arm over simulated time, the camera images
//! with their calibration, the fused cloud, the heightmaps, the grasp candidates coloured by
//! score, the push Q map, the chosen action and its outcome at every step.
//!
//! The rerun SDK is behind the cargo feature `rerun` (it pulls some 400 crates); a build
//! without it accepts `--rerun` and says how to get it. Timelines: `sim_time` (simulated
//! seconds since the scene was built) and `step` (decisions since then). Entity paths start
//! with a scope (`trial_00003`, `scene_00012`, `control`) so parallel trials share one file.
//! Logging reads the world and the decision; it never changes them, so a run's records are the
//! same with and without a viewer.

use std::path::Path;

use crate::config::Config;
use crate::error::Result;
use crate::outcome::StepOutcome;
use crate::perception::{self, camera::Camera};
use crate::plant::BodyFrame;
use crate::policy::QValues;
use crate::policy::{Decision, Observation};
use crate::sim::World;

/// Every how many ticks the bodies are recorded (25 frames per simulated second at 1 kHz).
pub const BODY_FRAME_TICKS: u64 = 40;

/// The rerun viewer version that opens the files this build writes.
pub const RERUN_VERSION: &str = "0.36";

/// A recording being written, seen through one scope.
#[derive(Clone)]
pub struct Viewer {
    #[cfg(feature = "rerun")]
    rec: rerun::RecordingStream,
    prefix: String,
    scene: imp::SceneState,
}

impl std::fmt::Debug for Viewer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Viewer({})", self.prefix)
    }
}

/// What a step's logging needs besides the decision.
pub struct StepView<'a> {
    pub step: usize,
    /// The tick the sensors were read at.
    pub tick: u64,
    /// The cameras' frames and clouds at that tick.
    pub cameras: &'a perception::Observation,
    pub obs: &'a Observation,
    pub decision: &'a Decision,
    pub q: Option<&'a QValues>,
}

impl Viewer {
    /// Starts a recording into `path` (`app` names it in the viewer); without the `rerun`
    /// feature, an error naming it.
    pub fn create(path: &Path, app: &str) -> Result<Self> {
        imp::create(path, app)
    }

    /// The same recording under another scope (`trial_00003`), with nothing of a scene yet.
    pub fn scoped(&self, prefix: &str) -> Self {
        let mut v = self.clone();
        v.prefix = prefix.into();
        v.scene = Default::default();
        v
    }

    /// A new scene: the table, the robot's shapes, the cameras and every object's mesh, at
    /// `tick` (the scene's time zero).
    pub fn scene(
        &mut self,
        world: &World,
        cfg: &Config,
        cameras: &[Camera],
        tick: u64,
    ) -> Result<()> {
        imp::scene(self, world, cfg, cameras, tick).map_err(imp::err)
    }

    /// The bodies at the recorded ticks; objects no longer present are cleared.
    pub fn bodies(&mut self, frames: &[BodyFrame]) -> Result<()> {
        imp::bodies(self, frames).map_err(imp::err)
    }

    /// A decision: the cameras, the cloud, the heightmaps, the candidates by score, the push Q
    /// map and the chosen action.
    pub fn decision(&mut self, s: &StepView<'_>) -> Result<()> {
        imp::decision(self, s).map_err(imp::err)
    }

    /// The cameras' frames, their clouds fused, at `tick` (a decision without an observation
    /// of the learned policies' kind: the scripted controller's).
    pub fn cameras(
        &mut self,
        step: usize,
        tick: u64,
        view: &perception::Observation,
    ) -> Result<()> {
        imp::cameras(self, step, tick, view).map_err(imp::err)
    }

    /// A line of the step log.
    pub fn note(&mut self, step: usize, tick: u64, text: &str) -> Result<()> {
        imp::note(self, step, tick, text).map_err(imp::err)
    }

    /// What the step did, at `tick` (its end).
    pub fn outcome(&mut self, step: usize, tick: u64, out: &StepOutcome) -> Result<()> {
        imp::outcome(self, step, tick, out).map_err(imp::err)
    }

    /// Writes what is buffered to the file.
    pub fn flush(&self) -> Result<()> {
        imp::flush(self).map_err(imp::err)
    }
}

/// The default build: no viewer can be created, so the logging calls below are never reached.
#[cfg(not(feature = "rerun"))]
mod imp {
    use super::{StepView, Viewer};
    use crate::config::Config;
    use crate::error::{Error, Result};
    use crate::outcome::StepOutcome;
    use crate::perception::{camera::Camera, Observation};
    use crate::plant::BodyFrame;
    use crate::sim::World;
    use std::path::Path;

    /// Nothing of a scene is kept without the SDK.
    #[derive(Clone, Debug, Default)]
    pub struct SceneState;

    pub fn err(e: Error) -> Error {
        e
    }

    pub fn create(path: &Path, _app: &str) -> Result<Viewer> {
        Err(Error::invalid(
            format!("--rerun {}", path.display()),
            "this build has no viewer log: build with `cargo build --release --features rerun`",
        ))
    }

    pub fn scene(_: &mut Viewer, _: &World, _: &Config, _: &[Camera], _: u64) -> Result<()> {
        Ok(())
    }

    pub fn bodies(_: &mut Viewer, _: &[BodyFrame]) -> Result<()> {
        Ok(())
    }

    pub fn decision(_: &mut Viewer, _: &StepView<'_>) -> Result<()> {
        Ok(())
    }

    pub fn cameras(_: &mut Viewer, _: usize, _: u64, _: &Observation) -> Result<()> {
        Ok(())
    }

    pub fn note(_: &mut Viewer, _: usize, _: u64, _: &str) -> Result<()> {
        Ok(())
    }

    pub fn outcome(_: &mut Viewer, _: usize, _: u64, _: &StepOutcome) -> Result<()> {
        Ok(())
    }

    pub fn flush(_: &Viewer) -> Result<()> {
        Ok(())
    }
}

#[cfg(feature = "rerun")]
mod imp {
    use std::collections::BTreeMap;

    use nalgebra::Isometry3;

    use super::{StepView, Viewer};
    use crate::config::Config;
    use crate::error::Error;
    use crate::eval::images::{describe, push_map_image};
    use crate::grasp::overlay::viridis;
    use crate::outcome::StepOutcome;
    use crate::perception::camera::Camera;
    use crate::perception::Observation;
    use crate::plant::BodyFrame;
    use crate::policy::Action;
    use crate::sim::{ObjectId, World};

    type R<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

    pub fn err(e: impl std::fmt::Display) -> Error {
        Error::invalid("viewer log", e.to_string())
    }

    pub fn create(path: &std::path::Path, app: &str) -> crate::error::Result<Viewer> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let rec = rerun::RecordingStreamBuilder::new("pushgrasp")
            .recording_name(format!("pushgrasp {app}"))
            .save(path)
            .map_err(|e| Error::invalid(format!("--rerun {}", path.display()), e.to_string()))?;
        Ok(Viewer {
            rec,
            prefix: "run".into(),
            scene: SceneState::default(),
        })
    }

    pub fn flush(v: &Viewer) -> R<()> {
        Ok(v.rec.flush_blocking()?)
    }

    /// What the scope knows of its scene: time zero, the simulator's step, the objects shown.
    #[derive(Clone, Debug, Default)]
    pub struct SceneState {
        tick0: u64,
        dt: f64,
        strokes: crate::control::params::Strokes,
        objects: BTreeMap<ObjectId, String>,
        links: usize,
    }

    fn transform(p: &Isometry3<f64>) -> rerun::Transform3D {
        let t = p.translation.vector;
        let q = p.rotation.coords; // x, y, z, w
        rerun::Transform3D::from_translation_rotation(
            [t.x as f32, t.y as f32, t.z as f32],
            rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
        )
    }

    fn mesh(m: &crate::sim::mesh::Mesh, color: [f32; 3]) -> rerun::Mesh3D {
        let c = color.map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8);
        rerun::Mesh3D::new(
            m.vertices
                .iter()
                .map(|v| [v[0] as f32, v[1] as f32, v[2] as f32]),
        )
        .with_triangle_indices(m.triangles.iter().copied())
        .with_albedo_factor(rerun::Rgba32::from_rgb(c[0], c[1], c[2]))
    }

    impl Viewer {
        fn path(&self, rest: &str) -> String {
            format!("{}/{rest}", self.prefix)
        }

        fn at(&self, tick: u64, step: Option<usize>) {
            let s = &self.scene;
            let secs = tick.saturating_sub(s.tick0) as f64 * s.dt;
            self.rec.set_duration_secs("sim_time", secs);
            if let Some(k) = step {
                self.rec.set_time_sequence("step", k as i64);
            }
        }
    }

    pub fn scene(
        v: &mut Viewer,
        world: &World,
        cfg: &Config,
        cameras: &[Camera],
        tick: u64,
    ) -> R<()> {
        // Whatever an earlier scene of this scope showed goes.
        v.rec.log(v.path("world"), &rerun::Clear::recursive())?;
        v.scene = SceneState {
            tick0: tick,
            dt: cfg.sim.dt_s,
            strokes: cfg.control.strokes(&cfg.workspace),
            objects: BTreeMap::new(),
            links: 0,
        };
        v.at(tick, Some(0));
        v.rec
            .log_static(v.path("world"), &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        for it in crate::perception::raster::world_items(world)?
            .iter()
            .take(1)
        {
            v.rec
                .log(v.path("world/table"), &mesh(&it.mesh, it.color))?;
        }
        if let Some(body) = world.robot_body() {
            let grey = [0.55, 0.55, 0.6];
            for (k, (at, shape)) in body.base_shapes.iter().enumerate() {
                let p = v.path(&format!("world/robot/base/shape_{k}"));
                v.rec.log(p.clone(), &transform(&(body.base * at)))?;
                v.rec
                    .log(p, &mesh(&crate::sim::robot::shape_mesh(shape), grey))?;
            }
            for (i, link) in body.links.iter().enumerate() {
                for (k, (at, shape)) in link.shapes.iter().enumerate() {
                    let p = v.path(&format!("world/robot/link_{i:02}/shape_{k}"));
                    v.rec.log(p.clone(), &transform(at))?;
                    v.rec
                        .log(p, &mesh(&crate::sim::robot::shape_mesh(shape), grey))?;
                }
            }
            v.scene.links = body.links.len();
        }
        for (i, cam) in cameras.iter().enumerate() {
            let k = &cam.intrinsics;
            let p = v.path(&format!("world/camera_{i}"));
            v.rec.log(p.clone(), &transform(&cam.pose))?;
            v.rec.log(
                p,
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [k.fx as f32, k.fy as f32],
                    [k.width as f32, k.height as f32],
                )
                .with_principal_point([k.cx as f32, k.cy as f32]),
            )?;
        }
        for (id, o) in world.objects() {
            let p = v.path(&format!("world/objects/{:03}_{}", id.0, o.model.name));
            v.rec
                .log(p.clone(), &mesh(&o.model.render_mesh(), o.color))?;
            v.rec.log(p.clone(), &transform(&world.pose(id)?))?;
            v.scene.objects.insert(id, p);
        }
        Ok(())
    }

    pub fn bodies(v: &mut Viewer, frames: &[BodyFrame]) -> R<()> {
        for f in frames {
            v.at(f.tick, None);
            for (i, p) in f.links.iter().enumerate().take(v.scene.links) {
                v.rec
                    .log(v.path(&format!("world/robot/link_{i:02}")), &transform(p))?;
            }
            let mut gone: Vec<ObjectId> = v.scene.objects.keys().copied().collect();
            for (id, p) in &f.objects {
                gone.retain(|g| g != id);
                if let Some(path) = v.scene.objects.get(id) {
                    v.rec.log(path.clone(), &transform(p))?;
                }
            }
            for id in gone {
                if let Some(path) = v.scene.objects.remove(&id) {
                    v.rec.log(path, &rerun::Clear::recursive())?;
                }
            }
        }
        Ok(())
    }

    fn png(img: &image::RgbImage) -> R<rerun::EncodedImage> {
        let mut bytes = Vec::new();
        img.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )?;
        Ok(rerun::EncodedImage::from_file_contents(bytes))
    }

    fn depth_mm(depth: &[f32], w: usize, h: usize) -> rerun::DepthImage {
        let mut bytes = Vec::with_capacity(depth.len() * 2);
        for d in depth {
            let mm = if d.is_finite() && *d > 0.0 {
                (d * 1000.0).round().min(65535.0) as u16
            } else {
                0
            };
            bytes.extend_from_slice(&mm.to_le_bytes());
        }
        rerun::DepthImage::from_gray16(bytes, [w as u32, h as u32]).with_meter(1000.0)
    }

    pub fn cameras(v: &mut Viewer, step: usize, tick: u64, view: &Observation) -> R<()> {
        v.at(tick, Some(step));
        for (i, img) in view.images.iter().enumerate() {
            let rgb = image::RgbImage::from_fn(img.width as u32, img.height as u32, |x, y| {
                image::Rgb(img.rgb[y as usize * img.width + x as usize])
            });
            let p = format!("world/camera_{i}");
            v.rec.log(v.path(&format!("{p}/rgb")), &png(&rgb)?)?;
            v.rec.log(
                v.path(&format!("{p}/depth")),
                &depth_mm(&img.depth, img.width, img.height),
            )?;
        }
        let cloud = &view.cloud;
        let pts = cloud.points.iter().filter(|p| p[0].is_finite());
        let mut points = rerun::Points3D::new(pts).with_radii([0.0015]);
        if cloud.colors.len() == cloud.points.len() {
            points = points.with_colors(
                cloud
                    .points
                    .iter()
                    .zip(&cloud.colors)
                    .filter(|(p, _)| p[0].is_finite())
                    .map(|(_, c)| rerun::Color::from_rgb(c[0], c[1], c[2])),
            );
        }
        v.rec.log(v.path("world/cloud"), &points)?;
        Ok(())
    }

    pub fn note(v: &mut Viewer, step: usize, tick: u64, text: &str) -> R<()> {
        v.at(tick, Some(step));
        v.rec.log(v.path("log"), &rerun::TextLog::new(text))?;
        Ok(())
    }

    pub fn decision(v: &mut Viewer, s: &StepView<'_>) -> R<()> {
        cameras(v, s.step, s.tick, s.cameras)?;
        let h = &s.obs.heightmap;
        let color = image::RgbImage::from_fn(h.cols as u32, h.rows as u32, |x, y| {
            image::Rgb(h.colors[y as usize * h.cols + x as usize])
        });
        v.rec.log(v.path("heightmap/color"), &png(&color)?)?;
        v.rec.log(
            v.path("heightmap/depth"),
            &depth_mm(&h.heights, h.cols, h.rows),
        )?;
        // The candidates by score: the best 100, approach and closing drawn.
        let scores: Vec<f64> = match s.q {
            Some(q) if q.grasp.len() == s.obs.candidates.len() => {
                q.grasp.iter().map(|v| *v as f64).collect()
            }
            _ => s.obs.candidates.iter().map(|g| g.quality).collect(),
        };
        let mut order: Vec<usize> = (0..scores.len()).collect();
        order.sort_by(|a, b| scores[*b].total_cmp(&scores[*a]));
        order.truncate(100);
        let (lo, hi) = order
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                (a.min(scores[i]), b.max(scores[i]))
            });
        let span = if hi > lo { hi - lo } else { 1.0 };
        let hand = |i: usize| {
            let g = &s.obs.candidates[i];
            let c = g.pose.translation.vector;
            let (a, w) = (g.approach(), g.closing() * (g.width / 2.0 + 0.01));
            let f = |p: nalgebra::Vector3<f64>| [p.x as f32, p.y as f32, p.z as f32];
            // Fingers: back along the approach from each side, joined behind the object.
            [
                vec![f(c - w), f(c - w - a * 0.04), f(c + w - a * 0.04), f(c + w)],
                vec![f(c - a * 0.04), f(c - a * 0.10)],
            ]
        };
        let mut strips = Vec::new();
        let mut colors = Vec::new();
        for &i in &order {
            let c = viridis((scores[i] - lo) / span);
            for st in hand(i) {
                strips.push(st);
                colors.push(rerun::Color::from_rgb(c.0, c.1, c.2));
            }
        }
        v.rec.log(
            v.path("world/candidates"),
            &rerun::LineStrips3D::new(strips)
                .with_colors(colors)
                .with_radii([0.0008]),
        )?;
        // The chosen action.
        let chosen = v.path("world/chosen");
        let text = describe(&s.decision.action, s.decision.score);
        match &s.decision.action {
            Action::Grasp { candidate } if *candidate < s.obs.candidates.len() => {
                v.rec.log(
                    chosen,
                    &rerun::LineStrips3D::new(hand(*candidate))
                        .with_colors([rerun::Color::from_rgb(230, 30, 30)])
                        .with_radii([0.003])
                        .with_labels([text.clone()]),
                )?;
            }
            Action::Push { pixel, rotation } | Action::GraspTopDown { pixel, rotation } => {
                let [x, y] = h.world_of(pixel.0, pixel.1);
                let th = std::f64::consts::TAU * *rotation as f64 / s.obs.rotations.max(1) as f64;
                let z = h.heights[pixel.0 * h.cols + pixel.1].max(0.0) as f64 + 0.01;
                let len = if matches!(s.decision.action, Action::Push { .. }) {
                    v.scene.strokes.length(x, y, th)
                } else {
                    0.04
                };
                v.rec.log(
                    chosen,
                    &rerun::Arrows3D::from_vectors([[
                        (th.cos() * len) as f32,
                        (th.sin() * len) as f32,
                        0.0,
                    ]])
                    .with_origins([[x as f32, y as f32, z as f32]])
                    .with_colors([rerun::Color::from_rgb(230, 30, 30)])
                    .with_radii([0.003])
                    .with_labels([text.clone()]),
                )?;
            }
            Action::Grasp { .. } => {}
        }
        if let Some(q) = s.q {
            if !q.push.is_empty() {
                let (pixel, rotation) = match s.decision.action {
                    Action::Push { pixel, rotation } => (Some(pixel), rotation),
                    _ => q.best_push().map_or((None, 0), |(p, r, _)| (Some(p), r)),
                };
                v.rec
                    .log(v.path("q/push"), &png(&push_map_image(q, rotation, pixel))?)?;
            }
        }
        note(v, s.step, s.tick, &format!("step {}: {text}", s.step))
    }

    pub fn outcome(v: &mut Viewer, step: usize, tick: u64, out: &StepOutcome) -> R<()> {
        v.at(tick, Some(step));
        let held = match out.grasped {
            Some(true) => "held",
            Some(false) => "missed",
            None => {
                if out.changed {
                    "changed the scene"
                } else {
                    "changed nothing"
                }
            }
        };
        let mut text = format!(
            "step {step}: {:?} {held}, {} ticks, {} left",
            out.primitive, out.ticks, out.objects_left
        );
        if !out.binned.is_empty() {
            text += &format!(", binned {}", out.binned.join(", "));
        }
        if !out.gone.is_empty() {
            text += &format!(", lost {}", out.gone.join(", "));
        }
        note(v, step, tick, &text)?;
        v.rec.log(
            v.path("objects_left"),
            &rerun::Scalars::single(out.objects_left as f64),
        )?;
        v.rec.log(v.path("world/chosen"), &rerun::Clear::flat())?;
        Ok(())
    }
}
