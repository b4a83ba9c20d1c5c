//! What fixes a model's nets and what its metadata file says — plain data, no libtorch: the
//! library reads a model's metadata (the report tells methods apart by it) without linking the
//! nets, which live in the `pushgrasp-nets` crate.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Where the rotation is applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum RotateMode {
    /// Rotate the input heightmaps and run the trunks R times (the paper's; exact equivariance).
    Inputs,
    /// Run the trunks once and rotate their feature maps (a speed variant).
    Features,
}

/// Which trunk a net uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TrunkKind {
    /// Four stride-2 3×3 conv + BN + ReLU stages and one stride-1 stage (stride 16); the CPU default.
    Light,
    /// DenseNet-121 `features` (1024 channels, stride 32), as the paper.
    Densenet121,
}

impl TrunkKind {
    /// Name used in metadata files.
    pub fn name(&self) -> &'static str {
        match self {
            TrunkKind::Light => "light",
            TrunkKind::Densenet121 => "densenet121",
        }
    }
}

/// Which method's nets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Architecture {
    /// Tang et al.: a push FCN and a 6-DoF grasp scorer.
    Paper,
    /// VPG: push and grasp FCNs.
    Vpg,
}

/// What the grasp scorer feeds its layers of a candidate's features.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum GraspInput {
    /// The features as they are (models saved before the choice existed).
    #[default]
    Raw,
    /// Centred and scaled by `grasp::FEATURE_MEAN` / `FEATURE_STD`.
    Standardised,
}

/// What to build: everything that fixes the variables' names and shapes, and how the nets
/// read their input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetSpec {
    pub architecture: Architecture,
    pub trunk: TrunkKind,
    /// Base width of the light trunk (ignored by DenseNet).
    pub light_width: i64,
    /// Push (and VPG grasp) rotations.
    pub rotations: i64,
    pub rotate: RotateMode,
    /// The paper's grasp scorer's feature input (absent in older metadata: raw).
    #[serde(default)]
    pub grasp_input: GraspInput,
    /// Kernel of the rotated map's readout conv, the head's last (absent in older metadata:
    /// 1, the pointwise head, blind to the push direction in "features" mode;
    /// docs/decisions.md "Q-networks").
    #[serde(default = "pointwise")]
    pub head_kernel: i64,
}

fn pointwise() -> i64 {
    1
}

/// Whether `k` is a head kernel the nets build: odd, 1..=7.
pub fn head_kernel_ok(k: i64) -> bool {
    (1..=7).contains(&k) && k % 2 == 1
}

/// The metadata written next to a weights file (`<file>.meta.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetsMeta {
    /// Always "pushgrasp-nets".
    pub format: String,
    pub version: u32,
    pub spec: NetSpec,
    /// Hash of the configuration the nets were trained under.
    pub config_hash: String,
    pub pushgrasp_version: String,
    pub tch_version: String,
    pub parameters: i64,
    /// Every variable's shape, by name.
    pub variables: BTreeMap<String, Vec<i64>>,
    /// What the nets expect of the observation (compared on load, with `spec`).
    #[serde(default)]
    pub observation: Option<ObservationSpec>,
    /// How the nets were trained (recorded, never compared).
    #[serde(default)]
    pub training: Option<TrainingMeta>,
}

/// The observation a saved model was trained on: a model loads only where these agree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationSpec {
    pub heightmap_rows: usize,
    pub heightmap_cols: usize,
    /// m per pixel.
    pub heightmap_resolution: f64,
    /// The grasp candidates' feature vector, in order.
    pub grasp_features: Vec<String>,
}

impl ObservationSpec {
    /// The observation of a configuration.
    pub fn of(cfg: &crate::config::Config) -> Result<Self> {
        let res = cfg.perception.heightmap_resolution_m;
        let (rows, cols) = crate::perception::heightmap::Heightmap::shape(&cfg.workspace, res)?;
        Ok(Self {
            heightmap_rows: rows,
            heightmap_cols: cols,
            heightmap_resolution: res,
            grasp_features: crate::grasp::FEATURE_NAMES
                .iter()
                .map(|s| s.to_string())
                .collect(),
        })
    }

    /// The first field that differs from `other` (named), if any.
    pub fn mismatch(&self, other: &Self) -> Option<String> {
        if self.heightmap_rows != other.heightmap_rows
            || self.heightmap_cols != other.heightmap_cols
        {
            return Some(format!(
                "observation.heightmap size: {} × {} here, {} × {} in the model",
                other.heightmap_rows,
                other.heightmap_cols,
                self.heightmap_rows,
                self.heightmap_cols
            ));
        }
        if (self.heightmap_resolution - other.heightmap_resolution).abs() > 1e-9 {
            return Some(format!(
                "observation.heightmap_resolution: {} here, {} in the model",
                other.heightmap_resolution, self.heightmap_resolution
            ));
        }
        if self.grasp_features != other.grasp_features {
            return Some(format!(
                "observation.grasp_features: {:?} here, {:?} in the model",
                other.grasp_features, self.grasp_features
            ));
        }
        None
    }
}

/// How a model was trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingMeta {
    /// "ours", "ours-push-reward" or "vpg".
    pub method: String,
    /// Reward of a push that changed the scene.
    pub push_reward: f64,
    /// What a grasp's label was (`train.grasp_label`); models saved before it: "lift".
    #[serde(default)]
    pub grasp_label: crate::learn::GraspLabel,
    /// Where exploring pushes went (`train.push_explore`); models saved before it: "uniform".
    #[serde(default)]
    pub push_explore: crate::learn::PushExplore,
    /// `train.lost_push_pixels` (0: off); models saved before it: 0.
    #[serde(default)]
    pub lost_push_pixels: u64,
    pub gamma: f64,
    /// Actions trained on.
    pub actions: u64,
    pub seed: u64,
    /// Source commit of the build that trained it.
    pub commit: String,
}

impl NetSpec {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<()> {
        if !(1..=64).contains(&self.rotations) {
            return Err(Error::invalid(
                "rotations",
                format!("must be in 1..=64, got {}", self.rotations),
            ));
        }
        if !(4..=512).contains(&self.light_width) || self.light_width % 2 != 0 {
            return Err(Error::invalid(
                "light_width",
                format!("must be even and in 4..=512, got {}", self.light_width),
            ));
        }
        if !head_kernel_ok(self.head_kernel) {
            return Err(Error::invalid(
                "head_kernel",
                format!("must be odd and in 1..=7, got {}", self.head_kernel),
            ));
        }
        Ok(())
    }
}

/// The metadata file that goes with a weights file (`<file>.meta.json`).
pub fn meta_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".meta.json");
    PathBuf::from(s)
}

/// Reads the metadata of a weights file.
pub fn read_meta(path: &Path) -> Result<NetsMeta> {
    let mp = meta_path(path);
    let text = std::fs::read_to_string(&mp).map_err(|e| Error::io(&mp, e))?;
    serde_json::from_str(&text).map_err(|e| Error::SceneFile {
        path: mp,
        line: e.line(),
        reason: e.to_string(),
    })
}
