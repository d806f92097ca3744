//! dagdiff: dual-arm grasp-pair planning from two depth cameras (DAGDiff).
//!
//! The modules follow the one path data takes (docs/design.md), in layers that import only
//! downward (`tests/layers.rs`): clouds are decoded and filtered (`cloud`), candidates are
//! sampled (`sampling`), each grasp and pair is verified (`verify`, over `gripper` contacts and
//! the `quality` wrench test and collision), assigned to the arms (`reach`), ranked (`plan`).

#![warn(missing_docs)]

pub mod calib;
pub mod cell;
pub mod check;
pub mod cloud;
pub mod config;
pub mod datagen;
pub mod eval;
pub mod geometry;
pub mod gripper;
pub mod mesh;
pub mod model;
pub mod objects;
pub mod parallel;
pub mod plan;
pub mod quality;
pub mod reach;
pub mod ros;
pub mod sampling;
pub mod scene;
pub mod sim;
pub mod verify;
pub mod yaml;
