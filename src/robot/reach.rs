//! Mounting and reachability: the base pose and the fractions of the workspace that top-down
//! and side grasps reach (IK within limits, arm clear of the table).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::kinematics::{IkOptions, Kinematics};
use crate::config::Workspace;

/// A grasp frame: columns [approach, closing, hand axis] (DESIGN.md "Conventions").
pub fn grasp_frame(
    position: [f64; 3],
    approach: Vector3<f64>,
    closing: Vector3<f64>,
) -> Isometry3<f64> {
    let a = approach.normalize();
    let c = (closing - a * a.dot(&closing)).normalize();
    let h = a.cross(&c);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[a, c, h]));
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// A top-down grasp at `position` with the closing axis at `yaw` about +z.
pub fn top_down(position: [f64; 3], yaw: f64) -> Isometry3<f64> {
    grasp_frame(
        position,
        -Vector3::z(),
        Vector3::new(yaw.cos(), yaw.sin(), 0.0),
    )
}

/// A side grasp approaching along azimuth `azimuth` (rad about +z) tilted `tilt` below the
/// horizontal, closing vertically... or horizontally when `closing_vertical` is false.
pub fn side(position: [f64; 3], azimuth: f64, tilt: f64, closing_vertical: bool) -> Isometry3<f64> {
    let a = Vector3::new(
        azimuth.cos() * tilt.cos(),
        azimuth.sin() * tilt.cos(),
        -tilt.sin(),
    );
    let c = if closing_vertical {
        Vector3::z()
    } else {
        Vector3::new(-azimuth.sin(), azimuth.cos(), 0.0)
    };
    grasp_frame(position, a, c)
}

/// Reachability fractions of the workspace.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Reach {
    /// Grid points reached by a top-down grasp (any of 4 yaws), over the whole workspace.
    pub topdown: f64,
    /// Grid points reached by a side grasp (any of 8 azimuths, ≤ 30° from horizontal), over
    /// the centred rectangle with 80 % of the workspace's side lengths.
    pub side: f64,
    /// Points tested (top-down, side).
    pub points: (usize, usize),
    /// Grid spacing, m.
    pub spacing: f64,
}

/// Checks reachability on a grid of `spacing` (m) at heights 0.02 and 0.05 m.
pub fn reachability(kin: &Kinematics, ws: &Workspace, spacing: f64, opts: &IkOptions) -> Reach {
    reachability_with(kin, ws, spacing, opts, &|_, _| {})
}

/// [`reachability`], telling `progress(points checked, points in all)` as it goes.
pub fn reachability_with(
    kin: &Kinematics,
    ws: &Workspace,
    spacing: f64,
    opts: &IkOptions,
    progress: &dyn Fn(usize, usize),
) -> Reach {
    let grid = |x0: f64, x1: f64, y0: f64, y1: f64| {
        let nx = ((x1 - x0) / spacing).floor() as usize + 1;
        let ny = ((y1 - y0) / spacing).floor() as usize + 1;
        let mut pts = Vec::new();
        for z in [0.02, 0.05] {
            for i in 0..nx {
                for j in 0..ny {
                    pts.push([x0 + i as f64 * spacing, y0 + j as f64 * spacing, z]);
                }
            }
        }
        pts
    };
    let ok = |target: &Isometry3<f64>| {
        kin.ik(target, opts)
            .is_ok_and(|q| kin.clear_of_table(&q, -0.001) && kin.clear_of_obstacles(&q))
    };
    let all = grid(ws.x[0], ws.x[1], ws.y[0], ws.y[1]);
    let yaws = [
        0.0,
        std::f64::consts::FRAC_PI_4,
        std::f64::consts::FRAC_PI_2,
        3.0 * std::f64::consts::FRAC_PI_4,
    ];
    let (cx, cy) = ((ws.x[0] + ws.x[1]) / 2.0, (ws.y[0] + ws.y[1]) / 2.0);
    let (hx, hy) = (0.4 * (ws.x[1] - ws.x[0]), 0.4 * (ws.y[1] - ws.y[0]));
    let inner = grid(cx - hx, cx + hx, cy - hy, cy + hy);
    let total = all.len() + inner.len();
    let done = std::cell::Cell::new(0usize);
    let tick = || {
        done.set(done.get() + 1);
        if done.get().is_multiple_of(25) || done.get() == total {
            progress(done.get(), total);
        }
    };
    let top = all
        .iter()
        .filter(|p| {
            tick();
            yaws.iter().any(|&y| ok(&top_down(**p, y)))
        })
        .count();
    let azimuths: Vec<f64> = (0..8)
        .map(|k| k as f64 * std::f64::consts::FRAC_PI_4)
        .collect();
    let side_ok = inner
        .iter()
        .filter(|p| {
            tick();
            azimuths.iter().any(|&az| {
                [0.0, 30f64.to_radians()]
                    .iter()
                    .any(|&tilt| [true, false].iter().any(|&v| ok(&side(**p, az, tilt, v))))
            })
        })
        .count();
    Reach {
        topdown: top as f64 / all.len() as f64,
        side: side_ok as f64 / inner.len() as f64,
        points: (all.len(), inner.len()),
        spacing,
    }
}
