//! Perception parameters: the config's `[perception]` and its cameras.

use serde::{Deserialize, Serialize};

use crate::config::{all_positive, bad, nonneg};
use crate::error::Result;

/// One camera: a pinhole at `eye` looking at `target` (DESIGN.md "Conventions").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Camera position, m, world frame. Default [-0.1, 0, 0.6] (the paper's robot-mounted view).
    pub eye: [f64; 3],
    /// Point looked at, m. Default the workspace centre [-0.5, 0, 0].
    pub target: [f64; 3],
    /// World direction that is up in the image. Default [0, 0, 1].
    pub up: [f64; 3],
    /// Image width, px. Default 640.
    pub width: usize,
    /// Image height, px. Default 480.
    pub height: usize,
    /// Perspective angle across the larger side, degrees. Default 54.7 (fx = fy ≈ 618.6 px).
    pub fov_deg: f64,
    /// Near clipping distance, m. Default 0.01.
    pub near_m: f64,
    /// Far clipping distance, m. Default 10.
    pub far_m: f64,
    /// Depth noise σ = sigma0 + sigma2·z² (m); both 0 (default) = exact depth.
    pub noise_sigma0_m: f64,
    /// Quadratic depth-noise coefficient, 1/m. Default 0.
    pub noise_sigma2_per_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            eye: [-0.1, 0.0, 0.6],
            target: [-0.5, 0.0, 0.0],
            up: [0.0, 0.0, 1.0],
            width: 640,
            height: 480,
            fov_deg: 54.7,
            near_m: 0.01,
            far_m: 10.0,
            noise_sigma0_m: 0.0,
            noise_sigma2_per_m: 0.0,
        }
    }
}

/// Perception parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// The cameras (`[[perception.cameras]]`). Default two: the paper's view from (−0.1, 0, 0.6)
    /// and an opposite one from (−0.9, 0, 0.6), so that objects show opposing faces to the
    /// antipodal test (the paper's real set-up also fused a second, side-view camera).
    pub cameras: Vec<CameraConfig>,
    /// Heightmap pixel size, m. Default 0.002 (224 × 224 over the workspace).
    pub heightmap_resolution_m: f64,
    /// Points less than this above the table are the table, m. Default 0.002.
    pub table_clearance_m: f64,
    /// Statistical outlier removal neighbours; 0 (default) = off.
    pub outlier_k: usize,
    /// Statistical outlier removal threshold, standard deviations. Default 1.0.
    pub outlier_std: f64,
    /// The depth unit the cameras deliver, m: depth is rounded to whole units as a 16-bit
    /// sensor reports it (RealSense: 1 mm), so the frames `render` writes are exactly what
    /// the robot saw. Default 0.001; 0 = unrounded float depth.
    pub depth_unit_m: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            cameras: vec![
                CameraConfig::default(),
                CameraConfig {
                    eye: [-0.9, 0.0, 0.6],
                    ..CameraConfig::default()
                },
            ],
            heightmap_resolution_m: 0.002,
            table_clearance_m: 0.002,
            outlier_k: 0,
            outlier_std: 1.0,
            depth_unit_m: 0.001,
        }
    }
}

impl CameraConfig {
    pub(crate) fn validate(&self, o: &str, i: usize) -> Result<()> {
        let c = self;
        let f = |name: &str| format!("perception.cameras[{i}].{name}");
        if c.width == 0 || c.height == 0 || c.width * c.height > 16_000_000 {
            return Err(bad(o, &f("width"), "image must be 1..16M pixels"));
        }
        if !(c.fov_deg > 0.0 && c.fov_deg < 179.0) {
            return Err(bad(o, &f("fov_deg"), "must be in (0, 179) degrees"));
        }
        if !(c.near_m > 0.0 && c.far_m > c.near_m && c.far_m.is_finite()) {
            return Err(bad(o, &f("near_m"), "need 0 < near_m < far_m"));
        }
        if c.eye
            .iter()
            .chain(&c.target)
            .chain(&c.up)
            .any(|v| !v.is_finite())
        {
            return Err(bad(o, &f("eye"), "eye, target and up must be finite"));
        }
        if !nonneg(c.noise_sigma0_m) || !nonneg(c.noise_sigma2_per_m) {
            return Err(bad(
                o,
                &f("noise_sigma0_m"),
                "noise coefficients must be >= 0",
            ));
        }
        Ok(())
    }
}

impl PerceptionConfig {
    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        if self.cameras.is_empty() {
            return Err(bad(o, "perception.cameras", "needs at least one camera"));
        }
        for (i, c) in self.cameras.iter().enumerate() {
            c.validate(o, i)?;
        }
        all_positive(
            o,
            "perception",
            &[
                ("heightmap_resolution_m", self.heightmap_resolution_m),
                ("outlier_std", self.outlier_std),
            ],
        )?;
        if !nonneg(self.table_clearance_m) {
            return Err(bad(o, "perception.table_clearance_m", "must be >= 0"));
        }
        let u = self.depth_unit_m;
        if !(u == 0.0 || (1e-5..=0.01).contains(&u)) {
            return Err(bad(
                o,
                "perception.depth_unit_m",
                "must be 0 (float depth) or in [0.00001, 0.01] m",
            ));
        }
        Ok(())
    }
}
