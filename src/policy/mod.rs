//! Q-networks in tch. Never imports `sim/` or `ffi/`: a policy sees observations only.
//! (The push FCN, grasp scorer and VPG nets arrive with the Q-network issue.)

pub mod torch;
