//! `grasps`: 6-DoF grasp candidates from a cloud file or a scene, with stage times.

use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

use super::scene::SceneSource;
use super::{parse_xyz, Report};
use pushgrasp::bench::median;
use pushgrasp::config::Config;
use pushgrasp::grasp::{self, GraspCandidate, GraspSearch, HandGeometry, SearchReport};
use pushgrasp::perception::{self, cloud::Cloud, heightmap::Heightmap};
use pushgrasp::rng::Seeds;

#[derive(Clone, Copy, clap::ValueEnum)]
enum HandArg {
    /// The project's Robotiq 3-finger in pinch mode.
    Robotiq,
    /// GPG's default hand (for comparisons with GPG).
    Gpg,
}

#[derive(Args)]
pub struct GraspsArgs {
    /// A world-frame PCD (x y z, optionally normal_x/y/z); needs --viewpoint unless it has normals.
    #[arg(long, value_name = "FILE.pcd", conflicts_with_all = ["set", "case"])]
    cloud: Option<PathBuf>,
    /// Where the cloud was seen from (normals are flipped toward it), X,Y,Z (default: the
    /// PCD's VIEWPOINT, which `render` writes).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz, allow_hyphen_values = true)]
    viewpoint: Option<[f64; 3]>,
    #[command(flatten)]
    scene: SceneSource,
    /// Sample points (default: the config's `grasp.samples`).
    #[arg(long)]
    samples: Option<usize>,
    /// Hand orientations about each sample's curvature axis (default: `grasp.orientations`).
    #[arg(long)]
    orientations: Option<usize>,
    /// Hand geometry (default: the config's `grasp.hand`).
    #[arg(long, value_enum)]
    hand: Option<HandArg>,
    /// Threads for normals and the search (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Filter by the arm's IK (default: on for scenes, off for --cloud).
    #[arg(long)]
    ik: Option<bool>,
    /// Repetitions; the median of each time is reported.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Write an overlay PNG of the best candidates on the heightmap.
    #[arg(long, value_name = "FILE.png")]
    out: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct GraspsOutput {
    source: String,
    hand: String,
    samples: usize,
    orientations: usize,
    threads: usize,
    repeat: usize,
    points: usize,
    points_voxel: usize,
    candidates: usize,
    antipodal: usize,
    after_filters: usize,
    removed_workspace: usize,
    removed_approach: usize,
    removed_table: usize,
    removed_body: usize,
    removed_reach: usize,
    normals_ms: f64,
    search_ms: f64,
    filter_ms: f64,
    total_ms: f64,
    best: Vec<GraspCandidate>,
    out: Option<PathBuf>,
}

impl Report for GraspsOutput {
    fn print(&self) {
        println!(
            "grasps on {} ({} hand, {} samples × {} orientations, {} threads)",
            self.source, self.hand, self.samples, self.orientations, self.threads
        );
        println!("  points {} → voxel {}", self.points, self.points_voxel);
        println!(
            "  hands {} (antipodal {}) → after filters {} (workspace −{}, approach −{}, table −{}, hand body −{}, reach −{})",
            self.candidates,
            self.antipodal,
            self.after_filters,
            self.removed_workspace,
            self.removed_approach,
            self.removed_table,
            self.removed_body,
            self.removed_reach
        );
        println!(
            "  normals {:.1} ms, search {:.1} ms, filters {:.1} ms, total {:.1} ms (median of {})",
            self.normals_ms, self.search_ms, self.filter_ms, self.total_ms, self.repeat
        );
        if let Some(p) = &self.out {
            println!("  overlay {}", p.display());
        }
    }
}

/// The clouds to search: one view per camera (or the file), optional normals, the heightmap
/// for the overlay, and whether to filter by IK.
type Views = (
    String,
    Vec<(Cloud, [f32; 3])>,
    Option<pushgrasp::perception::cloud::Normals>,
    Heightmap,
    bool,
);

fn views(cfg: &mut Config, a: &GraspsArgs) -> Result<Views> {
    if let Some(path) = &a.cloud {
        let (cloud, normals) = Cloud::read_pcd_point_normals(path)?;
        // The file's VIEWPOINT (render writes its camera's) unless --viewpoint overrides it.
        let viewpoint = a.viewpoint.or(Cloud::pcd_viewpoint(path)?);
        if normals.is_none() && viewpoint.is_none() {
            bail!(
                "{}: the cloud has no normals and no VIEWPOINT; give --viewpoint X,Y,Z to estimate them",
                path.display()
            );
        }
        let vp = viewpoint.unwrap_or([0.0; 3]).map(|v| v as f32);
        let hm = Heightmap::from_clouds(
            &[&cloud],
            &cfg.workspace,
            cfg.perception.heightmap_resolution_m,
        )?;
        let source = path.display().to_string();
        return Ok((
            source,
            vec![(cloud, vp)],
            normals,
            hm,
            a.ik.unwrap_or(false),
        ));
    }
    let (source, world) = a.scene.build_with_arm(cfg)?;
    let cams = perception::cameras(&cfg.perception)?;
    let seeds = Seeds::new(cfg.seed).child("observation", 0);
    let obs = perception::observe(&world, &cams, cfg, &seeds)?;
    let views = grasp::observation_views(&obs)
        .into_iter()
        .map(|(c, vp)| (c.clone(), vp))
        .collect();
    Ok((source, views, None, obs.heightmap, a.ik.unwrap_or(true)))
}

pub fn grasps(mut cfg: Config, a: GraspsArgs) -> Result<()> {
    if a.repeat == 0 || a.orientations == Some(0) {
        bail!("--repeat and --orientations must be >= 1");
    }
    let base = cfg.grasp_search();
    let search = GraspSearch {
        hand: match a.hand {
            Some(HandArg::Robotiq) => HandGeometry::robotiq_pinch(),
            Some(HandArg::Gpg) => HandGeometry::gpg(),
            None => base.hand,
        },
        samples: a.samples.unwrap_or(base.samples),
        orientations: a.orientations.unwrap_or(base.orientations),
        threads: a.threads.unwrap_or(cfg.threads).max(1),
        ..base
    };
    let (source, views, normals, heightmap, use_ik) = views(&mut cfg, &a)?;
    let (_, kin) = pushgrasp::plant::robot_setup(&cfg)?;
    let kin = use_ik.then_some(&kin);
    let seeds = Seeds::new(cfg.seed);
    let mut runs = Vec::with_capacity(a.repeat);
    for r in 0..a.repeat {
        let vs: Vec<grasp::View> = views
            .iter()
            .map(|(c, vp)| grasp::View {
                cloud: c,
                normals: normals.as_ref().map(|n| n.normals.as_slice()),
                curvature: normals
                    .as_ref()
                    .filter(|n| !n.curvature.is_empty())
                    .map(|n| n.curvature.as_slice()),
                viewpoint: *vp,
            })
            .collect();
        let result = grasp::generate_views(&vs, &cfg.workspace, kin, &search, &seeds)?;
        tracing::info!(
            repeat = r,
            total_ms = result.2.total_ms,
            kept = result.1.len(),
            "grasp search"
        );
        runs.push(result);
    }
    if let (Some(path), Some(last)) = (&a.cloud, runs.last()) {
        if last.1.is_empty() && !last.0.is_empty() {
            tracing::warn!(
                cloud = %path.display(),
                hands = last.0.len(),
                "no antipodal grasp in this cloud: one camera sees one side of each object (render's cloud.pcd fuses the cameras, with normals)"
            );
        }
    }
    let med =
        |f: fn(&SearchReport) -> f64| median(&runs.iter().map(|r| f(&r.2)).collect::<Vec<_>>());
    let (normals_ms, search_ms, filter_ms, total_ms) = (
        med(|r| r.normals_ms),
        med(|r| r.search_ms),
        med(|r| r.filter_ms),
        med(|r| r.total_ms),
    );
    let (_, kept, rep) = runs.pop().expect("--repeat >= 1 ran once");
    let mut best = kept.clone();
    best.sort_by(|x, y| y.quality.total_cmp(&x.quality));
    best.truncate(10);
    if let Some(out) = &a.out {
        grasp::overlay::write(&heightmap, &kept, out)?;
    }
    let hand = if search.hand == HandGeometry::gpg() {
        "gpg"
    } else {
        "robotiq"
    };
    GraspsOutput {
        source,
        hand: hand.into(),
        samples: search.samples,
        orientations: search.orientations,
        threads: search.threads,
        repeat: a.repeat,
        points: rep.points_in,
        points_voxel: rep.points_voxel,
        candidates: rep.candidates,
        antipodal: rep.antipodal,
        after_filters: rep.after_filters,
        removed_workspace: rep.removed_workspace,
        removed_approach: rep.removed_approach,
        removed_table: rep.removed_table,
        removed_body: rep.removed_body,
        removed_reach: rep.removed_reach,
        normals_ms,
        search_ms,
        filter_ms,
        total_ms,
        best,
        out: a.out,
    }
    .emit(a.json)
}
