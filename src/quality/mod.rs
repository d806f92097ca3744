//! Grasp quality: the dual-arm wrench test, force-closure margin, collision.

pub mod collision;
pub mod margin;
pub mod wrench;
