//! The shipped configuration loads; bad files stop with the file, the key path and what was expected.

use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::calib::Extrinsics;
use dagdiff::config::{Config, ConfigError};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn shipped() -> String {
    std::fs::read_to_string(root().join("config/dagdiff.yaml")).unwrap()
}

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::from_yaml(text, Path::new("/cfg/dagdiff.yaml"))
}

#[test]
fn shipped_config_and_extrinsics_load() {
    let cfg = Config::load(&root().join("config/dagdiff.yaml")).unwrap();
    assert_eq!(cfg.arms.len(), 2);
    assert_eq!(cfg.arms[0].name, "xarm7");
    assert_eq!(cfg.verification.friction, 0.4);
    assert_eq!(cfg.verification.object_mass, 0.5);
    // The vendor's figures: xArm7 3.5 kg with an 802 g gripper, Lite 6 0.6 kg with 0.28 kg.
    assert_eq!((cfg.arms[0].payload, cfg.arms[0].gripper.mass), (3.5, 0.802));
    assert_eq!((cfg.arms[1].payload, cfg.arms[1].gripper.mass), (0.6, 0.28));
    assert_eq!(cfg.arms[0].gripper.grip_force, 30.0);
    let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
    assert_eq!(ext.world_frame, cfg.world_frame);
    for cam in &cfg.cameras {
        let e = &ext.cameras[&cam.name];
        assert_eq!(e.frame_id, cam.frame_id);
        // The sample cameras look at the table centre: the optical z axis points at it.
        let pose = e.pose();
        let z = pose.rotation * nalgebra::Vector3::z();
        let to_centre = (nalgebra::Vector3::new(0.0, 0.0, 0.1) - pose.translation.vector).normalize();
        assert!(
            z.dot(&to_centre) > 0.999,
            "{}: camera does not face the table",
            cam.name
        );
    }
}

#[test]
fn each_stages_default_parameters_are_the_shipped_ones() {
    // A stage built with `Default` (a test, a bench, a library user) plans as the node does.
    use dagdiff::cloud::fusion::FusionParams;
    use dagdiff::cloud::prepare::CloudParams;
    use dagdiff::config::NodeParams;
    use dagdiff::plan::PlannerParams;
    use dagdiff::verify::VerificationParams;
    let cfg = Config::load(&root().join("config/dagdiff.yaml")).unwrap();
    assert_eq!(cfg.cloud, CloudParams::default());
    assert_eq!(cfg.verification, VerificationParams::default());
    assert_eq!(cfg.planner, PlannerParams::default());
    assert_eq!(cfg.fusion, FusionParams::default());
    assert_eq!(cfg.node, NodeParams::default());
}

#[test]
fn unknown_key_is_named_with_its_path() {
    let text = shipped().replace("  friction: 0.4", "  friction: 0.4\n  fricton: 0.5");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("/cfg/dagdiff.yaml"), "{err}");
    assert!(err.contains("verification") && err.contains("fricton"), "{err}");
}

#[test]
fn wrong_type_is_named_with_its_path() {
    let text = shipped().replace("max_opening: 0.085", "max_opening: wide");
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("arms[0].gripper.max_opening"), "{err}");
}

#[test]
fn out_of_range_values_are_named_with_their_path() {
    let cases = [
        ("friction: 0.4", "friction: -0.4", "verification.friction"),
        ("top_k: 10", "top_k: 0", "planner.top_k"),
        (
            "min_opening: 0.0                # narrowest",
            "min_opening: 0.09 # narrowest",
            "arms[0].gripper.min_opening",
        ),
        (
            "workspace: {min: [-0.6, -0.6, -0.05]",
            "workspace: {min: [0.7, -0.6, -0.05]",
            "workspace.max[0]",
        ),
        (
            "snap_points: 8 ",
            "snap_points: 0 ",
            "planner.diffusion.snap_points",
        ),
        (
            "snap_radius: 0.06 ",
            "snap_radius: -0.06 ",
            "planner.diffusion.snap_radius",
        ),
        (
            "min_cost_drop: 0.04",
            "min_cost_drop: 4.0",
            "fusion.icp.min_cost_drop",
        ),
        (
            "size: [1.2, 0.8] ",
            "size: [1.2, 0.0] ",
            "fusion.table_top.size[1]",
        ),
        (
            "thickness: 0.04 ",
            "thickness: -0.04 ",
            "fusion.table_top.thickness",
        ),
        (
            "centre_tolerance: 0.0 ",
            "centre_tolerance: -0.01 ",
            "fusion.centre_tolerance",
        ),
        (
            "min_closure_margin: 0.001 ",
            "min_closure_margin: -0.001 ",
            "verification.min_closure_margin",
        ),
        // A payload that the gripper alone uses up leaves nothing to lift.
        ("payload: 0.6 ", "payload: 0.2 ", "arms[1].payload"),
        (
            "grip_force: 30.0 ",
            "grip_force: 0.0 ",
            "arms[0].gripper.grip_force",
        ),
        ("lift_time: 0.5 ", "lift_time: 0.0 ", "verification.lift_time"),
        // The arm comes in from the pre-grasp: an approach checked for less may start in the object.
        (
            "backoff_distance: 0.10 ",
            "backoff_distance: 0.05 ",
            "planner.analytic.backoff_distance",
        ),
        (
            "contact_spacing: 0.004 ",
            "contact_spacing: 0.0 ",
            "planner.analytic.contact_spacing",
        ),
        (
            "voxel_size: 0.05 ",
            "voxel_size: -0.05 ",
            "planner.capability.voxel_size",
        ),
    ];
    for (from, to, key) in cases {
        let text = shipped().replace(from, to);
        assert_ne!(text, shipped(), "replacement {from:?} did not apply");
        let err = parse(&text).unwrap_err();
        assert!(matches!(err, ConfigError::Invalid { .. }), "{err}");
        assert!(err.to_string().contains(key), "expected {key} in: {err}");
    }
}

#[test]
fn missing_key_is_reported() {
    let text = shipped().replace(
        "  top_k: 10                           # pairs published, best first\n",
        "",
    );
    let err = parse(&text).unwrap_err().to_string();
    assert!(err.contains("top_k"), "{err}");
}

#[test]
fn extrinsics_errors_name_the_camera_key() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("extrinsics.yaml");
    let text = std::fs::read_to_string(root().join("config/extrinsics.yaml")).unwrap();
    let bad = text.replacen(
        "rotation: [-0.419378, -0.770878, 0.421157, 0.229121]",
        "rotation: [0, 0, 0, 0]",
        1,
    );
    std::fs::write(&f, bad).unwrap();
    let err = Extrinsics::load(&f).unwrap_err().to_string();
    assert!(
        err.contains("cameras.camera1.rotation") && err.contains(&*f.to_string_lossy()),
        "{err}"
    );
    let bad = text.replace("size: 0.16", "size: big");
    std::fs::write(&f, bad).unwrap();
    let err = Extrinsics::load(&f).unwrap_err().to_string();
    assert!(err.contains("tag.size"), "{err}");
}

#[test]
fn check_config_command_prints_ok_or_the_bad_key() {
    let bin = env!("CARGO_BIN_EXE_dagdiff");
    let out = Command::new(bin)
        .args(["check-config", "--config"])
        .arg(root().join("config/dagdiff.yaml"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "ok");

    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.yaml");
    // Keep relative paths valid by pointing at the shipped extrinsics.
    let ext = root().join("config/extrinsics.yaml");
    let text = shipped()
        .replace(
            "extrinsics: extrinsics.yaml",
            &format!("extrinsics: {}", ext.display()),
        )
        .replace("object_mass: 0.5", "object_mass: 0.0");
    std::fs::write(&f, text).unwrap();
    let out = Command::new(bin)
        .args(["check-config", "--config"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("verification.object_mass") && err.contains("bad.yaml") && err.contains("> 0"),
        "{err}"
    );
}
