//! The push Q-network (paper III-B; VPG's FCN): colour and depth heightmaps rotated to R
//! orientations, trunk features of both concatenated, a conv head (1×1, then a k×k readout),
//! bilinear upsampling, rotated back → Q of shape [R, H, W]. Channel k scores pushing along
//! θ_k = k·360°/R, counter-clockwise about +z from +x (DESIGN.md "Conventions").

use tch::nn::{self, ModuleT};
use tch::Tensor;

use super::trunk::Trunk;
use crate::policy::spec::NetSpec;
pub use crate::policy::spec::RotateMode;
use pushgrasp::error::{Error, Result};

/// A fully convolutional net over R rotations of colour + depth heightmaps.
#[derive(Debug)]
pub struct RotatedFcn {
    color: Trunk,
    depth: Trunk,
    head: nn::SequentialT,
    /// Number of rotations (16 in the paper).
    pub rotations: i64,
    /// Where rotations are applied.
    pub rotate: RotateMode,
}

/// Rotation matrices for `affine_grid` sampling, [R, 2, 3]. With `sign` = +1 the sampled image
/// is the input rotated by −θ_k (direction k brought onto +x); with −1 it is rotated back.
fn rotation_thetas(rotations: i64, sign: f64) -> Tensor {
    let mut v = Vec::with_capacity(rotations as usize * 6);
    for k in 0..rotations {
        let a = sign * std::f64::consts::TAU * k as f64 / rotations as f64;
        let (s, c) = a.sin_cos();
        v.extend_from_slice(&[c as f32, -s as f32, 0.0, s as f32, c as f32, 0.0]);
    }
    Tensor::of_slice(&v).view([rotations, 2, 3])
}

/// Resamples each image of a batch [R, C, H, W] by its rotation (bilinear, zero padding).
fn rotate(xs: &Tensor, thetas: &Tensor) -> Tensor {
    let size = xs.size();
    let grid = Tensor::affine_grid_generator(thetas, &size, false);
    xs.grid_sampler(&grid, 0, 0, false)
}

/// [`rotate`] followed by the crop of rows and columns `lo .. lo + side`, sampling only the
/// pixels kept (each output pixel reads its own grid point alone, so the values are those of
/// the whole rotation's crop).
fn rotate_cropped(xs: &Tensor, thetas: &Tensor, lo: i64, side: i64) -> Tensor {
    let size = xs.size();
    let grid = Tensor::affine_grid_generator(thetas, &size, false)
        .narrow(1, lo, side)
        .narrow(2, lo, side);
    xs.grid_sampler(&grid, 0, 0, false)
}

/// Side of the square the heightmap is padded to so that rotation never cuts a corner:
/// ⌈side·√2⌉ rounded up to a multiple of 32 (VPG's rule; 224 → 320).
pub fn padded_side(side: i64) -> i64 {
    let diag = (side as f64 * std::f64::consts::SQRT_2).ceil() as i64;
    diag.div_euclid(32) * 32 + if diag % 32 == 0 { 0 } else { 32 }
}

impl RotatedFcn {
    /// Builds the net of `spec` (trunk, width, rotations, rotation mode, head kernel) under `p`.
    ///
    /// With rotated features a 1×1 head is pointwise, and rotating, scoring pointwise and
    /// rotating back scores every rotation alike (exactly so at multiples of 90°): only a
    /// head that sees a neighbourhood can tell the directions apart. The readout conv is
    /// `head_kernel` wide (3: a neighbourhood of 3 × 3 feature cells, 9.6 cm at stride 16);
    /// there it costs one 3 × 3 × 64 dot product per cell, where a wide first conv would
    /// cost a 128 → 64-channel layer.
    pub fn new(p: &nn::Path, spec: &NetSpec) -> Self {
        let (rotations, rotate) = (spec.rotations, spec.rotate);
        let color = Trunk::new(&(p / "color"), spec.trunk, spec.light_width);
        let depth = Trunk::new(&(p / "depth"), spec.trunk, spec.light_width);
        let c = color.channels + depth.channels;
        let hp = p / "head";
        let head = nn::seq_t()
            .add(nn::batch_norm2d(&hp / "norm0", c, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::conv2d(
                &hp / "conv0",
                c,
                64,
                1,
                nn::ConvConfig {
                    bias: false,
                    ..Default::default()
                },
            ))
            .add(nn::batch_norm2d(&hp / "norm1", 64, Default::default()))
            .add_fn(|x| x.relu())
            .add(nn::conv2d(
                &hp / "conv1",
                64,
                1,
                spec.head_kernel,
                nn::ConvConfig {
                    bias: false,
                    padding: spec.head_kernel / 2,
                    // Zero: an untrained push net values every push at 0 (docs/decisions.md),
                    // rather than at the extremes of a random map, which the argmax over
                    // R·H·W pushes would pick and the TD target would bootstrap from.
                    ws_init: nn::Init::Const(0.0),
                    ..Default::default()
                },
            ));
        Self {
            color,
            depth,
            head,
            rotations,
            rotate,
        }
    }

    /// Q maps [R, H, W] for normalised colour [1, 3, H, W] and depth [1, 3, H, W] inputs
    /// (see `policy::input`). H = W is required.
    pub fn forward_t(&self, color: &Tensor, depth: &Tensor, train: bool) -> Result<Tensor> {
        let all: Vec<i64> = (0..self.rotations).collect();
        self.forward_rotations(color, depth, &all, train)
    }

    /// Q maps [len(ks), H, W] of the rotations `ks` only (training evaluates the executed
    /// rotation alone, as VPG does; in eval mode each map equals its slice of `forward_t`).
    pub fn forward_rotations(
        &self,
        color: &Tensor,
        depth: &Tensor,
        ks: &[i64],
        train: bool,
    ) -> Result<Tensor> {
        let size = color.size();
        if size.len() != 4
            || size[0] != 1
            || size[1] != 3
            || size[2] != size[3]
            || depth.size() != size
        {
            return Err(Error::invalid(
                "push net input",
                format!(
                    "expected two [1, 3, S, S] tensors, got {:?} and {:?}",
                    size,
                    depth.size()
                ),
            ));
        }
        if ks.is_empty() || ks.iter().any(|k| !(0..self.rotations).contains(k)) {
            return Err(Error::invalid(
                "push rotations",
                format!("{ks:?}: need at least one, each in 0..{}", self.rotations),
            ));
        }
        let side = size[2];
        let padded = padded_side(side);
        let (lo, hi) = ((padded - side) / 2, padded - side - (padded - side) / 2);
        let pad = |x: &Tensor| x.constant_pad_nd(&[lo, hi, lo, hi]);
        let (c, d) = (pad(color), pad(depth));
        let r = ks.len() as i64;
        let pick = |t: Tensor| t.index_select(0, &Tensor::of_slice(ks));
        let to_k = pick(rotation_thetas(self.rotations, 1.0));
        let back = pick(rotation_thetas(self.rotations, -1.0));
        let features = match self.rotate {
            RotateMode::Inputs => {
                let c = rotate(&c.expand(&[r, 3, padded, padded], false), &to_k);
                let d = rotate(&d.expand(&[r, 3, padded, padded], false), &to_k);
                Tensor::cat(
                    &[
                        self.color.forward_t(&c, train),
                        self.depth.forward_t(&d, train),
                    ],
                    1,
                )
            }
            RotateMode::Features => {
                let f = Tensor::cat(
                    &[
                        self.color.forward_t(&c, train),
                        self.depth.forward_t(&d, train),
                    ],
                    1,
                );
                let s = f.size();
                rotate(&f.expand(&[r, s[1], s[2], s[3]], false), &to_k)
            }
        };
        let q = self.head.forward_t(&features, train);
        let q = q.upsample_bilinear2d(&[padded, padded], false, None, None);
        Ok(rotate_cropped(&q, &back, lo, side).squeeze_dim(1))
    }
}

/// Huber loss on the executed push only (paper III-A): the Q value at rotation `k`, pixel
/// (`row`, `col`) against `target`; every other entry of `q` gets zero gradient.
pub fn push_loss(q: &Tensor, k: i64, row: i64, col: i64, target: f64) -> Result<Tensor> {
    let s = q.size();
    if s.len() != 3
        || !(0..s[0]).contains(&k)
        || !(0..s[1]).contains(&row)
        || !(0..s[2]).contains(&col)
    {
        return Err(Error::invalid(
            "push loss index",
            format!("({k}, {row}, {col}) outside Q of shape {s:?}"),
        ));
    }
    if !target.is_finite() {
        return Err(Error::invalid("push loss target", format!("{target}")));
    }
    let executed = q.get(k).get(row).get(col);
    Ok(executed.huber_loss(&Tensor::from(target as f32), tch::Reduction::Mean, 1.0))
}

/// Checks a Q tensor for NaN/Inf (a diverged net is an error, not a silent action).
pub fn check_finite(q: &Tensor, what: &str) -> Result<()> {
    let bad = q.isfinite().logical_not().any().int64_value(&[]);
    if bad != 0 {
        return Err(Error::invalid(what, "contains NaN or infinite values"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn the_cropped_rotation_is_the_rotation_cropped_bit_for_bit() {
        tch::manual_seed(3);
        let x = Tensor::randn(&[16, 1, 64, 64], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let thetas = rotation_thetas(16, -1.0);
        let (lo, side) = (10, 45);
        let whole = rotate(&x, &thetas).narrow(2, lo, side).narrow(3, lo, side);
        let cropped = rotate_cropped(&x, &thetas, lo, side);
        let bits = |t: &Tensor| -> Vec<u32> {
            Vec::<f32>::from(&t.detach().flatten(0, -1))
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(whole.size(), cropped.size());
        assert_eq!(bits(&whole), bits(&cropped));
        // The gradient the training step takes through it (one executed pixel, paper III-A)
        // is the same bit for bit; a loss over every pixel sums the same terms in another
        // grouping, equal to rounding.
        let grad = |q: &Tensor, w: &Tensor| {
            Tensor::run_backward(&[(q * w).sum(Kind::Float)], &[&x], true, false).remove(0)
        };
        let one = Tensor::zeros(&[16, 1, side, side], (Kind::Float, Device::Cpu));
        let _ = one.get(5).get(0).get(20).get(31).fill_(1.0);
        assert_eq!(bits(&grad(&whole, &one)), bits(&grad(&cropped, &one)));
        let dense = Tensor::randn(&[16, 1, side, side], (Kind::Float, Device::Cpu));
        let (g1, g2) = (grad(&whole, &dense), grad(&cropped, &dense));
        let off = (&g1 - &g2).abs().max().double_value(&[]);
        let scale = g1.abs().max().double_value(&[]);
        assert!(
            scale > 0.0 && off <= 1e-5 * scale,
            "gradients differ by {off} of {scale}"
        );
    }
}
