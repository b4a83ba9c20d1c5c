//! The push map's speed variant against the exact one: the same trained weights run with the
//! inputs rotated (the paper's, exact rotation equivariance) and with the trunk features
//! rotated (one trunk pass), on seeded settled scenes. Reported per scene and as medians: the
//! correlation of the two Q maps over the allowed push starts, their mean absolute difference,
//! whether the best push agrees (same rotation, start within 3 px), the exact map's loss at the
//! variant's best push, and each forward's wall time measured in the same run.

use serde::Serialize;
use std::path::Path;
use std::time::Instant;

use crate::policy::learned::push_mask;
use crate::policy::push_net::RotateMode;
use crate::policy::store::NetsKind;
use crate::policy::{input, Nets};
use pushgrasp::config::Config;
use pushgrasp::error::{Error, Result};
use pushgrasp::perception;

/// One scene's comparison.
#[derive(Clone, Debug, Serialize)]
pub struct SceneCompare {
    pub seed: u64,
    /// Pearson correlation of the two maps over the allowed starts of every rotation.
    pub correlation: f64,
    pub mean_abs_diff: f64,
    /// The exact map's range over the allowed starts (the scale of `mean_abs_diff`).
    pub exact_range: f64,
    pub best_agrees: bool,
    /// Exact max − exact Q at the variant's best push (0 when they agree exactly).
    pub regret: f64,
    pub inputs_ms: f64,
    pub features_ms: f64,
}

/// What `bench rotate` measured.
#[derive(Clone, Debug, Serialize)]
pub struct RotateReport {
    pub model: String,
    pub objects: usize,
    pub threads: usize,
    pub scenes: Vec<SceneCompare>,
    pub correlation_median: f64,
    pub mean_abs_diff_median: f64,
    pub best_agreement: f64,
    pub regret_median: f64,
    pub inputs_ms_median: f64,
    pub features_ms_median: f64,
}

fn best(q: &[f32], mask: &[bool], n: usize) -> (usize, usize, f32) {
    let mut b = (0, 0, f32::NEG_INFINITY);
    for (i, v) in q.iter().enumerate() {
        if mask[i % n] && *v > b.2 {
            b = (i / n, i % n, *v);
        }
    }
    b
}

/// Compares the two rotation modes of the model at `path` on `scenes` seeded scenes of
/// `objects` test-set objects (seeds cfg.seed, cfg.seed + 1, …).
pub fn compare(cfg: &Config, path: &Path, scenes: usize, objects: usize) -> Result<RotateReport> {
    crate::policy::torch::init(cfg.threads, cfg.seed)?;
    let (mut nets, _) = Nets::load_model(path, cfg)?;
    let cams = perception::cameras(&cfg.perception)?;
    let mut out = Vec::new();
    for k in 0..scenes.max(1) {
        let mut c = cfg.clone();
        c.seed = cfg.seed + k as u64;
        let world = pushgrasp::bench::settled_scene(&c, objects)?;
        let obs = perception::observe(&world, &cams, &c, &pushgrasp::rng::Seeds::new(c.seed))?;
        let h = &obs.heightmap;
        let (color, depth) = (input::color_tensor(h), input::depth_tensor(h));
        let mut run = |mode: RotateMode| -> Result<(Vec<f32>, f64)> {
            let NetsKind::Paper { push, .. } = &mut nets.nets else {
                return Err(Error::invalid(
                    path.display().to_string(),
                    "a VPG model: compare the paper's push net",
                ));
            };
            push.rotate = mode;
            let t = Instant::now();
            let q = tch::no_grad(|| push.forward_t(&color, &depth, false))?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            Ok((Vec::<f32>::from(&q.flatten(0, -1)), ms))
        };
        let (exact, inputs_ms) = run(RotateMode::Inputs)?;
        let (approx, features_ms) = run(RotateMode::Features)?;
        let mask = push_mask(h);
        let n = mask.len();
        let pairs: Vec<(f64, f64)> = exact
            .iter()
            .zip(&approx)
            .enumerate()
            .filter(|(i, _)| mask[i % n])
            .map(|(_, (a, b))| (*a as f64, *b as f64))
            .collect();
        let m = pairs.len().max(1) as f64;
        let (ma, mb) = pairs
            .iter()
            .fold((0.0, 0.0), |(x, y), (a, b)| (x + a / m, y + b / m));
        let (mut sab, mut saa, mut sbb, mut sad) = (0.0, 0.0, 0.0, 0.0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (a, b) in &pairs {
            sab += (a - ma) * (b - mb);
            saa += (a - ma) * (a - ma);
            sbb += (b - mb) * (b - mb);
            sad += (a - b).abs();
            lo = lo.min(*a);
            hi = hi.max(*a);
        }
        let (re, pe, ve) = best(&exact, &mask, n);
        let (ra, pa, _) = best(&approx, &mask, n);
        let cols = h.cols;
        let near = (pe / cols).abs_diff(pa / cols) <= 3 && (pe % cols).abs_diff(pa % cols) <= 3;
        out.push(SceneCompare {
            seed: c.seed,
            correlation: sab / (saa * sbb).sqrt().max(1e-30),
            mean_abs_diff: sad / m,
            exact_range: hi - lo,
            best_agrees: re == ra && near,
            regret: (ve - exact[ra * n + pa]) as f64,
            inputs_ms,
            features_ms,
        });
    }
    let col = |f: &dyn Fn(&SceneCompare) -> f64| {
        pushgrasp::bench::median(&out.iter().map(f).collect::<Vec<_>>())
    };
    Ok(RotateReport {
        model: path.display().to_string(),
        objects,
        threads: cfg.threads,
        correlation_median: col(&|s| s.correlation),
        mean_abs_diff_median: col(&|s| s.mean_abs_diff),
        best_agreement: out.iter().filter(|s| s.best_agrees).count() as f64 / out.len() as f64,
        regret_median: col(&|s| s.regret),
        inputs_ms_median: col(&|s| s.inputs_ms),
        features_ms_median: col(&|s| s.features_ms),
        scenes: out,
    })
}
