//! Net inputs from heightmaps. Colour: RGB / 255 normalised with ImageNet's mean and standard
//! deviation. Depth: height (m, empty = 0) as (h − 0.01) / 0.03, repeated on 3 channels (VPG's
//! normalisation, so ImageNet trunks take it). Both [1, 3, rows, cols], float.

use tch::Tensor;

use pushgrasp::perception::heightmap::Heightmap;

/// ImageNet channel means.
pub const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet channel standard deviations.
pub const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Normalised colour tensor [1, 3, rows, cols].
pub fn color_tensor(h: &Heightmap) -> Tensor {
    let n = h.rows * h.cols;
    let mut v = vec![0f32; 3 * n];
    for (i, c) in h.colors.iter().enumerate() {
        for k in 0..3 {
            v[k * n + i] = (c[k] as f32 / 255.0 - MEAN[k]) / STD[k];
        }
    }
    Tensor::of_slice(&v).view([1, 3, h.rows as i64, h.cols as i64])
}

/// Normalised depth tensor [1, 3, rows, cols].
pub fn depth_tensor(h: &Heightmap) -> Tensor {
    let d: Vec<f32> = h.filled(0.0).iter().map(|x| (x - 0.01) / 0.03).collect();
    Tensor::of_slice(&d)
        .view([1, 1, h.rows as i64, h.cols as i64])
        .repeat(&[1, 3, 1, 1])
}
