//! The evaluation harness: the paper's metrics on the object meshes, the baselines, physics trials
//! and the report.

pub mod physics;
