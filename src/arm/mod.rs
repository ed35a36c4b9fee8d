//! The arm: an ABB IRB 120 read from its URDF (`robot`), forward kinematics from the URDF
//! chain and closed-form inverse kinematics with ABB confdata (`kinematics`), and collision
//! checking of links, gripper and held part against the cell by formats.md §1 (`collision`).
//! The crate's `convert` is the one place where nalgebra meets urdf-rs, rs-opw-kinematics
//! and parry; the solids and their distances are `geometry::solid`'s.
//!
//! Units at this API: millimetres, degrees, `base_from_tool0` poses in the robot base frame.

pub mod collision;
mod kinematics;
mod robot;

pub use kinematics::{confdata, IkSolution};
pub use robot::{LinkSolid, Robot};

/// A URDF that cannot serve as the arm.
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error("{file}: URDF does not load: {message}")]
    Load { file: String, message: String },
    #[error("{file}: not a 6-revolute serial chain: {message}")]
    NotSerial6R { file: String, message: String },
    #[error("{file}: {message}")]
    Model { file: String, message: String },
}
