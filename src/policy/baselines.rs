//! Non-learning policies: `geometric` (the best antipodal candidate, else a push from the edge
//! of the densest cluster toward free space) and a seeded `random` floor.

use rand::Rng;

use super::observation::{Action, Decision, Observation, Policy};
use crate::rng::Stream;

/// Heights above this count as occupied, m.
const OCCUPIED: f32 = 0.01;

/// Grasps the candidate with the best antipodal quality; pushes when there is none.
#[derive(Debug, Default)]
pub struct Geometric;

impl Policy for Geometric {
    fn name(&self) -> &str {
        "geometric"
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        let best = obs
            .candidates
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.quality.total_cmp(&b.1.quality).then(b.0.cmp(&a.0)));
        if let Some((i, g)) = best {
            return Decision {
                action: Action::Grasp { candidate: i },
                score: g.quality,
            };
        }
        let (pixel, rotation) = cluster_push(obs);
        Decision {
            action: Action::Push { pixel, rotation },
            score: 0.0,
        }
    }
}

/// The push that leaves the densest cluster toward free space: the centre of the 31 × 31 px
/// window with the most occupied pixels, the rotation whose 10 cm ray from there crosses the
/// fewest occupied pixels, starting 6 cm behind the centre.
pub fn cluster_push(obs: &Observation) -> ((usize, usize), usize) {
    let h = &obs.heightmap;
    let occ = |r: i64, c: i64| {
        r >= 0
            && c >= 0
            && (r as usize) < h.rows
            && (c as usize) < h.cols
            && h.heights[r as usize * h.cols + c as usize] > OCCUPIED
    };
    // Integral image of occupancy.
    let (rows, cols) = (h.rows, h.cols);
    let mut integral = vec![0u32; (rows + 1) * (cols + 1)];
    for r in 0..rows {
        for c in 0..cols {
            let v = occ(r as i64, c as i64) as u32;
            integral[(r + 1) * (cols + 1) + c + 1] =
                v + integral[r * (cols + 1) + c + 1] + integral[(r + 1) * (cols + 1) + c]
                    - integral[r * (cols + 1) + c];
        }
    }
    let window = |r: usize, c: usize, half: usize| {
        let (r0, c0) = (r.saturating_sub(half), c.saturating_sub(half));
        let (r1, c1) = ((r + half + 1).min(rows), (c + half + 1).min(cols));
        integral[r1 * (cols + 1) + c1] + integral[r0 * (cols + 1) + c0]
            - integral[r0 * (cols + 1) + c1]
            - integral[r1 * (cols + 1) + c0]
    };
    let mut centre = (rows / 2, cols / 2);
    let mut most = 0;
    for r in 0..rows {
        for c in 0..cols {
            let n = window(r, c, 15);
            if n > most {
                most = n;
                centre = (r, c);
            }
        }
    }
    let r_count = obs.rotations.max(1);
    let steps = (0.10 / h.resolution) as i64;
    let mut best = (u32::MAX, 0);
    for k in 0..r_count {
        let theta = std::f64::consts::TAU * k as f64 / r_count as f64;
        let (dx, dy) = (theta.cos(), theta.sin());
        let mut blocked = 0;
        for s in 8..=steps {
            let (c, r) = (
                centre.1 as f64 + dx * s as f64,
                centre.0 as f64 + dy * s as f64,
            );
            if occ(r.round() as i64, c.round() as i64) {
                blocked += 1;
            }
        }
        // Never toward the workspace's edge: an object pushed out is lost.
        let margin = 0.06 / h.resolution;
        let (ec, er) = (
            centre.1 as f64 + dx * (steps as f64 + margin),
            centre.0 as f64 + dy * (steps as f64 + margin),
        );
        if ec < 0.0 || er < 0.0 || ec >= cols as f64 || er >= rows as f64 {
            blocked += 10_000;
        }
        if blocked < best.0 {
            best = (blocked, k);
        }
    }
    let theta = std::f64::consts::TAU * best.1 as f64 / r_count as f64;
    let back = 0.06 / h.resolution;
    let r = (centre.0 as f64 - theta.sin() * back)
        .round()
        .clamp(0.0, (rows - 1) as f64) as usize;
    let c = (centre.1 as f64 - theta.cos() * back)
        .round()
        .clamp(0.0, (cols - 1) as f64) as usize;
    ((r, c), best.1)
}

/// Seeded random actions: a candidate half the time (when any), else a push at an occupied
/// pixel's neighbourhood in a random direction.
pub struct RandomPolicy {
    rng: Stream,
}

impl RandomPolicy {
    /// A random policy drawing from `rng`.
    pub fn new(rng: Stream) -> Self {
        Self { rng }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> &str {
        "random"
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        if !obs.candidates.is_empty() && self.rng.gen_bool(0.5) {
            let i = self.rng.gen_range(0..obs.candidates.len());
            return Decision {
                action: Action::Grasp { candidate: i },
                score: obs.candidates[i].quality,
            };
        }
        let h = &obs.heightmap;
        let occupied: Vec<usize> = (0..h.heights.len())
            .filter(|&i| h.heights[i] > OCCUPIED)
            .collect();
        let i = if occupied.is_empty() {
            self.rng.gen_range(0..h.heights.len())
        } else {
            occupied[self.rng.gen_range(0..occupied.len())]
        };
        let rotation = self.rng.gen_range(0..obs.rotations.max(1));
        Decision {
            action: Action::Push {
                pixel: (i / h.cols, i % h.cols),
                rotation,
            },
            score: 0.0,
        }
    }
}
