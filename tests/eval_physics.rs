//! The physics trial on cases whose outcome is obvious.

use std::time::Instant;

use dagdiff::config::Config;
use dagdiff::eval::physics::{run_trial, PhysicsObject, TrialParams};
use dagdiff::geometry::{tcp_pose, Pose};
use dagdiff::gripper::Gripper;
use dagdiff::objects::Mesh;
use nalgebra::{Point3, Vector3};

fn setup() -> (Config, [Gripper; 2], TrialParams) {
    let cfg =
        Config::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml")).unwrap();
    let grippers = [
        Gripper::new(&cfg.arms[0].gripper),
        Gripper::new(&cfg.arms[1].gripper),
    ];
    let trial = TrialParams::dg16m();
    (cfg, grippers, trial)
}

/// A plank standing on its long edge: 0.6 m along x, 30 mm thick along y (fits both jaws),
/// 0.12 m tall, on the table.
fn plank() -> Mesh {
    Mesh::cuboid(Point3::new(0.0, 0.0, 0.06), Vector3::new(0.3, 0.015, 0.06))
}

/// From above, closing along y, the pads 1 cm below the top edge at `x`.
fn top_grasp(x: f64, top: f64) -> Pose {
    tcp_pose(Point3::new(x, 0.0, top - 0.01), &-Vector3::z(), &Vector3::y()).unwrap()
}

#[test]
fn pinching_a_plank_at_both_ends_lifts_it() {
    let (_, grippers, trial) = setup();
    let object = PhysicsObject::from_mesh(&plank()).unwrap();
    let started = Instant::now();
    let out = run_trial(
        &object,
        [&grippers[0], &grippers[1]],
        [top_grasp(-0.25, 0.12), top_grasp(0.25, 0.12)],
        &trial,
    )
    .unwrap();
    eprintln!("both ends: {out:?} in {:?}", started.elapsed());
    assert!(out.held, "{out:?}");
    assert!((out.rise - trial.lift_height).abs() < 0.02, "{out:?}");
}

#[test]
fn the_same_pinch_with_little_friction_drops_it() {
    // 4 pads x 60 N x 0.1 = 24 N of friction against 60 N of weight.
    let (_, grippers, mut trial) = setup();
    trial.friction = 0.1;
    let object = PhysicsObject::from_mesh(&plank()).unwrap();
    let out = run_trial(
        &object,
        [&grippers[0], &grippers[1]],
        [top_grasp(-0.25, 0.12), top_grasp(0.25, 0.12)],
        &trial,
    )
    .unwrap();
    assert!(!out.held, "{out:?}");
}

#[test]
fn two_grasps_at_one_end_of_a_heavy_plank_drop_it() {
    let (_, grippers, trial) = setup();
    let object = PhysicsObject::from_mesh(&plank()).unwrap();
    let out = run_trial(
        &object,
        [&grippers[0], &grippers[1]],
        [top_grasp(-0.27, 0.12), top_grasp(-0.17, 0.12)],
        &trial,
    )
    .unwrap();
    eprintln!("one end: {out:?}");
    assert!(!out.held, "{out:?}");
}

#[test]
fn grasps_in_free_space_drop_it() {
    let (_, grippers, trial) = setup();
    let object = PhysicsObject::from_mesh(&plank()).unwrap();
    let out = run_trial(
        &object,
        [&grippers[0], &grippers[1]],
        [top_grasp(-0.25, 0.40), top_grasp(0.25, 0.40)],
        &trial,
    )
    .unwrap();
    assert!(!out.held, "{out:?}");
    assert!(out.rise < -0.05, "the plank should fall: {out:?}");
}
