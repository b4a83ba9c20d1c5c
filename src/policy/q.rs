//! What a learned policy's nets say about one observation, as plain numbers (no libtorch):
//! the push and grasp Q values, where a push may start, and the greedy order over them. The
//! nets that compute them live in the `pushgrasp-nets` crate.

use std::cmp::Ordering::Greater;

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
    /// Whether a push may start at each pixel, every rotation alike (rows × cols), or per
    /// rotation ([rotations × rows × cols], [`stroke_mask`]): [`QValues::push_allowed`].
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

/// The best entry of a [rotations × rows × cols] map among the masked entries (a mask of
/// rows × cols masks every rotation alike): (pixel, rotation, Q).
fn best_in(
    map: &[f32],
    mask: &[bool],
    rows: usize,
    cols: usize,
) -> Option<((usize, usize), usize, f32)> {
    let n = rows * cols;
    if n == 0 || mask.is_empty() {
        return None;
    }
    let mut best: Option<((usize, usize), usize, f32)> = None;
    for (i, q) in map.iter().enumerate() {
        let p = i % n;
        if !mask[i % mask.len()] {
            continue;
        }
        if best.is_none_or(|b| *q > b.2) {
            best = Some(((p / cols, p % cols), i / n, *q));
        }
    }
    best
}

impl QValues {
    /// Whether the push from pixel index `p` (row · cols + col) along `rotation` is allowed.
    pub fn push_allowed(&self, p: usize, rotation: usize) -> bool {
        let n = self.rows * self.cols;
        let m = &self.push_mask;
        !m.is_empty() && m[(rotation * n + p) % m.len()]
    }

    /// The best push (rotation, row, col) and its Q, among the allowed start pixels.
    pub fn best_push(&self) -> Option<((usize, usize), usize, f32)> {
        best_in(&self.push, &self.push_mask, self.rows, self.cols)
    }

    /// VPG's best top-down grasp (pixel, rotation, Q), among the occupied pixels.
    pub fn best_topdown(&self) -> Option<((usize, usize), usize, f32)> {
        best_in(&self.grasp_map, &self.grasp_mask, self.rows, self.cols)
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

/// `pixel_mask` (rows × cols, [`push_mask`]) per rotation: [rotations × rows × cols], a push
/// allowed where its start is and `strokes` offers it; `pixel_mask` itself where `strokes`
/// offers every push.
pub fn stroke_mask(
    pixel_mask: Vec<bool>,
    h: &crate::perception::heightmap::Heightmap,
    rotations: usize,
    strokes: &crate::control::params::Strokes,
) -> Vec<bool> {
    if strokes.inside.is_none() || strokes.min_m <= 0.0 {
        return pixel_mask;
    }
    let n = h.rows * h.cols;
    let mut out = vec![false; rotations * n];
    for k in 0..rotations {
        let theta = std::f64::consts::TAU * k as f64 / rotations as f64;
        let (cos, sin) = (theta.cos(), theta.sin());
        for p in (0..n).filter(|&p| pixel_mask[p]) {
            let [x, y] = h.world_of(p / h.cols, p % h.cols);
            out[k * n + p] = strokes.offered_along(x, y, cos, sin);
        }
    }
    out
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

/// VPG's top-down grasps ranked in the greedy order, at most (the environment checks the
/// first [`crate::env::MAX_REACH_CHECKS`] distinct hands among them for reachability).
pub const TOPDOWN_RANKED: usize = 512;

/// Pushes ranked in the greedy order, at most (the environment checks the first
/// [`crate::env::MAX_PUSH_CHECKS`] distinct starts among them for reachability).
pub const PUSH_RANKED: usize = 256;

/// The `k` best entries of a [rotations × rows × cols] `map` where `mask` allows them (a mask
/// of rows × cols masks every rotation alike), best first (ties to the lower index, as
/// [`best_in`]); knocked-out (non-finite) entries left out: (pixel, rotation, Q).
fn ranked_in(
    map: &[f32],
    mask: &[bool],
    rows: usize,
    cols: usize,
    k: usize,
) -> Vec<((usize, usize), usize, f32)> {
    let n = rows * cols;
    if n == 0 || mask.is_empty() {
        return Vec::new();
    }
    let mut all: Vec<(usize, f32)> = map
        .iter()
        .enumerate()
        .filter(|(i, v)| mask[i % mask.len()] && v.is_finite())
        .map(|(i, v)| (i, *v))
        .collect();
    let order = |a: &(usize, f32), b: &(usize, f32)| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0));
    if all.len() > k {
        all.select_nth_unstable_by(k, order);
        all.truncate(k);
    }
    all.sort_by(order);
    all.into_iter()
        .map(|(i, v)| (((i % n) / cols, (i % n) % cols), i / n, v))
        .collect()
}

/// The `k` best top-down grasps among the occupied pixels ([`ranked_in`]).
fn ranked_topdown(q: &QValues, k: usize) -> Vec<((usize, usize), usize, f32)> {
    ranked_in(&q.grasp_map, &q.grasp_mask, q.rows, q.cols, k)
}

/// The [`PUSH_RANKED`] best allowed pushes as decisions, best first ([`ranked_in`]).
fn ranked_pushes(q: &QValues) -> Vec<Decision> {
    ranked_in(&q.push, &q.push_mask, q.rows, q.cols, PUSH_RANKED)
        .into_iter()
        .map(|(pixel, rotation, s)| Decision {
            action: Action::Push { pixel, rotation },
            score: s as f64,
        })
        .collect()
}

/// The greedy order of a Q evaluation: the grasp candidates and the [`PUSH_RANKED`] best pushes
/// merged by Q, best first, a grasp before a push only when strictly better (the environment
/// takes the first the arm can execute, so an unreachable best push gives way to the next best
/// action).
pub fn greedy_order(q: &QValues) -> Vec<Decision> {
    if !q.grasp_map.is_empty() {
        // VPG: the better of the two maps' best — its top-down grasps best first down to the
        // best push (ties go to the grasp: an untrained VPG values everything at 0), then the
        // pushes, then the other grasps, so that the environment takes the best action the
        // arm can execute.
        let pushes = ranked_pushes(q);
        let floor = pushes.first().map_or(f32::NEG_INFINITY, |p| p.score as f32);
        let (above, below): (Vec<Decision>, Vec<Decision>) = ranked_topdown(q, TOPDOWN_RANKED)
            .into_iter()
            .map(|(pixel, rotation, s)| Decision {
                action: Action::GraspTopDown { pixel, rotation },
                score: s as f64,
            })
            .partition(|d| d.score as f32 >= floor);
        let mut out = above;
        out.extend(pushes);
        out.extend(below);
        if out.is_empty() {
            // Nothing but knocked-out grasps: the best of them, as before.
            out.extend(q.best_topdown().map(|(pixel, rotation, s)| Decision {
                action: Action::GraspTopDown { pixel, rotation },
                score: s as f64,
            }));
        }
        return out;
    }
    let mut grasps: Vec<(usize, f32)> = q.grasp.iter().copied().enumerate().collect();
    grasps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let grasp = |(i, s): (usize, f32)| Decision {
        action: Action::Grasp { candidate: i },
        score: s as f64,
    };
    // Merged by Q, a grasp before a push only when strictly better.
    let mut pushes = ranked_pushes(q).into_iter().peekable();
    let mut out = Vec::with_capacity(grasps.len() + PUSH_RANKED);
    for g in grasps {
        let grasp_better = |p: &Decision| (g.1 as f64).partial_cmp(&p.score) == Some(Greater);
        while let Some(p) = pushes.next_if(|p| !grasp_better(p)) {
            out.push(p);
        }
        out.push(grasp(g));
    }
    out.extend(pushes);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vpg_ranks_its_grasps_down_to_the_best_push_then_the_pushes_then_the_other_grasps() {
        // 2 rotations of a 2 × 2 map; pixel 3 is free (no grasp there), pixel 0 may start a push.
        let q = QValues {
            push: vec![0.4, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
            push_mask: vec![true, false, false, false],
            grasp_map: vec![0.3, 0.9, 0.5, 2.0, 0.4, 0.2, 0.7, 0.0],
            grasp_mask: vec![true, true, true, false],
            rows: 2,
            cols: 2,
            ..QValues::default()
        };
        let got: Vec<Action> = greedy_order(&q).into_iter().map(|d| d.action).collect();
        let g = |pixel, rotation| Action::GraspTopDown { pixel, rotation };
        assert_eq!(
            got,
            vec![
                g((0, 1), 0),
                g((1, 0), 1),
                g((1, 0), 0),
                g((0, 0), 1),
                Action::Push {
                    pixel: (0, 0),
                    rotation: 0
                },
                Action::Push {
                    pixel: (0, 0),
                    rotation: 1
                },
                g((0, 0), 0),
                g((0, 1), 1),
            ]
        );
        // A knocked-out map still offers its best entry.
        let out = QValues {
            grasp_map: vec![f32::NEG_INFINITY; 8],
            push_mask: vec![false; 4],
            ..q
        };
        assert_eq!(greedy_order(&out).len(), 1);
    }

    #[test]
    fn grasps_and_the_best_pushes_are_merged_by_q_a_push_first_on_ties() {
        // 2 rotations of a 2 × 2 map; pixel 3 may not start a push, one entry is knocked out.
        let q = QValues {
            push: vec![0.5, 0.2, f32::NAN, 0.9, 0.3, 0.0, 0.3, 0.1],
            push_mask: vec![true, true, true, false],
            grasp: vec![0.3, 0.6, 0.05],
            rows: 2,
            cols: 2,
            ..QValues::default()
        };
        let got: Vec<Action> = greedy_order(&q).into_iter().map(|d| d.action).collect();
        let p = |pixel, rotation| Action::Push { pixel, rotation };
        let g = |candidate| Action::Grasp { candidate };
        assert_eq!(
            got,
            vec![
                g(1),
                p((0, 0), 0),
                p((0, 0), 1),
                p((1, 0), 1),
                g(0),
                p((0, 1), 0),
                g(2),
                p((0, 1), 1),
            ]
        );
        assert_eq!(greedy_order(&q)[1].score, q.best_push().unwrap().2 as f64);
    }

    #[test]
    fn a_mask_per_rotation_keeps_the_best_push_to_its_allowed_rotations() {
        // 2 rotations of a 2 × 2 map; the best entry (rotation 1, pixel 2) is masked.
        let mut q = QValues {
            push: vec![0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.9, 0.5],
            push_mask: vec![true, true, true, true],
            rows: 2,
            cols: 2,
            ..QValues::default()
        };
        assert_eq!(q.best_push(), Some(((1, 0), 1, 0.9)));
        q.push_mask = vec![true, true, true, false, true, true, false, true];
        assert_eq!(q.best_push(), Some(((1, 1), 1, 0.5)));
        assert!(q.push_allowed(2, 0) && !q.push_allowed(2, 1) && !q.push_allowed(3, 0));
        q.push_mask = vec![false; 8];
        assert_eq!(q.best_push(), None);
    }

    #[test]
    fn the_stroke_mask_leaves_out_the_pushes_that_would_stop_short_at_the_edge() {
        use crate::control::params::ControlConfig;
        let ws = crate::config::Workspace::default();
        let h = crate::perception::heightmap::Heightmap::bare(&ws, 0.002).unwrap();
        let (rows, cols) = (h.rows, h.cols);
        let mut c = ControlConfig {
            push_keep_inside: false,
            ..ControlConfig::default()
        };
        let every = vec![true; rows * cols];
        // Off: the pixel mask itself.
        assert_eq!(stroke_mask(every.clone(), &h, 16, &c.strokes(&ws)), every);
        c.push_keep_inside = true;
        let m = stroke_mask(every, &h, 16, &c.strokes(&ws));
        assert_eq!(m.len(), 16 * rows * cols);
        let n = rows * cols;
        let at = |row: usize, col: usize, k: usize| m[k * n + row * cols + col];
        // At the +x edge's middle: pushing along -x (rotation 8) offered, along +x (0) not.
        let (r, last) = (rows / 2, cols - 1);
        assert!(at(r, last, 8) && !at(r, last, 0));
        // In the middle every rotation is offered.
        assert!((0..16).all(|k| at(rows / 2, cols / 2, k)));
    }
}
