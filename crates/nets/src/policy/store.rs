//! The nets of a policy in one VarStore, seeded initialisation, save/load with a metadata
//! file, ImageNet weights for DenseNet trunks, and the push net's target copy.

use std::collections::BTreeMap;
use std::path::Path;
use tch::nn;
use tch::{Device, Tensor};

use super::grasp_net::GraspNet;
use super::push_net::RotatedFcn;
use super::trunk::TrunkKind;
use super::vpg::VpgNets;
use crate::policy::spec;
pub use crate::policy::spec::{Architecture, NetSpec, NetsMeta, ObservationSpec, TrainingMeta};
use pushgrasp::error::{Error, Result};

/// The nets themselves.
#[derive(Debug)]
pub enum NetsKind {
    Paper { push: RotatedFcn, grasp: GraspNet },
    Vpg(VpgNets),
}

/// A policy's nets and the VarStore that owns their variables.
pub struct Nets {
    pub vs: nn::VarStore,
    pub spec: NetSpec,
    pub nets: NetsKind,
}

impl Nets {
    /// Builds the nets with weights initialised from `seed` (via `tch::manual_seed`).
    pub fn new(spec: NetSpec, seed: u64) -> Result<Self> {
        spec.validate()?;
        let _guard = super::torch::INIT_LOCK
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        tch::manual_seed(seed as i64);
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root();
        let nets = match spec.architecture {
            Architecture::Paper => NetsKind::Paper {
                push: RotatedFcn::new(&(&root / "push"), &spec),
                grasp: GraspNet::new(
                    &(&root / "grasp"),
                    spec.trunk,
                    spec.light_width,
                    spec.grasp_input,
                ),
            },
            Architecture::Vpg => NetsKind::Vpg(VpgNets::new(&(&root / "vpg"), &spec)),
        };
        Ok(Self { vs, spec, nets })
    }

    /// Number of scalar parameters (trainable variables).
    pub fn parameters(&self) -> i64 {
        self.vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum()
    }

    /// Parameters of the variables whose names start with `prefix`.
    pub fn parameters_under(&self, prefix: &str) -> i64 {
        self.vs
            .variables()
            .iter()
            .filter(|(n, t)| n.starts_with(prefix) && t.requires_grad())
            .map(|(_, t)| t.numel() as i64)
            .sum()
    }

    fn meta(&self, config_hash: &str) -> NetsMeta {
        self.meta_with(config_hash, None, None)
    }

    fn meta_with(
        &self,
        config_hash: &str,
        observation: Option<ObservationSpec>,
        training: Option<TrainingMeta>,
    ) -> NetsMeta {
        NetsMeta {
            format: "pushgrasp-nets".into(),
            version: 1,
            spec: self.spec,
            config_hash: config_hash.into(),
            pushgrasp_version: env!("CARGO_PKG_VERSION").into(),
            tch_version: "0.10.3".into(),
            parameters: self.parameters(),
            variables: self
                .vs
                .variables()
                .into_iter()
                .map(|(n, t)| (n, t.size()))
                .collect(),
            observation,
            training,
        }
    }

    /// Writes the weights (libtorch's format) and `<path>.meta.json`.
    pub fn save(&self, path: &Path, config_hash: &str) -> Result<()> {
        save_sorted(&self.vs, path)?;
        let meta = serde_json::to_string_pretty(&self.meta(config_hash))
            .map_err(|e| Error::invalid("nets metadata", e.to_string()))?;
        let mp = spec::meta_path(path);
        std::fs::write(&mp, meta + "\n").map_err(|e| Error::io(mp, e))
    }

    /// Writes the weights and metadata with the observation of `cfg` and how they were trained.
    pub fn save_with(
        &self,
        path: &Path,
        config_hash: &str,
        cfg: &pushgrasp::config::Config,
        training: Option<&TrainingMeta>,
    ) -> Result<()> {
        let tmp = path.with_extension("ot.tmp");
        save_sorted(&self.vs, &tmp)?;
        let meta = self.meta_with(
            config_hash,
            Some(ObservationSpec::of(cfg)?),
            training.cloned(),
        );
        let text = serde_json::to_string_pretty(&meta)
            .map_err(|e| Error::invalid("nets metadata", e.to_string()))?;
        let mp = spec::meta_path(path);
        let mtmp = mp.with_extension("json.tmp");
        std::fs::write(&mtmp, text + "\n").map_err(|e| Error::io(&mtmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        std::fs::rename(&mtmp, &mp).map_err(|e| Error::io(&mp, e))
    }

    /// Loads a saved model for a configuration: the architecture from its metadata, checked
    /// against the configuration's observation (a model of another heightmap or feature
    /// layout is an error naming the field; other settings may differ).
    pub fn load_model(path: &Path, cfg: &pushgrasp::config::Config) -> Result<(Self, NetsMeta)> {
        let meta = spec::read_meta(path)?;
        if let Some(o) = &meta.observation {
            if let Some(m) = o.mismatch(&ObservationSpec::of(cfg)?) {
                return Err(Error::invalid(format!("model {}", path.display()), m));
            }
        }
        let nets = Self::load(path, meta.spec)?;
        Ok((nets, meta))
    }

    /// Loads nets saved by [`Nets::save`]. A file made for another architecture, trunk or
    /// shape — or a truncated file — is an error naming the difference.
    pub fn load(path: &Path, spec: NetSpec) -> Result<Self> {
        let meta = spec::read_meta(path)?;
        if meta.format != "pushgrasp-nets" || meta.version != 1 {
            return Err(Error::invalid(
                format!("nets file {}", path.display()),
                format!("format {:?} version {}", meta.format, meta.version),
            ));
        }
        if meta.spec != spec {
            return Err(Error::invalid(
                format!("nets file {}", path.display()),
                format!("made for {:?}, but {:?} was asked for", meta.spec, spec),
            ));
        }
        let mut nets = Self::new(spec, 0)?;
        let expected: BTreeMap<String, Vec<i64>> = nets
            .vs
            .variables()
            .into_iter()
            .map(|(n, t)| (n, t.size()))
            .collect();
        if expected != meta.variables {
            return Err(Error::invalid(
                format!("nets file {}", path.display()),
                "its variables do not match this build's nets",
            ));
        }
        nets.vs.load(path).map_err(|e| Error::Native {
            lib: "libtorch",
            message: format!("loading {}: {e}", path.display()),
        })?;
        Ok(nets)
    }

    /// Loads torchvision DenseNet-121 ImageNet weights (`features.*` names; a `.ot` file written
    /// by tch or a `.npz` of the state dict) into every DenseNet trunk. Returns tensors copied.
    pub fn load_imagenet(&mut self, path: &Path) -> Result<usize> {
        if self.spec.trunk != TrunkKind::Densenet121 {
            return Err(Error::invalid(
                "ImageNet weights",
                "apply only to densenet121 trunks",
            ));
        }
        let err = |e: tch::TchError| Error::Native {
            lib: "libtorch",
            message: format!("reading {}: {e}", path.display()),
        };
        let named = if path.extension().is_some_and(|e| e == "npz") {
            Tensor::read_npz(path).map_err(err)?
        } else {
            Tensor::load_multi(path).map_err(err)?
        };
        let vars = self.vs.variables();
        let mut copied = 0;
        for (name, src) in &named {
            if !name.starts_with("features.") {
                continue;
            }
            for (_, var) in vars.iter().filter(|(v, _)| {
                v.ends_with(name.as_str())
                    && v.len() > name.len()
                    && v.as_bytes()[v.len() - name.len() - 1] == b'.'
            }) {
                if var.size() != src.size() {
                    return Err(Error::invalid(
                        format!("ImageNet weights {}", path.display()),
                        format!("{name}: shape {:?}, trunk has {:?}", src.size(), var.size()),
                    ));
                }
                tch::no_grad(|| {
                    let mut v = var.shallow_clone();
                    v.copy_(src)
                });
                copied += 1;
            }
        }
        if copied == 0 {
            return Err(Error::invalid(
                format!("ImageNet weights {}", path.display()),
                "no `features.*` tensor matched a trunk",
            ));
        }
        Ok(copied)
    }
}

/// A frozen copy of the paper's push net, θ⁻ of the TD target (paper III-A).
pub struct TargetNet {
    vs: nn::VarStore,
    /// The copied push net.
    pub push: RotatedFcn,
}

impl TargetNet {
    /// A target copy of `nets`' push net (paper architecture only).
    pub fn new(nets: &Nets) -> Result<Self> {
        if nets.spec.architecture != Architecture::Paper {
            return Err(Error::invalid(
                "target net",
                "only the paper's push net has a target copy",
            ));
        }
        let mut vs = nn::VarStore::new(Device::Cpu);
        let push = RotatedFcn::new(&(&vs.root() / "push"), &nets.spec);
        vs.copy(&nets.vs).map_err(crate::torch_error)?;
        vs.freeze();
        Ok(Self { vs, push })
    }

    /// Writes the target's weights (libtorch's format).
    pub fn save(&self, path: &Path) -> Result<()> {
        save_sorted(&self.vs, path)
    }

    /// Reads weights written by [`TargetNet::save`].
    pub fn load(&mut self, path: &Path) -> Result<()> {
        self.vs.load(path).map_err(|e| Error::Native {
            lib: "libtorch",
            message: format!("loading {}: {e}", path.display()),
        })
    }

    /// Hard update: θ⁻ ← θ.
    pub fn hard_update(&mut self, nets: &Nets) -> Result<()> {
        self.vs.copy(&nets.vs).map_err(crate::torch_error)?;
        Ok(())
    }

    /// Soft update: θ⁻ ← τ·θ + (1 − τ)·θ⁻.
    pub fn soft_update(&mut self, nets: &Nets, tau: f64) -> Result<()> {
        if !(0.0..=1.0).contains(&tau) {
            return Err(Error::invalid(
                "soft update tau",
                format!("must be in [0, 1], got {tau}"),
            ));
        }
        let src = nets.vs.variables();
        tch::no_grad(|| {
            for (name, mut t) in self.vs.variables() {
                let s = src.get(&name).ok_or_else(|| {
                    Error::invalid("target net", format!("{name} missing in the source"))
                })?;
                let mixed = &t * (1.0 - tau) + s * tau;
                t.copy_(&mixed);
            }
            Ok(())
        })
    }
}

/// Writes a var store's weights (libtorch's multi-tensor format, which `VarStore::load` reads)
/// in the order of their names: `VarStore::save` writes them in its hash map's order, which
/// changes from process to process, so two identical runs wrote files that differed in every
/// byte (the weights the same).
fn save_sorted(vs: &tch::nn::VarStore, path: &Path) -> Result<()> {
    let mut named: Vec<(String, tch::Tensor)> = vs.variables().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    tch::Tensor::save_multi(&named, path).map_err(|e| Error::Native {
        lib: "libtorch",
        message: format!("saving {}: {e}", path.display()),
    })
}
