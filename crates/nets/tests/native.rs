//! libtorch is real: it trains a small conv net with the configured thread count.

use pushgrasp::config::Config;
use tch::nn::{self, ModuleT, OptimizerConfig};
use tch::{Device, Kind, Tensor};

#[test]
fn libtorch_runs_a_conv_net_forward_and_backward_with_the_configured_threads() {
    let cfg = Config::default();
    pushgrasp_nets::policy::torch::init(cfg.threads, 0).unwrap();
    assert_eq!(pushgrasp_nets::policy::torch::threads(), cfg.threads);
    let vs = nn::VarStore::new(Device::Cpu);
    let root = vs.root();
    let net = nn::seq_t()
        .add(nn::conv2d(
            &root / "c1",
            4,
            8,
            3,
            nn::ConvConfig {
                padding: 1,
                ..Default::default()
            },
        ))
        .add(nn::batch_norm2d(&root / "bn", 8, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::conv2d(&root / "c2", 8, 1, 1, Default::default()));
    let net = |x: &Tensor| net.forward_t(x, true);
    let x = Tensor::randn(&[2, 4, 32, 32], (Kind::Float, Device::Cpu));
    let target = Tensor::zeros(&[2, 1, 32, 32], (Kind::Float, Device::Cpu));
    let mut opt = nn::Sgd {
        momentum: 0.9,
        ..Default::default()
    }
    .build(&vs, 1e-2)
    .unwrap();
    let loss0 = net(&x).mse_loss(&target, tch::Reduction::Mean);
    assert_eq!(net(&x).size(), vec![2, 1, 32, 32]);
    opt.zero_grad();
    loss0.backward();
    let grad_norm: f64 = vs
        .trainable_variables()
        .iter()
        .map(|v| v.grad().norm().double_value(&[]))
        .sum();
    assert!(
        grad_norm.is_finite() && grad_norm > 0.0,
        "gradients {grad_norm}"
    );
    opt.step();
    for _ in 0..20 {
        opt.backward_step(&net(&x).mse_loss(&target, tch::Reduction::Mean));
    }
    let loss1 = net(&x)
        .mse_loss(&target, tch::Reduction::Mean)
        .double_value(&[]);
    assert!(
        loss1 < loss0.double_value(&[]),
        "training did not reduce the loss: {loss1}"
    );
}

#[test]
fn libtorch_computes_the_same_with_openblas_kept_to_one_thread() {
    // Every pushgrasp process keeps OpenBLAS to the calling thread at start (src/blas.rs);
    // libtorch's matrix products must give the same numbers as with OpenBLAS's pool.
    tch::manual_seed(7);
    let a = Tensor::randn(&[384, 384], (Kind::Float, Device::Cpu));
    let before = a.matmul(&a);
    assert!(
        pushgrasp::blas::single_threaded(),
        "OpenBLAS is not loaded: the native stack installs libopenblas0-pthread"
    );
    let after = a.matmul(&a);
    assert!(
        pushgrasp::blas::single_threaded(),
        "a second call changes nothing"
    );
    let again = a.matmul(&a);
    let bits = |t: &Tensor| -> Vec<u32> {
        Vec::<f32>::from(&t.flatten(0, -1))
            .iter()
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&before), bits(&after));
    assert_eq!(bits(&before), bits(&again));
    assert!(Vec::<f32>::from(&after.flatten(0, -1))
        .iter()
        .any(|v| *v != 0.0));
}
