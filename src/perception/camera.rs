//! Pinhole cameras in OpenCV's optical convention (x right, y down, z forward); depth is the
//! camera-frame z in metres, not the ray length (DESIGN.md "Conventions").

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, Result};

/// Pinhole intrinsics, pixels; clipping planes, m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width, px.
    pub width: usize,
    /// Image height, px.
    pub height: usize,
    /// Focal lengths, px.
    pub fx: f64,
    pub fy: f64,
    /// Principal point, px (pixel centres are at integer + 0.5).
    pub cx: f64,
    pub cy: f64,
    /// Near and far clipping distances along the optical axis, m.
    pub near: f64,
    pub far: f64,
}

impl Intrinsics {
    /// The paper's simulated camera: 640 × 480, 54.7° perspective angle across the width
    /// (fx = fy ≈ 618.6 px), near/far 0.01/10 m.
    pub fn paper() -> Self {
        Self::from_fov(640, 480, 54.7f64.to_radians(), 0.01, 10.0)
    }

    /// Square pixels with `fov` (rad) across the larger image side.
    pub fn from_fov(width: usize, height: usize, fov: f64, near: f64, far: f64) -> Self {
        let f = width.max(height) as f64 / 2.0 / (fov / 2.0).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            near,
            far,
        }
    }

    /// Checks sizes, focal lengths and clipping planes.
    pub fn validate(&self) -> Result<()> {
        let ok = self.width > 0
            && self.height > 0
            && self.width * self.height <= 16_000_000
            && self.fx.is_finite()
            && self.fx > 0.0
            && self.fy.is_finite()
            && self.fy > 0.0
            && self.cx.is_finite()
            && self.cy.is_finite()
            && self.near > 0.0
            && self.far > self.near
            && self.far.is_finite();
        if ok {
            Ok(())
        } else {
            Err(Error::invalid("camera intrinsics", format!("{self:?}")))
        }
    }
}

/// Optional depth noise for robustness studies: Gaussian with σ = `sigma0 + sigma2 · z²`
/// (m), drawn from the "depth_noise" stream of the master seed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthNoise {
    /// Constant part of σ, m.
    pub sigma0: f64,
    /// Quadratic part of σ, 1/m.
    pub sigma2: f64,
}

impl DepthNoise {
    /// Adds noise to every valid depth (0 = no return stays 0).
    pub fn apply(&self, depth: &mut [f32], rng: &mut impl Rng) {
        let unit = Normal::new(0.0, 1.0).expect("unit normal");
        for d in depth.iter_mut().filter(|d| **d > 0.0) {
            let z = *d as f64;
            let s = self.sigma0 + self.sigma2 * z * z;
            *d = (z + s * unit.sample(rng)).max(0.0) as f32;
        }
    }
}

/// A camera: intrinsics and the pose of its optical frame in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    /// Optical frame → world.
    pub pose: Isometry3<f64>,
    /// Depth noise; `None` (default) renders exact depth.
    pub noise: Option<DepthNoise>,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with the image's up toward `up` (world frame).
    pub fn look_at(
        intrinsics: Intrinsics,
        eye: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
    ) -> Result<Self> {
        intrinsics.validate()?;
        let eye = Vector3::from(eye);
        let z = Vector3::from(target) - eye;
        let up = Vector3::from(up);
        if z.norm().is_nan()
            || z.norm() <= 1e-9
            || z.cross(&up).norm() < 1e-9 * z.norm() * up.norm().max(1e-300)
        {
            return Err(Error::invalid(
                "camera pose",
                "eye equals target, or up is parallel to the view direction",
            ));
        }
        let z = z.normalize();
        let x = z.cross(&up).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_basis_unchecked(&[x, y, z]);
        Ok(Self {
            intrinsics,
            pose: Isometry3::from_parts(
                Translation3::from(eye),
                UnitQuaternion::from_rotation_matrix(&r),
            ),
            noise: None,
        })
    }

    /// The paper's robot-mounted view: eye (−0.1, 0, 0.6) looking at the workspace centre
    /// (−0.5, 0, 0), image up toward +z.
    pub fn paper_default() -> Self {
        Self::look_at(
            Intrinsics::paper(),
            [-0.1, 0.0, 0.6],
            [-0.5, 0.0, 0.0],
            [0.0, 0.0, 1.0],
        )
        .expect("valid default camera")
    }

    /// Camera position in the world, m.
    pub fn eye(&self) -> [f64; 3] {
        self.pose.translation.vector.into()
    }

    /// Projects a world point: (u, v) in pixels (continuous; pixel centres at +0.5) and the
    /// camera-frame depth z, or `None` when it is behind the near plane.
    pub fn project(&self, world: [f64; 3]) -> Option<(f64, f64, f64)> {
        let p = self.pose.inverse_transform_point(&Point3::from(world));
        if p.z < self.intrinsics.near {
            return None;
        }
        let k = &self.intrinsics;
        Some((k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy, p.z))
    }

    /// Back-projects pixel coordinates (u, v) at depth z (camera-frame, m) to the world.
    pub fn back_project(&self, u: f64, v: f64, depth: f64) -> [f64; 3] {
        let k = &self.intrinsics;
        let p = Point3::new((u - k.cx) / k.fx * depth, (v - k.cy) / k.fy * depth, depth);
        (self.pose * p).coords.into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_focal_length() {
        let k = Intrinsics::paper();
        assert!((k.fx - 618.6).abs() < 0.2, "{}", k.fx);
    }

    #[test]
    fn default_camera_looks_down_at_the_workspace_with_up_toward_z() {
        let c = Camera::paper_default();
        let (u, v, z) = c.project([-0.5, 0.0, 0.0]).unwrap();
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        assert!((z - (0.4f64 * 0.4 + 0.36).sqrt()).abs() < 1e-12);
        // A point higher up appears higher in the image (smaller v).
        let (_, v_up, _) = c.project([-0.5, 0.0, 0.1]).unwrap();
        assert!(v_up < v);
        // Looking toward −x with z up, +y world is to the right of the image.
        let (u_right, _, _) = c.project([-0.5, 0.1, 0.0]).unwrap();
        assert!(u_right > 320.0);
        assert!(Camera::look_at(Intrinsics::paper(), [0.0; 3], [0.0; 3], [0.0, 0.0, 1.0]).is_err());
    }
}
