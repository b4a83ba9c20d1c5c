//! The Q-networks: shapes, rotation equivariance, loss masking, a real learning check,
//! persistence, target copies and ImageNet weight loading.

use pushgrasp_nets::policy::grasp_net::{grasp_loss, GRASP_FEATURES, PIXEL_FEATURES};
use pushgrasp_nets::policy::push_net::{push_loss, RotateMode};
use pushgrasp_nets::policy::store::NetsKind;
use pushgrasp_nets::policy::trunk::{Trunk, TrunkKind};
use pushgrasp_nets::policy::{Architecture, NetSpec, Nets, TargetNet};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

/// libtorch's generator and thread count are process-wide: the tests here run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn spec(
    architecture: Architecture,
    trunk: TrunkKind,
    rotations: i64,
    rotate: RotateMode,
) -> NetSpec {
    NetSpec {
        architecture,
        trunk,
        light_width: 16,
        rotations,
        rotate,
        grasp_input: pushgrasp::policy::GraspInput::Standardised,
        head_kernel: 3,
    }
}

fn inputs(side: i64, seed: i64) -> (Tensor, Tensor) {
    tch::manual_seed(seed);
    (
        Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu)),
        Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu)),
    )
}

fn paper(
    nets: &Nets,
) -> (
    &pushgrasp_nets::policy::push_net::RotatedFcn,
    &pushgrasp_nets::policy::grasp_net::GraspNet,
) {
    match &nets.nets {
        NetsKind::Paper { push, grasp } => (push, grasp),
        _ => panic!("paper nets expected"),
    }
}

/// `n` candidates with features spread as real candidates' are, at random pixels.
fn candidates(n: i64, side: i64) -> (Tensor, Tensor) {
    let mean = Tensor::of_slice(&pushgrasp::grasp::FEATURE_MEAN).unsqueeze(0);
    let sd = Tensor::of_slice(&pushgrasp::grasp::FEATURE_STD).unsqueeze(0);
    let f = Tensor::randn(&[n, GRASP_FEATURES], (Kind::Float, Device::Cpu)) * sd + mean;
    let px = Tensor::randint(side, &[n, 2], (Kind::Int64, Device::Cpu));
    (f, px)
}

#[test]
fn every_net_and_trunk_has_the_documented_shapes() {
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let vs = nn::VarStore::new(Device::Cpu);
    let light = Trunk::new(&(vs.root() / "l"), TrunkKind::Light, 32);
    let dense = Trunk::new(&(vs.root() / "d"), TrunkKind::Densenet121, 32);
    let x = Tensor::randn(&[2, 3, 224, 224], (Kind::Float, Device::Cpu));
    assert_eq!(light.forward_t(&x, false).size(), vec![2, 64, 14, 14]);
    assert_eq!(dense.forward_t(&x, false).size(), vec![2, 1024, 7, 7]);
    let (c, d) = inputs(224, 1);
    for rotate in [RotateMode::Inputs, RotateMode::Features] {
        let nets = Nets::new(spec(Architecture::Paper, TrunkKind::Light, 16, rotate), 0).unwrap();
        let (push, grasp) = paper(&nets);
        assert_eq!(
            push.forward_t(&c, &d, false).unwrap().size(),
            vec![16, 224, 224]
        );
        let fmap = grasp.feature_map(&c, false).unwrap();
        assert_eq!(fmap.size(), vec![PIXEL_FEATURES, 224, 224]);
        let (f, px) = candidates(200, 224);
        let q = grasp.scores(&fmap, &f, &px).unwrap();
        assert_eq!(q.size(), vec![200]);
        assert!(
            q.min().double_value(&[]) > 0.0 && q.max().double_value(&[]) < 1.0,
            "sigmoid range"
        );
    }
    // The paper's trunk (2 rotations keep the test fast; shapes do not depend on R).
    let nets = Nets::new(
        spec(
            Architecture::Paper,
            TrunkKind::Densenet121,
            2,
            RotateMode::Inputs,
        ),
        0,
    )
    .unwrap();
    let (push, grasp) = paper(&nets);
    assert_eq!(
        push.forward_t(&c, &d, false).unwrap().size(),
        vec![2, 224, 224]
    );
    assert_eq!(
        grasp.feature_map(&c, false).unwrap().size(),
        vec![PIXEL_FEATURES, 224, 224]
    );
    let vpg = Nets::new(
        spec(Architecture::Vpg, TrunkKind::Light, 16, RotateMode::Inputs),
        0,
    )
    .unwrap();
    match &vpg.nets {
        NetsKind::Vpg(v) => {
            assert_eq!(
                v.push.forward_t(&c, &d, false).unwrap().size(),
                vec![16, 224, 224]
            );
            assert_eq!(
                v.grasp.forward_t(&c, &d, false).unwrap().size(),
                vec![16, 224, 224]
            );
        }
        _ => panic!("vpg nets expected"),
    }
    // Bad shapes are errors, not panics.
    assert!(push
        .forward_t(
            &Tensor::zeros(&[1, 3, 10, 12], (Kind::Float, Device::Cpu)),
            &d,
            false
        )
        .is_err());
    let (f, _) = candidates(3, 224);
    let bad_px = Tensor::of_slice(&[0i64, 0, 5, 500, 1, 1]).view([3, 2]);
    let fmap = grasp.feature_map(&c, false).unwrap();
    assert!(grasp.scores(&fmap, &f, &bad_px).is_err());
}

/// The heightmap rotated by +90° about +z (rows = y, cols = x): H'[r, c] = H[N − 1 − c, r].
fn rot90_world(x: &Tensor) -> Tensor {
    x.flip(&[-2]).transpose(-2, -1)
}

/// Gives the push head's last layer random weights (a fresh net's is zero: every Q is 0).
fn randomise_push_head(nets: &Nets) {
    tch::manual_seed(11);
    tch::no_grad(|| {
        for (name, mut t) in nets.vs.variables() {
            if name.starts_with("push.head.conv1") {
                let r = Tensor::randn(&t.size(), (Kind::Float, Device::Cpu)) * 0.1;
                t.copy_(&r);
            }
        }
    });
}

#[test]
fn a_fresh_push_net_values_every_push_at_zero() {
    let _serial = serial();
    let nets = Nets::new(
        spec(
            Architecture::Paper,
            TrunkKind::Light,
            16,
            RotateMode::Inputs,
        ),
        3,
    )
    .unwrap();
    let (push, _) = paper(&nets);
    let (c, d) = inputs(224, 2);
    let q = push.forward_t(&c, &d, false).unwrap();
    assert_eq!(q.abs().max().double_value(&[]), 0.0);
}

#[test]
fn a_90_degree_input_rotation_permutes_the_rotation_channels() {
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let nets = Nets::new(
        spec(
            Architecture::Paper,
            TrunkKind::Light,
            16,
            RotateMode::Inputs,
        ),
        3,
    )
    .unwrap();
    randomise_push_head(&nets);
    let (push, _) = paper(&nets);
    let (c, d) = inputs(224, 2);
    let q = push.forward_t(&c, &d, false).unwrap();
    let q2 = push
        .forward_t(&rot90_world(&c), &rot90_world(&d), false)
        .unwrap();
    let scale = q.abs().max().double_value(&[]);
    for k in 0..16 {
        let expect = rot90_world(&q.get(k));
        let got = q2.get((k + 4) % 16);
        let err = (&got - &expect).abs().max().double_value(&[]);
        assert!(
            err < 1e-3 * scale,
            "rotation {k}: max error {err} (scale {scale})"
        );
    }
    // And the channels really differ (the check above is not trivially true).
    let spread = (q.get(0) - q.get(4)).abs().max().double_value(&[]);
    assert!(spread > 1e-3 * scale);
}

#[test]
fn with_rotated_features_only_a_head_wider_than_a_pixel_tells_the_push_directions_apart() {
    // Rotate, score pointwise, rotate back: a 1×1 head gives every direction the same map
    // (exactly at multiples of 90°), so its push net cannot learn where to push from.
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let (c, d) = inputs(224, 2);
    let spread = |head_kernel: i64| {
        let nets = Nets::new(
            NetSpec {
                head_kernel,
                ..spec(
                    Architecture::Paper,
                    TrunkKind::Light,
                    16,
                    RotateMode::Features,
                )
            },
            3,
        )
        .unwrap();
        randomise_push_head(&nets);
        let q = paper(&nets).0.forward_t(&c, &d, false).unwrap();
        let scale = q.abs().max().double_value(&[]);
        assert!(scale > 0.0);
        let diff = |a: i64, b: i64| (q.get(a) - q.get(b)).abs().max().double_value(&[]) / scale;
        (diff(0, 4), diff(1, 5))
    };
    let (right_angle, other) = spread(1);
    assert!(
        right_angle < 1e-6,
        "1×1 head, rotations 0 and 4 differ by {right_angle}"
    );
    assert!(
        other < 1e-4,
        "1×1 head, rotations 1 and 5 differ by {other}"
    );
    let (right_angle, other) = spread(3);
    assert!(
        right_angle > 1e-2,
        "3×3 head, rotations 0 and 4 differ by {right_angle}"
    );
    assert!(
        other > 1e-2,
        "3×3 head, rotations 1 and 5 differ by {other}"
    );
}

/// A light paper net with 4 rotations of its features.
fn rotated_features() -> NetSpec {
    spec(
        Architecture::Paper,
        TrunkKind::Light,
        4,
        RotateMode::Features,
    )
}

/// A model as saved before `field` was recorded: nets of `spec` written to `dir`, the field
/// taken out of its metadata's spec.
fn saved_before(dir: &std::path::Path, spec: NetSpec, field: &str) -> std::path::PathBuf {
    let path = dir.join("older.ot");
    Nets::new(spec, 0).unwrap().save(&path, "cfg").unwrap();
    let mp = pushgrasp::policy::spec::meta_path(&path);
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    let recorded = meta["spec"].as_object_mut().unwrap().remove(field);
    assert!(recorded.is_some(), "the metadata records no {field}");
    std::fs::write(&mp, meta.to_string()).unwrap();
    path
}

#[test]
fn a_model_saved_before_the_head_kernel_loads_with_its_pointwise_head() {
    let _g = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let pointwise = NetSpec {
        head_kernel: 1,
        ..rotated_features()
    };
    let path = saved_before(dir.path(), pointwise, "head_kernel");
    let meta = pushgrasp::policy::spec::read_meta(&path).unwrap();
    assert_eq!(meta.spec, pointwise);
    assert_eq!(meta.variables["push.head.conv1.weight"][2..], [1, 1]);
    let nets = Nets::load(&path, meta.spec).unwrap();
    assert_eq!(nets.spec, pointwise);
    let e = Nets::load(
        &path,
        NetSpec {
            head_kernel: 5,
            ..meta.spec
        },
    )
    .err()
    .expect("mismatch")
    .to_string();
    assert!(e.contains("older.ot") && e.contains("head_kernel"), "{e}");
    let e = Nets::new(
        NetSpec {
            head_kernel: 2,
            ..meta.spec
        },
        0,
    )
    .err()
    .expect("an even kernel")
    .to_string();
    assert!(e.contains("head_kernel"), "{e}");
}

#[test]
fn the_push_loss_reaches_only_the_executed_pixel_and_rotation() {
    let _serial = serial();
    let q = Tensor::randn(&[16, 224, 224], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let loss = push_loss(&q, 5, 100, 37, 0.7).unwrap();
    loss.backward();
    let g = q.grad();
    let nonzero = g.ne(0.0).sum(Kind::Int64).int64_value(&[]);
    assert_eq!(nonzero, 1);
    assert!(g.double_value(&[5, 100, 37]).abs() > 0.0);
    assert!(push_loss(&q, 16, 0, 0, 0.0).is_err());
    assert!(push_loss(&q, 0, 0, 0, f64::NAN).is_err());
    // Through a real net the executed pixel's gradient flows into the weights.
    let nets = Nets::new(
        spec(Architecture::Paper, TrunkKind::Light, 4, RotateMode::Inputs),
        0,
    )
    .unwrap();
    let (push, _) = paper(&nets);
    let (c, d) = inputs(64, 1);
    push_loss(&push.forward_t(&c, &d, true).unwrap(), 1, 10, 10, 1.0)
        .unwrap()
        .backward();
    let total: f64 = nets
        .vs
        .trainable_variables()
        .iter()
        .filter(|v| v.grad().defined())
        .map(|v| v.grad().abs().sum(Kind::Float).double_value(&[]))
        .sum();
    assert!(total > 0.0);
}

#[test]
fn the_grasp_net_overfits_a_tiny_labelled_set() {
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let nets = Nets::new(
        spec(Architecture::Paper, TrunkKind::Light, 4, RotateMode::Inputs),
        11,
    )
    .unwrap();
    let (_, grasp) = paper(&nets);
    tch::manual_seed(5);
    let (color, _) = inputs(64, 5);
    let (f, px) = candidates(24, 64);
    // Labels from the candidates' own features (a learnable rule).
    let labels = f.select(1, 0).gt(0.0).to_kind(Kind::Float);
    let mut opt = nn::Adam::default().build(&nets.vs, 3e-3).unwrap();
    let loss_of = |train: bool| {
        let fmap = grasp.feature_map(&color, train).unwrap();
        let logits = grasp.logits(&fmap, &f, &px).unwrap();
        logits.binary_cross_entropy_with_logits::<Tensor>(&labels, None, None, tch::Reduction::Mean)
    };
    let first = loss_of(true).double_value(&[]);
    let mut last = first;
    for _ in 0..300 {
        let loss = loss_of(true);
        opt.backward_step(&loss);
        last = loss.double_value(&[]);
    }
    assert!(last < first / 10.0, "loss {first} → {last}");
    // The single-candidate loss is BCE on that candidate only.
    let fmap = grasp.feature_map(&color, false).unwrap();
    let logits = grasp.logits(&fmap, &f, &px).unwrap();
    let one = grasp_loss(&logits, 3, true).unwrap().double_value(&[]);
    let p = logits.get(3).sigmoid().double_value(&[]);
    assert!((one + p.ln()).abs() < 1e-4);
    assert!(grasp_loss(&logits, 24, true).is_err());
}

#[test]
fn save_load_is_bitwise_and_bad_files_are_errors() {
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let s = spec(Architecture::Paper, TrunkKind::Light, 4, RotateMode::Inputs);
    let a = Nets::new(s, 7).unwrap();
    let b = Nets::new(s, 7).unwrap();
    let c = Nets::new(s, 8).unwrap();
    let same = |x: &Nets, y: &Nets| {
        x.vs.variables()
            .iter()
            .all(|(n, t)| t.equal(&y.vs.variables()[n]))
    };
    assert!(same(&a, &b), "same seed, different initial weights");
    assert!(!same(&a, &c), "different seeds, same weights");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nets.ot");
    a.save(&path, "cfg").unwrap();
    // The same weights make the same file (tch's own save wrote them in a hash map's order,
    // which differs between two stores).
    // (libtorch names the archive's entries after the file, so the same name, elsewhere.)
    let dir_b = tempfile::tempdir().unwrap();
    let path_b = dir_b.path().join("nets.ot");
    b.save(&path_b, "cfg").unwrap();
    assert!(
        std::fs::read(&path).unwrap() == std::fs::read(&path_b).unwrap(),
        "the same weights saved to files that differ"
    );
    let loaded = Nets::load(&path, s).unwrap();
    let (c_in, d_in) = inputs(64, 3);
    let qa = paper(&a).0.forward_t(&c_in, &d_in, false).unwrap();
    let ql = paper(&loaded).0.forward_t(&c_in, &d_in, false).unwrap();
    assert!(qa.equal(&ql), "outputs after load differ");
    assert_eq!(
        pushgrasp::policy::spec::read_meta(&path)
            .unwrap()
            .parameters,
        a.parameters()
    );
    // Another architecture or shape.
    let other = NetSpec {
        light_width: 32,
        ..s
    };
    let e = Nets::load(&path, other)
        .err()
        .expect("mismatch must fail")
        .to_string();
    assert!(
        e.contains("nets.ot") && e.contains("light_width: 16"),
        "{e}"
    );
    // A truncated weights file.
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.ot");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::copy(
        pushgrasp::policy::spec::meta_path(&path),
        pushgrasp::policy::spec::meta_path(&cut),
    )
    .unwrap();
    let e = Nets::load(&cut, s)
        .err()
        .expect("truncated must fail")
        .to_string();
    assert!(e.contains("cut.ot"), "{e}");
    // A missing metadata file.
    let bare = dir.path().join("bare.ot");
    std::fs::write(&bare, &bytes).unwrap();
    assert!(Nets::load(&bare, s)
        .err()
        .unwrap()
        .to_string()
        .contains("bare.ot.meta.json"));
}

#[test]
fn the_target_copy_follows_hard_and_soft_updates() {
    let _serial = serial();
    let s = spec(Architecture::Paper, TrunkKind::Light, 2, RotateMode::Inputs);
    let nets = Nets::new(s, 1).unwrap();
    let mut target = TargetNet::new(&nets).unwrap();
    let (c, d) = inputs(64, 2);
    let q = paper(&nets).0.forward_t(&c, &d, false).unwrap();
    assert!(target.push.forward_t(&c, &d, false).unwrap().equal(&q));
    // Change the online weights; the target holds until updated.
    tch::no_grad(|| {
        for mut v in nets.vs.trainable_variables() {
            let _ = v.f_add_(&Tensor::from(0.01f32)).unwrap();
        }
    });
    let q_new = paper(&nets).0.forward_t(&c, &d, false).unwrap();
    assert!(!target.push.forward_t(&c, &d, false).unwrap().equal(&q_new));
    target.soft_update(&nets, 0.5).unwrap();
    let half = target.push.forward_t(&c, &d, false).unwrap();
    assert!(!half.equal(&q) && !half.equal(&q_new));
    target.hard_update(&nets).unwrap();
    assert!(target.push.forward_t(&c, &d, false).unwrap().equal(&q_new));
    assert!(target.soft_update(&nets, 2.0).is_err());
}

#[test]
fn torchvision_named_densenet_weights_load_into_every_trunk() {
    let _serial = serial();
    // A file with torchvision's `features.*` names, as converted from densenet121's state dict.
    let dir = tempfile::tempdir().unwrap();
    let src = nn::VarStore::new(Device::Cpu);
    tch::manual_seed(42);
    let _t = Trunk::new(&src.root(), TrunkKind::Densenet121, 32);
    let file = dir.path().join("densenet121.ot");
    src.save(&file).unwrap();
    let mut nets = Nets::new(
        spec(
            Architecture::Paper,
            TrunkKind::Densenet121,
            2,
            RotateMode::Inputs,
        ),
        0,
    )
    .unwrap();
    let copied = nets.load_imagenet(&file).unwrap();
    let per_trunk = src.variables().len();
    assert_eq!(
        copied,
        3 * per_trunk,
        "push colour, push depth and grasp colour trunks"
    );
    let w = &src.variables()["features.conv0.weight"];
    assert!(nets.vs.variables()["push.color.features.conv0.weight"].equal(w));
    assert!(nets.vs.variables()["grasp.color.features.conv0.weight"].equal(w));
    let mut light = Nets::new(
        spec(Architecture::Paper, TrunkKind::Light, 2, RotateMode::Inputs),
        0,
    )
    .unwrap();
    assert!(light.load_imagenet(&file).is_err());
}

#[test]
fn a_standardised_grasp_net_feeds_its_layers_the_centred_scaled_features() {
    // Same seed, same weights: the standardised net on features f scores as the raw net on
    // (f − mean) / std.
    let _serial = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let raw_spec = NetSpec {
        grasp_input: pushgrasp::policy::GraspInput::Raw,
        ..spec(Architecture::Paper, TrunkKind::Light, 4, RotateMode::Inputs)
    };
    let std_spec = NetSpec {
        grasp_input: pushgrasp::policy::GraspInput::Standardised,
        ..raw_spec
    };
    let (raw, std) = (
        Nets::new(raw_spec, 4).unwrap(),
        Nets::new(std_spec, 4).unwrap(),
    );
    let (color, _) = inputs(64, 6);
    let (f, px) = candidates(12, 64);
    let mean = Tensor::of_slice(&pushgrasp::grasp::FEATURE_MEAN).unsqueeze(0);
    let sd = Tensor::of_slice(&pushgrasp::grasp::FEATURE_STD).unsqueeze(0);
    let scaled = (&f - mean) / sd;
    let q = |n: &Nets, x: &Tensor| {
        let (_, g) = paper(n);
        g.logits(&g.feature_map(&color, false).unwrap(), x, &px)
            .unwrap()
    };
    let (a, b) = (q(&std, &f), q(&raw, &scaled));
    assert!(a.allclose(&b, 1e-5, 1e-5, false), "{a:?} {b:?}");
    assert!(!q(&raw, &f).allclose(&a, 1e-3, 1e-3, false));
}

#[test]
fn a_model_saved_before_standardised_grasp_input_loads_reading_raw_features() {
    // Metadata older than the choice loads as trained, on the raw features; asking for the
    // other input is a clear error naming the file.
    let _g = serial();
    pushgrasp_nets::policy::torch::init(2, 0).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let raw = NetSpec {
        grasp_input: pushgrasp::policy::GraspInput::Raw,
        ..rotated_features()
    };
    let path = saved_before(dir.path(), raw, "grasp_input");
    let meta = pushgrasp::policy::spec::read_meta(&path).unwrap();
    assert_eq!(meta.spec.grasp_input, pushgrasp::policy::GraspInput::Raw);
    assert_eq!(Nets::load(&path, meta.spec).unwrap().spec, raw);
    let e = Nets::load(
        &path,
        NetSpec {
            grasp_input: pushgrasp::policy::GraspInput::Standardised,
            ..raw
        },
    )
    .err()
    .expect("mismatch")
    .to_string();
    assert!(e.contains("older.ot") && e.contains("grasp_input"), "{e}");
}
