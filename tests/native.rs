//! The native stack is real: libtorch trains a small conv net with the configured thread
//! count, PCL filters clouds and estimates normals, OpenCV counts changed pixels.

use pushgrasp::config::Config;
use pushgrasp::perception::change::ChangeTest;
use pushgrasp::perception::cloud::Cloud;
use tch::nn::{self, ModuleT, OptimizerConfig};
use tch::{Device, Kind, Tensor};

#[test]
fn libtorch_runs_a_conv_net_forward_and_backward_with_the_configured_threads() {
    let cfg = Config::default();
    pushgrasp::policy::torch::init(cfg.threads, 0).unwrap();
    assert_eq!(pushgrasp::policy::torch::threads(), cfg.threads);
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

fn plane(n: usize, spacing: f32) -> Cloud {
    let mut points = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            points.push([i as f32 * spacing - 0.5, j as f32 * spacing, 0.01]);
        }
    }
    Cloud::from_points(points)
}

#[test]
fn pcl_voxel_filter_and_normals_on_a_plane() {
    let cloud = plane(100, 0.001); // 10 × 10 cm at 1 mm
    let down = cloud.voxel_filter(0.005).unwrap();
    assert!(
        (380..=480).contains(&down.points.len()),
        "{} voxels",
        down.points.len()
    );
    assert!(down.points.iter().all(|p| (p[2] - 0.01).abs() < 1e-6));
    let up = down.normals(0.012, [-0.45, 0.05, 0.6], 2).unwrap();
    assert_eq!(up.normals.len(), down.points.len());
    for n in &up.normals {
        assert!(n[2] > 0.999, "normal {n:?} not toward the camera above");
    }
    let below = down.normals(0.012, [-0.45, 0.05, -0.6], 2).unwrap();
    assert!(
        below.normals.iter().all(|n| n[2] < -0.999),
        "normals not flipped toward the viewpoint"
    );
    assert!(up.curvature.iter().all(|c| c.abs() < 1e-4));
    let bad = Cloud::from_points(vec![[0.0, 0.0, f32::INFINITY]]);
    // Non-finite points are not points: skipped, never passed to PCL.
    assert!(bad.voxel_filter(0.01).unwrap().is_empty());
    assert!(bad.normals(0.01, [0.0; 3], 1).unwrap().normals.is_empty());
    assert!(cloud.voxel_filter(0.0).is_err());
}

#[test]
fn opencv_counts_changed_pixels_within_thresholds() {
    let (rows, cols) = (224, 224);
    let before = vec![0.02f32; rows * cols];
    let test = ChangeTest::default();
    let with_block = |delta: f32, size: usize| {
        let mut after = before.clone();
        for r in 50..50 + size {
            for c in 80..80 + size {
                after[r * cols + c] += delta;
            }
        }
        after
    };
    let moved = test
        .compare(&before, &with_block(0.05, 20), rows, cols)
        .unwrap();
    assert_eq!(moved.changed_pixels, 400);
    assert!(moved.changed);
    let small = test
        .compare(&before, &with_block(0.05, 17), rows, cols)
        .unwrap();
    assert_eq!(small.changed_pixels, 289);
    assert!(!small.changed, "289 px is not more than 300");
    assert_eq!(
        test.compare(&before, &with_block(0.005, 20), rows, cols)
            .unwrap()
            .changed_pixels,
        0
    );
    assert_eq!(
        test.compare(&before, &with_block(0.5, 20), rows, cols)
            .unwrap()
            .changed_pixels,
        0
    );
    let mask = test
        .mask(&before, &with_block(0.05, 20), rows, cols)
        .unwrap();
    assert_eq!(mask.iter().filter(|&&m| m == 255).count(), 400);
    assert_eq!(mask.iter().filter(|&&m| m == 0).count(), rows * cols - 400);
    assert!(test.compare(&before, &before[1..], rows, cols).is_err());
}
