//! Feature trunks: the paper's DenseNet-121 (`features` part, with torchvision's variable
//! paths so converted ImageNet weights load) and a light trunk sized for 2 CPU cores.

use tch::nn::{self, ModuleT};
use tch::Tensor;

pub use crate::policy::spec::TrunkKind;

/// A trunk: image [N, 3, H, W] → features [N, channels, H/stride, W/stride].
pub struct Trunk {
    net: nn::SequentialT,
    /// Output channels.
    pub channels: i64,
    /// Downsampling factor.
    pub stride: i64,
}

impl std::fmt::Debug for Trunk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Trunk {{ channels: {}, stride: {} }}",
            self.channels, self.stride
        )
    }
}

impl Trunk {
    /// Builds a trunk of `kind` under `p`; `light_width` sets the light trunk's base width.
    pub fn new(p: &nn::Path, kind: TrunkKind, light_width: i64) -> Self {
        match kind {
            TrunkKind::Light => light(p, light_width),
            TrunkKind::Densenet121 => densenet121_features(p),
        }
    }

    /// Applies the trunk (`train` selects batch-norm batch statistics).
    pub fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.net.forward_t(xs, train)
    }
}

fn conv(p: nn::Path, c_in: i64, c_out: i64, k: i64, padding: i64, stride: i64) -> nn::Conv2D {
    nn::conv2d(
        p,
        c_in,
        c_out,
        k,
        nn::ConvConfig {
            stride,
            padding,
            bias: false,
            ..Default::default()
        },
    )
}

/// The light trunk: conv3×3/2 (3→w/2) → conv3×3/2 (→w) → conv3×3/1 (w→w) → conv3×3/2 (→2w) →
/// conv3×3/2 (2w→2w), each followed by batch-norm and ReLU. Stride 16, 2w channels.
fn light(p: &nn::Path, w: i64) -> Trunk {
    let stages = [
        (3, w / 2, 2),
        (w / 2, w, 2),
        (w, w, 1),
        (w, 2 * w, 2),
        (2 * w, 2 * w, 2),
    ];
    let mut seq = nn::seq_t();
    for (i, (c_in, c_out, stride)) in stages.into_iter().enumerate() {
        seq = seq
            .add(conv(p / format!("conv{i}"), c_in, c_out, 3, 1, stride))
            .add(nn::batch_norm2d(
                p / format!("norm{i}"),
                c_out,
                Default::default(),
            ))
            .add_fn(|x| x.relu());
    }
    Trunk {
        net: seq,
        channels: 2 * w,
        stride: 16,
    }
}

fn dense_layer(p: nn::Path, c_in: i64, bn_size: i64, growth: i64) -> impl ModuleT {
    let c_inter = bn_size * growth;
    let bn1 = nn::batch_norm2d(&p / "norm1", c_in, Default::default());
    let conv1 = conv(&p / "conv1", c_in, c_inter, 1, 0, 1);
    let bn2 = nn::batch_norm2d(&p / "norm2", c_inter, Default::default());
    let conv2 = conv(&p / "conv2", c_inter, growth, 3, 1, 1);
    nn::func_t(move |xs, train| {
        let ys = xs
            .apply_t(&bn1, train)
            .relu()
            .apply(&conv1)
            .apply_t(&bn2, train)
            .relu()
            .apply(&conv2);
        Tensor::cat(&[xs, &ys], 1)
    })
}

/// torchvision's `densenet121().features`: conv0, norm0, relu, pool0, 4 dense blocks with 3
/// transitions, norm5 (no final ReLU; heads apply their own). Variables live under
/// `p / "features"` exactly as in torchvision, so its converted weights load.
fn densenet121_features(p: &nn::Path) -> Trunk {
    let (c0, bn_size, growth, blocks) = (64, 4, 32, [6i64, 12, 24, 16]);
    let fp = p / "features";
    let mut seq = nn::seq_t()
        .add(conv(&fp / "conv0", 3, c0, 7, 3, 2))
        .add(nn::batch_norm2d(&fp / "norm0", c0, Default::default()))
        .add_fn(|xs| {
            xs.relu()
                .max_pool2d(&[3, 3], &[2, 2], &[1, 1], &[1, 1], false)
        });
    let mut nfeat = c0;
    for (i, &nlayers) in blocks.iter().enumerate() {
        let bp = &fp / format!("denseblock{}", i + 1);
        for l in 0..nlayers {
            seq = seq.add(dense_layer(
                &bp / format!("denselayer{}", l + 1),
                nfeat + l * growth,
                bn_size,
                growth,
            ));
        }
        nfeat += nlayers * growth;
        if i + 1 != blocks.len() {
            let tp = &fp / format!("transition{}", i + 1);
            seq = seq
                .add(nn::batch_norm2d(&tp / "norm", nfeat, Default::default()))
                .add_fn(|xs| xs.relu())
                .add(conv(&tp / "conv", nfeat, nfeat / 2, 1, 0, 1))
                .add_fn(|xs| xs.avg_pool2d_default(2));
            nfeat /= 2;
        }
    }
    seq = seq.add(nn::batch_norm2d(&fp / "norm5", nfeat, Default::default()));
    Trunk {
        net: seq,
        channels: nfeat,
        stride: 32,
    }
}
