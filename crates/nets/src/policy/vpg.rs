//! The VPG baseline's nets (Zeng et al. 2018): dense push and grasp FCNs over 16 rotations.
//! A grasp at pixel (u, v) and rotation k is top-down with the gripper's closing axis at θ_k.

use tch::nn;

use super::push_net::RotatedFcn;
use crate::policy::spec::NetSpec;

/// VPG's two FCNs, each with its own colour and depth trunks.
#[derive(Debug)]
pub struct VpgNets {
    pub push: RotatedFcn,
    pub grasp: RotatedFcn,
}

impl VpgNets {
    /// Builds both under `p` ("push", "grasp").
    pub fn new(p: &nn::Path, spec: &NetSpec) -> Self {
        Self {
            push: RotatedFcn::new(&(p / "push"), spec),
            grasp: RotatedFcn::new(&(p / "grasp"), spec),
        }
    }
}
