//! Perception: point-cloud processing through PCL and scene change through OpenCV.
//! (Cameras, the rasteriser and heightmaps arrive with the perception issue.)

pub mod change;
pub mod cloud;
