//! The paper's learned policy: the push FCN's R-rotation Q map and the grasp scorer's Q over
//! every candidate, greedy on the larger (paper III), ε-greedy while training.
//!
//! Pushes are considered only where they can touch something: free table pixels between
//! 1 and 4 cm from an occupied pixel (a push lowers its fingertips to the highest point within
//! ±1 cm of its start, so a start on or beside an object would ride over it, and one far from
//! every object moves nothing). Exploration, with probability ε, picks the primitive at random
//! (a grasp only when there are candidates) and then an action of it uniformly at random.

use rand::seq::SliceRandom;
use rand::Rng;
use tch::Tensor;

use super::grasp_net::GRASP_FEATURES;
use super::observation::{Action, Decision, Observation, Policy};
use super::store::{Nets, NetsKind};
use super::{input, push_net};
use crate::error::{Error, Result};
use crate::rng::Stream;

/// Heights above this count as occupied, m.
const OCCUPIED: f32 = 0.01;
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

/// The candidates' features [N, F] and heightmap pixels [N, 2] as the grasp net takes them.
pub fn candidate_tensors(obs: &Observation, centre: [f64; 3]) -> (Tensor, Tensor) {
    let h = &obs.heightmap;
    let n = obs.candidates.len() as i64;
    let feats: Vec<f32> = obs
        .candidates
        .iter()
        .flat_map(|g| g.features(centre))
        .collect();
    let pixels: Vec<i64> = obs
        .candidates
        .iter()
        .flat_map(|g| {
            let t = g.pose.translation.vector;
            let (row, col) = h
                .pixel_of(t.x, t.y)
                .unwrap_or_else(|| clamp_pixel(h, t.x, t.y));
            [row as i64, col as i64]
        })
        .collect();
    (
        Tensor::of_slice(&feats).view([n, GRASP_FEATURES]),
        Tensor::of_slice(&pixels).view([n, 2]),
    )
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

/// Q values of the nets on `obs` (eval mode, no gradient): the paper's push map and grasp
/// scorer, or VPG's two dense maps.
pub fn evaluate(nets: &Nets, obs: &Observation, centre: [f64; 3]) -> Result<QValues> {
    let t0 = std::time::Instant::now();
    let h = &obs.heightmap;
    let (color, depth) = (input::color_tensor(h), input::depth_tensor(h));
    let flat = |q: &Tensor| Vec::<f32>::from(&q.flatten(0, -1));
    tch::no_grad(|| {
        let (push_q, grasp_q, grasp_map, grasp_mask) = match &nets.nets {
            NetsKind::Paper { push, grasp } => {
                let q = push.forward_t(&color, &depth, false)?;
                push_net::check_finite(&q, "push Q map")?;
                let grasp_q = if obs.candidates.is_empty() {
                    Vec::new()
                } else {
                    let (f, p) = candidate_tensors(obs, centre);
                    let fmap = grasp.feature_map(&color, false)?;
                    let s = grasp.scores(&fmap, &f, &p)?;
                    push_net::check_finite(&s, "grasp Q")?;
                    Vec::<f32>::from(&s)
                };
                (flat(&q), grasp_q, Vec::new(), Vec::new())
            }
            NetsKind::Vpg(v) => {
                let q = v.push.forward_t(&color, &depth, false)?;
                push_net::check_finite(&q, "push Q map")?;
                let g = v.grasp.forward_t(&color, &depth, false)?;
                push_net::check_finite(&g, "grasp Q map")?;
                let occupied = h.heights.iter().map(|v| *v > OCCUPIED).collect();
                (flat(&q), Vec::new(), flat(&g), occupied)
            }
        };
        Ok(QValues {
            push: push_q,
            push_mask: push_mask(h),
            grasp: grasp_q,
            grasp_map,
            grasp_mask,
            rows: h.rows,
            cols: h.cols,
            nets_ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    })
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

/// The learned policy over the paper's nets.
pub struct QPolicy {
    pub nets: Nets,
    /// The workspace centre the candidates' features are relative to.
    pub centre: [f64; 3],
    /// Exploration probability (0: greedy).
    pub epsilon: f64,
    /// The exploration stream.
    pub explore: Stream,
    /// The last decision's Q values and whether it explored (read by the trainer).
    pub last: Option<(QValues, bool)>,
    /// The last evaluation error (a policy cannot return one through the trait).
    pub error: Option<Error>,
    /// In evaluation: skip actions that just failed on an unchanged scene (see `outcome`).
    pub avoid_repeats: bool,
    futile_pushes: Vec<((usize, usize), usize)>,
    failed_grasps: Vec<nalgebra::Isometry3<f64>>,
    failed_topdown: Vec<((usize, usize), usize)>,
    name: String,
}

/// A push or top-down grasp this near (pixels, same rotation) to one that failed is skipped.
const SAME_PIXEL: usize = 10;

fn near_pixel(a: (usize, usize), b: (usize, usize)) -> bool {
    a.0.abs_diff(b.0) <= SAME_PIXEL && a.1.abs_diff(b.1) <= SAME_PIXEL
}

impl QPolicy {
    /// `q` with the actions that failed since the scene last changed valued at −∞.
    fn without_failures(&self, obs: &Observation, q: &QValues) -> QValues {
        let mut q = q.clone();
        let n = q.rows * q.cols;
        let knock = |map: &mut Vec<f32>, failed: &[((usize, usize), usize)]| {
            for (i, v) in map.iter_mut().enumerate() {
                let (k, p) = (i / n, i % n);
                if failed
                    .iter()
                    .any(|(fp, fk)| *fk == k && near_pixel(*fp, (p / q.cols, p % q.cols)))
                {
                    *v = f32::NEG_INFINITY;
                }
            }
        };
        knock(&mut q.push, &self.futile_pushes);
        knock(&mut q.grasp_map, &self.failed_topdown);
        for (i, g) in obs.candidates.iter().enumerate() {
            let same = |f: &nalgebra::Isometry3<f64>| {
                (f.translation.vector - g.pose.translation.vector).norm() < 0.01
                    && f.rotation.angle_to(&g.pose.rotation) < 15f64.to_radians()
            };
            if self.failed_grasps.iter().any(same) {
                if let Some(v) = q.grasp.get_mut(i) {
                    *v = f32::NEG_INFINITY;
                }
            }
        }
        q
    }

    /// A policy over `nets`, named `name` in tables.
    pub fn new(nets: Nets, centre: [f64; 3], epsilon: f64, explore: Stream, name: &str) -> Self {
        Self {
            nets,
            centre,
            epsilon,
            explore,
            last: None,
            error: None,
            avoid_repeats: false,
            futile_pushes: Vec::new(),
            failed_grasps: Vec::new(),
            failed_topdown: Vec::new(),
            name: name.into(),
        }
    }

    fn explore_order(
        &mut self,
        obs: &Observation,
        q: &QValues,
        greedy: Vec<Decision>,
    ) -> Vec<Decision> {
        let band: Vec<usize> = (0..q.push_mask.len()).filter(|&i| q.push_mask[i]).collect();
        if !q.grasp_map.is_empty() {
            // VPG: a random primitive, then a random allowed pixel and rotation of it.
            let occupied: Vec<usize> = (0..q.grasp_mask.len())
                .filter(|&i| q.grasp_mask[i])
                .collect();
            let grasp = !occupied.is_empty() && (band.is_empty() || self.explore.gen_bool(0.5));
            let pool = if grasp { &occupied } else { &band };
            let Some(&p) = pool.choose(&mut self.explore) else {
                return greedy;
            };
            let rotation = self.explore.gen_range(0..obs.rotations.max(1));
            let pixel = (p / q.cols, p % q.cols);
            let action = if grasp {
                Action::GraspTopDown { pixel, rotation }
            } else {
                Action::Push { pixel, rotation }
            };
            let score = q.of(&action).unwrap_or(0.0) as f64;
            return vec![Decision { action, score }];
        }
        let grasp = !obs.candidates.is_empty() && (band.is_empty() || self.explore.gen_bool(0.5));
        if grasp {
            let mut order: Vec<usize> = (0..obs.candidates.len()).collect();
            order.shuffle(&mut self.explore);
            return order
                .into_iter()
                .map(|i| Decision {
                    action: Action::Grasp { candidate: i },
                    score: q.grasp[i] as f64,
                })
                .collect();
        }
        let Some(&p) = band.choose(&mut self.explore) else {
            return greedy;
        };
        let rotation = self.explore.gen_range(0..obs.rotations.max(1));
        let action = Action::Push {
            pixel: (p / q.cols, p % q.cols),
            rotation,
        };
        let score = q.of(&action).unwrap_or(0.0) as f64;
        vec![Decision { action, score }]
    }
}

impl Policy for QPolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        self.ranked(obs).remove(0)
    }

    fn q_values(&self) -> Option<&QValues> {
        self.last.as_ref().map(|(q, _)| q)
    }

    /// With `avoid_repeats`: a change of the scene forgets past failures; then a push that
    /// changed nothing, a grasp that held nothing, or an action the arm could not reach is
    /// remembered, so that a greedy policy on an unchanged scene does not choose it again.
    fn outcome(&mut self, obs: &Observation, action: &Action, out: &crate::outcome::StepOutcome) {
        if !self.avoid_repeats {
            return;
        }
        if out.changed || out.grasped == Some(true) {
            self.futile_pushes.clear();
            self.failed_grasps.clear();
            self.failed_topdown.clear();
        }
        let unreachable = out.kind == crate::outcome::OutcomeKind::Unreachable;
        match action {
            Action::Push { pixel, rotation } if !out.changed || unreachable => {
                self.futile_pushes.push((*pixel, *rotation))
            }
            Action::Grasp { candidate } if out.grasped != Some(true) || unreachable => {
                if let Some(g) = obs.candidates.get(*candidate) {
                    self.failed_grasps.push(g.pose);
                }
            }
            Action::GraspTopDown { pixel, rotation }
                if out.grasped != Some(true) || unreachable =>
            {
                self.failed_topdown.push((*pixel, *rotation))
            }
            _ => {}
        }
    }

    fn ranked(&mut self, obs: &Observation) -> Vec<Decision> {
        let q = match evaluate(&self.nets, obs, self.centre) {
            Ok(q) => q,
            Err(e) => {
                tracing::error!(error = %e, "the Q-networks failed");
                self.error = Some(e);
                self.last = None;
                // A push at the centre; the caller sees `error` and stops.
                return vec![Decision {
                    action: Action::Push {
                        pixel: (obs.heightmap.rows / 2, obs.heightmap.cols / 2),
                        rotation: 0,
                    },
                    score: f64::NAN,
                }];
            }
        };
        let greedy = if self.avoid_repeats {
            greedy_order(&self.without_failures(obs, &q))
        } else {
            greedy_order(&q)
        };
        let explored = self.epsilon > 0.0 && self.explore.gen_bool(self.epsilon.min(1.0));
        let mut order = if explored {
            self.explore_order(obs, &q, greedy)
        } else {
            greedy
        };
        if order.is_empty() {
            order.push(Decision {
                action: Action::Push {
                    pixel: (q.rows / 2, q.cols / 2),
                    rotation: 0,
                },
                score: 0.0,
            });
        }
        self.last = Some((q, explored));
        order
    }
}
