//! 6-DoF grasp candidates: a GPG-style sampler (ten Pas & Platt) in Rust over a PCL-filtered
//! cloud with PCL normals, the workspace/approach/reachability filters, the candidates' feature
//! vectors for the grasp net, and an overlay image.

pub mod overlay;
pub mod sampler;

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

pub use sampler::{generate, generate_views, GraspSearch, SearchReport, View};

/// Each camera's workspace cloud (table removed: [`crate::perception::Observation::views`])
/// with its viewpoint, ready for [`generate_views`].
pub fn observation_views(
    obs: &crate::perception::Observation,
) -> Vec<(&crate::perception::cloud::Cloud, [f32; 3])> {
    obs.views
        .iter()
        .zip(&obs.cameras)
        .map(|(c, cam)| (c, cam.eye().map(|v| v as f32)))
        .collect()
}

/// The fused cloud the grasp search runs on: each camera's workspace cloud (table removed),
/// voxel-filtered, with PCL normals flipped toward that camera (`render` writes it as
/// `cloud.pcd`; `grasps --cloud` on it searches the same points with the same normals).
pub fn observation_cloud(
    obs: &crate::perception::Observation,
    search: &GraspSearch,
) -> crate::error::Result<(
    crate::perception::cloud::Cloud,
    crate::perception::cloud::Normals,
)> {
    let mut points = Vec::new();
    let mut normals = crate::perception::cloud::Normals::default();
    for (c, vp) in observation_views(obs) {
        let (c, n, _, _) = sampler::searched_points(c, vp, search)?;
        points.extend(c.points);
        normals.normals.extend(n.normals);
        normals.curvature.extend(n.curvature);
    }
    Ok((
        crate::perception::cloud::Cloud::from_points(points),
        normals,
    ))
}

/// Every candidate an observation offers: each camera's workspace cloud searched with
/// `search`, the hands filtered to `ws`, without the reachability filter (checked when a
/// candidate is chosen); with the search's report (its stage times).
pub fn observation_candidates(
    obs: &crate::perception::Observation,
    ws: &crate::config::Workspace,
    search: &GraspSearch,
    seeds: &crate::rng::Seeds,
) -> crate::error::Result<(Vec<GraspCandidate>, SearchReport)> {
    let vs: Vec<View> = observation_views(obs)
        .into_iter()
        .map(|(cloud, viewpoint)| View {
            cloud,
            normals: None,
            curvature: None,
            viewpoint,
        })
        .collect();
    let (_, kept, report) = generate_views(&vs, ws, None, search, seeds)?;
    Ok((kept, report))
}

/// Length of a candidate's feature vector (DESIGN.md "Conventions"); the grasp net's input.
pub const FEATURE_LEN: usize = 15;

/// The features' names, in order (saved with a trained model: a model loads only where the
/// layout is the same).
pub const FEATURE_NAMES: [&str; FEATURE_LEN] = [
    "centre_x",
    "centre_y",
    "centre_z",
    "approach_x",
    "approach_y",
    "approach_z",
    "closing_x",
    "closing_y",
    "closing_z",
    "width",
    "quality",
    "closing_points_per_100",
    "centre_height",
    "cone_contacts_weaker_per_10",
    "wide_contacts_weaker_per_10",
];

/// Each feature's typical value and spread: the mean and standard deviation over the 5618
/// grasps executed in three 3000-action training runs (rounded; means of the symmetric
/// components set to 0). A grasp scorer built with `GraspInput::Standardised` feeds its
/// layers (feature − mean) / std, so that every feature moves its weights alike
/// (docs/decisions.md "Learning").
pub const FEATURE_MEAN: [f32; FEATURE_LEN] = [
    0.0, 0.0, 0.025, 0.0, 0.0, -0.75, 0.68, 0.0, 0.0, 0.06, 0.17, 5.6, 0.025, 3.8, 7.5,
];
/// See [`FEATURE_MEAN`].
pub const FEATURE_STD: [f32; FEATURE_LEN] = [
    0.09, 0.1, 0.012, 0.39, 0.45, 0.23, 0.35, 0.61, 0.2, 0.029, 0.15, 2.4, 0.012, 4.3, 5.8,
];

/// Hand geometry for the search, m (default: the Robotiq pinch hand).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandGeometry {
    /// Finger (pad) thickness along the closing axis.
    pub finger_width: f64,
    /// Outer span across both fingers when fully open.
    pub outer_diameter: f64,
    /// Finger length along the approach.
    pub depth: f64,
    /// Finger extent along the hand axis.
    pub height: f64,
    /// How far the fingertips first reach past the sampled surface point.
    pub init_bite: f64,
    /// Grasp centre = this far back from the fingertips along the approach.
    pub centre_from_tip: f64,
    /// The palm behind the fingers: depth along the approach, width along the closing axis,
    /// height along the hand axis, m, centred on the grasp. With `grasp.body_check` it must,
    /// with the fingers, be free of the cloud at the grasp and along the approach from the
    /// pre-grasp ([`sampler::body_free`]); a zero depth skips that check (GPG's hand has none).
    pub palm: [f64; 3],
}

impl Default for HandGeometry {
    fn default() -> Self {
        Self::robotiq_pinch()
    }
}

impl HandGeometry {
    /// The project's Robotiq 3-finger in pinch mode: 12 mm pads, 60 mm long, 30 mm wide,
    /// aperture 155 mm (outer span 179 mm), the palm 60 × 120 × 70 mm (the URDF's `hand`
    /// box); the grasp centre is the tool frame, 15 mm above the fingertips.
    pub fn robotiq_pinch() -> Self {
        Self {
            finger_width: 0.012,
            outer_diameter: 0.179,
            depth: 0.06,
            height: 0.03,
            init_bite: 0.01,
            centre_from_tip: 0.015,
            palm: [0.06, 0.12, 0.07],
        }
    }

    /// GPG's default hand (DESIGN.md "Parameters"); the centre is mid-depth.
    pub fn gpg() -> Self {
        Self {
            finger_width: 0.01,
            outer_diameter: 0.12,
            depth: 0.06,
            height: 0.02,
            init_bite: 0.01,
            centre_from_tip: 0.03,
            palm: [0.0; 3],
        }
    }
}

/// One grasp candidate.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraspCandidate {
    /// Grasp centre and rotation with columns [approach, closing, hand axis], world frame.
    #[serde(serialize_with = "ser_pose")]
    pub pose: Isometry3<f64>,
    /// Object width between the contacts along the closing axis, m.
    pub width: f64,
    /// The sampled surface point it came from, m.
    pub sample: [f64; 3],
    /// Fraction of closing-region points whose normals lie in the friction cone.
    pub quality: f64,
    /// Points between the fingers.
    pub closing_points: usize,
    /// Contacts inside the cone on each side (−closing, +closing).
    pub contacts: (usize, usize),
    /// Closing-region points on each side whose normals lie within 45° of ∓closing (what a
    /// grip with friction ≈ 1 could hold on to, antipodal or not).
    pub wide_contacts: (usize, usize),
    /// Offset of the hand's centre line from the grasp centre along the closing axis, m
    /// (the fingers' inner faces are at this ± (outer diameter / 2 − finger width)).
    pub hand_offset: f64,
    /// Whether the contacts' mean normal axis agrees with the closing axis (see `GraspSearch`).
    pub aligned: bool,
    /// Whether it passes the antipodal test (enough contacts in the cone on both sides, and
    /// aligned).
    pub antipodal: bool,
}

fn ser_pose<S: serde::Serializer>(p: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
    let t = p.translation.vector;
    let r = p.rotation.to_rotation_matrix();
    let m = r.matrix();
    #[derive(Serialize)]
    struct P {
        position: [f64; 3],
        approach: [f64; 3],
        closing: [f64; 3],
        hand_axis: [f64; 3],
    }
    P {
        position: [t.x, t.y, t.z],
        approach: [m[(0, 0)], m[(1, 0)], m[(2, 0)]],
        closing: [m[(0, 1)], m[(1, 1)], m[(2, 1)]],
        hand_axis: [m[(0, 2)], m[(1, 2)], m[(2, 2)]],
    }
    .serialize(s)
}

impl GraspCandidate {
    /// The same grasp turned half a turn about its approach (a parallel jaw is symmetric):
    /// closing and hand axes negated, the contact sides swapped.
    pub fn flipped(&self) -> Self {
        let a = self.pose.rotation * Vector3::x_axis();
        let flip = nalgebra::UnitQuaternion::from_axis_angle(&a, std::f64::consts::PI);
        Self {
            pose: Isometry3::from_parts(self.pose.translation, flip * self.pose.rotation),
            hand_offset: -self.hand_offset,
            contacts: (self.contacts.1, self.contacts.0),
            wide_contacts: (self.wide_contacts.1, self.wide_contacts.0),
            ..self.clone()
        }
    }

    /// Approach direction (unit), world frame.
    pub fn approach(&self) -> Vector3<f64> {
        self.pose.rotation * Vector3::x()
    }
    /// The approach's angle from pointing straight down, rad (0 … π).
    pub fn tilt(&self) -> f64 {
        (-self.approach().z).clamp(-1.0, 1.0).acos()
    }
    /// Closing direction (unit), world frame.
    pub fn closing(&self) -> Vector3<f64> {
        self.pose.rotation * Vector3::y()
    }

    /// The grasp net's 15 features: DESIGN.md's 13 (centre relative to the workspace centre (3),
    /// approach (3), closing axis (3), width, antipodal quality, closing-region points / 100,
    /// centre height above the table), then the contacts in the cone and within 45° on the
    /// weaker side / 10 (the observation offers non-antipodal hands too; docs/decisions.md).
    pub fn features(&self, workspace_centre: [f64; 3]) -> [f32; FEATURE_LEN] {
        let t = self.pose.translation.vector;
        let a = self.approach();
        let c = self.closing();
        [
            (t.x - workspace_centre[0]) as f32,
            (t.y - workspace_centre[1]) as f32,
            (t.z - workspace_centre[2]) as f32,
            a.x as f32,
            a.y as f32,
            a.z as f32,
            c.x as f32,
            c.y as f32,
            c.z as f32,
            self.width as f32,
            self.quality as f32,
            self.closing_points as f32 / 100.0,
            t.z as f32,
            self.contacts.0.min(self.contacts.1) as f32 / 10.0,
            self.wide_contacts.0.min(self.wide_contacts.1) as f32 / 10.0,
        ]
    }
}
