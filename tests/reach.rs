//! Reachability: URDFs, FK against the published flange positions, IK success rate, rejects
//! (out of reach, too wide for the gripper, arms through each other) and the default cell.

use std::f64::consts::PI;
use std::path::Path;

use dagdiff::config::Config;
use dagdiff::geometry::{pose_from_xyz_rpy, tcp_pose, Pose};
use dagdiff::reach::{Arm, Cell, GraspTarget};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn config() -> Config {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml");
    Config::load(&file).expect("default config loads")
}

fn cell() -> Cell {
    Cell::from_config(&config()).expect("default cell loads")
}

fn arm<'a>(cell: &'a Cell, name: &str) -> &'a Arm {
    cell.arms.iter().find(|a| a.name() == name).expect(name)
}

fn random_in_limits(arm: &Arm, rng: &mut ChaCha8Rng) -> Vec<f64> {
    arm.joint_limits()
        .iter()
        .map(|(lo, hi)| rng.random_range(*lo..=*hi))
        .collect()
}

fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn fk_at_zero_matches_the_published_flange_positions() {
    let cell = cell();
    let xarm = arm(&cell, "xarm7");
    let flange = xarm.fk_flange_in_base(&[0.0; 7]);
    let expected = pose_from_xyz_rpy([0.206, 0.0, 0.1205], [PI, 0.0, 0.0]);
    let (dp, dr) = pose_error(&flange, &expected);
    assert!(dp < 1e-6 && dr < 1e-6, "xArm7 flange at zero: {flange}");

    let lite = arm(&cell, "lite6");
    let flange = lite.fk_flange_in_base(&[0.0; 6]);
    // Published "about (0.087, 0, 0.1536)"; a second source says 0.1542.
    let (dp, _) = pose_error(&flange, &pose_from_xyz_rpy([0.087, 0.0, 0.1536], [PI, 0.0, 0.0]));
    assert!(dp < 1e-3, "Lite 6 flange at zero: {flange}");
    // Flange z points down at zero, as on the xArm7.
    let z = flange.rotation * Vector3::z();
    assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-6, "{z}");
}

#[test]
fn urdfs_load_with_urdf_rs_and_k_and_agree_with_the_arm_model() {
    let cell = cell();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for arm in &cell.arms {
        let robot = urdf_rs::read_file(arm.urdf_path()).expect("urdf-rs reads it");
        let tree = k::Chain::<f64>::from(&robot);
        let flange = k::SerialChain::from_end(tree.find_link(arm.flange_link()).unwrap());
        assert_eq!(flange.dof(), arm.dof(), "{}", arm.name());
        let names: Vec<String> = flange.iter_joints().map(|j| j.name.clone()).collect();
        assert_eq!(names, arm.joint_names(), "{}", arm.name());
        // k's FK and ours agree at random configurations.
        for _ in 0..50 {
            let q = random_in_limits(arm, &mut rng);
            flange.set_joint_positions(&q).unwrap();
            let t = flange.end_transform();
            let ours = arm.fk_flange_in_base(&q);
            let kq = t.rotation.quaternion();
            let theirs = Pose::from_parts(
                nalgebra::Translation3::new(t.translation.x, t.translation.y, t.translation.z),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(kq.w, kq.i, kq.j, kq.k)),
            );
            let (dp, dr) = pose_error(&ours, &theirs);
            assert!(dp < 1e-9 && dr < 1e-9, "{} at {q:?}: {dp} {dr}", arm.name());
        }
        // The URDF's TCP link sits where the configuration's tcp_offset says.
        let tcp = k::SerialChain::from_end(tree.find_link("link_tcp").expect("link_tcp"));
        tcp.set_joint_positions(&vec![0.0; arm.dof()]).unwrap();
        let at_tcp = tcp.end_transform();
        let tcp_in_base = arm.base().inverse() * arm.fk_tcp(&vec![0.0; arm.dof()]);
        let d = Vector3::new(at_tcp.translation.x, at_tcp.translation.y, at_tcp.translation.z)
            - tcp_in_base.translation.vector;
        assert!(d.norm() < 1e-9, "{}: link_tcp off by {d}", arm.name());
        assert!(
            arm.body_part_count() > arm.dof(),
            "{}: collision primitives",
            arm.name()
        );
        // Every joint carries its effort and velocity limits.
        for j in robot
            .joints
            .iter()
            .filter(|j| j.joint_type == urdf_rs::JointType::Revolute)
        {
            assert!(j.limit.effort > 0.0 && j.limit.velocity > 0.0, "{}", j.name);
        }
    }
}

#[test]
fn ik_solves_at_least_98_percent_of_random_reachable_targets() {
    let cell = cell();
    for arm in &cell.arms {
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let mut solved = 0;
        for _ in 0..200 {
            let q_true = random_in_limits(arm, &mut rng);
            let target = arm.fk_tcp(&q_true);
            let Some(q) = arm.ik_tcp(&target, &[]) else {
                continue;
            };
            assert!(arm.within_limits(&q), "{}: {q:?} outside limits", arm.name());
            let (dp, dr) = pose_error(&arm.fk_tcp(&q), &target);
            assert!(
                dp < 1e-3 && dr < 0.01,
                "{}: FK of the answer is off by {dp} m, {dr} rad",
                arm.name()
            );
            solved += 1;
        }
        assert!(solved >= 196, "{}: solved {solved} of 200", arm.name());
    }
}

#[test]
fn targets_out_of_reach_are_rejected() {
    let cell = cell();
    for arm in &cell.arms {
        let base = arm.base().translation.vector;
        let down = UnitQuaternion::from_euler_angles(PI, 0.0, 0.0);
        for offset in [
            Vector3::new(1.2, 0.0, 0.3),
            Vector3::new(0.0, 0.0, 1.5),
            Vector3::new(-0.9, 0.4, 0.1),
        ] {
            let target = Pose::from_parts((base + offset).into(), down);
            assert!(
                !arm.may_reach(&target),
                "{}: {offset} passes the reach bound",
                arm.name()
            );
            assert!(
                arm.ik_tcp(&target, &[]).is_none(),
                "{} reached {offset}",
                arm.name()
            );
            assert!(
                arm.ik_grasp(&target, &[]).is_none(),
                "{} reached {offset}",
                arm.name()
            );
        }
        // Top-down at z = 0.1 along the arm's own x: reached at the first distance, not a few
        // centimetres beyond the nominal reach (about 700 mm and 440 mm to the wrist).
        let (inside, outside) = if arm.name() == "xarm7" {
            (0.6, 0.8)
        } else {
            (0.35, 0.5)
        };
        let x = arm.base().rotation * Vector3::x();
        let at = |d: f64| Pose::from_parts((base + x * d + Vector3::new(0.0, 0.0, 0.1)).into(), down);
        assert!(
            arm.ik_tcp(&at(inside), &[]).is_some(),
            "{} misses {inside} m",
            arm.name()
        );
        assert!(
            arm.ik_tcp(&at(outside), &[]).is_none(),
            "{} reached {outside} m",
            arm.name()
        );
    }
}

/// A top-down grasp (approach world -z) at `p` closing along world x.
fn top_down(p: [f64; 3], width: f64) -> GraspTarget {
    GraspTarget {
        tcp: tcp_pose(Point3::from(p), &-Vector3::z(), &Vector3::x()).unwrap(),
        width,
    }
}

fn check_assignment(cell: &Cell, grasps: &[GraspTarget; 2], a: &dagdiff::reach::Assignment, approach: f64) {
    assert_ne!(a.arm_for_grasp[0], a.arm_for_grasp[1]);
    for (g, grasp) in grasps.iter().enumerate() {
        let arm = &cell.arms[a.arm_for_grasp[g]];
        assert!(arm.within_limits(&a.joints[g]) && arm.within_limits(&a.pregrasp_joints[g]));
        let (dp, dr) = pose_error(&arm.fk_tcp(&a.joints[g]), &a.grasp_tcp[g]);
        assert!(dp < 1e-3 && dr < 0.01, "grasp {g}: {dp} {dr}");
        // The reached TCP is the target or the target rolled by pi about its approach axis.
        let (dp, _) = pose_error(&a.grasp_tcp[g], &grasp.tcp);
        assert!(dp < 1e-12);
        let za = a.grasp_tcp[g].rotation * Vector3::z();
        let zt = grasp.tcp.rotation * Vector3::z();
        assert!((za - zt).norm() < 1e-9);
        let (dp, dr) = pose_error(&arm.fk_tcp(&a.pregrasp_joints[g]), &a.pregrasp[g]);
        assert!(dp < 1e-3 && dr < 0.01, "pre-grasp {g}: {dp} {dr}");
        let back = a.grasp_tcp[g].translation.vector - a.pregrasp[g].translation.vector;
        assert!(
            (back - za * approach).norm() < 1e-9,
            "pre-grasp backs off along -z"
        );
    }
    assert!(a.score > 0.0 && a.score <= 1.0);
}

#[test]
fn the_default_cell_reaches_both_ends_of_a_half_metre_bar() {
    let cfg = config();
    let cell = cell();
    let approach = cfg.planner.approach_distance;
    // A 0.5 m bar centred at the origin along the line between the two bases, 30 mm thick,
    // top at z = 0.1: top-down grasps near its two ends.
    let grasps = [
        top_down([0.0, -0.22, 0.1], 0.03),
        top_down([0.0, 0.22, 0.1], 0.03),
    ];
    let a = cell
        .assign(&grasps, approach)
        .expect("the default cell reaches the bar");
    check_assignment(&cell, &grasps, &a, approach);
    // Each arm takes the end on its side.
    let xarm = cell.arms.iter().position(|a| a.name() == "xarm7").unwrap();
    assert_eq!(a.arm_for_grasp[0], xarm);
    let by_arm: [&[f64]; 2] = if xarm == 0 {
        [&a.joints[0], &a.joints[1]]
    } else {
        [&a.joints[1], &a.joints[0]]
    };
    assert!(cell.clearance(by_arm) >= cell.clearance_margin);
    // Listing the grasps the other way round swaps the arms, not the answer's validity.
    let swapped = [grasps[1], grasps[0]];
    let b = cell.assign(&swapped, approach).expect("same pair, other order");
    assert_eq!(b.arm_for_grasp, [a.arm_for_grasp[1], a.arm_for_grasp[0]]);
}

#[test]
fn a_grasp_wider_than_the_lite6_gripper_goes_to_the_xarm7() {
    let cell = cell();
    let xarm = cell.arms.iter().position(|a| a.name() == "xarm7").unwrap();
    // Two grasps side by side, 24 cm apart across the line between the bases, each within
    // reach of either arm; only the xArm Gripper opens to 60 mm, so the wide grasp must be the
    // xArm7's whichever it is listed as.
    let left = [0.12, 0.1, 0.12];
    let right = [-0.12, 0.1, 0.12];
    for g in 0..2 {
        for arm in &cell.arms {
            let p = if g == 0 { left } else { right };
            assert!(
                arm.ik_grasp(&top_down(p, 0.02).tcp, &[]).is_some(),
                "{} reaches {p:?}",
                arm.name()
            );
        }
    }
    for (wide, narrow) in [(left, right), (right, left)] {
        let pair = [top_down(wide, 0.06), top_down(narrow, 0.02)];
        let a = cell.assign(&pair, 0.1).expect("assignable");
        check_assignment(&cell, &pair, &a, 0.1);
        assert_eq!(a.arm_for_grasp[0], xarm, "wide grasp at {wide:?}");
        // Too wide for both grippers: no assignment.
        let too_wide = [top_down(wide, 0.09), top_down(narrow, 0.02)];
        assert!(cell.assign(&too_wide, 0.1).is_none());
    }
}

#[test]
fn a_pair_that_puts_the_arms_through_each_other_is_rejected() {
    let cell = cell();
    // Two top-down grasps 4 cm apart at the origin: each arm reaches its grasp alone, but the
    // grippers (75 and 77 mm bodies) would have to share the same space.
    let grasps = [
        top_down([0.0, -0.02, 0.1], 0.02),
        top_down([0.0, 0.02, 0.1], 0.02),
    ];
    for (g, arm) in [(0, 0), (1, 1), (0, 1), (1, 0)] {
        let arm = &cell.arms[arm];
        assert!(
            arm.ik_grasp(&grasps[g].tcp, &[]).is_some(),
            "{} alone reaches grasp {g}",
            arm.name()
        );
    }
    let q0 = cell.arms[0].ik_grasp(&grasps[0].tcp, &[]).unwrap().joints;
    let q1 = cell.arms[1].ik_grasp(&grasps[1].tcp, &[]).unwrap().joints;
    let (d, l0, l1) = cell.closest_links([&q0, &q1]);
    assert!(d < cell.clearance_margin, "{d} between {l0} and {l1}");
    assert!(!cell.arms_clear([&q0, &q1]));
    assert!(cell.assign(&grasps, 0.1).is_none());
}

#[test]
fn a_bad_flange_link_names_the_file_and_the_link() {
    let mut cfg = config();
    cfg.arms[1].flange_link = "link_nowhere".into();
    let err = Cell::from_config(&cfg).unwrap_err().to_string();
    assert!(
        err.contains("lite6.urdf") && err.contains("link_nowhere"),
        "{err}"
    );
    let mut cfg = config();
    cfg.arms[0].home.pop();
    let err = Cell::from_config(&cfg).unwrap_err().to_string();
    assert!(err.contains("xarm7") && err.contains("expected 7"), "{err}");
}
