//! Helpers shared by the integration tests.

use std::path::Path;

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
