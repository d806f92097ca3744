//! `dagdiff node` over DDS, inside a private loopback-only network namespace: a two-camera bag
//! written by the `rosbags` library replayed into the node, /dual_grasps received by an
//! independent Cyclone DDS subscriber; bad clouds logged and dropped; the log on /rosout; clean
//! shutdown on SIGTERM.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dagdiff::calib::Extrinsics;
use dagdiff::config::Config;
use dagdiff::eval::metrics::surface_centroid;
use dagdiff::geometry::Pose;
use dagdiff::gripper::close_on_mesh;
use dagdiff::plan::Planner;
use dagdiff::quality::collision::MeshShape;
use dagdiff::ros::capture::{camera_captures, camera_view};
use dagdiff::ros::msgs::TFMessage;
use dagdiff::ros::netns::in_private_netns;
use dagdiff::ros::tf::StaticTree;
use dagdiff::sim::capture::CaptureParams;
use nalgebra::{Point3, Quaternion, Translation3, UnitQuaternion};
use serde_json::{json, Value};

mod common;
use common::{dagdiff_bin, venv_python};

const LOG: &str =
    "info,rustdds=off,ros2_client::context=warn,ros2_client::node=warn,ros2_client::distributions=error";
/// A smaller analytic search than the shipped default keeps the test quick in a debug build.
/// A smaller analytic budget, and no free-space check: these tests are about the node's
/// mechanics, and on the opposite-camera views the check rejects every single grasp (no
/// candidates), which would hide whether the node planned on an object at all. The check's own
/// tests are in tests/fusion.rs.
const FAST_PLANNER: [&str; 6] = [
    "-p",
    "planner.analytic.contact_budget:=150",
    "-p",
    "planner.analytic.pair_budget:=3000",
    "-p",
    "fusion.free_space.check:=false",
];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A child process ended when the test ends.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Lines of a child's stdout or stderr, read on a thread.
fn lines_of(reader: impl Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(reader).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn spawn(cmd: &mut Command) -> (Proc, mpsc::Receiver<String>, mpsc::Receiver<String>) {
    let mut child = cmd
        .env("RUST_LOG", LOG)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start a child process");
    let out = lines_of(child.stdout.take().unwrap());
    let err = lines_of(child.stderr.take().unwrap());
    (Proc(child), out, err)
}

/// The shipped configuration with cameras facing the object from opposite sides (in front of
/// and behind the table, both at y = +0.55 looking at (0, 0, 0.1)). The shipped layout puts both
/// cameras beyond one corner so ICP can observe calibration errors, which leaves the objects'
/// far sides unseen and no antipodal pair on the tray's views; these tests are about the node,
/// so they give it views a pair can be planned on.
fn opposite_cameras_config(dir: &Path) -> PathBuf {
    let ext = dir.join("extrinsics.yaml");
    std::fs::write(
        &ext,
        "world_frame: world\n\
         tag: {family: tag36h11, id: 0, size: 0.16}\n\
         cameras:\n\
         \x20 camera1: {frame_id: camera1_depth_optical_frame, translation: [0.85, 0.55, 0.75], \
         rotation: [-0.419378, -0.770878, 0.421157, 0.229121], reprojection_rms_px: 0.4}\n\
         \x20 camera2: {frame_id: camera2_depth_optical_frame, translation: [-0.85, 0.55, 0.75], \
         rotation: [-0.419378, 0.770878, -0.421157, 0.229121], reprojection_rms_px: 0.4}\n",
    )
    .unwrap();
    config_with_extrinsics(dir, &ext)
}

/// The shipped configuration, written to `dir`, reading the extrinsics file `ext`.
fn config_with_extrinsics(dir: &Path, ext: &Path) -> PathBuf {
    let shipped = std::fs::read_to_string(root().join("config/dagdiff.yaml")).unwrap();
    let text = shipped
        .replace(
            "extrinsics: extrinsics.yaml",
            &format!("extrinsics: {}", ext.display()),
        )
        .replace("urdf: ../urdf/", &format!("urdf: {}/urdf/", root().display()))
        .replace(
            "model: ../models/",
            &format!("model: {}/models/", root().display()),
        );
    let cfg = dir.join("dagdiff.yaml");
    std::fs::write(&cfg, text).unwrap();
    cfg
}

fn start_node(config: &Path) -> (Proc, mpsc::Receiver<String>) {
    start_node_with(config, &[])
}

/// [`start_node`] with more `--ros-args` after the fast planner's.
fn start_node_with(config: &Path, ros_args: &[&str]) -> (Proc, mpsc::Receiver<String>) {
    let mut cmd = Command::new(dagdiff_bin());
    cmd.args(["node", "--config"])
        .arg(config)
        .arg("--ros-args")
        .args(FAST_PLANNER)
        .args(ros_args);
    let (node, _out, err) = spawn(&mut cmd);
    (node, err)
}

/// A /dual_grasps message's header stamp, ns since the epoch.
fn stamp_ns(msg: &Value) -> u64 {
    let stamp = &msg["header"]["stamp"];
    stamp["sec"].as_u64().unwrap() * 1_000_000_000 + stamp["nanosec"].as_u64().unwrap()
}

fn start_listener(count: usize, timeout: f64) -> (Proc, mpsc::Receiver<String>) {
    start_listener_on("/dual_grasps", count, timeout)
}

/// [`start_listener`] on another DualGraspArray topic.
fn start_listener_on(topic: &str, count: usize, timeout: f64) -> (Proc, mpsc::Receiver<String>) {
    start_typed_listener("grasps", topic, count, timeout)
}

/// A Cyclone DDS listener printing each message of `kind` (`grasps` or `markers`) on `topic` as
/// a JSON line.
fn start_typed_listener(
    kind: &str,
    topic: &str,
    count: usize,
    timeout: f64,
) -> (Proc, mpsc::Receiver<String>) {
    let mut cmd = Command::new(venv_python());
    cmd.arg(root().join("tests/fixtures/ros_cyclone.py")).args([
        "listen",
        "--type",
        kind,
        "--topic",
        topic,
        "--count",
        &count.to_string(),
        "--timeout",
        &timeout.to_string(),
    ]);
    let (p, out, _err) = spawn(&mut cmd);
    let ready = out
        .recv_timeout(Duration::from_secs(30))
        .expect("listener ready line");
    assert!(ready.contains("ready"), "{ready}");
    (p, out)
}

/// An independent /rosout subscriber (Cyclone DDS, ROS 2's /rosout QoS) printing each
/// rcl_interfaces/Log as a JSON line, for up to `seconds`.
fn start_rosout_listener(seconds: f64) -> (Proc, mpsc::Receiver<String>) {
    let mut cmd = Command::new(venv_python());
    cmd.arg(root().join("tests/fixtures/ros_cyclone.py"))
        .args(["rosout", "--seconds", &seconds.to_string()]);
    let (p, out, _err) = spawn(&mut cmd);
    let ready = out
        .recv_timeout(Duration::from_secs(30))
        .expect("rosout listener ready line");
    assert!(ready.contains("ready"), "{ready}");
    (p, out)
}

/// The defects `ros_cyclone.py clouds` can bend a cloud into, one cloud each.
const BAD_CLOUDS: [&str; 6] = [
    "wrong_point_step",
    "truncated",
    "unknown_datatype",
    "empty",
    "all_nan",
    "unknown_frame",
];
/// Words the node's drop warnings must use to name the reasons (the empty and the all-NaN cloud
/// share "no valid points").
const DROP_REASONS: [&str; 5] = [
    "past point_step",
    "data has",
    "datatype 42",
    "no valid points",
    "kinect_depth_frame",
];

/// Publishes one cloud per [`BAD_CLOUDS`] case on `topic` (an independent Cyclone DDS writer).
fn send_bad_clouds(topic: &str) {
    let sender = Command::new(venv_python())
        .arg(root().join("tests/fixtures/ros_cyclone.py"))
        .args(["clouds", "--topic", topic, "--cases", &BAD_CLOUDS.join(",")])
        .status()
        .unwrap();
    assert!(sender.success());
}

/// Collects lines until `done` holds for one or the time is up.
fn collect(rx: &mpsc::Receiver<String>, limit: Duration, mut done: impl FnMut(&str) -> bool) -> Vec<String> {
    let end = Instant::now() + limit;
    let mut got = Vec::new();
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(line) => {
                let stop = done(&line);
                got.push(line);
                if stop {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    got
}

/// A two-camera bag of the tray, written by rosbags; returns the bag and its cloud stamps.
fn rosbags_capture(dir: &Path, config: &Path, frames: usize) -> (PathBuf, Vec<u64>) {
    let cfg = Config::load(config).unwrap();
    rosbags_bag(dir, &cfg, &tray_views(&cfg), frames)
}

/// The test tray's surface as each configured camera sees it, in its optical frame.
fn tray_views(cfg: &Config) -> Vec<Vec<Point3<f64>>> {
    let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
    let (_, mesh) = dagdiff::objects::test_objects()
        .into_iter()
        .find(|(n, _)| *n == "tray")
        .unwrap();
    let object = dagdiff::objects::sample_surface(&mesh, 8000, 3);
    cfg.cameras
        .iter()
        .map(|c| camera_view(&object, &ext.cameras[&c.name].pose()))
        .collect()
}

/// A two-camera bag written by rosbags: `views[i]` (in camera i's optical frame) on the config's
/// camera i topic, `frames` times, 0.5 s apart, camera2 4 ms behind camera1 (within the default
/// 50 ms slop); returns the bag and camera1's cloud stamps.
fn rosbags_bag(dir: &Path, cfg: &Config, views: &[Vec<Point3<f64>>], frames: usize) -> (PathBuf, Vec<u64>) {
    rosbags_bag_with_lag(dir, cfg, views, frames, 4_000_000)
}

/// [`rosbags_bag`] with camera2's stamps `lag` ns behind camera1's.
fn rosbags_bag_with_lag(
    dir: &Path,
    cfg: &Config,
    views: &[Vec<Point3<f64>>],
    frames: usize,
    lag: u64,
) -> (PathBuf, Vec<u64>) {
    rosbags_bag_from(dir, cfg, views, frames, lag, 1_700_000_000_000_000_000)
}

/// [`rosbags_bag_with_lag`] with camera1's first stamp at `t0` ns.
fn rosbags_bag_from(
    dir: &Path,
    cfg: &Config,
    views: &[Vec<Point3<f64>>],
    frames: usize,
    lag: u64,
    t0: u64,
) -> (PathBuf, Vec<u64>) {
    let stamps: Vec<u64> = (0..frames as u64).map(|i| t0 + i * 500_000_000).collect();
    let spec: Vec<Value> = cfg
        .cameras
        .iter()
        .zip(views)
        .enumerate()
        .map(|(i, (c, view))| {
            let pts: Vec<[f64; 3]> = view.iter().map(|p| [p.x, p.y, p.z]).collect();
            let lag = if i == 1 { lag } else { 0 };
            json!({
                "topic": c.topic,
                "frame_id": c.frame_id,
                "points": pts,
                "stamps": stamps.iter().map(|s| s + lag).collect::<Vec<u64>>(),
            })
        })
        .collect();
    let spec_file = dir.join("spec.json");
    std::fs::write(&spec_file, serde_json::to_vec(&spec).unwrap()).unwrap();
    let bag = dir.join("capture");
    let out = Command::new(venv_python())
        .arg(root().join("tests/fixtures/ros_bags.py"))
        .arg("capture")
        .arg(&bag)
        .arg("--spec")
        .arg(&spec_file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    (bag, stamps)
}

/// The shipped config on the near layout (`config/extrinsics-near.yaml`), written to `dir`, and
/// full-resolution simulated D455 captures of the library's stool (seed 11) from it: what the
/// node plans pairs from as shipped. Returns the config's path, the config, the true mesh and
/// each camera's view in its optical frame.
fn near_stool(dir: &Path) -> (PathBuf, Config, dagdiff::objects::Mesh, Vec<Vec<Point3<f64>>>) {
    let config = config_with_extrinsics(dir, &root().join("config/extrinsics-near.yaml"));
    let cfg = Config::load(&config).unwrap();
    let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
    let mesh = dagdiff::objects::library::build("stool", 11).unwrap().mesh;
    let views = camera_captures(&mesh, &ext, &cfg.cameras, &CaptureParams::default(), 0).unwrap();
    (config, cfg, mesh, views)
}

/// Plays `bag` with `dagdiff replay` after `delay` seconds (for discovery), to the end.
fn replay(bag: &Path, delay: u32) {
    let status = Command::new(dagdiff_bin())
        .arg("replay")
        .arg(bag)
        .args(["--delay", &delay.to_string()])
        .env("RUST_LOG", LOG)
        .status()
        .unwrap();
    assert!(status.success(), "replay of {}: {status}", bag.display());
}

/// Starts a Cyclone DDS listener on /dual_grasps, replays `bag` (after 3 s, for discovery) and
/// returns the first message the listener prints within `seconds`.
fn replay_for_a_listener(bag: &Path, seconds: u64) -> Value {
    replay_for_a_listener_on("/dual_grasps", bag, seconds)
}

/// [`replay_for_a_listener`] listening on `topic`.
fn replay_for_a_listener_on(topic: &str, bag: &Path, seconds: u64) -> Value {
    let (_listener, results) = start_listener_on(topic, 1, seconds as f64);
    replay(bag, 3);
    let got = collect(&results, Duration::from_secs(seconds), |l| l.contains("header"));
    serde_json::from_str(got.last().expect("a DualGraspArray message")).unwrap()
}

fn unit(q: &Value) -> f64 {
    ["x", "y", "z", "w"]
        .iter()
        .map(|k| q[k].as_f64().unwrap().powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Every published pair must be a verified, reachable dual-arm grasp in the world frame, best
/// first.
fn check_pairs(msg: &Value, cfg: &Config) {
    assert_eq!(msg["header"]["frame_id"], cfg.world_frame.as_str());
    let planner = msg["planner"].as_str().unwrap();
    assert!(planner == "analytic" || planner == "diffusion", "{planner}");
    let grasps = msg["grasps"].as_array().unwrap();
    // The planner ran on a real object; whether any pair survives verification and reach on a
    // partial two-camera view is the planner's business (tests/plan_*), not the node's.
    assert!(
        msg["candidates"].as_u64().unwrap() > 0,
        "planner saw no object: {msg}"
    );
    assert!(grasps.len() <= cfg.planner.top_k);
    assert!(msg["candidates"].as_u64().unwrap() >= grasps.len() as u64);
    let mut last = f64::INFINITY;
    for pair in grasps {
        assert_eq!(pair["force_closure"], true, "unverified pair published: {pair}");
        let score = pair["score"].as_f64().unwrap();
        assert!(score <= last + 1e-6, "not best first");
        last = score;
        let arms = pair["arms"].as_array().unwrap();
        assert_eq!(arms.len(), 2);
        let names: Vec<&str> = arms.iter().map(|a| a["arm"].as_str().unwrap()).collect();
        assert_eq!(names, [cfg.arms[0].name.as_str(), cfg.arms[1].name.as_str()]);
        for (arm, a) in cfg.arms.iter().zip(arms) {
            assert!((unit(&a["tcp_pose"]["orientation"]) - 1.0).abs() < 1e-6);
            assert!((unit(&a["pregrasp_pose"]["orientation"]) - 1.0).abs() < 1e-6);
            let w = a["width"].as_f64().unwrap();
            assert!(w >= 0.0 && w <= arm.gripper.max_opening + 1e-6, "width {w}");
            assert_eq!(a["joint_positions"].as_array().unwrap().len(), arm.home.len());
            // The URDF's revolute joints, in its order, under the driver's prefix: L_joint1, ...
            let names: Vec<&str> = a["joint_names"]
                .as_array()
                .unwrap()
                .iter()
                .map(|n| n.as_str().unwrap())
                .collect();
            let urdf: Vec<String> = (1..=arm.home.len())
                .map(|j| format!("{}joint{j}", arm.prefix))
                .collect();
            assert_eq!(names, urdf);
        }
    }
}

#[test]
fn node_plans_a_rosbags_bag_for_a_cyclone_subscriber_and_stops_on_sigterm() {
    if !in_private_netns("node_plans_a_rosbags_bag_for_a_cyclone_subscriber_and_stops_on_sigterm") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let (bag, stamps) = rosbags_capture(dir.path(), &config, 2);
    let cfg = Config::load(&config).unwrap();
    let (mut node, node_log) = start_node(&config);
    let msg = replay_for_a_listener(&bag, 240);
    let stamp = stamp_ns(&msg);
    // The newer stamp of the pair: camera2's, 4 ms after camera1's.
    assert!(
        stamps.iter().any(|s| s + 4_000_000 == stamp),
        "stamp {stamp} not from the bag"
    );
    check_pairs(&msg, &cfg);

    // SIGTERM: clean exit, status 0.
    stop_node(&mut node, &node_log, "TERM");
}

/// launch_ros writes a namespaced node's parameters under `/NS/NAME`. With `-r __ns:=/cell1`
/// that section of the params file must take effect (the object mass and top_k here), and the
/// node's relative names must move under the namespace: the action and every output topic
/// (the node says where), the pairs arriving on /cell1/dual_grasps and its markers on
/// /cell1/dual_grasps/markers, and nothing on /dual_grasps.
#[test]
fn a_namespaced_node_takes_its_params_file_section_and_publishes_under_its_namespace() {
    if !in_private_netns("a_namespaced_node_takes_its_params_file_section_and_publishes_under_its_namespace")
    {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let (bag, _) = rosbags_capture(dir.path(), &config, 2);
    let params = dir.path().join("params.yaml");
    std::fs::write(
        &params,
        "/other/dagdiff:\n  ros__parameters:\n    object_mass: 5.0\n\
         /cell1/dagdiff:\n  ros__parameters:\n    object_mass: 0.3\n    planner:\n      top_k: 2\n",
    )
    .unwrap();
    let params = params.display().to_string();
    let (mut node, node_log) = start_node_with(&config, &["--params-file", &params, "-r", "__ns:=/cell1"]);
    let started = collect(&node_log, Duration::from_secs(60), |l| l.contains("publishing"));
    for name in [
        "action /cell1/plan_dual_grasps ready",
        "publishing /cell1/dual_grasps, /cell1/dual_grasps/markers, /cell1/dual_grasps/object",
    ] {
        assert!(
            started.iter().any(|l| l.contains(name)),
            "no {name:?}: {started:#?}"
        );
    }
    let (_root, at_root) = start_listener_on("/dual_grasps", 1, 60.0);
    let (_markers, markers) = start_typed_listener("markers", "/cell1/dual_grasps/markers", 1, 240.0);
    let msg = replay_for_a_listener_on("/cell1/dual_grasps", &bag, 240);
    let drawn = collect(&markers, Duration::from_secs(60), |l| l.contains("markers"));
    assert!(
        drawn
            .iter()
            .any(|l| l.contains("DELETEALL") || l.contains("\"action\": 3")),
        "no markers on /cell1/dual_grasps/markers: {drawn:?}"
    );
    assert!((msg["object_mass"].as_f64().unwrap() - 0.3).abs() < 1e-6, "{msg}");
    assert!(msg["grasps"].as_array().unwrap().len() <= 2, "{msg}");
    let stray: Vec<String> = at_root.try_iter().filter(|l| l.contains("header")).collect();
    assert!(stray.is_empty(), "published outside the namespace: {stray:?}");
    stop_node(&mut node, &node_log, "TERM");
}

/// An independent /tf_static reader (Cyclone DDS, tf2's static QoS) beside a peer publishing
/// realsense2_camera's own static tree for camera1: the composed tree must put
/// camera1_depth_optical_frame where the extrinsics file does, to 1e-6, and each arm's base
/// where the config does. A cloud in camera1_color_optical_frame (what the driver sends with
/// `align_depth`) must then be taken as camera1's, not dropped.
#[test]
fn the_static_tree_places_the_cameras_as_calibrated_and_joins_the_drivers_frames() {
    if !in_private_netns("the_static_tree_places_the_cameras_as_calibrated_and_joins_the_drivers_frames") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let cfg = Config::load(&config).unwrap();
    let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
    let (mut node, node_log) = start_node(&config);
    let mut cmd = Command::new(venv_python());
    cmd.arg(root().join("tests/fixtures/ros_cyclone.py")).args([
        "tf",
        "--seconds",
        "8",
        "--realsense",
        "camera1",
    ]);
    let (_tf, heard, _err) = spawn(&mut cmd);
    let heard: Vec<String> = collect(&heard, Duration::from_secs(60), |_| false);
    let mut tree = StaticTree::default();
    for line in heard.iter().filter(|l| l.contains("transforms")) {
        let msg: TFMessage = serde_json::from_str(line).unwrap();
        tree.insert(&msg);
    }
    let pose_error = |got: &Pose, want: &Pose| {
        (
            (got.translation.vector - want.translation.vector).norm(),
            got.rotation.angle_to(&want.rotation),
        )
    };
    let world_from_optical = tree
        .lookup("world", "camera1_depth_optical_frame")
        .unwrap_or_else(|| panic!("camera1's optical frame not joined to world: {heard:#?}"));
    let (dt, dr) = pose_error(&world_from_optical, &ext.cameras["camera1"].pose());
    assert!(dt < 1e-6 && dr < 1e-6, "camera1 off by {dt} m, {dr} rad");
    // camera2 has no driver tree here: only its link is placed.
    assert!(tree.lookup("world", "camera2_link").is_some());
    for arm in &cfg.arms {
        let frame = format!("{}link_base", arm.prefix);
        let base = tree
            .lookup("world", &frame)
            .unwrap_or_else(|| panic!("{frame} not on /tf_static: {heard:#?}"));
        let (dt, dr) = pose_error(&base, &arm.base.to_pose());
        assert!(dt < 1e-9 && dr < 1e-9, "{frame} off by {dt} m, {dr} rad");
    }

    // The driver's tree stays known to the node: a cloud in the colour optical frame is camera1's.
    let (_listener, results) = start_listener(1, 60.0);
    let sender = Command::new(venv_python())
        .arg(root().join("tests/fixtures/ros_cyclone.py"))
        .args(["clouds", "--topic", &cfg.cameras[0].topic])
        .args(["--frame", "camera1_color_optical_frame", "--cases", "valid"])
        .status()
        .unwrap();
    assert!(sender.success());
    // camera2 is silent: after camera_timeout the node plans from camera1 alone.
    let got = collect(&results, Duration::from_secs(60), |l| l.contains("header"));
    let log: Vec<String> = node_log.try_iter().collect();
    assert!(
        !log.iter().any(|l| l.contains("dropped")),
        "colour-frame cloud dropped: {log:#?}"
    );
    let msg: Value = serde_json::from_str(got.last().expect("a plan on camera1's cloud")).unwrap();
    assert!(msg["message"].as_str().unwrap().contains("camera1"), "{msg}");
    stop_node(&mut node, &node_log, "TERM");
}

/// Runs the fixture's action client with `goal` (JSON) and returns its JSON lines.
fn action_client(goal: &str, cancel_after: Option<f64>) -> (Proc, mpsc::Receiver<String>) {
    let mut cmd = Command::new(venv_python());
    cmd.arg(root().join("tests/fixtures/ros_cyclone.py")).args([
        "action",
        "--goal",
        goal,
        "--timeout",
        "240",
    ]);
    if let Some(s) = cancel_after {
        cmd.args(["--cancel-after", &s.to_string()]);
    }
    let (p, out, _err) = spawn(&mut cmd);
    let ready = out
        .recv_timeout(Duration::from_secs(30))
        .expect("action client ready line");
    assert!(ready.contains("ready"), "{ready}");
    (p, out)
}

fn lines_until_status(out: &mpsc::Receiver<String>) -> Vec<Value> {
    collect(out, Duration::from_secs(300), |l| l.contains("\"status\""))
        .iter()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A pick pipeline asks instead of listening: in `on_request` mode the node plans nothing
/// until a `plan_dual_grasps` goal comes (from an independent Cyclone DDS action client), then
/// answers it from the next cloud pair, at the goal's mass and top_k, with feedback on the way.
/// A goal whose region holds none of the object is answered NO_OBJECT, and a cancelled goal
/// ends CANCELED with no plan.
#[test]
fn action_goals_are_answered_with_pairs_with_no_object_outside_their_region_and_cancelled() {
    if !in_private_netns(
        "action_goals_are_answered_with_pairs_with_no_object_outside_their_region_and_cancelled",
    ) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (config, cfg, _, views) = near_stool(dir.path());
    // Three captures of the stool, each with newer stamps (the node plans only newer clouds).
    let bags: Vec<PathBuf> = (0..3u64)
        .map(|i| {
            let sub = dir.path().join(format!("bag{i}"));
            std::fs::create_dir(&sub).unwrap();
            let t0 = 1_700_000_000_000_000_000 + i * 10_000_000_000;
            rosbags_bag_from(&sub, &cfg, &views, 1, 4_000_000, t0).0
        })
        .collect();
    let (mut node, _out, node_log) = spawn(
        Command::new(dagdiff_bin())
            .args(["node", "--config"])
            .arg(&config)
            // The cameras pause between replays, longer than node.camera_timeout: the first
            // cloud after the pause still waits for its partner, and the goal gets a pair.
            .args(["--ros-args", "-p", "node.mode:=on_request"]),
    );
    let (_grasps, grasps) = start_listener(1, 600.0);
    // No goal: the clouds are not planned on.
    replay(&bags[0], 3);
    std::thread::sleep(Duration::from_secs(2));
    assert!(
        grasps.try_iter().all(|l| !l.contains("header")),
        "planned without a goal"
    );

    // This node has no model: a goal for the diffusion planner is refused as it arrives.
    let (_client, answers) = action_client(r#"{"planner": "diffusion"}"#, None);
    let refused = collect(&answers, Duration::from_secs(60), |l| l.contains("accepted"));
    assert!(refused.last().unwrap().contains("false"), "{refused:?}");

    // A goal at 0.2 kg, at most 2 pairs: answered from the next pair of clouds, both cameras'.
    let (_client, answers) = action_client(r#"{"object_mass": 0.2, "top_k": 2}"#, None);
    let accepted = collect(&answers, Duration::from_secs(60), |l| l.contains("accepted"));
    assert!(accepted.last().unwrap().contains("true"), "{accepted:?}");
    replay(&bags[1], 2);
    let got = lines_until_status(&answers);
    let end = got.last().unwrap();
    assert_eq!(end["status"], 4, "SUCCEEDED: {got:?}");
    let result = &end["result"];
    assert!(
        (result["object_mass"].as_f64().unwrap() - 0.2).abs() < 1e-6,
        "{result}"
    );
    let pairs = result["grasps"].as_array().unwrap();
    assert!(!pairs.is_empty() && pairs.len() <= 2, "{result}");
    check_pairs(result, &cfg);
    let said = result["message"].as_str().unwrap();
    assert!(!said.contains("alone"), "planned from one camera: {said}");
    let stages: Vec<&str> = got.iter().filter_map(|l| l["feedback"].as_str()).collect();
    assert!(
        stages.contains(&"waiting for clouds") && stages.contains(&"planning"),
        "{stages:?}"
    );

    // A region 1 m away from the stool: nothing of it lies there.
    let (_client, answers) = action_client(
        r#"{"object_mass": 0.2, "region_center": [1.5, 1.5, 0.2], "region_size": [0.3, 0.3, 0.3]}"#,
        None,
    );
    collect(&answers, Duration::from_secs(60), |l| l.contains("accepted"));
    replay(&bags[2], 2);
    let got = lines_until_status(&answers);
    let result = &got.last().unwrap()["result"];
    assert_eq!(result["status"], 1, "NO_OBJECT: {got:?}");
    assert!(result["grasps"].as_array().unwrap().is_empty());
    assert!(result["message"].as_str().unwrap().contains("region"), "{result}");

    // Cancelled while it waits for clouds: CANCELED, and the next clouds are not planned on.
    let (_client, answers) = action_client("{}", Some(1.0));
    let got = lines_until_status(&answers);
    assert!(got.iter().any(|l| l["cancel"] == 0), "cancel accepted: {got:?}");
    assert_eq!(got.last().unwrap()["status"], 5, "CANCELED: {got:?}");
    stop_node(&mut node, &node_log, "TERM");
}

/// `ros2 param list` / `get` / `set` as a Cyclone-based ROS installation makes them (an
/// independent client in rmw_cyclonedds's service layout): every configuration leaf is listed
/// under its key path with the value the node runs with (a `-p` override included), and
/// setting one is refused as read-only.
#[test]
fn the_configuration_is_listed_and_read_as_read_only_parameters() {
    if !in_private_netns("the_configuration_is_listed_and_read_as_read_only_parameters") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let (mut node, node_log) =
        start_node_with(&config, &["-p", "object_mass:=0.3", "-r", "__node:=planner1"]);
    let started = collect(&node_log, Duration::from_secs(60), |l| l.contains("publishing"));
    assert!(!started.is_empty());
    let out = Command::new(venv_python())
        .arg(root().join("tests/fixtures/ros_cyclone.py"))
        .args(["params", "--node", "/planner1", "--set", "planner.top_k"])
        .args([
            "--get",
            "verification.object_mass,planner.top_k,arms.1.name,node.mode",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let names = lines
        .iter()
        .find_map(|l| l["names"].as_array())
        .expect("a list reply");
    assert!(names.len() > 50, "{names:?}");
    for want in [
        "verification.object_mass",
        "planner.top_k",
        "arms.0.payload",
        "fusion.refine",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not listed");
    }
    let values = lines
        .iter()
        .find(|l| l["values"].is_object())
        .expect("a get reply");
    let v = &values["values"];
    assert_eq!(v["verification.object_mass"]["type"], 3);
    assert!((v["verification.object_mass"]["value"].as_f64().unwrap() - 0.3).abs() < 1e-9);
    assert_eq!(v["planner.top_k"]["type"], 2);
    assert_eq!(v["arms.1.name"]["value"], "lite6");
    assert_eq!(v["node.mode"]["value"], "stream");
    let set = lines
        .iter()
        .find_map(|l| l["set"].as_array())
        .expect("a set reply");
    assert_eq!(set[0]["successful"], false);
    assert!(
        set[0]["reason"].as_str().unwrap().contains("read-only"),
        "{set:?}"
    );
    stop_node(&mut node, &node_log, "TERM");
}

/// RViz must never show a stale plan: after a plan with pairs, a plan on clouds with no object
/// in the workspace publishes an empty array saying NO_OBJECT, and markers that are one
/// DELETEALL and nothing else. The plan with pairs draws, per pair, two grippers, the line
/// between them and a rank label.
#[test]
fn markers_are_cleared_when_a_plan_finds_nothing() {
    if !in_private_netns("markers_are_cleared_when_a_plan_finds_nothing") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // The layout and object the node plans pairs from as shipped (see the near-capture test).
    let (config, cfg, _, views) = near_stool(dir.path());
    let (good, _) = rosbags_bag(dir.path(), &cfg, &views, 1);
    // 30 cm in front of each lens: far outside the workspace box.
    let nothing: Vec<Point3<f64>> = (0..400)
        .map(|i| Point3::new(0.001 * (i % 20) as f64, 0.001 * (i / 20) as f64, 0.3))
        .collect();
    let empty_dir = dir.path().join("empty");
    std::fs::create_dir(&empty_dir).unwrap();
    let (empty, _) = rosbags_bag_from(
        &empty_dir,
        &cfg,
        &[nothing.clone(), nothing],
        1,
        4_000_000,
        1_700_000_100_000_000_000,
    );
    let (mut node, _out, node_log) = spawn(
        Command::new(dagdiff_bin())
            .args(["node", "--config"])
            .arg(&config),
    );
    let (_markers, markers) = start_typed_listener("markers", "/dual_grasps/markers", 2, 240.0);
    let (_grasps, grasps) = start_listener(2, 240.0);
    replay(&good, 3);
    let first = collect(&markers, Duration::from_secs(240), |l| l.contains("markers"));
    let drawn: Value = serde_json::from_str(first.last().expect("markers of the first plan")).unwrap();
    let drawn = drawn["markers"].as_array().unwrap();
    assert_eq!(drawn[0]["action"], 3, "DELETEALL first");
    let of_type = |t: i64| drawn.iter().filter(|m| m["type"] == t).count();
    let labels: Vec<&str> = drawn
        .iter()
        .filter(|m| m["type"] == 9)
        .map(|m| m["text"].as_str().unwrap())
        .collect();
    let planned = collect(&grasps, Duration::from_secs(30), |l| l.contains("header"));
    assert!(
        !labels.is_empty() && labels[0].starts_with("#1 "),
        "no rank labels in {first:?}; plan {planned:?}"
    );
    // Two gripper outlines and one link per pair, all line lists.
    assert_eq!(of_type(5), 3 * labels.len());
    replay(&empty, 1);
    let second = collect(&markers, Duration::from_secs(240), |l| l.contains("markers"));
    let cleared: Value = serde_json::from_str(second.last().expect("markers of the failed plan")).unwrap();
    let cleared = cleared["markers"].as_array().unwrap();
    assert_eq!(cleared.len(), 1, "{cleared:?}");
    assert_eq!(cleared[0]["action"], 3);
    let msgs = collect(&grasps, Duration::from_secs(30), |l| l.contains("header"));
    let last: Value =
        serde_json::from_str(msgs.iter().rev().find(|l| l.contains("header")).unwrap()).unwrap();
    assert_eq!(last["status"], 1, "{last}");
    assert!(last["grasps"].as_array().unwrap().is_empty());
    assert!(last["message"].as_str().unwrap().contains("no object"), "{last}");
    stop_node(&mut node, &node_log, "TERM");
}

/// Full-resolution simulated D455 captures of the library's test stool (seed 11) from
/// config/extrinsics-near.yaml, one frame per camera, in a bag written by rosbags and replayed
/// into the node as shipped (the analytic planner, the free-space check on): the node must
/// publish verified pairs to the Cyclone subscriber, and at least three quarters of them must
/// hold on the stool's true mesh (the DG16M wrench test with the mesh's centre of gravity), as
/// planning from that layout does offline (tests/fusion.rs). Measured when written: 10
/// published, all holding.
#[test]
fn node_plans_pairs_from_near_camera_captures_that_hold_on_the_true_mesh() {
    if !in_private_netns("node_plans_pairs_from_near_camera_captures_that_hold_on_the_true_mesh") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (config, cfg, mesh, views) = near_stool(dir.path());
    let (bag, _) = rosbags_bag(dir.path(), &cfg, &views, 1);
    let (mut node, _out, node_log) = spawn(
        Command::new(dagdiff_bin())
            .args(["node", "--config"])
            .arg(&config),
    );
    let msg = replay_for_a_listener(&bag, 300);
    check_pairs(&msg, &cfg);
    let pairs = msg["grasps"].as_array().unwrap();
    assert!(!pairs.is_empty(), "no pair published: {msg}");

    let planner = Planner::new(cfg.clone(), false).unwrap();
    let shape = MeshShape::new(&mesh).unwrap();
    let centre = surface_centroid(&mesh);
    let pose = |p: &Value| {
        let (t, q) = (&p["position"], &p["orientation"]);
        let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
        Pose::from_parts(
            Translation3::new(f(t, "x"), f(t, "y"), f(t, "z")),
            UnitQuaternion::from_quaternion(Quaternion::new(f(q, "w"), f(q, "x"), f(q, "y"), f(q, "z"))),
        )
    };
    let loads: Vec<(bool, f64)> = pairs
        .iter()
        .map(|pair| {
            let contacts: Vec<_> = pair["arms"]
                .as_array()
                .unwrap()
                .iter()
                .zip(&planner.grippers)
                .flat_map(|(arm, g)| {
                    close_on_mesh(g, &pose(&arm["tcp_pose"]), &shape)
                        .map(|jaws| jaws.contacts.to_vec())
                        .unwrap_or_default()
                })
                .collect();
            if contacts.len() < 4 {
                return (false, 0.0);
            }
            let outcome = planner.wrench.evaluate(&contacts, &centre);
            (outcome.passed, outcome.load_factor)
        })
        .collect();
    let holding = loads.iter().filter(|l| l.0).count();
    println!(
        "{} pairs published on the near-camera stool, {holding} holding on the mesh: {loads:?}",
        pairs.len()
    );
    assert!(
        4 * holding >= 3 * pairs.len(),
        "{holding} of {} hold: {loads:?}",
        pairs.len()
    );
    stop_node(&mut node, &node_log, "TERM");
}

/// camera2 is dead and camera1 streams faster than the slop: the node must plan on camera1
/// alone, with a warning, once camera2 has been silent for `node.camera_timeout`. The bag is
/// camera1's alone, a frame every 0.5 s, and the slop is raised to 1 s, so that each cloud is
/// replaced before it has waited a slop itself: as a 30 Hz camera against the default 50 ms.
/// The plan must come while camera1 still streams, not from the bag's last cloud, which waits
/// once nothing replaces it: before the pairer counted the wait from the first of the replaced
/// clouds, that was the only plan.
#[test]
fn node_plans_from_one_camera_when_the_other_is_dead() {
    if !in_private_netns("node_plans_from_one_camera_when_the_other_is_dead") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let cfg = Config::load(&config).unwrap();
    // camera1's view only: the bag has no camera2 topic at all.
    let (bag, stamps) = rosbags_bag(dir.path(), &cfg, &tray_views(&cfg)[..1], 12);
    let (mut node, node_log) = start_node_with(&config, &["-p", "node.slop:=1.0"]);
    let msg = replay_for_a_listener(&bag, 60);
    check_pairs(&msg, &cfg);
    let stamp = stamp_ns(&msg);
    assert!(
        stamps.contains(&stamp),
        "stamp {stamp} is not one of camera1's {stamps:?}"
    );
    assert!(
        stamp < stamps[stamps.len() - 1],
        "planned only on the last cloud, once camera1 stopped: {stamp}"
    );
    let frame = stamps.iter().position(|&s| s == stamp).unwrap();
    println!(
        "planned on camera1 alone from its frame {frame} of {}",
        stamps.len()
    );
    let log: Vec<String> = node_log.try_iter().collect();
    assert!(
        log.iter().any(|l| l.contains("silent") && l.contains("alone")),
        "no warning that camera2 is silent: {log:#?}"
    );
    stop_node(&mut node, &node_log, "TERM");
}

/// Both cameras stream, but camera2's stamps are 300 ms behind camera1's (clocks not
/// synchronised), more than the 50 ms slop: no two clouds pair and neither camera is silent, so
/// nothing is planned while they stream. The node must say why, with the gap between the newest
/// clouds (-0.2 s or 0.3 s with frames 0.5 s apart), rather than stay quiet.
#[test]
fn node_warns_when_the_cameras_stamps_never_pair() {
    if !in_private_netns("node_warns_when_the_cameras_stamps_never_pair") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let cfg = Config::load(&config).unwrap();
    let (bag, _) = rosbags_bag_with_lag(dir.path(), &cfg, &tray_views(&cfg), 8, 300_000_000);
    let (mut node, node_log) = start_node(&config);
    replay(&bag, 3);
    let log = collect(&node_log, Duration::from_secs(30), |l| l.contains("paired"));
    let warning = log
        .iter()
        .find(|l| l.contains("no two clouds have paired"))
        .unwrap_or_else(|| panic!("no warning that the clouds never pair: {log:#?}"));
    assert!(
        warning.contains("-0.200 s apart") || warning.contains("0.300 s apart"),
        "{warning}"
    );
    stop_node(&mut node, &node_log, "TERM");
}

#[test]
fn node_drops_bad_clouds_logs_them_and_keeps_planning() {
    if !in_private_netns("node_drops_bad_clouds_logs_them_and_keeps_planning") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let (bag, stamps) = rosbags_capture(dir.path(), &config, 1);
    let cfg = Config::load(&config).unwrap();
    let (mut node, node_log) = start_node(&config);
    let (_listener, results) = start_listener(1, 240.0);
    send_bad_clouds(&cfg.cameras[0].topic);
    // The other camera is silent for longer than camera_timeout now; still nothing to plan on.
    std::thread::sleep(Duration::from_secs_f64(cfg.node.camera_timeout + 0.5));
    assert!(node.0.try_wait().unwrap().is_none(), "node died on bad input");
    let early: Vec<String> = results.try_iter().collect();
    assert!(early.is_empty(), "published from bad input: {early:?}");
    let log: Vec<String> = node_log.try_iter().collect();
    let dropped: Vec<&String> = log.iter().filter(|l| l.contains("dropped")).collect();
    assert_eq!(
        dropped.len(),
        BAD_CLOUDS.len(),
        "one warning per bad cloud: {log:#?}"
    );
    for why in DROP_REASONS {
        assert!(
            dropped.iter().any(|l| l.to_lowercase().contains(why)),
            "no drop reason mentioning {why:?}: {dropped:#?}"
        );
    }

    // Still alive and planning: a good pair gets through.
    replay(&bag, 1);
    let got = collect(&results, Duration::from_secs(240), |l| l.contains("header"));
    let msg: Value = serde_json::from_str(got.last().expect("a /dual_grasps message")).unwrap();
    assert_eq!(
        msg["header"]["stamp"]["sec"].as_u64().unwrap(),
        (stamps[0] + 4_000_000) / 1_000_000_000
    );
    check_pairs(&msg, &cfg);

    // SIGINT (Ctrl-C beside the arm drivers): the same clean exit as SIGTERM.
    stop_node(&mut node, &node_log, "INT");
}

/// The /rosout line for one of the node's log calls must name that call: its file, and a line
/// of it that calls `log.LEVEL(`.
fn check_call_site(log: &Value, level: &str) {
    assert_eq!(log["file"], "src/ros/node.rs", "{log}");
    let source = std::fs::read_to_string(root().join("src/ros/node.rs")).unwrap();
    let line = log["line"].as_u64().unwrap() as usize;
    let text = source.lines().nth(line.wrapping_sub(1)).unwrap_or("");
    assert!(
        text.contains(&format!("log.{level}(")),
        "line {line} of src/ros/node.rs is not a log.{level} call: {text:?} ({log})"
    );
}

#[test]
fn node_logs_to_rosout_for_a_cyclone_subscriber() {
    if !in_private_netns("node_logs_to_rosout_for_a_cyclone_subscriber") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let config = opposite_cameras_config(dir.path());
    let cfg = Config::load(&config).unwrap();
    let (mut node, node_log) = start_node(&config);
    let (_listener, rosout) = start_rosout_listener(240.0);
    let parse = |line: &String| -> Value { serde_json::from_str(line).unwrap() };
    // The first line containing `needle` within `limit`, at INFO under the node's logger name.
    let info_line = |needle: &str, limit: u64| -> Value {
        let got = collect(&rosout, Duration::from_secs(limit), |l| l.contains(needle));
        let log = parse(
            got.last()
                .unwrap_or_else(|| panic!("no {needle:?} line on /rosout")),
        );
        assert!(log["msg"].as_str().unwrap().contains(needle), "{got:#?}");
        assert_eq!(log["level"], 20, "{log}");
        assert_eq!(log["name"], cfg.node.name.as_str(), "{log}");
        log
    };

    // Start-up, at INFO, under the node's logger name (its name, in the root namespace). The
    // listener may join after the node logged it: /rosout is transient local.
    let hello = info_line("listening on", 120);
    assert!(
        hello["msg"].as_str().unwrap().contains(&cfg.cameras[0].topic),
        "{hello}"
    );
    check_call_site(&hello, "info");

    // One WARN per bad cloud, each naming why it was dropped.
    send_bad_clouds(&cfg.cameras[0].topic);
    let mut drops = 0;
    let got = collect(&rosout, Duration::from_secs(60), |l| {
        drops += usize::from(l.contains("dropped"));
        drops == BAD_CLOUDS.len()
    });
    let dropped: Vec<Value> = got
        .iter()
        .map(parse)
        .filter(|l| l["msg"].as_str().unwrap().contains("dropped"))
        .collect();
    assert_eq!(
        dropped.len(),
        BAD_CLOUDS.len(),
        "one warning per bad cloud: {got:#?}"
    );
    for log in &dropped {
        assert_eq!(log["level"], 30, "{log}");
        assert_eq!(log["name"], cfg.node.name.as_str(), "{log}");
        check_call_site(log, "warn");
    }
    for why in DROP_REASONS {
        assert!(
            dropped
                .iter()
                .any(|l| l["msg"].as_str().unwrap().to_lowercase().contains(why)),
            "no drop reason mentioning {why:?} on /rosout: {dropped:#?}"
        );
    }

    // The shutdown line goes out before the node leaves the graph.
    stop_node(&mut node, &node_log, "TERM");
    info_line("SIGTERM: shutting down", 30);
}

/// Sends SIG`signal` to the node and expects a clean exit (status 0) that logs why.
fn stop_node(node: &mut Proc, node_log: &mpsc::Receiver<String>, signal: &str) {
    assert!(Command::new("kill")
        .args([format!("-{signal}"), node.0.id().to_string()])
        .status()
        .unwrap()
        .success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = node.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "node ignored SIG{signal}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let log: Vec<String> = node_log.try_iter().collect();
    assert!(status.success(), "node exit {status}: {log:#?}");
    let line = format!("SIG{signal}: shutting down");
    assert!(log.iter().any(|l| l.contains(&line)), "{log:#?}");
}
