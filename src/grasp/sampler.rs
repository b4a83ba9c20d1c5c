//! The GPG-style hand search. For each seeded sample point: a local frame from the normals in
//! a radius (M = Σ n nᵀ: normal = largest eigenvector oriented with the mean normal, curvature
//! axis = smallest), hand orientations about the curvature axis, finger placements across the
//! aperture against the points, deepening toward the object, and GPD's antipodal test.
//! Parallel over samples (rayon) with the output in sample order, so the result does not
//! depend on the thread count.

use kiddo::{KdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::seq::index::sample as sample_indices;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

use super::{GraspCandidate, HandGeometry};
use crate::config::Workspace;
use crate::error::{Error, Result};
use crate::perception::cloud::Cloud;
use crate::rng::Seeds;
use crate::robot::{IkOptions, Kinematics};

/// Search parameters (GPG's defaults, DESIGN.md "Parameters"); the config's `[grasp]` section
/// (`threads`, `pregrasp` and `lift` come from the config's `threads` and `[control]`).
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspSearch {
    /// The hand's geometry (`[grasp.hand]`). Default: the Robotiq 3-finger in pinch mode.
    pub hand: HandGeometry,
    /// Sample points drawn from the cloud. Default 300 (GPG's 1000 cost the decision its
    /// budget, and the learned policy's grasp success did not change with 300:
    /// docs/decisions.md "Grasp candidates").
    pub samples: usize,
    /// Hand orientations about the curvature axis, evenly in [−π/2, π/2). Default 8.
    pub orientations: usize,
    /// Finger placements across the aperture. Default 10.
    pub placements: usize,
    /// Voxel leaf of the grasp cloud, m (0 = none). Default 0.003 (GPG's).
    pub voxel: f64,
    /// Neighbourhood radius of the local frame, m. Default 0.01.
    pub frame_radius: f64,
    /// Normal-estimation radius, m. Default 0.01 (GPG's).
    pub normal_radius: f64,
    /// Half-angle of the friction cone, rad. Default 20° (GPD's).
    pub friction_cone: f64,
    /// Minimum contacts inside the cone on each side. Default 6 (GPD's).
    pub min_contacts: usize,
    /// Points whose surface variation exceeds this (edges, with blended normals) are not
    /// contacts. Default 0.05.
    pub max_contact_curvature: f64,
    /// An antipodal grasp's contact normals must also agree with its closing axis: each side's
    /// mean contact normal within this of ∓ closing (rad). Default 10°.
    pub axis_tolerance: f64,
    /// Step of the deepening search, m. Default 0.005.
    pub deepen_step: f64,
    /// Fingers may reach this far below the table top (pads press into it), m. Default 0.01.
    pub table_tolerance: f64,
    /// A hand deepened so far that its fingers would reach into the table backs off along its
    /// approach until they stay above it (else the filters remove it: the cloud has no
    /// table, and a top-down hand on an object lower than its fingers was never offered).
    /// Default true (docs/decisions.md "Grasp candidates").
    pub stop_at_table: bool,
    /// The approach filter: hands whose approach is further than this from pointing straight
    /// down are removed, rad. Default π/2 (none pointing up; the paper filters by approach
    /// direction without giving its bound).
    pub max_tilt: f64,
    /// Offer only antipodal hands. Default false: the paper hands the grasp net every
    /// collision-free hand that passes the workspace and approach filters.
    pub antipodal_only: bool,
    /// Remove hands whose palm, or a finger on the way in from the pre-grasp, meets the cloud
    /// ([`body_free`], with `hand.palm`). Default false: measured, it cut the losses on YCB
    /// but not on random-10, and costs a tenth of a second (docs/decisions.md "Grasp
    /// candidates").
    pub body_check: bool,
    /// Pre-grasp offset along the approach, m (for the filters; set from `control.pregrasp_m`).
    #[serde(skip)]
    pub pregrasp: f64,
    /// Lift after closing, m (the reachability filter checks the lift too; set from
    /// `control.lift_m`).
    #[serde(skip)]
    pub lift: f64,
    /// Threads (rayon and PCL; set from the config's `threads`).
    #[serde(skip)]
    pub threads: usize,
}

impl GraspSearch {
    /// Checks the `[grasp]` section.
    pub fn validate(&self, o: &str) -> Result<()> {
        use crate::config::{all_positive, bad, nonneg};
        let h = &self.hand;
        all_positive(
            o,
            "grasp",
            &[
                ("frame_radius", self.frame_radius),
                ("normal_radius", self.normal_radius),
                ("friction_cone", self.friction_cone),
                ("axis_tolerance", self.axis_tolerance),
                ("max_tilt", self.max_tilt),
                ("deepen_step", self.deepen_step),
                ("hand.finger_width", h.finger_width),
                ("hand.outer_diameter", h.outer_diameter),
                ("hand.depth", h.depth),
                ("hand.height", h.height),
            ],
        )?;
        if !nonneg(self.voxel) || !nonneg(h.init_bite) || !nonneg(h.centre_from_tip) {
            return Err(bad(
                o,
                "grasp.voxel",
                "voxel, hand.init_bite and hand.centre_from_tip must be >= 0",
            ));
        }
        if h.palm.iter().any(|v| !nonneg(*v)) {
            return Err(bad(o, "grasp.hand.palm", "must be three values >= 0, m"));
        }
        if h.outer_diameter <= 2.0 * h.finger_width {
            return Err(bad(
                o,
                "grasp.hand.outer_diameter",
                "must exceed two finger widths",
            ));
        }
        if self.max_tilt > std::f64::consts::FRAC_PI_2 {
            return Err(bad(
                o,
                "grasp.max_tilt",
                "must be at most π/2 (1.5708) rad: a hand pointing up comes from under the table",
            ));
        }
        if self.samples == 0 || self.orientations == 0 || self.placements == 0 {
            return Err(bad(
                o,
                "grasp.samples",
                "samples, orientations and placements must be >= 1",
            ));
        }
        Ok(())
    }
}

impl Default for GraspSearch {
    fn default() -> Self {
        Self {
            hand: HandGeometry::robotiq_pinch(),
            samples: 300,
            orientations: 8,
            placements: 10,
            voxel: 0.003,
            frame_radius: 0.01,
            normal_radius: 0.01,
            friction_cone: 20f64.to_radians(),
            min_contacts: 6,
            max_contact_curvature: 0.05,
            axis_tolerance: 10f64.to_radians(),
            deepen_step: 0.005,
            max_tilt: std::f64::consts::FRAC_PI_2,
            antipodal_only: false,
            body_check: false,
            table_tolerance: 0.01,
            stop_at_table: true,
            pregrasp: 0.10,
            lift: 0.15,
            threads: 2,
        }
    }
}

/// What the search did, with stage times (wall clock, for reports).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SearchReport {
    /// Points in, after the crop, after the voxel grid.
    pub points_in: usize,
    pub points_cropped: usize,
    pub points_voxel: usize,
    /// Whether normals came with the cloud.
    pub normals_given: bool,
    /// Collision-free hands with a non-empty closing region.
    pub candidates: usize,
    /// Of those, antipodal.
    pub antipodal: usize,
    /// Removed by each filter.
    pub removed_workspace: usize,
    pub removed_approach: usize,
    /// Hands whose fingers would reach into the table.
    pub removed_table: usize,
    pub removed_reach: usize,
    /// Removed because the palm, or a finger on the way in from the pre-grasp, meets the cloud
    /// (with `grasp.body_check`).
    pub removed_body: usize,
    /// Kept after all filters.
    pub after_filters: usize,
    /// Wall times of the stages, ms. The views' voxel grids and normals run side by side:
    /// `voxel_ms` is the longest view's voxel grid, `normals_ms` the rest of that phase.
    pub crop_ms: f64,
    pub voxel_ms: f64,
    pub normals_ms: f64,
    pub search_ms: f64,
    pub filter_ms: f64,
    pub total_ms: f64,
}

/// A hand and its contacts' normal axis (world frame).
struct Hand {
    candidate: GraspCandidate,
    contact_axis: Vector3<f64>,
    /// Summed contact normals on each side (−closing, +closing), world frame.
    sides: (Vector3<f64>, Vector3<f64>),
    /// Points on each side within the wide cone.
    wide: (usize, usize),
}

impl Hand {
    /// Enough contacts in the friction cone on both sides.
    fn antipodal(&self, min: usize) -> bool {
        self.candidate.contacts.0 >= min && self.candidate.contacts.1 >= min
    }
    /// ... and each side's mean contact normal within `tol` (rad) of ∓ the closing axis.
    fn aligned(&self, tol: f64) -> bool {
        let c = self.candidate.closing();
        let (l, r) = self.sides;
        l.norm() > 0.0
            && r.norm() > 0.0
            && (-l.normalize()).dot(&c) >= tol.cos()
            && r.normalize().dot(&c) >= tol.cos()
    }
}

/// A fixed generic rotation applied to the points stored in the kd-tree: radius queries are
/// rotation-invariant, and it keeps the many equal coordinates of axis-aligned faces (which
/// overflow kiddo's buckets) off the tree's split axes.
fn tree_rotation() -> &'static Matrix3<f32> {
    static R: std::sync::OnceLock<Matrix3<f32>> = std::sync::OnceLock::new();
    R.get_or_init(|| *Rotation3::from_euler_angles(0.3f32, 0.7, 1.1).matrix())
}

fn to_tree(p: &[f32; 3]) -> [f32; 3] {
    let v = tree_rotation() * Vector3::new(p[0], p[1], p[2]);
    [v.x, v.y, v.z]
}

/// A neighbour of a sample: offset from the sample and normal (world frame), and whether it is
/// flat enough to be a contact.
#[derive(Clone, Copy)]
struct Near {
    d: [f64; 3],
    n: [f64; 3],
    flat: bool,
}

/// The thickness of the hand's base behind the fingers, m (a base point is a collision).
const BASE_THICKNESS: f64 = 0.01;
/// The hand-frame slabs along the approach that a finger test reads, m.
const SLAB: f64 = 0.005;
/// The extra half-thickness of [`Scratch::wide`], m.
const WIDE_SLAB: f64 = 0.02;

/// Per-thread scratch reused across samples (no allocation per candidate).
#[derive(Default)]
struct Scratch {
    /// The sample's neighbours within the hand's reach: listed only when a refined hand turns
    /// too far out of [`Scratch::wide`] (empty until then).
    near: Vec<Near>,
    /// Of those, the ones within the hand's height (and a hair) of the plane the base
    /// orientations turn in: they all share the sample's curvature axis as the hand axis.
    slab: Vec<Near>,
    /// Those within [`WIDE_SLAB`] more: a superset of what a hand turned a little out of that
    /// plane keeps.
    wide: Vec<Near>,
    hand: HandFrame,
}

/// One hand's points in its frame, those within its height: x (along the approach) and y
/// (along the closing axis), grouped into [`SLAB`]-thick slabs along x (a counting sort), each
/// with its index in the neighbour list; `starts[k]` is where slab k begins.
#[derive(Default)]
struct HandFrame {
    xs: Vec<f64>,
    ys: Vec<f64>,
    src: Vec<u32>,
    /// (x, y, neighbour, slab) before the sort.
    unsorted: Vec<(f64, f64, u32, u32)>,
    starts: Vec<u32>,
    fill: Vec<u32>,
}

struct Searcher<'a> {
    points: &'a [[f32; 3]],
    normals: &'a [[f32; 3]],
    /// PCL surface variation per point (0 when the normals were given).
    curvature: &'a [f32],
    tree: &'a KdTree<f32, 3>,
    s: &'a GraspSearch,
}

fn v3(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

impl Searcher<'_> {
    fn tree_point(&self, i: usize) -> [f32; 3] {
        to_tree(&self.points[i])
    }

    /// The local frame at point `i`: [normal, binormal, curvature axis], or None when degenerate.
    fn frame(&self, i: usize) -> Option<Matrix3<f64>> {
        let q = self.tree_point(i);
        let r2 = (self.s.frame_radius * self.s.frame_radius) as f32;
        let mut m = Matrix3::zeros();
        let mut mean = Vector3::zeros();
        let mut n_used = 0;
        for nb in self.tree.within_unsorted::<SquaredEuclidean>(&q, r2) {
            let n = v3(&self.normals[nb.item as usize]);
            if !n.iter().all(|c| c.is_finite()) {
                continue;
            }
            m += n * n.transpose();
            mean += n;
            n_used += 1;
        }
        if n_used < 3 {
            return None;
        }
        let eig = m.symmetric_eigen();
        let (mut lo, mut hi) = (0, 0);
        for k in 1..3 {
            if eig.eigenvalues[k] < eig.eigenvalues[lo] {
                lo = k;
            }
            if eig.eigenvalues[k] > eig.eigenvalues[hi] {
                hi = k;
            }
        }
        if lo == hi {
            return None;
        }
        let mut normal: Vector3<f64> = eig.eigenvectors.column(hi).into();
        if normal.dot(&mean) < 0.0 {
            normal = -normal;
        }
        let axis: Vector3<f64> = eig.eigenvectors.column(lo).into();
        let binormal = axis.cross(&normal).normalize();
        let axis = normal.cross(&binormal);
        Some(Matrix3::from_columns(&[normal, binormal, axis]))
    }

    /// Hands at sample `i`, appended to `out`.
    fn hands(&self, i: usize, scratch: &mut Scratch, out: &mut Vec<GraspCandidate>) {
        let Some(frame) = self.frame(i) else { return };
        let h = &self.s.hand;
        let sample = v3(&self.points[i]);
        // Every point a hand at this sample can touch: its fingers at the outermost placement
        // reach `span` beyond the half aperture across, its base `depth` + 2 cm back.
        let span = h.outer_diameter / 2.0 - h.finger_width;
        let reach = ((span + h.outer_diameter / 2.0).powi(2)
            + (h.depth + 0.02).powi(2)
            + (h.height / 2.0).powi(2))
        .sqrt();
        let neighbours = self
            .tree
            .within_unsorted::<SquaredEuclidean>(&self.tree_point(i), (reach * reach) as f32);
        // Offsets and normals once per sample (each hand below only turns them).
        let Scratch {
            near,
            slab,
            wide,
            hand,
        } = scratch;
        near.clear();
        slab.clear();
        wide.clear();
        let curvature_axis: Vector3<f64> = frame.column(2).into();
        let near_at = |k: usize, d: Vector3<f64>| Near {
            d: d.into(),
            n: v3(&self.normals[k]).into(),
            flat: (self.curvature[k] as f64) <= self.s.max_contact_curvature,
        };
        let offset = |k: usize| v3(&self.points[k]) - sample;
        for nb in &neighbours {
            let k = nb.item as usize;
            let d = offset(k);
            // Supersets of what each base orientation keeps (its own test is exact), and of
            // what a hand turned by less than WIDE_SLAB / reach keeps.
            let z = curvature_axis.dot(&d).abs();
            if z <= h.height / 2.0 + WIDE_SLAB {
                let p = near_at(k, d);
                wide.push(p);
                if z <= h.height / 2.0 + 1e-9 {
                    slab.push(p);
                }
            }
        }
        for o in 0..self.s.orientations {
            let theta = -std::f64::consts::FRAC_PI_2
                + std::f64::consts::PI * o as f64 / self.s.orientations as f64;
            // Rotate normal and binormal about the curvature axis; approach = −normal.
            let (st, ct) = theta.sin_cos();
            let n = frame.column(0) * ct + frame.column(1) * st;
            let b = frame.column(1) * ct - frame.column(0) * st;
            let approach: Vector3<f64> = -n;
            let closing: Vector3<f64> = b;
            let Some(mut best) = self.evaluate(approach, closing, sample, slab, hand) else {
                continue;
            };
            // An antipodal hand is turned so that it closes exactly along its contacts' mean
            // normal axis, the approach re-orthogonalised to it (kept only if the hand stays
            // collision-free and antipodal).
            let min = self.s.min_contacts;
            let already = best.antipodal(min) && best.aligned(self.s.axis_tolerance);
            if !already
                && best.wide.0 >= min
                && best.wide.1 >= min
                && best.contact_axis.norm() > 1e-6
            {
                let c = best.contact_axis.normalize();
                // First the exact alignment (approach re-orthogonalised), then a turn about the
                // approach only.
                let a = approach - c * c.dot(&approach);
                let turned = c - approach * approach.dot(&c);
                let tries = [(a, c), (approach, turned)];
                for (ta, tc) in tries {
                    if ta.norm() < 1e-3 || tc.norm() < 1e-3 {
                        continue;
                    }
                    let (ta, tc) = (ta.normalize(), tc.normalize());
                    // |axis·d| ≤ h/2 implies |axis₀·d| ≤ h/2 + |axis ∓ axis₀|·|d|.
                    let turned_axis = ta.cross(&tc);
                    let off = (turned_axis - curvature_axis)
                        .norm()
                        .min((turned_axis + curvature_axis).norm());
                    // (1 µm for the float radius of the tree query.)
                    let pts = if off * (reach + 1e-6) <= WIDE_SLAB {
                        &wide[..]
                    } else {
                        // Every neighbour, listed once per sample when first needed.
                        if near.is_empty() {
                            near.extend(neighbours.iter().map(|nb| {
                                let k = nb.item as usize;
                                near_at(k, offset(k))
                            }));
                        }
                        &near[..]
                    };
                    if let Some(refined) = self.evaluate(ta, tc, sample, pts, hand) {
                        if refined.antipodal(min) {
                            best = refined;
                            break;
                        }
                    }
                }
            }
            let aligned = best.aligned(self.s.axis_tolerance);
            let antipodal = best.antipodal(min) && aligned;
            let mut g = best.candidate;
            g.aligned = aligned;
            g.antipodal = antipodal;
            out.push(g);
        }
    }

    /// One hand at `sample` with the given approach and closing axes over the neighbours
    /// `pts`: finger placement, deepening, closing region and contacts; `None` when no
    /// placement is free.
    fn evaluate(
        &self,
        approach: Vector3<f64>,
        closing: Vector3<f64>,
        sample: Vector3<f64>,
        pts: &[Near],
        w: &mut HandFrame,
    ) -> Option<Hand> {
        let h = &self.s.hand;
        let cos_cone = self.s.friction_cone.cos();
        let axis = approach.cross(&closing);
        let rot = Matrix3::from_columns(&[approach, closing, axis]);
        let dot = |a: &Vector3<f64>, v: &[f64; 3]| a.x * v[0] + a.y * v[1] + a.z * v[2];
        // Into the hand frame, keeping the points within the hand's height and within the
        // x-range that any finger test below reads: from the first test's base (later tests
        // only go deeper) to the deepest tip.
        let tip0 = h.init_bite;
        let x_lo = tip0 - h.depth - BASE_THICKNESS;
        let x_hi = tip0.max(h.depth);
        // Monotone in x, so a window's slabs hold every point of the window.
        let slab = |x: f64| ((x - x_lo) * (1.0 / SLAB)) as usize;
        w.unsorted.clear();
        for (k, p) in pts.iter().enumerate() {
            if dot(&axis, &p.d).abs() <= h.height / 2.0 {
                let x = dot(&approach, &p.d);
                if x >= x_lo && x <= x_hi {
                    w.unsorted
                        .push((x, dot(&closing, &p.d), k as u32, slab(x) as u32));
                }
            }
        }
        let slabs = slab(x_hi) + 1;
        w.starts.clear();
        w.starts.resize(slabs + 1, 0);
        for p in &w.unsorted {
            w.starts[p.3 as usize + 1] += 1;
        }
        for k in 1..=slabs {
            w.starts[k] += w.starts[k - 1];
        }
        let n = w.unsorted.len();
        w.xs.resize(n, 0.0);
        w.ys.resize(n, 0.0);
        w.src.resize(n, 0);
        w.fill.clone_from(&w.starts);
        for &(x, y, k, b) in &w.unsorted {
            let at = w.fill[b as usize] as usize;
            w.fill[b as usize] += 1;
            (w.xs[at], w.ys[at], w.src[at]) = (x, y, k);
        }
        let (xs, ys, starts) = (&w.xs, &w.ys, &w.starts);
        // Fingers occupy x ∈ [tip − depth, tip]; the base sits just behind them. Only points
        // with x in [tip − depth − base, tip] can touch either (the same answer as testing
        // all). Counted without branches in blocks, the blocks stopping at a collision.
        let finger_free = |tip: f64, c: f64| {
            let (x0, x1) = (tip - h.depth, tip);
            let xb = x0 - BASE_THICKNESS;
            let (l0, l1) = (
                c - h.outer_diameter / 2.0,
                c - h.outer_diameter / 2.0 + h.finger_width,
            );
            let (r0, r1) = (
                c + h.outer_diameter / 2.0 - h.finger_width,
                c + h.outer_diameter / 2.0,
            );
            let lo = starts[slab(xb)] as usize;
            let hi = starts[slab(x1) + 1] as usize;
            let mut closing = 0u32;
            for (bx, by) in xs[lo..hi].chunks(32).zip(ys[lo..hi].chunks(32)) {
                let mut blocked = 0u32;
                for (&x, &y) in bx.iter().zip(by) {
                    let base = (x >= xb) & (x < x0) & (y >= l0) & (y <= r1);
                    let along = (x >= x0) & (x <= x1);
                    let finger = along & (((y >= l0) & (y <= l1)) | ((y >= r0) & (y <= r1)));
                    blocked += (base | finger) as u32;
                    closing += (along & (y > l1) & (y < r0)) as u32;
                }
                if blocked > 0 {
                    return None;
                }
            }
            (closing > 0).then_some(closing as usize)
        };
        let span = h.outer_diameter / 2.0 - h.finger_width;
        let np = self.s.placements.max(1);
        let place = |k: usize| {
            if np == 1 {
                0.0
            } else {
                -span + 2.0 * span * k as f64 / (np - 1) as f64
            }
        };
        let (mut first_free, mut last_free) = (None, None);
        for k in 0..np {
            if finger_free(tip0, place(k)).is_some() {
                first_free.get_or_insert(k);
                last_free = Some(k);
            } else if first_free.is_some() {
                break;
            }
        }
        let c = place((first_free? + last_free?) / 2);
        // Deepen toward the object while the hand stays free.
        let mut tip = tip0;
        while tip + self.s.deepen_step <= h.depth
            && finger_free(tip + self.s.deepen_step, c).is_some()
        {
            tip += self.s.deepen_step;
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
        // The hand's closing region, contacts and pose with its fingertips at `tip`.
        let hand_at = |tip: f64| -> Option<Hand> {
            let (x0, x1) = (tip - h.depth, tip);
            let (inner_l, inner_r) = (
                c - h.outer_diameter / 2.0 + h.finger_width,
                c + h.outer_diameter / 2.0 - h.finger_width,
            );
            let (mut ymin, mut ymax, mut count, mut left, mut right) =
                (f64::INFINITY, f64::NEG_INFINITY, 0usize, 0usize, 0usize);
            let (mut nl, mut nr) = (Vector3::zeros(), Vector3::zeros());
            // A wide (45°) cone finds the contact axis a hand could turn to.
            let cos_wide = std::f64::consts::FRAC_1_SQRT_2;
            let (mut wl, mut wr, mut nwl, mut nwr) =
                (0usize, 0usize, Vector3::zeros(), Vector3::zeros());
            let (lo, hi) = (starts[slab(x0)] as usize, starts[slab(x1) + 1] as usize);
            for j in lo..hi {
                let (x, y) = (xs[j], ys[j]);
                if x >= x0 && x <= x1 && y > inner_l && y < inner_r {
                    let p = &pts[w.src[j] as usize];
                    let nn =
                        Vector3::new(dot(&approach, &p.n), dot(&closing, &p.n), dot(&axis, &p.n));
                    count += 1;
                    ymin = ymin.min(y);
                    ymax = ymax.max(y);
                    if p.flat && nn.y <= -cos_cone {
                        left += 1;
                        nl += nn;
                    } else if p.flat && nn.y >= cos_cone {
                        right += 1;
                        nr += nn;
                    }
                    if nn.y <= -cos_wide {
                        wl += 1;
                        nwl += nn;
                    } else if nn.y >= cos_wide {
                        wr += 1;
                        nwr += nn;
                    }
                }
            }
            if count == 0 {
                return None;
            }
            let centre_local = Vector3::new(tip - h.centre_from_tip, (ymin + ymax) / 2.0, 0.0);
            let centre = sample + rot * centre_local;
            let contact_axis = if wl > 0 && wr > 0 {
                rot * (nwr.normalize() - nwl.normalize())
            } else {
                Vector3::zeros()
            };
            let wide = (wl, wr);
            Some(Hand {
                candidate: GraspCandidate {
                    pose: Isometry3::from_parts(Translation3::from(centre), q),
                    width: ymax - ymin,
                    sample: sample.into(),
                    quality: (left + right) as f64 / count as f64,
                    closing_points: count,
                    contacts: (left, right),
                    wide_contacts: (wl, wr),
                    hand_offset: c - (ymin + ymax) / 2.0,
                    aligned: false,
                    antipodal: false,
                },
                contact_axis,
                sides: (rot * nl, rot * nr),
                wide,
            })
        };
        let deepest = hand_at(tip)?;
        // How far the fingers reach below the table's tolerance (≤ 0: they clear it).
        let short = |hand: &Hand| -self.s.table_tolerance - finger_bottom(&hand.candidate, h);
        let too_deep = short(&deepest);
        if !self.s.stop_at_table || too_deep <= 0.0 {
            return Some(deepest);
        }
        // Fingers that would reach into the table (it is not in the cloud): back off along the
        // approach to where a hand of the same width clears it — backing off by Δ raises the
        // fingers by −approach.z·Δ — and on while the closing region's new width keeps them
        // in it. A hand that does not point down cannot rise this way.
        if approach.z < -1e-3 {
            let steps = (too_deep / (-approach.z * self.s.deepen_step) - 1e-9)
                .ceil()
                .max(1.0);
            tip -= steps * self.s.deepen_step;
            while tip >= tip0 - 1e-12 {
                match hand_at(tip) {
                    Some(hand) if short(&hand) <= 0.0 => return Some(hand),
                    Some(_) => tip -= self.s.deepen_step,
                    None => break,
                }
            }
        }
        Some(deepest)
    }
}

/// One camera's cloud: world-frame points, optional given normals, and where it was seen from
/// (estimated normals are flipped toward it).
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    pub cloud: &'a Cloud,
    pub normals: Option<&'a [[f32; 3]]>,
    /// With given normals: their curvature (PCL's surface variation), 0 when not given.
    pub curvature: Option<&'a [f32]>,
    pub viewpoint: [f32; 3],
}

/// Runs the whole pipeline on one world-frame cloud (see [`generate_views`]).
pub fn generate(
    cloud: &Cloud,
    normals: Option<&[[f32; 3]]>,
    viewpoint: [f32; 3],
    ws: &Workspace,
    kin: Option<&Kinematics>,
    search: &GraspSearch,
    seeds: &Seeds,
) -> Result<(Vec<GraspCandidate>, Vec<GraspCandidate>, SearchReport)> {
    generate_views(
        &[View {
            cloud,
            normals,
            curvature: None,
            viewpoint,
        }],
        ws,
        kin,
        search,
        seeds,
    )
}

/// One view's points as the search sees them: the voxel grid, then PCL normals flipped toward
/// `viewpoint`; with the two stages' times (ms).
pub fn searched_points(
    c: &Cloud,
    viewpoint: [f32; 3],
    search: &GraspSearch,
) -> Result<(Cloud, crate::perception::cloud::Normals, f64, f64)> {
    let tv = Instant::now();
    let c = if search.voxel > 0.0 {
        c.voxel_filter(search.voxel as f32)?
    } else {
        c.clone()
    };
    let voxel_ms = tv.elapsed().as_secs_f64() * 1e3;
    let tn = Instant::now();
    let nr = c.normals(search.normal_radius as f32, viewpoint, search.threads)?;
    Ok((c, nr, voxel_ms, tn.elapsed().as_secs_f64() * 1e3))
}

/// Runs the whole pipeline on one or several views: per view, crop to the workspace, voxel
/// grid and normals (PCL, flipped toward that view's camera, unless given); then the hand
/// search over all views' points, then the filters (workspace, approach from above the table,
/// and IK when `kin` is given). Normals are oriented per view because a fused cloud has no
/// single viewpoint that every surface faces. Returns (hands, antipodal hands kept, report).
pub fn generate_views(
    views: &[View],
    ws: &Workspace,
    kin: Option<&Kinematics>,
    search: &GraspSearch,
    seeds: &Seeds,
) -> Result<(Vec<GraspCandidate>, Vec<GraspCandidate>, SearchReport)> {
    let t0 = Instant::now();
    let mut rep = SearchReport {
        normals_given: views.iter().any(|v| v.normals.is_some()),
        ..Default::default()
    };
    let ms = |a: Instant| a.elapsed().as_secs_f64() * 1e3;
    // (A NaN or infinite coordinate fails the bounds.)
    let inside = |p: &[f32; 3]| crate::perception::cloud::in_workspace(ws, p);
    let (mut points, mut pnormals, mut curvature) = (Vec::new(), Vec::new(), Vec::new());
    // Each view cropped; the ones without normals voxel-filtered and given PCL's afterwards.
    let mut cropped = Vec::with_capacity(views.len());
    for view in views {
        rep.points_in += view.cloud.len();
        if let Some(n) = view.normals {
            if n.len() != view.cloud.points.len() {
                return Err(Error::invalid(
                    "cloud normals",
                    format!("{} normals for {} points", n.len(), view.cloud.points.len()),
                ));
            }
            if !n.is_empty() && n.iter().all(|v| !v.iter().all(|c| c.is_finite())) {
                return Err(Error::invalid(
                    "cloud normals",
                    "every normal is NaN: the file's normal fields are unusable",
                ));
            }
        }
        // Crop (keeping given normals aligned with their points).
        let tc = Instant::now();
        let mut pts = Vec::new();
        let mut given = Vec::new();
        for (i, p) in view.cloud.points.iter().enumerate() {
            if inside(p) {
                pts.push(*p);
                if let Some(n) = view.normals {
                    given.push(n[i]);
                }
            }
        }
        rep.points_cropped += pts.len();
        rep.crop_ms += ms(tc);
        cropped.push((view, Cloud::from_points(pts), given));
    }
    // The views' voxel grids and normals side by side, the threads shared among them (the
    // normals do not depend on the threads: tests/native.rs). The stage times are wall
    // times: the voxel grid's the longest view's, the normals' the rest of the phase.
    let estimate: Vec<_> = cropped
        .iter()
        .filter(|(v, _, _)| v.normals.is_none())
        .collect();
    let side_by_side = search.threads.clamp(1, estimate.len().max(1));
    let each = GraspSearch {
        threads: (search.threads / side_by_side).max(1),
        ..search.clone()
    };
    let tn = Instant::now();
    let mut estimated = crate::perception::on_threads(side_by_side, &estimate, |(v, c, _)| {
        searched_points(c, v.viewpoint, &each)
    })
    .into_iter();
    let mut voxel_ms: f64 = 0.0;
    for (view, kept, given) in &cropped {
        if view.normals.is_some() {
            // Given normals: no voxel grid (it would average points but not normals).
            match view.curvature {
                Some(k) if k.len() == view.cloud.points.len() => curvature.extend(
                    view.cloud
                        .points
                        .iter()
                        .zip(k)
                        .filter(|(p, _)| inside(p))
                        .map(|(_, k)| *k),
                ),
                _ => curvature.extend(std::iter::repeat_n(0.0, kept.points.len())),
            }
            points.extend_from_slice(&kept.points);
            pnormals.extend_from_slice(given);
        } else {
            let (c, nr, v_ms, _) = estimated.next().expect("one estimate per view")?;
            voxel_ms = voxel_ms.max(v_ms);
            points.extend(c.points);
            pnormals.extend(nr.normals);
            curvature.extend(nr.curvature);
        }
    }
    if !estimate.is_empty() {
        rep.voxel_ms = voxel_ms;
        rep.normals_ms = ms(tn) - voxel_ms;
    }
    rep.points_voxel = points.len();
    if points.len() < 4 || search.samples == 0 {
        rep.total_ms = ms(t0);
        return Ok((Vec::new(), Vec::new(), rep));
    }
    let ts = Instant::now();
    let rotated: Vec<[f32; 3]> = points.iter().map(to_tree).collect();
    let tree: KdTree<f32, 3> =
        std::panic::catch_unwind(|| KdTree::from(&rotated)).map_err(|_| {
            Error::invalid(
                "grasp cloud",
                "the kd-tree could not be built (too many coincident coordinates)",
            )
        })?;
    let mut rng = seeds.stream("grasp_samples");
    let n = search.samples.min(points.len());
    let picks: Vec<usize> = sample_indices(&mut rng, points.len(), n).into_vec();
    let searcher = Searcher {
        points: &points,
        normals: &pnormals,
        curvature: &curvature,
        tree: &tree,
        s: search,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(search.threads.max(1))
        .build()
        .map_err(|e| Error::invalid("threads", e.to_string()))?;
    let per_sample: Vec<Vec<GraspCandidate>> = pool.install(|| {
        picks
            .par_iter()
            .map_init(Scratch::default, |scratch, &i| {
                let mut out = Vec::new();
                searcher.hands(i, scratch, &mut out);
                out
            })
            .collect()
    });
    let hands: Vec<GraspCandidate> = per_sample.into_iter().flatten().collect();
    rep.candidates = hands.len();
    rep.antipodal = hands.iter().filter(|g| g.antipodal).count();
    // The paper's rule: every collision-free hand goes on to the filters (its antipodal quality
    // is one of its features); `antipodal_only` keeps the antipodal ones alone.
    let offered: Vec<GraspCandidate> = hands
        .iter()
        .filter(|g| g.antipodal || !search.antipodal_only)
        .cloned()
        .collect();
    rep.search_ms = ms(ts);
    // Filters.
    let tf = Instant::now();
    let in_ws = |p: &Vector3<f64>| {
        p.x >= ws.x[0]
            && p.x <= ws.x[1]
            && p.y >= ws.y[0]
            && p.y <= ws.y[1]
            && p.z >= 0.0
            && p.z <= ws.z[1] + search.pregrasp
    };
    let mut kept = Vec::with_capacity(offered.len());
    for g in offered {
        let pre = g.pose.translation.vector - g.approach() * search.pregrasp;
        if !in_ws(&g.pose.translation.vector) || !in_ws(&pre) {
            rep.removed_workspace += 1;
        } else if g.approach().z > 0.0 || g.tilt() > search.max_tilt {
            rep.removed_approach += 1;
        } else if finger_bottom(&g, &search.hand) < -search.table_tolerance {
            rep.removed_table += 1;
        } else {
            kept.push(g);
        }
    }
    if search.body_check && search.hand.palm[0] > 0.0 {
        let before = kept.len();
        let body = |g: &GraspCandidate| body_free(g, &points, &tree, &search.hand, search.pregrasp);
        kept = pool.install(|| kept.into_par_iter().filter(body).collect());
        rep.removed_body = before - kept.len();
    }
    if let Some(kin) = kin {
        let natural = kin.fk(&kin.rest).rotation * Vector3::y();
        let before = kept.len();
        kept = pool.install(|| {
            kept.par_iter()
                .filter_map(|g| executable(kin, g, &natural, search))
                .collect()
        });
        rep.removed_reach = before - kept.len();
    }
    rep.after_filters = kept.len();
    rep.filter_ms = ms(tf);
    rep.total_ms = ms(t0);
    Ok((hands, kept, rep))
}

/// How far each finger opens beyond the grasp's width, m: the grasp primitive opens the hand
/// to the width + 2 cm before the approach.
pub const OPEN_MARGIN: f64 = 0.01;

/// Whether the hand's body is free of the cloud: the palm behind the fingers at the grasp and
/// at every point of the approach from the pre-grasp `pregrasp` back along it, and the fingers
/// (opened as the primitive opens them) on the way in. The search tests the fingers at the
/// grasp itself and a thin base behind them; this tests what the hand sweeps to get there.
pub fn body_free(
    g: &GraspCandidate,
    points: &[[f32; 3]],
    tree: &KdTree<f32, 3>,
    hand: &HandGeometry,
    pregrasp: f64,
) -> bool {
    let [palm_depth, palm_width, palm_height] = hand.palm;
    let base = hand.centre_from_tip - hand.depth;
    let (f_in, f_out) = (
        g.width / 2.0 + OPEN_MARGIN,
        g.width / 2.0 + OPEN_MARGIN + hand.finger_width,
    );
    let (ph, pw, fh) = (palm_height / 2.0, palm_width / 2.0, hand.height / 2.0);
    let x_lo = base - palm_depth - pregrasp;
    // One ball around the swept volume holds every point either test can meet.
    let centre_x = (x_lo + base) / 2.0;
    let half = Vector3::new((base - x_lo) / 2.0, pw.max(f_out), ph.max(fh));
    let (a, c) = (g.approach(), g.closing());
    let b = a.cross(&c);
    let o = g.pose.translation.vector;
    let ball = o + a * centre_x;
    let q = to_tree(&[ball.x as f32, ball.y as f32, ball.z as f32]);
    let r2 = (half.norm_squared() + 1e-6) as f32;
    !tree
        .within_unsorted::<SquaredEuclidean>(&q, r2)
        .iter()
        .any(|nb| {
            let d = v3(&points[nb.item as usize]) - o;
            let (x, y, z) = (a.dot(&d), c.dot(&d).abs(), b.dot(&d).abs());
            let palm = x >= x_lo && x < base && y <= pw && z <= ph;
            let finger = x >= base - pregrasp && x < base && y >= f_in && y <= f_out && z <= fh;
            palm || finger
        })
}

/// The lowest point of the fingers (world z, m) when the hand closes on `g`, opened to the
/// grasp's width + 2 cm as the grasp primitive opens it: the cloud has no table, so this is
/// the hand's collision check against the table.
pub fn finger_bottom(g: &GraspCandidate, hand: &HandGeometry) -> f64 {
    let r = g.pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let (a_z, c_z, b_z) = (m[(2, 0)], m[(2, 1)], m[(2, 2)]);
    let tip_z = g.pose.translation.z + a_z * hand.centre_from_tip;
    // Along the approach the fingers run back from the tip (up, for a downward approach).
    let back = (-a_z).min(0.0) * hand.depth;
    let half_open = g.width / 2.0 + OPEN_MARGIN + hand.finger_width;
    tip_z + back - c_z.abs() * half_open - b_z.abs() * hand.height / 2.0
}

/// The grasp as the arm can execute it, or `None`: of its two symmetric forms, the one whose
/// closing axis is nearer `natural` (the arm's at rest, so the wrist does not turn half a turn)
/// first. Executable means the pre-grasp has an IK solution, the approach line from it reaches
/// the grasp without an IK branch jump, neither posture puts a link into the pedestal, and one
/// of the lift heights the primitive tries is reachable by a line from there.
pub fn executable(
    kin: &Kinematics,
    g: &GraspCandidate,
    natural: &Vector3<f64>,
    search: &GraspSearch,
) -> Option<GraspCandidate> {
    let preferred = if g.closing().dot(natural) < 0.0 {
        g.flipped()
    } else {
        g.clone()
    };
    let other = preferred.flipped();
    [preferred, other]
        .into_iter()
        .find(|c| pose_executable(kin, &c.pose, search))
}

/// Whether the grasp primitive can execute a hand at `pose` as it stands (the tests of
/// [`executable`], without the symmetric form).
pub fn pose_executable(kin: &Kinematics, pose: &Isometry3<f64>, search: &GraspSearch) -> bool {
    let opts = IkOptions {
        restarts: 2,
        ..kin.ik
    };
    let approach = pose.rotation * Vector3::x();
    let pre = Translation3::from(-approach * search.pregrasp) * pose;
    let Ok(q_pre) = kin.ik(&pre, &opts) else {
        return false;
    };
    let Some(q) = kin.line_reachable(&q_pre, pose) else {
        return false;
    };
    // An arm pressed on its own pedestal is held back there (and, before the drives' speed
    // clamp, sprang free across the clutter): such a posture is not executable.
    if !(kin.clear_of_obstacles(&q_pre) && kin.clear_of_obstacles(&q)) {
        return false;
    }
    crate::control::primitives::lift_heights(search.lift)
        .iter()
        .any(|h| {
            let up = Translation3::new(0.0, 0.0, *h) * pose;
            kin.line_reachable(&q, &up).is_some()
        })
}
