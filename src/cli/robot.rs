//! `robot`: describe a robot model and check its reach over the workspace.

use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use super::{parse_xyz, Report};
use pushgrasp::config::Config;
use pushgrasp::robot::{model::JointKind, reach, RobotModel};

#[derive(Args)]
pub struct RobotArgs {
    /// URDF of a serial arm (optionally ending in a gripper with finger joints).
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// Base position X,Y,Z in metres (default: the config's `robot.base`).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz, allow_hyphen_values = true)]
    base: Option<[f64; 3]>,
    /// Grid spacing of the reachability check over the workspace, m.
    #[arg(long, default_value_t = 0.01)]
    spacing: f64,
    /// Skip the reachability check.
    #[arg(long)]
    no_reach: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct JointOut {
    name: String,
    kind: JointKind,
    lower: f64,
    upper: f64,
    velocity: f64,
    effort: f64,
}

#[derive(Serialize)]
struct RobotOutput {
    name: String,
    urdf: PathBuf,
    dof: usize,
    gripper_dof: usize,
    tool_link: String,
    base: [f64; 3],
    joints: Vec<JointOut>,
    fingers: Vec<JointOut>,
    reach_topdown: Option<f64>,
    reach_side: Option<f64>,
    reach_points: Option<(usize, usize)>,
    reach_spacing_m: f64,
    reach_ms: f64,
}

impl Report for RobotOutput {
    fn print(&self) {
        println!(
            "robot {} ({}): {} arm joints, {} gripper joints, tool frame '{}'",
            self.name,
            self.urdf.display(),
            self.dof,
            self.gripper_dof,
            self.tool_link
        );
        for j in self.joints.iter().chain(&self.fingers) {
            let kind = format!("{:?}", j.kind).to_lowercase();
            // Revolute joints in rad, rad/s, N·m; prismatic ones in m, m/s, N.
            let (pos, vel, eff) = if kind == "prismatic" {
                ("m", "m/s", "N")
            } else {
                ("rad", "rad/s", "N·m")
            };
            println!(
                "  {:<14} {:<9} [{:>8.3}, {:>8.3}] {pos:<3}  speed {:.3} {vel:<5}  effort {:.0} {eff}",
                j.name, kind, j.lower, j.upper, j.velocity, j.effort
            );
        }
        if let (Some(t), Some(s)) = (self.reach_topdown, self.reach_side) {
            println!("  reach (grid {:.3} m, heights 0.02/0.05): top-down {:.1} % of the workspace, side {:.1} % of its inner 80 %", self.reach_spacing_m, t * 100.0, s * 100.0);
        }
    }
}

pub fn robot(mut cfg: Config, a: RobotArgs) -> Result<()> {
    if let Some(u) = &a.urdf {
        cfg.robot.urdf = Some(u.clone());
    }
    if let Some(b) = a.base {
        cfg.robot.base = b;
    }
    if !(a.spacing.is_finite() && a.spacing >= 0.002) {
        bail!("--spacing must be >= 0.002 m");
    }
    let model = Arc::new(match &cfg.robot.urdf {
        Some(p) => RobotModel::load(p)?,
        None => RobotModel::default_robot()?,
    });
    let joint = |j: usize| {
        let jt = &model.joints[j];
        JointOut {
            name: jt.name.clone(),
            kind: jt.kind,
            lower: jt.lower,
            upper: jt.upper,
            velocity: jt.velocity,
            effort: jt.effort,
        }
    };
    // Another arm than the configured one gets a zero rest posture.
    let rest = if cfg.robot.rest.len() == model.dof() {
        cfg.robot.rest.clone()
    } else {
        vec![0.0; model.dof()]
    };
    let kin = pushgrasp::plant::kinematics(model.clone(), &cfg, rest)?;
    let t = Instant::now();
    let r = (!a.no_reach).then(|| {
        tracing::info!(spacing = a.spacing, "checking reachability");
        let work = super::Work::new("checking reachability", "grid points");
        reach::reachability_with(&kin, &cfg.workspace, a.spacing, &cfg.robot.ik, &|d, n| {
            work.set(d, n)
        })
    });
    RobotOutput {
        name: model.name.clone(),
        urdf: model.source.clone(),
        dof: model.dof(),
        gripper_dof: model.fingers.len(),
        tool_link: model.links[model.tool_link].name.clone(),
        base: cfg.robot.base,
        joints: model.arm.iter().map(|&j| joint(j)).collect(),
        fingers: model.fingers.iter().map(|&j| joint(j)).collect(),
        reach_topdown: r.as_ref().map(|r| r.topdown),
        reach_side: r.as_ref().map(|r| r.side),
        reach_points: r.as_ref().map(|r| r.points),
        reach_spacing_m: a.spacing,
        reach_ms: t.elapsed().as_secs_f64() * 1e3,
    }
    .emit(a.json)
}
