//! End to end on the bundled test objects: every pair `plan` reports passes the wrench test again
//! on the object's MESH contacts, and no reported gripper intersects the mesh.

use std::path::PathBuf;
use std::process::Command;

use dagdiff::cloud::prepare::prepare_object_cloud;
use dagdiff::config::Config;
use dagdiff::gripper::close_on_mesh;
use dagdiff::objects::{sample_surface, test_objects};
use dagdiff::plan::Planner;
use dagdiff::quality::collision::{gripper_hits_mesh, grippers_collide, MeshShape};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn config() -> Config {
    Config::load(&root().join("config/dagdiff.yaml")).unwrap()
}

#[test]
fn reported_pairs_hold_on_the_mesh_and_do_not_collide_with_it() {
    let cfg = config();
    let planner = Planner::new(cfg.clone(), true).unwrap();
    let mut planned = Vec::new();
    for (name, mesh) in test_objects() {
        let sample = sample_surface(&mesh, 20_000, 7);
        let cloud = prepare_object_cloud(
            &sample.points,
            Some(&sample.normals),
            &cfg.world_frame,
            &cfg.cloud,
            Some(&cfg.workspace),
        );
        let report = planner.plan(&cloud);
        let shape = MeshShape::new(&mesh).unwrap();
        // The wrench test on the mesh uses the mesh's own centroid as the centre of gravity.
        let centre = sample.centroid();
        if !report.pairs.is_empty() {
            planned.push(name);
        }
        for (rank, pair) in report.pairs.iter().enumerate() {
            assert!(
                pair.force_closure,
                "{name} #{rank}: published without force closure"
            );
            let mut contacts = Vec::new();
            for (k, arm) in pair.arms.iter().enumerate() {
                let g = &planner.grippers[k];
                assert_eq!(arm.arm, cfg.arms[k].name);
                assert!(
                    !gripper_hits_mesh(g, &arm.tcp, g.max_opening(), &shape, 0.0),
                    "{name} #{rank}: {} gripper intersects the mesh",
                    arm.arm
                );
                let jaws = close_on_mesh(g, &arm.tcp, &shape).unwrap_or_else(|e| {
                    panic!("{name} #{rank}: {} does not close on the mesh: {e}", arm.arm)
                });
                assert!(jaws.width <= g.max_opening() + 1e-9);
                contacts.extend(jaws.contacts);
                assert_eq!(
                    arm.joint_positions.len(),
                    cfg.arms[k].home.len(),
                    "{name} #{rank}: no IK solution"
                );
            }
            let [a, b] = &pair.arms;
            let [ga, gb] = &planner.grippers;
            assert!(!grippers_collide(
                ga,
                &a.tcp,
                ga.max_opening(),
                gb,
                &b.tcp,
                gb.max_opening(),
                0.0
            ));
            let outcome = planner.wrench.evaluate(&contacts, &centre);
            assert!(
                outcome.passed,
                "{name} #{rank}: fails the wrench test on the mesh: {outcome:?}"
            );
        }
    }
    // The box (every side wider than both jaws), the flat plank (only its 2 cm thickness fits the
    // jaws, and closing across it puts a finger through the table) and the lying cylinder (40 mm
    // in the Lite 6's 44 mm jaws leaves no clearance) have no dual-arm grasp for this cell.
    for name in ["tray", "bucket"] {
        assert!(
            planned.contains(&name),
            "no verified pair on the {name}; planned on {planned:?}"
        );
    }
}

#[test]
fn published_pairs_keep_the_minimum_closure_margin() {
    // A stool from the test split: the analytic planner publishes its full top_k there.
    let mut cfg = config();
    let object = dagdiff::objects::library::build("stool", 11).unwrap();
    let cloud = dagdiff::eval::complete_cloud(&object.mesh, &cfg, 11);
    cfg.verification.min_closure_margin = 0.0;
    let open = Planner::new(cfg.clone(), true).unwrap().plan(&cloud);
    let mut margins: Vec<f64> = open.pairs.iter().map(|p| p.closure_margin).collect();
    margins.sort_by(f64::total_cmp);
    assert!(margins.len() >= 4, "too few pairs to test with: {margins:?}");
    // Half of what was published falls below this bar.
    let bar = margins[margins.len() / 2];
    cfg.verification.min_closure_margin = bar;
    let strict = Planner::new(cfg, true).unwrap().plan(&cloud);
    assert!(!strict.pairs.is_empty());
    assert!(strict.pairs.iter().all(|p| p.closure_margin >= bar), "{bar}");
    assert!(strict.counts.fragile > open.counts.fragile);
    // What stays is ranked from the same passing pairs.
    assert_eq!(strict.counts.passing, open.counts.passing);
}

#[test]
fn plan_command_prints_json_mirroring_dual_grasp_array() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_dagdiff");
    let made = Command::new(bin)
        .arg("objects")
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let out = Command::new(bin)
        .current_dir(root())
        .arg("plan")
        .arg("--cloud")
        .arg(dir.path().join("tray.ply"))
        .args(["--top-k", "3", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frame_id"], "world");
    assert_eq!(v["planner"], "analytic");
    assert!(v["planning_time"].as_f64().unwrap() > 0.0);
    assert!(v["candidates"].as_u64().unwrap() > 0);
    // Verified for the shipped mass; pairs, so status OK and nothing to say.
    assert_eq!(v["object_mass"].as_f64().unwrap(), 0.5);
    assert_eq!(v["status"], 0);
    assert_eq!(v["message"], "");
    let grasps = v["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty() && grasps.len() <= 3);
    let mut last = f64::INFINITY;
    for g in grasps {
        let score = g["score"].as_f64().unwrap();
        assert!(score <= last, "not ranked best first");
        last = score;
        assert!(
            g["energy"].is_null() && g["fc_probability"].is_null() && g["collision_probability"].is_null()
        );
        assert_eq!(g["force_closure"], true);
        let arms = g["arms"].as_array().unwrap();
        assert_eq!(arms.len(), 2);
        assert_eq!(arms[0]["arm"], "xarm7");
        assert_eq!(arms[1]["arm"], "lite6");
        for a in arms {
            assert_eq!(a["tcp_pose"]["position"].as_array().unwrap().len(), 3);
            let q: Vec<f64> = a["tcp_pose"]["orientation"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9);
            assert!(a["pregrasp_pose"]["position"].is_array());
            assert!(a["width"].as_f64().unwrap() > 0.0);
            let q = a["joint_positions"].as_array().unwrap();
            assert!(!q.is_empty());
            assert_eq!(a["joint_names"].as_array().unwrap().len(), q.len());
        }
    }
}

#[test]
fn plan_command_says_which_stage_emptied_the_pool() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_dagdiff");
    let made = Command::new(bin)
        .arg("objects")
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let plan = |mass: &str| {
        Command::new(bin)
            .current_dir(root())
            .arg("plan")
            .arg("--cloud")
            .arg(dir.path().join("tray.ply"))
            .args(["--mass", mass, "--json"])
            .output()
            .unwrap()
    };
    // At 1 kg the grippers hold some of the tray's pairs, but each puts more than the Lite 6's
    // 0.32 kg (beyond its gripper) on it: the payload is the stage that empties the pool.
    let out = plan("1");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["object_mass"].as_f64().unwrap(), 1.0);
    assert!(v["grasps"].as_array().unwrap().is_empty());
    assert_eq!(v["status"], 2, "NO_PAIRS: {v}");
    let message = v["message"].as_str().unwrap();
    assert!(message.starts_with("none the arms can carry"), "{message}");
    assert!(
        message.contains("lite6 refuses") && !message.contains("lite6 refuses 0"),
        "{message}"
    );
    // A plank lying flat: only its 2 cm thickness fits the jaws, and closing across it puts the
    // fingers through the table. That is the answer, with the check that refused the grasps.
    let out = Command::new(bin)
        .current_dir(root())
        .arg("plan")
        .arg("--cloud")
        .arg(dir.path().join("plank.ply"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], 2, "NO_PAIRS: {v}");
    let message = v["message"].as_str().unwrap();
    assert!(
        message.starts_with("no single grasp fits") && message.contains("below the table"),
        "{message}"
    );
    // A mass that is not one stops the command, naming the flag.
    let bad = plan("0");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--mass"));
}

#[test]
fn plan_command_reports_a_missing_cloud_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .current_dir(root())
        .args(["plan", "--cloud", "no/such/cloud.ply"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no/such/cloud.ply"), "{err}");
    // The cause is said once, not once by the library's message and again by its source.
    let cause = std::fs::read("no/such/cloud.ply").unwrap_err().to_string();
    assert_eq!(err.matches(&*cause).count(), 1, "{err}");
}

#[test]
fn plan_command_refuses_a_frame_beside_fused_captures() {
    // Fused captures are in the world frame; a --frame would be ignored, so it is an error.
    let out = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .current_dir(root())
        .args([
            "plan",
            "--cloud",
            "c1.ply",
            "--extrinsics",
            "config/extrinsics.yaml",
        ])
        .args(["--frame", "camera1_depth_optical_frame"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "a usage error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--frame") && err.contains("--extrinsics"), "{err}");
}

/// What the jaws and the arm do with a published grasp, on the true mesh: the arm comes in from
/// the pre-grasp in a straight line and must not pass through the object on the way (a stool's
/// pre-grasp once put the palm 22 mm into the seat); the jaws close symmetrically about the TCP,
/// so it must lie on the middle of what they close on (a pot's 7 mm wall once had its TCP 7.6 mm
/// off, and one pad of each gripper never touched); and the stated width is where the pads stop
/// (rims once were stated 0.5-15 mm narrower, a finger meeting the flare above its pad first).
#[test]
fn published_grasps_approach_clear_close_centred_and_state_their_width() {
    let cfg = config();
    let planner = Planner::new(cfg.clone(), true).unwrap();
    let mut planned = 0;
    for (family, seed) in [("saucepan", 21), ("stool", 11), ("bucket", 13), ("basin", 19)] {
        let object = dagdiff::objects::library::build(family, seed).unwrap();
        let cloud = dagdiff::eval::complete_cloud(&object.mesh, &cfg, seed);
        let shape = MeshShape::new(&object.mesh).unwrap();
        let report = planner.plan(&cloud);
        planned += usize::from(!report.pairs.is_empty());
        for (rank, pair) in report.pairs.iter().enumerate() {
            for (k, arm) in pair.arms.iter().enumerate() {
                let g = &planner.grippers[k];
                let at = format!("{family} #{seed} pair {rank} {}", arm.arm);
                // Every 5 mm from the pre-grasp to the grasp, the open gripper clears the mesh.
                let (from, to) = (arm.pregrasp.translation.vector, arm.tcp.translation.vector);
                let steps = ((from - to).norm() / 0.005).ceil() as usize;
                for s in 0..=steps {
                    let mut pose = arm.tcp;
                    pose.translation.vector = to + (from - to) * (s as f64 / steps.max(1) as f64);
                    assert!(
                        !gripper_hits_mesh(g, &pose, g.max_opening(), &shape, 0.0),
                        "{at}: the approach hits the mesh {:.3} m before the grasp",
                        (pose.translation.vector - to).norm()
                    );
                }
                let jaws = close_on_mesh(g, &arm.tcp, &shape)
                    .unwrap_or_else(|e| panic!("{at}: does not close on the mesh: {e}"));
                assert!(
                    jaws.offset.abs() <= 0.0025,
                    "{at}: TCP {:.4} m off the jaws' middle",
                    jaws.offset
                );
                assert!(
                    (jaws.width - arm.width).abs() <= 0.003,
                    "{at}: stated width {:.4}, the pads stop at {:.4}",
                    arm.width,
                    jaws.width
                );
            }
        }
    }
    assert!(planned >= 3, "pairs on only {planned} of the 4 objects");
}
