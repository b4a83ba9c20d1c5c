//! SGD with momentum and weight decay over a group of a VarStore's variables, as
//! `torch.optim.SGD` computes it (dampening 0, no Nesterov): g ← ∇ + wd·w; b ← μ·b + g (b = g
//! on the first step); w ← w − lr·b. Written here rather than taken from tch because tch's
//! optimiser cannot save or restore its momentum buffers, and a resumed run must continue
//! with exactly the buffers it stopped with. A group may give the variables under a prefix
//! their own rate (the grasp scorer's layers, `policy.grasp_head_learning_rate`).

use std::collections::BTreeMap;
use std::path::Path;
use tch::Tensor;

use pushgrasp::error::{Error, Result};

/// One optimiser over the trainable variables whose names start with `prefix`.
pub struct Sgd {
    prefix: String,
    pub lr: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Variables under this prefix step at their own rate (the grasp scorer's layers).
    head: Option<(String, f64)>,
    buffers: BTreeMap<String, Tensor>,
    /// Steps taken.
    pub steps: u64,
}

impl Sgd {
    /// An optimiser for the variables under `prefix` (e.g. "push.").
    pub fn new(prefix: &str, lr: f64, momentum: f64, weight_decay: f64) -> Self {
        Self {
            prefix: prefix.into(),
            lr,
            momentum,
            weight_decay,
            head: None,
            buffers: BTreeMap::new(),
            steps: 0,
        }
    }

    /// The variables under `prefix` (within the group) step at `lr` instead.
    pub fn with_head(self, prefix: &str, lr: f64) -> Self {
        Self {
            head: Some((prefix.into(), lr)),
            ..self
        }
    }

    /// The learning rate of the variable `name`.
    fn lr_of(&self, name: &str) -> f64 {
        match &self.head {
            Some((prefix, lr)) if name.starts_with(prefix.as_str()) => *lr,
            _ => self.lr,
        }
    }

    fn group(&self, vs: &tch::nn::VarStore) -> Vec<(String, Tensor)> {
        vs.variables()
            .into_iter()
            .filter(|(n, t)| n.starts_with(&self.prefix) && t.requires_grad())
            .collect()
    }

    /// Zeroes the group's gradients.
    pub fn zero_grad(&self, vs: &tch::nn::VarStore) {
        for (_, mut t) in self.group(vs) {
            t.zero_grad();
        }
    }

    /// One step on the gradients the last backward pass left.
    pub fn step(&mut self, vs: &tch::nn::VarStore) {
        let (mu, wd) = (self.momentum, self.weight_decay);
        tch::no_grad(|| {
            for (name, mut w) in self.group(vs) {
                let lr = self.lr_of(&name);
                let g = w.grad();
                if !g.defined() {
                    continue;
                }
                let d = if wd != 0.0 {
                    &g + &w * wd
                } else {
                    g.shallow_clone()
                };
                let b = match self.buffers.get_mut(&name) {
                    Some(b) if mu != 0.0 => {
                        let nb = &*b * mu + &d;
                        b.copy_(&nb);
                        b.shallow_clone()
                    }
                    _ => {
                        let b = d.detach().copy();
                        self.buffers.insert(name.clone(), b.shallow_clone());
                        b
                    }
                };
                let nw = &w - &b * lr;
                w.copy_(&nw);
            }
        });
        self.steps += 1;
    }

    /// Writes the momentum buffers (libtorch's multi-tensor format).
    pub fn save(&self, path: &Path) -> Result<()> {
        let named: Vec<(&str, &Tensor)> =
            self.buffers.iter().map(|(n, t)| (n.as_str(), t)).collect();
        Tensor::save_multi(&named, path).map_err(|e| Error::Native {
            lib: "libtorch",
            message: format!("saving {}: {e}", path.display()),
        })
    }

    /// Reads buffers written by [`Sgd::save`]; each must match a variable of the group.
    pub fn load(&mut self, path: &Path, vs: &tch::nn::VarStore) -> Result<()> {
        let named = Tensor::load_multi(path).map_err(|e| Error::Native {
            lib: "libtorch",
            message: format!("reading {}: {e}", path.display()),
        })?;
        let group: BTreeMap<String, Tensor> = self.group(vs).into_iter().collect();
        self.buffers.clear();
        for (name, t) in named {
            let Some(v) = group.get(&name) else {
                return Err(Error::invalid(
                    format!("optimiser state {}", path.display()),
                    format!("{name} is not a variable of the nets"),
                ));
            };
            if v.size() != t.size() {
                return Err(Error::invalid(
                    format!("optimiser state {}", path.display()),
                    format!(
                        "{name}: shape {:?}, the variable has {:?}",
                        t.size(),
                        v.size()
                    ),
                ));
            }
            self.buffers.insert(name, t);
        }
        Ok(())
    }
}
