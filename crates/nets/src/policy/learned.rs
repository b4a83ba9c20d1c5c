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
use super::store::{Nets, NetsKind};
use super::{input, push_net};
use crate::policy::observation::{Action, Decision, Observation, Policy};
use crate::policy::q::OCCUPIED;
pub use crate::policy::q::{clamp_pixel, greedy_order, push_mask, stroke_mask, QValues};
use pushgrasp::error::{Error, Result};
use pushgrasp::learn::PushExplore;
use pushgrasp::rng::Stream;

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
            push_mask: stroke_mask(push_mask(h), h, obs.rotations.max(1), &obs.strokes),
            grasp: grasp_q,
            grasp_map,
            grasp_mask,
            rows: h.rows,
            cols: h.cols,
            nets_ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    })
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
    /// Where an exploring push goes (`train.push_explore`).
    pub push_explore: PushExplore,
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
            push_explore: PushExplore::Uniform,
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
        let rotations = obs.rotations.max(1);
        let band: Vec<usize> = (0..q.rows * q.cols)
            .filter(|&p| (0..rotations).any(|k| q.push_allowed(p, k)))
            .collect();
        if !q.grasp_map.is_empty() {
            // VPG: a random primitive, then a random allowed pixel and rotation of it.
            let occupied: Vec<usize> = (0..q.grasp_mask.len())
                .filter(|&i| q.grasp_mask[i])
                .collect();
            let grasp = !occupied.is_empty() && (band.is_empty() || self.explore.gen_bool(0.5));
            let action = if grasp {
                let Some(&p) = occupied.choose(&mut self.explore) else {
                    return greedy;
                };
                let rotation = self.explore.gen_range(0..obs.rotations.max(1));
                Action::GraspTopDown {
                    pixel: (p / q.cols, p % q.cols),
                    rotation,
                }
            } else {
                let Some(push) = self.explore_push(obs, q, &band) else {
                    return greedy;
                };
                push
            };
            let score = q.of(&action).unwrap_or(0.0) as f64;
            // A random grasp the arm cannot reach gives way to the greedy order.
            let mut order = vec![Decision { action, score }];
            if grasp {
                order.extend(greedy);
            }
            return order;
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
        let Some(action) = self.explore_push(obs, q, &band) else {
            return greedy;
        };
        let score = q.of(&action).unwrap_or(0.0) as f64;
        vec![Decision { action, score }]
    }

    /// An exploring push among the allowed start pixels `band`: uniform (a start, then one of
    /// its allowed rotations), or the push net's best (`push_explore`), equal maxima drawn at
    /// random (an untrained push head is zero everywhere).
    fn explore_push(&mut self, obs: &Observation, q: &QValues, band: &[usize]) -> Option<Action> {
        let n = q.rows * q.cols;
        let (p, rotation) = match self.push_explore {
            PushExplore::Uniform => {
                let &p = band.choose(&mut self.explore)?;
                let rotations = obs.rotations.max(1);
                let k = if q.push_mask.len() == n {
                    // Every rotation alike: drawn as before the per-rotation masks.
                    self.explore.gen_range(0..rotations)
                } else {
                    let allowed: Vec<usize> =
                        (0..rotations).filter(|&k| q.push_allowed(p, k)).collect();
                    *allowed.choose(&mut self.explore)?
                };
                (p, k)
            }
            PushExplore::Best => {
                let (_, _, best) = q.best_push()?;
                let ties: Vec<usize> = (0..q.push.len())
                    .filter(|&i| q.push_allowed(i % n, i / n) && q.push[i] == best)
                    .collect();
                let &i = ties.choose(&mut self.explore)?;
                (i % n, i / n)
            }
        };
        Some(Action::Push {
            pixel: (p / q.cols, p % q.cols),
            rotation,
        })
    }
}

impl Policy for QPolicy {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        self.ranked(obs).remove(0)
    }

    /// VPG's nets grasp top-down at pixels: they rank no candidates.
    fn ranks_candidates(&self) -> bool {
        !matches!(self.nets.nets, NetsKind::Vpg(_))
    }

    fn q_values(&self) -> Option<&QValues> {
        self.last.as_ref().map(|(q, _)| q)
    }

    /// With `avoid_repeats`: a change of the scene forgets past failures; then a push that
    /// changed nothing, a grasp that held nothing, or an action the arm could not reach is
    /// remembered, so that a greedy policy on an unchanged scene does not choose it again.
    fn outcome(
        &mut self,
        obs: &Observation,
        action: &Action,
        out: &pushgrasp::outcome::StepOutcome,
    ) {
        if !self.avoid_repeats {
            return;
        }
        if out.changed || out.grasped == Some(true) {
            self.futile_pushes.clear();
            self.failed_grasps.clear();
            self.failed_topdown.clear();
        }
        let unreachable = out.kind == pushgrasp::outcome::OutcomeKind::Unreachable;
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
