//! The 6-DoF grasp scorer (paper III-C): colour trunk → 2 conv → bilinear upsample to the
//! heightmap → per-candidate feature at the pixel under the grasp centre, concatenated with
//! the candidate's feature vector → fully connected layers → sigmoid Q (grasp success).

use tch::nn::{self, Module, ModuleT};
use tch::{Kind, Tensor};

use super::trunk::{Trunk, TrunkKind};
use pushgrasp::error::{Error, Result};
use pushgrasp::policy::GraspInput;

/// Length of a candidate's feature vector (DESIGN.md "Conventions": centre relative to the
/// workspace centre (3), approach (3), closing axis (3), width, antipodal quality, closing-region
/// points / 100, centre height). The grasp module owns the layout; this is its length.
pub const GRASP_FEATURES: i64 = pushgrasp::grasp::FEATURE_LEN as i64;

/// Channels of the per-pixel colour feature map.
pub const PIXEL_FEATURES: i64 = 32;

/// Scores grasp candidates.
#[derive(Debug)]
pub struct GraspNet {
    /// How the features enter the layers.
    input: GraspInput,
    trunk: Trunk,
    convs: nn::SequentialT,
    fc1: nn::Linear,
    fc2: nn::Linear,
}

impl GraspNet {
    /// Builds the net under `p`.
    pub fn new(p: &nn::Path, trunk: TrunkKind, light_width: i64, input: GraspInput) -> Self {
        let trunk = Trunk::new(&(p / "color"), trunk, light_width);
        let cp = p / "convs";
        let convs = nn::seq_t()
            .add(nn::batch_norm2d(
                &cp / "norm0",
                trunk.channels,
                Default::default(),
            ))
            .add_fn(|x| x.relu())
            .add(nn::conv2d(
                &cp / "conv0",
                trunk.channels,
                64,
                3,
                nn::ConvConfig {
                    padding: 1,
                    bias: false,
                    ..Default::default()
                },
            ))
            .add(nn::batch_norm2d(&cp / "norm1", 64, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::conv2d(
                &cp / "conv1",
                64,
                PIXEL_FEATURES,
                1,
                Default::default(),
            ));
        let fc1 = nn::linear(
            p / "fc1",
            PIXEL_FEATURES + GRASP_FEATURES,
            64,
            Default::default(),
        );
        let fc2 = nn::linear(p / "fc2", 64, 1, Default::default());
        Self {
            input,
            trunk,
            convs,
            fc1,
            fc2,
        }
    }

    /// The per-pixel colour feature map [PIXEL_FEATURES, H, W] of a normalised colour
    /// heightmap [1, 3, H, W] (computed once per decision, shared by all candidates).
    pub fn feature_map(&self, color: &Tensor, train: bool) -> Result<Tensor> {
        let s = color.size();
        if s.len() != 4 || s[0] != 1 || s[1] != 3 {
            return Err(Error::invalid(
                "grasp net input",
                format!("expected [1, 3, H, W], got {s:?}"),
            ));
        }
        let f = self
            .convs
            .forward_t(&self.trunk.forward_t(color, train), train);
        Ok(f.upsample_bilinear2d(&[s[2], s[3]], false, None, None)
            .squeeze_dim(0))
    }

    /// Logits [N] for candidates with features [N, GRASP_FEATURES] at heightmap pixels [N, 2] (row, col; i64).
    pub fn logits(
        &self,
        feature_map: &Tensor,
        candidates: &Tensor,
        pixels: &Tensor,
    ) -> Result<Tensor> {
        let fs = feature_map.size();
        let n = candidates.size();
        if n.len() != 2
            || n[1] != GRASP_FEATURES
            || pixels.size() != [n[0], 2]
            || pixels.kind() != Kind::Int64
        {
            return Err(Error::invalid(
                "grasp candidates",
                format!("expected features [N, {GRASP_FEATURES}] and i64 pixels [N, 2], got {n:?} and {:?}", pixels.size()),
            ));
        }
        let rows = pixels.select(1, 0);
        let cols = pixels.select(1, 1);
        let (h, w) = (fs[1], fs[2]);
        if n[0] > 0 {
            let (rmin, rmax) = (rows.min().int64_value(&[]), rows.max().int64_value(&[]));
            let (cmin, cmax) = (cols.min().int64_value(&[]), cols.max().int64_value(&[]));
            if rmin < 0 || cmin < 0 || rmax >= h || cmax >= w {
                return Err(Error::invalid(
                    "grasp candidate pixels",
                    format!("outside the {h} × {w} heightmap"),
                ));
            }
        }
        let flat = feature_map.view([fs[0], h * w]);
        let idx = &rows * w + &cols;
        let per = flat.index_select(1, &idx).transpose(0, 1);
        let features = candidates.to_kind(Kind::Float);
        let features = match self.input {
            GraspInput::Raw => features,
            GraspInput::Standardised => {
                let mean = Tensor::of_slice(&pushgrasp::grasp::FEATURE_MEAN);
                let std = Tensor::of_slice(&pushgrasp::grasp::FEATURE_STD);
                (features - mean.unsqueeze(0)) / std.unsqueeze(0)
            }
        };
        let x = Tensor::cat(&[per, features], 1);
        Ok(self
            .fc2
            .forward(&self.fc1.forward(&x).relu())
            .squeeze_dim(1))
    }

    /// Grasp success probabilities [N] (sigmoid of the logits).
    pub fn scores(
        &self,
        feature_map: &Tensor,
        candidates: &Tensor,
        pixels: &Tensor,
    ) -> Result<Tensor> {
        Ok(self.logits(feature_map, candidates, pixels)?.sigmoid())
    }
}

/// Binary cross-entropy on the executed candidate only, from logits (numerically stable).
pub fn grasp_loss(logits: &Tensor, executed: i64, success: bool) -> Result<Tensor> {
    let n = logits.size();
    if n.len() != 1 || !(0..n[0]).contains(&executed) {
        return Err(Error::invalid(
            "grasp loss index",
            format!("{executed} outside {n:?}"),
        ));
    }
    let label = Tensor::from(if success { 1.0f32 } else { 0.0 });
    Ok(logits
        .get(executed)
        .binary_cross_entropy_with_logits::<Tensor>(&label, None, None, tch::Reduction::Mean))
}
