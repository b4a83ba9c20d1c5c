//! The whole decision task on a settled random scene, stage by stage: render and clouds and
//! heightmap (`render_ms`), grasp candidates (`candidates_ms`), the Q-networks on them — the
//! push map over every rotation and the grasp scorer over every candidate (`nets_ms`) — and
//! the reachability check of the ranked candidates (`reach_ms`), with the whole chain's
//! median and 99th percentile over the repetitions. The decision's budget is the control
//! loop's latency L (`control.latency_ticks` × `sim.dt_s`).

use serde::Serialize;
use std::time::Instant;

use super::percentile;
use crate::config::Config;
use crate::error::Result;
use crate::perception::{self, raster};
use crate::plant::{robot_setup, SimPlant};
use crate::policy::{self, input, store::NetsKind, Architecture, NetSpec, Nets};
use crate::rng::Seeds;

/// What `bench decision` measured (wall clock, ms).
#[derive(Clone, Debug, Serialize)]
pub struct DecisionReport {
    pub objects: usize,
    pub repeat: usize,
    pub threads: usize,
    pub trunk: String,
    /// Candidates the last repetition offered.
    pub candidates: usize,
    /// Medians per stage.
    pub render_ms: f64,
    pub candidates_ms: f64,
    pub nets_ms: f64,
    pub reach_ms: f64,
    /// The whole chain.
    pub total_ms_p50: f64,
    pub total_ms_p99: f64,
    /// The latency the control loop gives a decision, ms.
    pub budget_ms: f64,
}

/// Times `repeat` decisions on an `objects`-object test-set scene.
pub fn chain(cfg: &Config, objects: usize, repeat: usize) -> Result<DecisionReport> {
    let world = super::settled_scene(cfg, objects)?;
    let (model, kin) = robot_setup(cfg)?;
    let world = SimPlant::new(world, &model, cfg, &cfg.robot.home)?.world;
    let cams = perception::cameras(&cfg.perception)?;
    policy::torch::init(cfg.threads, Seeds::new(cfg.seed).u64_for("bench_decision"))?;
    let spec = NetSpec {
        architecture: Architecture::Paper,
        trunk: cfg.policy.trunk,
        light_width: cfg.policy.light_width,
        rotations: cfg.policy.rotations,
        rotate: cfg.policy.rotate,
    };
    let nets = Nets::new(spec, 0)?;
    let NetsKind::Paper { push, grasp } = &nets.nets else {
        return Err(crate::Error::invalid(
            "bench decision",
            "expected the paper's nets",
        ));
    };
    let search = cfg.grasp_search();
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    let (mut render, mut cand, mut net, mut reach, mut total) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut offered = 0;
    for r in 0..repeat.max(1) {
        let t0 = Instant::now();
        let items = raster::world_items(&world)?;
        let seeds = Seeds::new(cfg.seed).child("observation", r as u64);
        let obs = perception::observe_items(&items, &cams, cfg, &seeds)?;
        render.push(ms(t0));
        let t1 = Instant::now();
        let mut obs = crate::policy::Observation {
            candidates: crate::grasp::observation_candidates(
                &obs,
                &cfg.workspace,
                cfg.perception.table_clearance_m as f32,
                &search,
                &seeds,
            )?,
            heightmap: obs.heightmap,
            rotations: cfg.policy.rotations as usize,
        };
        let candidates = &obs.candidates;
        cand.push(ms(t1));
        let t2 = Instant::now();
        let hm = &obs.heightmap;
        let (color, depth) = (input::color_tensor(hm), input::depth_tensor(hm));
        let scores: Vec<f64> = tch::no_grad(|| -> Result<Vec<f64>> {
            let _q = push.forward_t(&color, &depth, false)?;
            if candidates.is_empty() {
                return Ok(Vec::new());
            }
            let centre = cfg.workspace.centre();
            let feats: Vec<f32> = candidates.iter().flat_map(|g| g.features(centre)).collect();
            let pixels: Vec<i64> = candidates
                .iter()
                .flat_map(|g| {
                    let t = g.pose.translation.vector;
                    let (row, col) = hm.pixel_of(t.x, t.y).unwrap_or((0, 0));
                    [row as i64, col as i64]
                })
                .collect();
            let n = candidates.len() as i64;
            let f = tch::Tensor::of_slice(&feats).view([n, policy::grasp_net::GRASP_FEATURES]);
            let p = tch::Tensor::of_slice(&pixels).view([n, 2]);
            let fmap = grasp.feature_map(&color, false)?;
            let s = grasp.scores(&fmap, &f, &p)?;
            Ok(Vec::<f64>::from(&s))
        })?;
        net.push(ms(t2));
        let t3 = Instant::now();
        // The candidates ranked by the grasp net, checked as the environment checks them.
        let mut ranked: Vec<policy::Decision> = scores
            .iter()
            .enumerate()
            .map(|(i, q)| policy::Decision {
                action: policy::Action::Grasp { candidate: i },
                score: *q,
            })
            .collect();
        ranked.sort_by(|a, b| b.score.total_cmp(&a.score));
        offered = obs.candidates.len();
        crate::env::executable_choice(&mut obs, ranked, &kin, &search);
        reach.push(ms(t3));
        total.push(ms(t0));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        percentile(v, 0.5)
    };
    total.sort_by(f64::total_cmp);
    Ok(DecisionReport {
        objects,
        repeat: repeat.max(1),
        threads: cfg.threads,
        trunk: cfg.policy.trunk.name().into(),
        candidates: offered,
        render_ms: med(&mut render),
        candidates_ms: med(&mut cand),
        nets_ms: med(&mut net),
        reach_ms: med(&mut reach),
        total_ms_p50: percentile(&total, 0.5),
        total_ms_p99: percentile(&total, 0.99),
        budget_ms: cfg.control.latency_ticks as f64 * cfg.sim.dt_s * 1e3,
    })
}
