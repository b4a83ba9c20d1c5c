//! What a policy sees and what it may do: heightmaps, the workspace cloud's grasp candidates
//! (already filtered for reachability), and the two primitives' action spaces.

use crate::grasp::GraspCandidate;
pub use crate::outcome::StepOutcome;
use crate::perception::heightmap::Heightmap;

/// One decision's observation.
#[derive(Clone, Debug)]
pub struct Observation {
    /// Colour and depth heightmaps of the workspace.
    pub heightmap: Heightmap,
    /// Grasp candidates: every collision-free hand that passed the workspace and approach
    /// filters (antipodal or not; reachability is checked when one is chosen).
    pub candidates: Vec<GraspCandidate>,
    /// Push rotations (16 in the paper).
    pub rotations: usize,
    /// How long a push's stroke is from where it starts, and which pushes a learned policy is
    /// offered (`control.push_keep_inside`).
    pub strokes: crate::control::params::Strokes,
}

/// An action (paper: push pixel + rotation, or a 6-DoF candidate; VPG: top-down grasp pixel).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Push from heightmap pixel (row, col) along rotation k (θ_k = k·360°/R from +x).
    Push {
        pixel: (usize, usize),
        rotation: usize,
    },
    /// Grasp candidate `index` of the observation.
    Grasp { candidate: usize },
    /// VPG's top-down grasp at a pixel with the closing axis at rotation k.
    GraspTopDown {
        pixel: (usize, usize),
        rotation: usize,
    },
}

/// A decision and the score it was chosen by (Q value, quality), for traces.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    pub action: Action,
    pub score: f64,
}

/// A policy: observation in, action out.
pub trait Policy: Send {
    /// Short name for tables and traces.
    fn name(&self) -> &str;
    /// Chooses an action.
    fn decide(&mut self, obs: &Observation) -> Decision;
    /// Its choices in order of preference, best first: when the arm cannot execute a chosen
    /// grasp candidate, the environment takes the next (never executing it blindly). Default:
    /// the one decision.
    fn ranked(&mut self, obs: &Observation) -> Vec<Decision> {
        vec![self.decide(obs)]
    }
    /// Whether it ranks the observation's grasp candidates (default: yes). A policy that grasps
    /// elsewhere (VPG, top-down at pixels) says no and the decision skips the grasp search.
    fn ranks_candidates(&self) -> bool {
        true
    }
    /// The Q values behind the last decision, for a policy that has them (pictures, traces).
    fn q_values(&self) -> Option<&crate::policy::QValues> {
        None
    }
    /// Learns what the action chosen on `obs` did (learning policies train on it; the
    /// baselines remember what the arm could not reach). Default: nothing.
    fn outcome(&mut self, _obs: &Observation, _action: &Action, _out: &StepOutcome) {}
}
