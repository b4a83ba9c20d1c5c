//! Q-network latency: the push map over all rotations, a batch of grasp candidates, and one
//! training step, on random inputs.

use serde::Serialize;
use tch::nn::OptimizerConfig;
use tch::{Device, Kind, Tensor};

use crate::policy::{self, grasp_net, push_net, store::NetsKind, Architecture, NetSpec, Nets};
use pushgrasp::bench::median_ms;
use pushgrasp::config::Config;
use pushgrasp::error::{Error, Result};
use pushgrasp::rng::Seeds;

/// What `bench nets` measured (medians, ms).
#[derive(Clone, Debug, Serialize)]
pub struct NetsReport {
    pub trunk: String,
    pub light_width: i64,
    pub rotate: String,
    pub rotations: i64,
    pub threads: usize,
    pub candidates: i64,
    pub repeat: usize,
    pub push_forward_ms: f64,
    pub grasp_forward_ms: f64,
    pub train_step_ms: f64,
    pub push_params: i64,
    pub grasp_params: i64,
    pub total_params: i64,
}

/// Times the paper architecture's nets as `spec` builds them, with `threads` libtorch threads.
pub fn latency(
    cfg: &Config,
    spec: NetSpec,
    threads: usize,
    candidates: i64,
    repeat: usize,
) -> Result<NetsReport> {
    if repeat == 0 || candidates < 1 {
        return Err(Error::invalid(
            "bench nets",
            "repeat and candidates must be >= 1",
        ));
    }
    policy::torch::init(threads, Seeds::new(cfg.seed).u64_for("bench_nets"))?;
    let spec = NetSpec {
        architecture: Architecture::Paper,
        ..spec
    };
    let nets = Nets::new(spec, 0)?;
    let NetsKind::Paper { push, grasp } = &nets.nets else {
        return Err(Error::invalid("bench nets", "expected the paper's nets"));
    };
    let side = 224;
    let color = Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu));
    let depth = Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu));
    let feats = Tensor::randn(
        &[candidates, grasp_net::GRASP_FEATURES],
        (Kind::Float, Device::Cpu),
    );
    let pixels = Tensor::randint(side, &[candidates, 2], (Kind::Int64, Device::Cpu));
    let timed = |f: &mut dyn FnMut() -> Result<()>| -> Result<f64> {
        f()?; // warm-up
        median_ms(repeat, f)
    };
    tracing::info!(trunk = spec.trunk.name(), threads, "timing push forward");
    let push_forward_ms =
        timed(&mut || tch::no_grad(|| push.forward_t(&color, &depth, false)).map(|_| ()))?;
    let grasp_forward_ms = timed(&mut || {
        tch::no_grad(|| -> Result<()> {
            let fmap = grasp.feature_map(&color, false)?;
            let _scores = grasp.scores(&fmap, &feats, &pixels)?;
            Ok(())
        })
    })?;
    let p = &cfg.policy;
    let mut opt = tch::nn::Sgd {
        momentum: p.momentum,
        wd: p.weight_decay,
        ..Default::default()
    }
    .build(&nets.vs, p.learning_rate)
    .map_err(crate::torch_error)?;
    tracing::info!("timing train step");
    let train_step_ms = timed(&mut || {
        let q = push.forward_t(&color, &depth, true)?;
        let pl = push_net::push_loss(&q, 3, 100, 100, 0.5)?;
        let fmap = grasp.feature_map(&color, true)?;
        let logits = grasp.logits(&fmap, &feats, &pixels)?;
        let gl = grasp_net::grasp_loss(&logits, 0, true)?;
        opt.backward_step(&(pl + gl));
        Ok(())
    })?;
    Ok(NetsReport {
        trunk: spec.trunk.name().into(),
        light_width: spec.light_width,
        rotate: format!("{:?}", spec.rotate).to_lowercase(),
        rotations: spec.rotations,
        threads,
        candidates,
        repeat,
        push_forward_ms,
        grasp_forward_ms,
        train_step_ms,
        push_params: nets.parameters_under("push."),
        grasp_params: nets.parameters_under("grasp."),
        total_params: nets.parameters(),
    })
}
