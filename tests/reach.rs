//! Reachability: URDFs, FK against the published flange positions, IK success rate, rejects
//! (out of reach, too wide for the gripper, arms through each other, links through the table or
//! through their own arm, arms through each other at the pre-grasp), the default cell, and the
//! capability maps (false rejections against IK, the disk cache).

use std::f64::consts::PI;
use std::path::Path;

use dagdiff::config::Config;
use dagdiff::geometry::{pose_from_xyz_rpy, tcp_pose, Pose};
use dagdiff::reach::{Arm, CapabilityMap, CapabilityParams, Cell, GraspTarget, Refusal};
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

#[test]
fn a_revolute_joint_with_bad_limits_names_the_file_and_the_joint() {
    // Upper below lower, equal limits, and no <limit> at all (which reads as 0 .. 0): each is an
    // error naming the joint, not a panic in the kinematics crate or a silently continuous joint.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let urdf = std::fs::read_to_string(root.join("urdf/lite6.urdf")).unwrap();
    let joint = "joint2";
    let start = urdf
        .find(&format!("<joint name=\"{joint}\""))
        .expect("lite6 has joint2");
    let end = start + urdf[start..].find("</joint>").unwrap();
    let limit_at = start + urdf[start..end].find("<limit").expect("joint2 has limits");
    let limit_end = limit_at + urdf[limit_at..].find("/>").unwrap() + 2;
    let dir = tempfile::tempdir().unwrap();
    for (case, limit) in [
        (
            "reversed",
            r#"<limit lower="1.0" upper="-1.0" effort="50" velocity="3.14"/>"#,
        ),
        (
            "equal",
            r#"<limit lower="0.5" upper="0.5" effort="50" velocity="3.14"/>"#,
        ),
        ("missing", ""),
    ] {
        let file = dir.path().join(format!("lite6-{case}.urdf"));
        let text = format!("{}{}{}", &urdf[..limit_at], limit, &urdf[limit_end..]);
        std::fs::write(&file, text).unwrap();
        let mut cfg = config();
        cfg.arms[1].urdf = file.clone();
        let err = match Cell::from_config(&cfg) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("{case}: the cell loaded"),
        };
        assert!(
            err.contains(&format!("lite6-{case}.urdf"))
                && err.contains(joint)
                && err.contains("lower < upper"),
            "{case}: {err}"
        );
    }
}

/// Pairs of grasps at the two ends of bar-like objects on the table (as benches/reach.rs makes
/// them), with approaches tilted up to `tilt` about the bar: many reach, some collide.
fn bar_pairs(n: usize, seed: u64, tilt: f64) -> Vec<[GraspTarget; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let centre = Vector3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), 0.0);
            let yaw: f64 = rng.random_range(-0.6..0.6);
            let along = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
            let half = rng.random_range(0.1..0.3);
            let mut grasp = |end: f64| {
                let p = centre + along * (end * half) + Vector3::new(0.0, 0.0, rng.random_range(0.05..0.15));
                let turn = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(along),
                    rng.random_range(-tilt..tilt),
                );
                let approach = turn * -Vector3::z();
                GraspTarget {
                    tcp: tcp_pose(Point3::from(p), &approach, &along.cross(&approach)).unwrap(),
                    width: rng.random_range(0.01..0.04),
                }
            };
            [grasp(-1.0), grasp(1.0)]
        })
        .collect()
}

/// Arm 0's joints first, whichever grasp each arm took.
fn by_arm(a: &dagdiff::reach::Assignment, pregrasp: bool) -> [&[f64]; 2] {
    let q = if pregrasp { &a.pregrasp_joints } else { &a.joints };
    let mut out: [&[f64]; 2] = [&[], &[]];
    out[a.arm_for_grasp[0]] = &q[0];
    out[a.arm_for_grasp[1]] = &q[1];
    out
}

#[test]
fn assignments_keep_every_link_above_the_table_off_its_own_arm_and_clear_at_the_pregrasp() {
    let cell = cell();
    let mut refused = std::collections::BTreeMap::<&str, usize>::new();
    for pair in bar_pairs(160, 26, 1.6) {
        for order in [[0usize, 1], [1, 0]] {
            let a = match cell.try_assign_as(&pair, order, 0.1) {
                Ok(a) => a,
                Err(e) => {
                    let kind = match e {
                        Refusal::Table { .. } => "table",
                        Refusal::SelfCollision { .. } => "self",
                        Refusal::ArmsAtPregrasp => "pregrasp",
                        _ => "other",
                    };
                    *refused.entry(kind).or_default() += 1;
                    continue;
                }
            };
            *refused.entry("assigned").or_default() += 1;
            for pregrasp in [false, true] {
                let q = by_arm(&a, pregrasp);
                for (arm, q) in cell.arms.iter().zip(q) {
                    assert_eq!(arm.link_below_table(q), None, "{} at {q:?}", arm.name());
                    assert_eq!(arm.self_collision(q), None, "{} at {q:?}", arm.name());
                }
                assert!(cell.arms_clear(q), "arms too close (pre-grasp: {pregrasp})");
            }
        }
    }
    // The sample exercises the new checks: each refuses some assignment the old ones passed.
    println!("{refused:?}");
    // (A pair clear at the grasp and not at the pre-grasp has its own test below.)
    for kind in ["assigned", "table", "self"] {
        assert!(
            refused.get(kind).is_some_and(|n| *n > 0),
            "no {kind}: {refused:?}"
        );
    }
}

#[test]
fn a_grasp_from_under_the_table_is_refused_for_the_links_below_it() {
    let cell = cell();
    let xarm = cell.arms.iter().position(|a| a.name() == "xarm7").unwrap();
    // Approach straight up from under the table, 25 cm above it: IK alone reaches it, but the
    // wrist then sits under the table top.
    let under = GraspTarget {
        tcp: tcp_pose(Point3::new(0.0, -0.2, 0.25), &Vector3::z(), &Vector3::x()).unwrap(),
        width: 0.02,
    };
    let solution = cell.arms[xarm]
        .ik_grasp(&under.tcp, &[])
        .expect("IK alone reaches it");
    assert!(cell.arms[xarm].link_below_table(&solution.joints).is_some());
    let pair = [under, top_down([0.0, 0.15, 0.1], 0.02)];
    match cell.try_assign_as(&pair, [xarm, 1 - xarm], 0.1) {
        Err(Refusal::Table { grasp: 0, .. }) => {}
        other => panic!("expected a table refusal, got {other:?}"),
    }
    // The same place from above is taken.
    let above = [top_down([0.0, -0.2, 0.25], 0.02), pair[1]];
    assert!(cell.try_assign_as(&above, [xarm, 1 - xarm], 0.1).is_ok());
    // Home is above the table and free of itself for both arms.
    for arm in &cell.arms {
        assert_eq!(arm.link_below_table(arm.home()), None, "{}", arm.name());
        assert_eq!(arm.self_collision(arm.home()), None, "{}", arm.name());
        assert!(arm.self_check_pair_count() > 20, "{}", arm.name());
    }
}

#[test]
fn an_arm_folded_into_its_base_is_caught_and_adjacent_links_are_not() {
    let cell = cell();
    for arm in &cell.arms {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut hits = 0;
        for _ in 0..500 {
            let q = random_in_limits(arm, &mut rng);
            if let Some((a, b)) = arm.self_collision(&q) {
                hits += 1;
                assert_ne!(a, b, "{}", arm.name());
            }
        }
        // About 13 % (xArm7) and 32 % (Lite 6) of random in-limit configurations: the arms
        // can fold into their bases; a check that found none would be missing.
        assert!((25..300).contains(&hits), "{}: {hits}/500", arm.name());
    }
}

#[test]
fn a_pair_clear_at_the_grasp_but_colliding_at_the_pregrasp_is_refused() {
    let cell = cell();
    let xarm = cell.arms.iter().position(|a| a.name() == "xarm7").unwrap();
    let lite = 1 - xarm;
    // The xArm7 tilted 0.7 rad towards its base, backing off towards the Lite 6, which takes a
    // top-down grasp 30 cm away: apart at the grasps, crossing at the pre-grasps.
    let tilted = Vector3::new(0.0, -(0.7f64.sin()), -(0.7f64.cos()));
    let pair = [
        GraspTarget {
            tcp: tcp_pose(Point3::new(0.0, -0.2, 0.1), &tilted, &Vector3::x()).unwrap(),
            width: 0.02,
        },
        top_down([0.0, 0.1, 0.1], 0.02),
    ];
    let approach = 0.1;
    assert_eq!(
        cell.try_assign_as(&pair, [xarm, lite], approach).unwrap_err(),
        Refusal::ArmsAtPregrasp
    );
    // What assign_as solved, redone by hand: each arm alone is fine; the arms clear each other
    // at the grasps and not at the pre-grasps.
    let mut grasp_q = vec![Vec::new(); 2];
    let mut pregrasp_q = vec![Vec::new(); 2];
    for (g, arm) in [(0, xarm), (1, lite)] {
        let a = &cell.arms[arm];
        let s = a.ik_grasp(&pair[g].tcp, &[]).unwrap();
        let back = s.tcp * Pose::translation(0.0, 0.0, -approach);
        let p = a.ik_from(&back, &s.joints).unwrap();
        for q in [&s.joints, &p] {
            assert_eq!(a.link_below_table(q), None);
            assert_eq!(a.self_collision(q), None);
        }
        grasp_q[arm] = s.joints;
        pregrasp_q[arm] = p;
    }
    assert!(cell.arms_clear([&grasp_q[0], &grasp_q[1]]));
    assert!(!cell.arms_clear([&pregrasp_q[0], &pregrasp_q[1]]));
    assert!(cell.assign_as(&pair, [xarm, lite], approach).is_none());
}

/// Grasps for one arm in `region`: half FK of random in-limit configurations (IK-solvable by
/// construction), half uniform positions at uniform random orientations (mostly not).
fn capability_sample(arm: &Arm, region: [[f64; 3]; 2], n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let inside = |p: &Vector3<f64>| (0..3).all(|i| p[i] >= region[0][i] && p[i] < region[1][i]);
    let mut out = Vec::with_capacity(n);
    while out.len() < n / 2 {
        let tcp = arm.fk_tcp(&random_in_limits(arm, &mut rng));
        if inside(&tcp.translation.vector) {
            out.push(tcp);
        }
    }
    while out.len() < n {
        let p = Vector3::from_fn(|i, _| rng.random_range(region[0][i]..region[1][i]));
        let q =
            nalgebra::Quaternion::from_vector(nalgebra::Vector4::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        if q.norm() > 0.1 && q.norm() <= 1.0 {
            out.push(Pose::from_parts(p.into(), UnitQuaternion::from_quaternion(q)));
        }
    }
    out
}

/// A map small enough to build in a test: 8 cm voxels, 60 directions, over the table.
fn test_params() -> CapabilityParams {
    CapabilityParams {
        voxel_size: 0.08,
        directions: 60,
        region: [[-0.4, -0.6, 0.0], [0.4, 0.6, 0.48]],
        ..CapabilityParams::default()
    }
}

#[test]
fn capability_maps_rarely_drop_a_grasp_ik_solves_and_drop_most_it_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mut cell = cell();
    let params = test_params();
    let tcp = top_down([0.0, 0.0, 0.1], 0.02).tcp;
    assert!(
        cell.may_take(0, &tcp) && cell.may_take(1, &tcp),
        "no map: every pose kept"
    );
    cell.load_capability_maps(&params, dir.path()).unwrap();
    for (i, arm) in cell.arms.iter().enumerate() {
        let map = cell.capability_map(i).unwrap();
        let (mut solved, mut dropped, mut failed, mut kept) = (0, 0, 0, 0);
        for g in capability_sample(arm, params.region, 600, 26) {
            let take = cell.may_take(i, &g);
            assert_eq!(take, map.may_take(&g));
            if arm.ik_grasp(&g, &[]).is_some() {
                solved += 1;
                dropped += usize::from(!take);
            } else {
                failed += 1;
                kept += usize::from(take);
            }
        }
        println!(
            "{}: dropped {dropped}/{solved} solved, kept {kept}/{failed} failed",
            arm.name()
        );
        assert!(
            solved > 250 && failed > 100,
            "{}: sample {solved} / {failed}",
            arm.name()
        );
        // At most 1 % of IK-solvable grasps dropped (0 measured here for both arms; without
        // the voxel dilation 5 % and 11 % are), and at least a quarter of the IK-failing ones.
        assert!(
            dropped * 100 <= solved,
            "{}: dropped {dropped} of {solved}",
            arm.name()
        );
        assert!(kept * 4 <= failed * 3, "{}: kept {kept} of {failed}", arm.name());
    }
}

#[test]
fn capability_cache_is_reused_keyed_by_config_and_rebuilt_when_damaged() {
    let dir = tempfile::tempdir().unwrap();
    let cell = cell();
    let arm = &cell.arms[1];
    let params = CapabilityParams {
        voxel_size: 0.1,
        directions: 20,
        region: [[-0.2, 0.0, 0.0], [0.2, 0.4, 0.3]],
        ..CapabilityParams::default()
    };
    let built = CapabilityMap::load_or_build(arm, &params, dir.path()).unwrap();
    assert!(!built.from_cache());
    let file = CapabilityMap::cache_file(arm, &params, dir.path()).unwrap();
    assert!(file.exists(), "{}", file.display());
    let again = CapabilityMap::load_or_build(arm, &params, dir.path()).unwrap();
    assert!(again.from_cache());
    let sample = capability_sample(arm, params.region, 200, 3);
    assert!(sample.iter().all(|g| built.may_take(g) == again.may_take(g)));
    // A damaged file is not trusted: rebuilt, and rewritten whole.
    let mut bytes = std::fs::read(&file).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&file, &bytes).unwrap();
    assert!(!CapabilityMap::load_or_build(arm, &params, dir.path())
        .unwrap()
        .from_cache());
    assert!(CapabilityMap::load_or_build(arm, &params, dir.path())
        .unwrap()
        .from_cache());
    std::fs::write(&file, &bytes[..100]).unwrap();
    assert!(!CapabilityMap::load_or_build(arm, &params, dir.path())
        .unwrap()
        .from_cache());
    // Other params, another TCP offset or another base: another file (the thread count is no
    // part of the key).
    let other = CapabilityParams {
        directions: 30,
        ..params.clone()
    };
    assert_ne!(CapabilityMap::cache_file(arm, &other, dir.path()).unwrap(), file);
    let threads = CapabilityParams {
        threads: 1,
        ..params.clone()
    };
    assert_eq!(
        CapabilityMap::cache_file(arm, &threads, dir.path()).unwrap(),
        file
    );
    let mut cfg = config();
    cfg.arms[1].gripper.tcp_offset += 0.01;
    let moved = Arm::from_config(&cfg.arms[1], &cfg.base_dir).unwrap();
    assert_ne!(
        CapabilityMap::cache_file(&moved, &params, dir.path()).unwrap(),
        file
    );
    let mut cfg = config();
    cfg.arms[1].base.xyz[0] += 0.05;
    let moved = Arm::from_config(&cfg.arms[1], &cfg.base_dir).unwrap();
    assert_ne!(
        CapabilityMap::cache_file(&moved, &params, dir.path()).unwrap(),
        file
    );
    // A bad parameter is an error, not a panic.
    let bad = CapabilityParams {
        voxel_size: 0.0,
        ..params
    };
    assert!(CapabilityMap::load_or_build(arm, &bad, dir.path()).is_err());
}
