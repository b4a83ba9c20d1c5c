//! What a learned policy's nets say about one observation, as plain numbers (no libtorch):
//! the push and grasp Q values, where a push may start, and the greedy order over them. The
//! nets that compute them live in the `pushgrasp-nets` crate.

use super::observation::{Action, Decision};

/// Heights above this count as occupied, m.
pub const OCCUPIED: f32 = 0.01;
/// Push starts are free pixels at least this far from every occupied pixel, m …
const PUSH_MIN_CLEARANCE: f64 = 0.01;
/// … and at most this far from one, m.
const PUSH_MAX_CLEARANCE: f64 = 0.04;

/// The nets' values on one observation.
#[derive(Clone, Debug, Default)]
pub struct QValues {
    /// Push Q, [rotations × rows × cols] row-major.
    pub push: Vec<f32>,
    /// Whether a push may start at each pixel (rows × cols).
    pub push_mask: Vec<bool>,
    /// Grasp success probability per candidate (the paper's scorer).
    pub grasp: Vec<f32>,
    /// VPG's dense top-down grasp Q, [rotations × rows × cols] (empty for the paper's nets).
    pub grasp_map: Vec<f32>,
    /// Where VPG may grasp (occupied pixels), rows × cols.
    pub grasp_mask: Vec<bool>,
    pub rows: usize,
    pub cols: usize,
    /// Wall time of the forward passes, ms.
    pub nets_ms: f64,
}

/// The best entry of a [rotations × rows × cols] map among the masked pixels: (pixel,
/// rotation, Q).
fn best_in(map: &[f32], mask: &[bool], cols: usize) -> Option<((usize, usize), usize, f32)> {
    let n = mask.len();
    let mut best: Option<((usize, usize), usize, f32)> = None;
    for (i, q) in map.iter().enumerate() {
        let p = i % n;
        if !mask[p] {
            continue;
        }
        if best.is_none_or(|b| *q > b.2) {
            best = Some(((p / cols, p % cols), i / n, *q));
        }
    }
    best
}

impl QValues {
    /// The best push (rotation, row, col) and its Q, among the allowed start pixels.
    pub fn best_push(&self) -> Option<((usize, usize), usize, f32)> {
        best_in(&self.push, &self.push_mask, self.cols)
    }

    /// VPG's best top-down grasp (pixel, rotation, Q), among the occupied pixels.
    pub fn best_topdown(&self) -> Option<((usize, usize), usize, f32)> {
        best_in(&self.grasp_map, &self.grasp_mask, self.cols)
    }

    /// The best grasp candidate and its Q.
    pub fn best_grasp(&self) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f32)> = None;
        for (i, q) in self.grasp.iter().enumerate() {
            if best.is_none_or(|b| *q > b.1) {
                best = Some((i, *q));
            }
        }
        best
    }

    /// Q of an action of this observation.
    pub fn of(&self, action: &Action) -> Option<f32> {
        match action {
            Action::Push { pixel, rotation } => self
                .push
                .get((rotation * self.rows + pixel.0) * self.cols + pixel.1)
                .copied(),
            Action::Grasp { candidate } => self.grasp.get(*candidate).copied(),
            Action::GraspTopDown { pixel, rotation } => self
                .grasp_map
                .get((rotation * self.rows + pixel.0) * self.cols + pixel.1)
                .copied(),
        }
    }
}

/// The allowed push starts of a heightmap: free pixels with an occupied pixel within
/// [`PUSH_MAX_CLEARANCE`] and none within [`PUSH_MIN_CLEARANCE`] (square neighbourhoods).
pub fn push_mask(h: &crate::perception::heightmap::Heightmap) -> Vec<bool> {
    let (rows, cols) = (h.rows, h.cols);
    let occ: Vec<bool> = h.heights.iter().map(|v| *v > OCCUPIED).collect();
    let near = |radius_m: f64| {
        let r = (radius_m / h.resolution).round() as usize;
        // Separable max filter (rows, then columns).
        let mut tmp = vec![false; rows * cols];
        for row in 0..rows {
            for col in 0..cols {
                let (a, b) = (col.saturating_sub(r), (col + r).min(cols - 1));
                tmp[row * cols + col] = occ[row * cols + a..=row * cols + b].iter().any(|x| *x);
            }
        }
        let mut out = vec![false; rows * cols];
        for row in 0..rows {
            let (a, b) = (row.saturating_sub(r), (row + r).min(rows - 1));
            for col in 0..cols {
                out[row * cols + col] = (a..=b).any(|rr| tmp[rr * cols + col]);
            }
        }
        out
    };
    let (inner, outer) = (near(PUSH_MIN_CLEARANCE), near(PUSH_MAX_CLEARANCE));
    (0..rows * cols).map(|i| outer[i] && !inner[i]).collect()
}

/// The nearest heightmap pixel to (x, y) (for a grasp centre just outside the grid).
pub fn clamp_pixel(h: &crate::perception::heightmap::Heightmap, x: f64, y: f64) -> (usize, usize) {
    let ws = &h.workspace;
    let col = ((x - ws.x[0]) / h.resolution)
        .floor()
        .clamp(0.0, (h.cols - 1) as f64);
    let row = ((y - ws.y[0]) / h.resolution)
        .floor()
        .clamp(0.0, (h.rows - 1) as f64);
    (row as usize, col as usize)
}

/// The greedy order of a Q evaluation: grasps better than the best push (best first), the
/// push, then the other grasps (the environment takes the first the arm can execute).
pub fn greedy_order(q: &QValues) -> Vec<Decision> {
    if !q.grasp_map.is_empty() {
        // VPG: the better of the two maps' best.
        let push = q.best_push();
        let grasp = q.best_topdown();
        let d = match (push, grasp) {
            // Ties go to the grasp (an untrained VPG values everything at 0).
            (Some(p), Some(g)) if g.2 >= p.2 => Some((
                Action::GraspTopDown {
                    pixel: g.0,
                    rotation: g.1,
                },
                g.2,
            )),
            (Some(p), _) => Some((
                Action::Push {
                    pixel: p.0,
                    rotation: p.1,
                },
                p.2,
            )),
            (None, Some(g)) => Some((
                Action::GraspTopDown {
                    pixel: g.0,
                    rotation: g.1,
                },
                g.2,
            )),
            (None, None) => None,
        };
        return d
            .map(|(action, s)| Decision {
                action,
                score: s as f64,
            })
            .into_iter()
            .collect();
    }
    let mut grasps: Vec<(usize, f32)> = q.grasp.iter().copied().enumerate().collect();
    grasps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let push = q.best_push().map(|(pixel, rotation, s)| Decision {
        action: Action::Push { pixel, rotation },
        score: s as f64,
    });
    let grasp = |(i, s): (usize, f32)| Decision {
        action: Action::Grasp { candidate: i },
        score: s as f64,
    };
    let split = push.as_ref().map_or(grasps.len(), |p| {
        grasps.partition_point(|g| g.1 as f64 > p.score)
    });
    let mut out: Vec<Decision> = grasps[..split].iter().copied().map(grasp).collect();
    out.extend(push);
    out.extend(grasps[split..].iter().copied().map(grasp));
    out
}
