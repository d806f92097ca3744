//! Camera extrinsics: the AprilTag calibration result the node reads (`config/extrinsics.yaml`),
//! and the calibration that makes it (`dagdiff calibrate`).
//!
//! One job per file: `apriltag` wraps the C detector, `image` reads frames, `camera` reads
//! intrinsics, `pnp` estimates a tag pose from its corners, `average` averages frames, `setup`
//! reads the tag-pose file, `calibrate` runs the whole path and writes the extrinsics file, and
//! `render` draws synthetic tag images for tests.

pub mod apriltag;
pub mod average;
pub mod calibrate;
pub mod camera;
pub mod image;
pub mod pnp;
pub mod render;
pub mod setup;

pub use crate::cell::{CameraExtrinsics, Extrinsics, TagSpec};
