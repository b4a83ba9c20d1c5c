//! `decide`: a policy on RGB-D frames and calibration from outside the simulator.

use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

use super::{apply_seed, rows, Report};
use pushgrasp::config::Config;
use pushgrasp::perception::frames;
use pushgrasp::policy::Action;
use pushgrasp::rng::Seeds;

#[derive(Args)]
pub struct DecideArgs {
    /// The policy: a trained model (FILE.ot, with its .meta.json), or geometric.
    #[arg(long, value_name = "FILE.ot")]
    pub(super) model: String,
    /// The cameras' calibration (the cameras.json that `render` writes).
    #[arg(long, value_name = "FILE")]
    cameras: PathBuf,
    /// Colour images, one per camera in the order of cameras.json (default: its `files`).
    #[arg(long, value_name = "PNG")]
    rgb: Vec<PathBuf>,
    /// 16-bit depth images in millimetres, one per camera (default: cameras.json's `files`).
    #[arg(long, value_name = "PNG")]
    depth: Vec<PathBuf>,
    /// Write pictures of the decision here (heightmap, candidates with the chosen one, push Q).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Master seed (overrides the config's `seed`): the grasp search's sampling.
    #[arg(long)]
    seed: Option<u64>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct GraspOut {
    /// Grasp centre, world frame, m.
    position: [f64; 3],
    /// Hand rotation (columns approach, closing, hand axis), world frame.
    rotation_xyzw: [f64; 4],
    approach: [f64; 3],
    closing: [f64; 3],
    /// Object width between the contacts, m.
    width: f64,
}

#[derive(Serialize)]
struct PushOut {
    /// Where the closed fingertips start, world frame, m (z: the local surface).
    start: [f64; 3],
    /// Unit direction in the table plane.
    direction: [f64; 3],
    length_m: f64,
    rotation: usize,
    pixel: (usize, usize),
}

#[derive(Serialize)]
struct DecideOutput {
    model: String,
    cameras: usize,
    candidates: usize,
    /// "grasp" or "push".
    action: String,
    /// The policy's value of the chosen action (grasp success probability or push Q).
    q: f64,
    grasp: Option<GraspOut>,
    push: Option<PushOut>,
    pictures: Vec<PathBuf>,
}

impl Report for DecideOutput {
    fn print(&self) {
        println!(
            "decide: {} on {} camera(s), {} grasp candidates",
            self.model, self.cameras, self.candidates
        );
        let v3 = |v: &[f64; 3]| format!("({:.3}, {:.3}, {:.3})", v[0], v[1], v[2]);
        let mut r = vec![
            ("action", self.action.clone()),
            ("Q", format!("{:.3}", self.q)),
        ];
        if let Some(g) = &self.grasp {
            r.push(("centre (m)", v3(&g.position)));
            r.push(("approach", v3(&g.approach)));
            r.push(("closing", v3(&g.closing)));
            r.push(("width (m)", format!("{:.3}", g.width)));
        }
        if let Some(p) = &self.push {
            r.push(("start (m)", v3(&p.start)));
            r.push(("direction", v3(&p.direction)));
            r.push(("length (m)", format!("{:.3}", p.length_m)));
        }
        rows(&r);
        for p in &self.pictures {
            println!("  wrote {}", p.display());
        }
    }
}

pub fn decide(mut cfg: Config, a: DecideArgs) -> Result<()> {
    apply_seed(&mut cfg, a.seed);
    let cams = frames::read_cameras(&a.cameras)?;
    for (what, given) in [("--rgb", &a.rgb), ("--depth", &a.depth)] {
        if !given.is_empty() && given.len() != cams.len() {
            bail!(
                "{what}: {} file(s) for the {} camera(s) of {}",
                given.len(),
                cams.len(),
                a.cameras.display()
            );
        }
    }
    let mut cameras = Vec::new();
    let mut images = Vec::new();
    for (i, (cam, rgb, depth)) in cams.into_iter().enumerate() {
        let rgb = a.rgb.get(i).cloned().unwrap_or(rgb);
        let depth = a.depth.get(i).cloned().unwrap_or(depth);
        images.push(frames::read_frame(&cam, &rgb, &depth)?);
        cameras.push(cam);
    }
    let policy_name = if a.model == "geometric" {
        a.model.clone()
    } else {
        format!("model:{}", a.model)
    };
    let seeds = Seeds::new(cfg.seed);
    let mut policy = pushgrasp::eval::run::make_policy(&policy_name, &seeds, &cfg)?;
    let (obs, d) = pushgrasp::env::decide_on_frames(
        &cfg,
        policy.as_mut(),
        &cameras,
        images,
        &seeds.child("grasp_sampling", 0),
    )?;
    let h = &obs.heightmap;
    let (mut grasp, mut push) = (None, None);
    let action = match &d.action {
        Action::Grasp { candidate } => {
            let g = &obs.candidates[*candidate];
            let t = g.pose.translation.vector;
            let q = g.pose.rotation.quaternion();
            let v = |v: nalgebra::Vector3<f64>| [v.x, v.y, v.z];
            grasp = Some(GraspOut {
                position: [t.x, t.y, t.z],
                rotation_xyzw: [q.i, q.j, q.k, q.w],
                approach: v(g.approach()),
                closing: v(g.closing()),
                width: g.width,
            });
            "grasp"
        }
        Action::Push { pixel, rotation } | Action::GraspTopDown { pixel, rotation } => {
            let [x, y] = h.world_of(pixel.0, pixel.1);
            let th = std::f64::consts::TAU * *rotation as f64 / obs.rotations.max(1) as f64;
            let s = pushgrasp::env::push_start(h, [x, y], th, &cfg.grasp.hand, &cfg);
            let p = PushOut {
                start: [x, y, s.surface],
                direction: [th.cos(), th.sin(), 0.0],
                length_m: s.length,
                rotation: *rotation,
                pixel: *pixel,
            };
            push = Some(p);
            if matches!(d.action, Action::Push { .. }) {
                "push"
            } else {
                "top-down grasp"
            }
        }
    };
    let pictures = match &a.out {
        Some(dir) => pushgrasp::eval::images::step_images(dir, 0, &obs, &d, policy.q_values())?,
        None => Vec::new(),
    };
    DecideOutput {
        model: a.model,
        cameras: cameras.len(),
        candidates: obs.candidates.len(),
        action: action.into(),
        q: d.score,
        grasp,
        push,
        pictures,
    }
    .emit(a.json)
}
