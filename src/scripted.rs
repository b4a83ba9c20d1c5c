//! A scripted decision-maker for controller runs and benches: it looks only at the heightmap
//! (never at the simulator) and alternates a top-down grasp at the highest pixel with a push
//! toward it, cycling the 16 push directions. Learning replaces it.

use nalgebra::Isometry3;

use crate::perception::heightmap::Heightmap;
use crate::robot::reach::top_down;

/// An action for the primitives.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Push from (x, y) along θ (rad); `surface` is the local heightmap maximum, m.
    Push {
        x: f64,
        y: f64,
        theta: f64,
        surface: f64,
    },
    /// Grasp at a tool pose with an expected width, m.
    Grasp { pose: Isometry3<f64>, width: f64 },
}

/// The highest heightmap value within `radius` (m) of (x, y), 0 when empty.
pub fn local_max(h: &Heightmap, x: f64, y: f64, radius: f64) -> f64 {
    let r = (radius / h.resolution).ceil() as i64;
    let Some((row, col)) = h.pixel_of(x, y) else {
        return 0.0;
    };
    let mut best = 0.0f32;
    for dr in -r..=r {
        for dc in -r..=r {
            let (rr, cc) = (row as i64 + dr, col as i64 + dc);
            if rr >= 0 && cc >= 0 && (rr as usize) < h.rows && (cc as usize) < h.cols {
                let v = h.heights[rr as usize * h.cols + cc as usize];
                if v > best {
                    best = v;
                }
            }
        }
    }
    best as f64
}

/// The `n`-th scripted action for this heightmap, or `None` when nothing stands on the table.
pub fn decide(h: &Heightmap, n: u64) -> Option<Action> {
    let mut best = (0usize, 0.0f32);
    for (i, v) in h.heights.iter().enumerate() {
        if *v > best.1 {
            best = (i, *v);
        }
    }
    if best.1 < 0.01 {
        return None;
    }
    let [x, y] = h.world_of(best.0 / h.cols, best.0 % h.cols);
    let top = best.1 as f64;
    if n % 2 == 0 {
        let z = (top - 0.02).max(0.02);
        Some(Action::Grasp {
            pose: top_down([x, y, z], 0.0),
            width: 0.06,
        })
    } else {
        let theta = ((n / 2) % 16) as f64 * std::f64::consts::TAU / 16.0;
        let (sx, sy) = (x - 0.08 * theta.cos(), y - 0.08 * theta.sin());
        Some(Action::Push {
            x: sx,
            y: sy,
            theta,
            surface: local_max(h, sx, sy, 0.01),
        })
    }
}
