//! Helpers shared by the integration tests. Each test crate uses some of them, so the others
//! are dead code there.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use dagdiff::config::Config;
use dagdiff::gripper::Gripper;

/// (xArm Gripper, Lite 6 gripper) from the shipped configuration.
pub fn shipped_grippers() -> (Gripper, Gripper) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml");
    let cfg = Config::load(&file).expect("shipped config loads");
    let by_model = |m: &str| {
        let arm = cfg.arms.iter().find(|a| a.gripper.model == m).expect(m);
        Gripper::new(&arm.gripper)
    };
    (by_model("xArm Gripper"), by_model("Lite 6 gripper"))
}

/// The test venv's Python (`make venv`), which holds the fixtures' independent writers.
pub fn venv_python() -> PathBuf {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(py.exists(), "{} is missing: run `make venv`", py.display());
    py
}

/// The binary under test; DAGDIFF_BIN overrides it (another build to measure, or a build folder
/// shared by several checkouts that holds another checkout's `dagdiff`).
pub fn dagdiff_bin() -> String {
    std::env::var("DAGDIFF_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_dagdiff").to_string())
}
