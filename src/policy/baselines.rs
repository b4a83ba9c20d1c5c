//! Non-learning policies: `geometric` (the best antipodal candidate, else a push from the edge
//! of the densest cluster toward free space) and a seeded `random` floor.

use rand::seq::SliceRandom;
use rand::Rng;

use super::observation::{Action, Decision, Observation, Policy};
use crate::rng::Stream;

/// Heights above this count as occupied, m.
const OCCUPIED: f32 = 0.01;

/// Grasps the candidate with the best antipodal quality; pushes when there is none. It skips
/// actions the arm already found unreachable in this trial, and grasps at a spot where one
/// already closed on nothing since the last object was picked or the last push moved something (a
/// deterministic policy would otherwise choose the same infeasible or futile action until the
/// trial's cap).
#[derive(Debug, Default)]
pub struct Geometric {
    unreachable_grasps: Vec<nalgebra::Isometry3<f64>>,
    unreachable_pushes: Vec<((usize, usize), usize)>,
    /// Centres of grasps that closed on nothing since something last moved.
    failed_spots: Vec<nalgebra::Vector3<f64>>,
}

/// A candidate this near an unreachable grasp (position, m; approach, rad) is skipped.
const SAME_GRASP: (f64, f64) = (0.01, 0.26);
/// A candidate centred this near a grasp that closed on nothing is skipped, whatever its
/// orientation, m: the hands offered at one spot of an object differ mostly in their yaw, and
/// they fail together.
const FAILED_SPOT_M: f64 = 0.015;
/// One-sided hands (not antipodal) tilted further than this from pointing down go after the
/// other one-sided hands, rad: over the rule's random-clutter grasps those beyond 55° held 23 %
/// and flung more objects than any other kind (docs/decisions.md "Grasp candidates").
const STEEP_ONE_SIDED: f64 = std::f64::consts::FRAC_PI_4;
/// Antipodal hands tilted further than this from pointing down go after the other antipodal
/// hands (still before every one-sided hand), rad: over the rule's random-10 grasps at three
/// seeds, those at 55–65° held 49 % and lost 7 objects, those within 55° held 84 % and lost
/// none (docs/decisions.md "Grasp candidates").
const STEEP_ANTIPODAL: f64 = 55.0 * std::f64::consts::PI / 180.0;
/// Antipodal hands wider than this go after the other antipodal hands, m: in random clutter
/// such a hand mostly closes around two or three blocks at once, which fall back on the way up
/// (docs/decisions.md "Grasp candidates").
const WIDE_ANTIPODAL_M: f64 = 0.10;
/// A push this near an unreachable one (pixels, same rotation) is skipped.
const SAME_PUSH_PX: usize = 10;

fn same_grasp(a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>) -> bool {
    (a.translation.vector - b.translation.vector).norm() < SAME_GRASP.0
        && a.rotation.angle_to(&b.rotation) < SAME_GRASP.1
}

impl Geometric {
    fn grasp_known_futile(&self, pose: &nalgebra::Isometry3<f64>) -> bool {
        let at = pose.translation.vector;
        self.unreachable_grasps.iter().any(|u| same_grasp(u, pose))
            || self
                .failed_spots
                .iter()
                .any(|f| (f - at).norm() < FAILED_SPOT_M)
    }

    fn push_known_unreachable(&self, pixel: (usize, usize), rotation: usize) -> bool {
        self.unreachable_pushes.iter().any(|(p, k)| {
            *k == rotation
                && p.0.abs_diff(pixel.0) <= SAME_PUSH_PX
                && p.1.abs_diff(pixel.1) <= SAME_PUSH_PX
        })
    }
}

impl Policy for Geometric {
    fn name(&self) -> &str {
        "geometric"
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        self.ranked(obs).remove(0)
    }

    /// Antipodal candidates — those within [`STEEP_ANTIPODAL`] of pointing down and at most
    /// [`WIDE_ANTIPODAL_M`] wide first — by quality, then the other hands — those within
    /// [`STEEP_ONE_SIDED`] of pointing down first — by the weaker side's contacts within 45°
    /// (a hand with contacts on one side only holds nothing) and quality, then the push.
    fn ranked(&mut self, obs: &Observation) -> Vec<Decision> {
        let mut grasps: Vec<(usize, &crate::grasp::GraspCandidate)> = obs
            .candidates
            .iter()
            .enumerate()
            .filter(|(_, g)| !self.grasp_known_futile(&g.pose))
            .collect();
        // Stable on ties: the earlier candidate first.
        // Antipodal first, the steep and the wide ones after the others; then one-sided hands,
        // the steep ones last, by the weaker side.
        let rank = |g: &crate::grasp::GraspCandidate| {
            if g.antipodal {
                let plain = g.tilt() <= STEEP_ANTIPODAL && g.width <= WIDE_ANTIPODAL_M;
                (2 + u8::from(plain), usize::MAX)
            } else {
                let tier = u8::from(g.tilt() <= STEEP_ONE_SIDED);
                (tier, g.wide_contacts.0.min(g.wide_contacts.1))
            }
        };
        grasps.sort_by(|a, b| {
            rank(b.1)
                .cmp(&rank(a.1))
                .then(b.1.quality.total_cmp(&a.1.quality))
                .then(a.0.cmp(&b.0))
        });
        let mut out: Vec<Decision> = grasps
            .into_iter()
            .map(|(i, g)| Decision {
                action: Action::Grasp { candidate: i },
                score: g.quality,
            })
            .collect();
        let pushes = cluster_pushes(obs);
        let (pixel, rotation) = pushes
            .iter()
            .find(|(p, k)| !self.push_known_unreachable(*p, *k))
            .or(pushes.first())
            .copied()
            .unwrap_or(((obs.heightmap.rows / 2, obs.heightmap.cols / 2), 0));
        out.push(Decision {
            action: Action::Push { pixel, rotation },
            score: 0.0,
        });
        out
    }

    fn outcome(&mut self, obs: &Observation, action: &Action, out: &crate::outcome::StepOutcome) {
        use crate::outcome::OutcomeKind;
        let moved_something =
            !out.binned.is_empty() || (matches!(action, Action::Push { .. }) && out.changed);
        if moved_something {
            self.failed_spots.clear();
        }
        if let (Action::Grasp { candidate }, Some(false)) = (action, out.grasped) {
            if let Some(g) = obs.candidates.get(*candidate) {
                self.failed_spots.push(g.pose.translation.vector);
            }
        }
        if out.kind != OutcomeKind::Unreachable {
            return;
        }
        match action {
            Action::Grasp { candidate } => {
                if let Some(g) = obs.candidates.get(*candidate) {
                    self.unreachable_grasps.push(g.pose);
                }
            }
            Action::Push { pixel, rotation } => self.unreachable_pushes.push((*pixel, *rotation)),
            Action::GraspTopDown { .. } => {}
        }
    }
}

/// Clusters the ranked pushes come from.
const PUSH_CLUSTERS: usize = 4;

/// Pushes that leave dense clusters toward free space, best first: for each of the densest
/// 31 × 31 px windows (each at least a window apart from the ones before it), every rotation,
/// ordered by how few occupied pixels its 10 cm ray from the window's centre crosses, starting
/// 6 cm behind the centre. Rotations toward the workspace's edge come last (an object pushed
/// out is lost).
pub fn cluster_pushes(obs: &Observation) -> Vec<((usize, usize), usize)> {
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
    let mut centres: Vec<(usize, usize)> = Vec::new();
    for _ in 0..PUSH_CLUSTERS {
        let mut centre = None;
        let mut most = 0;
        for r in 0..rows {
            for c in 0..cols {
                let apart = centres
                    .iter()
                    .all(|p| p.0.abs_diff(r) > 31 || p.1.abs_diff(c) > 31);
                let n = window(r, c, 15);
                if apart && n > most {
                    most = n;
                    centre = Some((r, c));
                }
            }
        }
        match centre {
            Some(c) => centres.push(c),
            None => break,
        }
    }
    if centres.is_empty() {
        centres.push((rows / 2, cols / 2));
    }
    let r_count = obs.rotations.max(1);
    let steps = (0.10 / h.resolution) as i64;
    let mut out = Vec::with_capacity(centres.len() * r_count);
    for centre in centres {
        let mut ranked: Vec<(u32, usize)> = (0..r_count)
            .map(|k| {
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
                let margin = 0.06 / h.resolution;
                let (ec, er) = (
                    centre.1 as f64 + dx * (steps as f64 + margin),
                    centre.0 as f64 + dy * (steps as f64 + margin),
                );
                if ec < 0.0 || er < 0.0 || ec >= cols as f64 || er >= rows as f64 {
                    blocked += 10_000;
                }
                (blocked, k)
            })
            .collect();
        ranked.sort();
        for (_, k) in ranked {
            let theta = std::f64::consts::TAU * k as f64 / r_count as f64;
            let back = 0.06 / h.resolution;
            let r = (centre.0 as f64 - theta.sin() * back)
                .round()
                .clamp(0.0, (rows - 1) as f64) as usize;
            let c = (centre.1 as f64 - theta.cos() * back)
                .round()
                .clamp(0.0, (cols - 1) as f64) as usize;
            out.push(((r, c), k));
        }
    }
    out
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

    /// A random candidate, then the others in a random order, then a random push; or the push
    /// alone.
    fn ranked(&mut self, obs: &Observation) -> Vec<Decision> {
        let first = self.decide(obs);
        let Action::Grasp { candidate } = first.action else {
            return vec![first];
        };
        let mut rest: Vec<usize> = (0..obs.candidates.len())
            .filter(|&i| i != candidate)
            .collect();
        rest.shuffle(&mut self.rng);
        let mut out = vec![first];
        out.extend(rest.into_iter().map(|i| Decision {
            action: Action::Grasp { candidate: i },
            score: obs.candidates[i].quality,
        }));
        out.push(self.random_push(obs));
        out
    }

    fn decide(&mut self, obs: &Observation) -> Decision {
        if !obs.candidates.is_empty() && self.rng.gen_bool(0.5) {
            let i = self.rng.gen_range(0..obs.candidates.len());
            return Decision {
                action: Action::Grasp { candidate: i },
                score: obs.candidates[i].quality,
            };
        }
        self.random_push(obs)
    }
}

impl RandomPolicy {
    fn random_push(&mut self, obs: &Observation) -> Decision {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::GraspCandidate;
    use crate::outcome::{OutcomeKind, StepOutcome};
    use crate::perception::heightmap::Heightmap;
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};

    fn hand(x: f64, yaw: f64, quality: f64) -> GraspCandidate {
        GraspCandidate {
            pose: Isometry3::from_parts(
                Vector3::new(x, 0.0, 0.02).into(),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
            width: 0.04,
            sample: [x, 0.0, 0.02],
            quality,
            closing_points: 50,
            contacts: (10, 10),
            wide_contacts: (20, 20),
            hand_offset: 0.0,
            aligned: true,
            antipodal: true,
        }
    }

    fn observation(candidates: Vec<GraspCandidate>) -> Observation {
        let (rows, cols) = (8, 8);
        let mut heights = vec![0.0; rows * cols];
        heights[3 * cols + 3] = 0.03;
        Observation {
            heightmap: Heightmap {
                rows,
                cols,
                resolution: 0.002,
                workspace: Default::default(),
                heights,
                colors: vec![[0; 3]; rows * cols],
            },
            candidates,
            rotations: 16,
            strokes: Default::default(),
        }
    }

    fn outcome(grasped: Option<bool>, changed: bool, binned: &[&str]) -> StepOutcome {
        StepOutcome {
            primitive: crate::outcome::PrimitiveKind::Grasp,
            grasped,
            held_at_bin: grasped,
            changed,
            changed_pixels: 0,
            vanished_pixels: 0,
            kind: OutcomeKind::Executed,
            detail: None,
            ticks: 1,
            binned: binned.iter().map(|s| s.to_string()).collect(),
            gone: vec![],
            objects_left: 1,
        }
    }

    #[test]
    fn geometric_leaves_a_spot_where_a_grasp_closed_on_nothing_until_something_moves() {
        // Three hands at one spot, turned about it, and a worse one 5 cm away.
        let obs = observation(vec![
            hand(-0.50, 0.0, 0.9),
            hand(-0.50, 0.5, 0.8),
            hand(-0.505, 1.0, 0.7),
            hand(-0.45, 0.0, 0.3),
        ]);
        let mut g = Geometric::default();
        let first = g.decide(&obs);
        assert_eq!(first.action, Action::Grasp { candidate: 0 });
        // It closed on nothing: its turned neighbours at the same spot are skipped too.
        g.outcome(&obs, &first.action, &outcome(Some(false), false, &[]));
        assert_eq!(g.decide(&obs).action, Action::Grasp { candidate: 3 });
        g.outcome(
            &obs,
            &Action::Grasp { candidate: 3 },
            &outcome(Some(false), false, &[]),
        );
        // Every spot failed: it pushes.
        assert!(matches!(g.decide(&obs).action, Action::Push { .. }));
        // A pick changes the scene: every spot is tried again.
        g.outcome(
            &obs,
            &Action::Grasp { candidate: 3 },
            &outcome(Some(true), true, &["cube"]),
        );
        assert_eq!(g.decide(&obs).action, Action::Grasp { candidate: 0 });
    }

    /// A hand at (x, 0, 0.02) turned about y by `beta_deg`: its approach (the hand's x) tilts
    /// 90° − beta from pointing down.
    fn turned_about_y(x: f64, beta_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Vector3::new(x, 0.0, 0.02).into(),
            UnitQuaternion::from_euler_angles(0.0, beta_deg.to_radians(), 0.0),
        )
    }

    /// The geometric rule's ranking of `obs`, actions only.
    fn ranked_actions(obs: &Observation) -> Vec<Action> {
        Geometric::default()
            .ranked(obs)
            .into_iter()
            .map(|d| d.action)
            .collect()
    }

    #[test]
    fn geometric_takes_steep_hands_after_the_others() {
        let tilted = |x: f64, beta_deg: f64, weaker: usize, antipodal: bool| GraspCandidate {
            pose: turned_about_y(x, beta_deg),
            wide_contacts: (weaker, 30),
            contacts: (0, 10),
            antipodal,
            aligned: false,
            ..hand(x, 0.0, 0.5)
        };
        let obs = observation(vec![
            tilted(-0.50, 30.0, 12, false), // 60° from down, one-sided
            tilted(-0.45, 80.0, 3, false),  // 10° from down, one-sided, fewer contacts
            tilted(-0.40, 30.0, 0, true),   // 60° from down, antipodal
            GraspCandidate {
                quality: 0.3,
                ..tilted(-0.35, 80.0, 0, true) // 10° from down, antipodal, lower quality
            },
        ]);
        let ranked = ranked_actions(&obs);
        assert_eq!(
            ranked[..4],
            [
                Action::Grasp { candidate: 3 },
                Action::Grasp { candidate: 2 },
                Action::Grasp { candidate: 1 },
                Action::Grasp { candidate: 0 },
            ]
        );
        assert!(matches!(ranked[4], Action::Push { .. }));
    }

    #[test]
    fn geometric_takes_wide_antipodal_hands_after_the_other_antipodal_ones() {
        // 10° from pointing down (turned 80° about y), antipodal unless said.
        let down = |x: f64, width: f64, quality: f64| GraspCandidate {
            pose: turned_about_y(x, 80.0),
            width,
            ..hand(x, 0.0, quality)
        };
        let obs = observation(vec![
            down(-0.50, 0.115, 0.9), // wide: around two or three blocks at once
            down(-0.45, 0.04, 0.3),
            GraspCandidate {
                antipodal: false,
                contacts: (0, 10),
                ..down(-0.40, 0.04, 0.95)
            },
        ]);
        let ranked = ranked_actions(&obs);
        assert_eq!(
            ranked[..3],
            [
                Action::Grasp { candidate: 1 },
                Action::Grasp { candidate: 0 },
                Action::Grasp { candidate: 2 },
            ]
        );
        assert!(matches!(ranked[3], Action::Push { .. }));
    }
}
