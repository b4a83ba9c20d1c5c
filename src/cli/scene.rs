//! `scene` and `render`: build a scene, report it, and write what the cameras see.

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

use super::{apply_seed, rows, Report, SetArg};
use pushgrasp::config::Config;
use pushgrasp::perception::{self, images};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::rng::Seeds;
use pushgrasp::sim::{scene, World};

/// Where a scene comes from: random clutter or an arrangement file.
#[derive(Args)]
pub struct SceneSource {
    /// Shape set for random clutter: train (5 blocks), test (10 shapes) or ycb (12 objects).
    #[arg(long, value_enum, conflicts_with = "case")]
    set: Option<SetArg>,
    /// Number of objects to drop.
    #[arg(long, default_value_t = 10)]
    pub objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Arrangement file: the project's `.json` or VPG's `.txt` test-case format.
    #[arg(long, value_name = "FILE")]
    case: Option<PathBuf>,
    /// Directory that mesh names in an arrangement resolve against.
    #[arg(long, value_name = "DIR", default_value = ".")]
    mesh_dir: PathBuf,
    /// Refuse an arrangement whose objects start more than 2 mm (`scene.strict_overlap_m`)
    /// inside the table or each other, instead of moving them out and reporting it.
    #[arg(long)]
    strict: bool,
}

impl SceneSource {
    /// Builds the scene into `world`; returns its description and report.
    pub fn build(
        &self,
        cfg: &mut Config,
        world: &mut World,
    ) -> Result<(String, scene::SceneReport)> {
        apply_seed(cfg, self.seed);
        cfg.scene.strict |= self.strict;
        match (&self.case, self.set) {
            (Some(case), _) => {
                let arrangement = scene::load_arrangement(case, &self.mesh_dir, cfg)?;
                tracing::info!(file = %case.display(), objects = arrangement.placements.len(), skipped = arrangement.skipped, "placing arrangement");
                let report = scene::place_and_settle(world, &arrangement, cfg)?;
                Ok((case.display().to_string(), report))
            }
            (None, Some(set)) => {
                tracing::info!(
                    objects = self.objects,
                    seed = cfg.seed,
                    "dropping random clutter"
                );
                let seeds = Seeds::new(cfg.seed);
                let work = super::Work::new("dropping clutter", "objects dropped");
                let report = scene::random_clutter_with(
                    world,
                    set.into(),
                    self.objects,
                    &seeds,
                    cfg,
                    &|d, n| work.set(d, n),
                )?;
                Ok((format!("random:{}", set.name()), report))
            }
            (None, None) => {
                bail!("give --set S (with --objects N --seed S) or --case FILE; see --help")
            }
        }
    }

    /// Builds the scene with the arm in the world, parked out of view, as when the robot
    /// observes.
    pub fn build_with_arm(&self, cfg: &mut Config) -> Result<(String, World)> {
        let mut world = World::new(&cfg.sim)?;
        let (source, _) = self.build(cfg, &mut world)?;
        let (model, _) = robot_setup(cfg)?;
        Ok((
            source,
            SimPlant::new(world, &model, cfg, &cfg.robot.home)?.world,
        ))
    }
}

#[derive(Args)]
pub struct SceneArgs {
    #[command(flatten)]
    scene: SceneSource,
    /// Write the settled scene in the project's format.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct SceneOutput {
    source: String,
    seed: u64,
    #[serde(flatten)]
    report: scene::SceneReport,
    wall_ms: f64,
    out: Option<PathBuf>,
}

impl Report for SceneOutput {
    fn print(&self) {
        let r = &self.report;
        println!("scene {} (seed {})", self.source, self.seed);
        let settled = if r.settled { "yes" } else { "NO (tick cap)" };
        rows(&[
            ("objects", r.objects.to_string()),
            ("in workspace", r.objects_in_workspace.to_string()),
            ("skipped (outside)", r.skipped.to_string()),
            ("fell off the table", r.fallen.to_string()),
            (
                "settled",
                format!("{settled} after {} ticks", r.settle_ticks),
            ),
            (
                "simulated",
                format!("{:.3} s in {:.0} ms wall", r.sim_seconds, self.wall_ms),
            ),
            ("state hash", r.state_hash.clone()),
        ]);
        if !r.corrections.is_empty() || r.max_displacement_mm > 0.0 {
            rows(&[(
                "moved while settling",
                format!(
                    "≤ {:.1} mm, ≤ {:.1}°",
                    r.max_displacement_mm, r.max_rotation_deg
                ),
            )]);
        }
        for c in &r.corrections {
            println!(
                "  corrected: {} {} started {:.1} mm into {}, moved ({:.1}, {:.1}, {:.1}) mm",
                c.origin,
                c.name,
                c.depth_mm,
                c.against,
                c.moved_mm[0],
                c.moved_mm[1],
                c.moved_mm[2]
            );
        }
        if let Some(p) = &self.out {
            rows(&[("written", p.display().to_string())]);
        }
    }
}

pub fn scene(mut cfg: Config, a: SceneArgs) -> Result<()> {
    let start = Instant::now();
    let mut world = World::new(&cfg.sim)?;
    let (source, report) = a.scene.build(&mut cfg, &mut world)?;
    if let Some(out) = &a.out {
        scene::write_scene(&world, out).with_context(|| format!("writing {}", out.display()))?;
    }
    SceneOutput {
        source,
        seed: cfg.seed,
        report,
        wall_ms: start.elapsed().as_secs_f64() * 1e3,
        out: a.out,
    }
    .emit(a.json)
}

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneSource,
    /// Output directory for rgb.png and depth.png (per camera, suffixed _1, _2, ... after the
    /// first), cloud_cam0.pcd, cloud_cam1.pcd, ... (each camera's workspace points, its pose as
    /// VIEWPOINT), cloud.pcd (the fused grasp cloud with normals), cameras.json (intrinsics,
    /// poses, depth units), heightmap_color.png and heightmap_depth.png.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct RenderOutput {
    source: String,
    seed: u64,
    cameras: usize,
    /// Valid points of the workspace cloud (all cameras, table removed).
    points: usize,
    render_ms: f64,
    cloud_ms: f64,
    normals_ms: f64,
    heightmap_ms: f64,
    heightmap_empty_pixels: usize,
    out: PathBuf,
    files: Vec<String>,
}

impl Report for RenderOutput {
    fn print(&self) {
        println!(
            "render {} (seed {}), {} camera(s)",
            self.source, self.seed, self.cameras
        );
        rows(&[
            ("workspace points", self.points.to_string()),
            ("render", format!("{:.1} ms", self.render_ms)),
            ("cloud", format!("{:.1} ms", self.cloud_ms)),
            ("voxel + normals", format!("{:.1} ms", self.normals_ms)),
            (
                "heightmap",
                format!(
                    "{:.1} ms ({} empty pixels)",
                    self.heightmap_ms, self.heightmap_empty_pixels
                ),
            ),
            (
                "wrote",
                format!("{} in {}", self.files.join(", "), self.out.display()),
            ),
        ]);
    }
}

pub fn render(mut cfg: Config, a: RenderArgs) -> Result<()> {
    let (source, world) = a.scene.build_with_arm(&mut cfg)?;
    let cams = perception::cameras(&cfg.perception)?;
    let obs = perception::observe(
        &world,
        &cams,
        &cfg,
        &Seeds::new(cfg.seed).child("observation", 0),
    )?;
    let t = Instant::now();
    let (grasp_cloud, normals) = pushgrasp::grasp::observation_cloud(&obs, &cfg.grasp_search())?;
    let normals_ms = t.elapsed().as_secs_f64() * 1e3;
    tracing::debug!(points = grasp_cloud.len(), "grasp cloud");
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut files = Vec::new();
    for (i, (img, cloud)) in obs.images.iter().zip(&obs.camera_clouds).enumerate() {
        let sfx = if i == 0 {
            String::new()
        } else {
            format!("_{i}")
        };
        let name = |stem: &str, ext: &str| format!("{stem}{sfx}.{ext}");
        images::write_rgb(img, &a.out.join(name("rgb", "png")))?;
        images::write_depth(img, &a.out.join(name("depth", "png")))?;
        let per_camera = format!("cloud_cam{i}.pcd");
        cloud
            .crop(&cfg.workspace)
            .write_pcd_seen_from(&a.out.join(&per_camera), Some(&cams[i].pose))?;
        files.extend([name("rgb", "png"), name("depth", "png"), per_camera]);
    }
    // The fused cloud the grasp search runs on, with its normals.
    grasp_cloud.write_pcd_with_normals(&a.out.join("cloud.pcd"), &normals)?;
    files.push("cloud.pcd".into());
    // The cameras' calibration, so that depth.png can be turned back into points.
    let path = a.out.join("cameras.json");
    pushgrasp::perception::frames::write_cameras(&path, &cams)?;
    files.push("cameras.json".into());
    images::write_heightmap_color(&obs.heightmap, &a.out.join("heightmap_color.png"))?;
    images::write_heightmap_depth(&obs.heightmap, &a.out.join("heightmap_depth.png"))?;
    files.extend(["heightmap_color.png".into(), "heightmap_depth.png".into()]);
    RenderOutput {
        source,
        seed: cfg.seed,
        cameras: cams.len(),
        points: obs.cloud.len(),
        render_ms: obs.timings.render_ms,
        cloud_ms: obs.timings.cloud_ms,
        normals_ms,
        heightmap_ms: obs.timings.heightmap_ms,
        heightmap_empty_pixels: obs.heightmap.empty_pixels(),
        out: a.out,
        files,
    }
    .emit(a.json)
}
