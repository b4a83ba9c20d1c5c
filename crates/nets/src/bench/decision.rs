//! The whole decision task on a settled random scene, stage by stage: the cameras' images
//! (`render_ms`), clouds (`cloud_ms`), heightmap (`heightmap_ms`), the grasp search
//! (`candidates_ms`, of which voxel grid and normals `normals_ms`), the ranking — the push map
//! over every rotation and the grasp scorer over every candidate (`nets_ms`) — and the
//! reachability check of the ranked candidates (`executable_ms`), with the whole chain's median
//! and 99th percentile over the repetitions. The decision's budget is the control loop's
//! latency L (`control.latency_ticks` × `sim.dt_s`).

use serde::Serialize;
use std::time::Instant;

use crate::policy::learned::QPolicy;
use crate::policy::{self, Nets, Policy};
use pushgrasp::bench::percentile;
use pushgrasp::config::Config;
use pushgrasp::error::Result;
use pushgrasp::perception::{self, raster};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::rng::Seeds;

/// What `bench decision` measured (wall clock, ms; medians unless named p99).
#[derive(Clone, Debug, Serialize)]
pub struct DecisionReport {
    pub objects: usize,
    pub repeat: usize,
    pub threads: usize,
    pub trunk: String,
    /// Who ranked the candidates: "learned (untrained)", "model:PATH" or "geometric".
    pub policy: String,
    /// The grasp search's sample points (`grasp.samples`).
    pub samples: usize,
    /// Candidates the last repetition offered.
    pub candidates: usize,
    /// The cameras' images.
    pub render_ms: f64,
    /// Back-projection to clouds and the workspace crop.
    pub cloud_ms: f64,
    pub heightmap_ms: f64,
    /// The grasp cloud's voxel grid and PCL normals (part of `candidates_ms`).
    pub normals_ms: f64,
    /// The hand search over the sampled points (part of `candidates_ms`).
    pub search_ms: f64,
    /// The workspace, approach, table and body filters of the hands (part of `candidates_ms`).
    pub filter_ms: f64,
    /// The whole candidate search.
    pub candidates_ms: f64,
    /// The push map over every rotation and the grasp scorer over every candidate (0 for the
    /// geometric ranking, which `rank_ms` then is).
    pub nets_ms: f64,
    /// The policy's whole ranking (the nets and the orderings).
    pub rank_ms: f64,
    /// The reachability check of the ranked candidates (IK).
    pub executable_ms: f64,
    /// The whole chain.
    pub total_ms_p50: f64,
    pub total_ms_p99: f64,
    /// The latency the control loop gives a decision, ms.
    pub budget_ms: f64,
}

/// Times `repeat` decisions on an `objects`-object test-set scene, ranked by `policy`:
/// "learned" (the default config's untrained nets), "model:PATH" or "geometric".
pub fn chain(cfg: &Config, objects: usize, repeat: usize, policy: &str) -> Result<DecisionReport> {
    let world = pushgrasp::bench::settled_scene(cfg, objects)?;
    let (model, kin) = robot_setup(cfg)?;
    let world = SimPlant::new(world, &model, cfg, &cfg.robot.home)?.world;
    let cams = perception::cameras(&cfg.perception)?;
    let seeds0 = Seeds::new(cfg.seed);
    policy::torch::init(cfg.threads, seeds0.u64_for("bench_decision"))?;
    let mut ranker: Box<dyn Policy> = match policy {
        "learned" => Box::new(QPolicy::new(
            Nets::new(crate::learn::trainer::spec_of(cfg), 0)?,
            cfg.workspace.centre(),
            0.0,
            seeds0.stream("bench"),
            "learned (untrained)",
        )),
        other => pushgrasp::eval::run::make_policy(other, &seeds0, cfg)?,
    };
    let search = cfg.grasp_search();
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3;
    // render, cloud, heightmap, normals, candidates, nets, rank, executable, total, search, filter
    let mut st: [Vec<f64>; 11] = Default::default();
    let mut offered = 0;
    for r in 0..repeat.max(1) {
        let t0 = Instant::now();
        let items = raster::world_items(&world)?;
        let seeds = Seeds::new(cfg.seed).child("observation", r as u64);
        let seen = perception::observe_items(&items, &cams, cfg, &seeds)?;
        let tm = seen.timings;
        let t1 = Instant::now();
        let (mut obs, rep) = pushgrasp::env::policy_observation(
            seen,
            cfg,
            ranker.ranks_candidates().then_some(&search),
            &seeds.child("grasp_sampling", 0),
        )?;
        let candidates_ms = ms(t1);
        let t2 = Instant::now();
        let ranked = ranker.ranked(&obs);
        let rank_ms = ms(t2);
        let nets_ms = ranker.q_values().map_or(0.0, |q| q.nets_ms);
        let t3 = Instant::now();
        offered = obs.candidates.len();
        pushgrasp::env::executable_choice(&mut obs, ranked, &kin, &search, cfg);
        let executable_ms = ms(t3);
        for (k, v) in [
            tm.render_ms,
            tm.cloud_ms,
            tm.heightmap_ms,
            rep.voxel_ms + rep.normals_ms,
            candidates_ms,
            nets_ms,
            rank_ms,
            executable_ms,
            ms(t0),
            rep.search_ms,
            rep.filter_ms,
        ]
        .into_iter()
        .enumerate()
        {
            st[k].push(v);
        }
    }
    for v in st.iter_mut() {
        v.sort_by(f64::total_cmp);
    }
    let med = |k: usize| percentile(&st[k], 0.5);
    Ok(DecisionReport {
        objects,
        repeat: repeat.max(1),
        threads: cfg.threads,
        trunk: cfg.policy.trunk.name().into(),
        policy: ranker.name().into(),
        samples: cfg.grasp.samples,
        candidates: offered,
        render_ms: med(0),
        cloud_ms: med(1),
        heightmap_ms: med(2),
        normals_ms: med(3),
        search_ms: med(9),
        filter_ms: med(10),
        candidates_ms: med(4),
        nets_ms: med(5),
        rank_ms: med(6),
        executable_ms: med(7),
        total_ms_p50: med(8),
        total_ms_p99: percentile(&st[8], 0.99),
        budget_ms: cfg.control.latency_ticks as f64 * cfg.sim.dt_s * 1e3,
    })
}
