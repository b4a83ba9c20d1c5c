//! Hardware in the loop: the controller and the plant as two ends of an FRI-like UDP link —
//! the wire format (`wire`) and the two ends (`link`: the plant served over UDP, and the
//! networked `Robot` backend the controller drives), and the plant as a process of its own
//! (`process`).

pub mod cell;
pub mod faults;
pub mod link;
pub mod process;
pub mod rt;
pub mod wire;
