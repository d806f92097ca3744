//! DDS tests: `dagdiff replay`, `echo` and `node` against an independent Cyclone DDS peer.
//!
//! Every test re-executes itself inside a private network namespace that has only loopback
//! (`dagdiff::ros::netns`), with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: nothing leaves the
//! machine.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use dagdiff::ros::bag::{BagWriter, OfferedQos};
use dagdiff::ros::cdr;
use dagdiff::ros::echo::to_echo_yaml;
use dagdiff::ros::msgs::{message_definition, ArmGrasp, DualGrasp, DualGraspArray, Pose, RosMessage};
use dagdiff::ros::netns::in_private_netns;
use dagdiff::ros::pointcloud2::{Header, Time};
use serde_json::Value;

mod common;
use common::{dagdiff_bin, venv_python};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A child process killed when the test ends, whatever happens.
struct Proc {
    child: Child,
    name: &'static str,
}

impl Proc {
    fn spawn(name: &'static str, cmd: &mut Command) -> Proc {
        // RustDDS is chatty at info level; keep the node's own messages.
        let child = cmd
            .env(
                "RUST_LOG",
                "info,rustdds=off,ros2_client::context=warn,ros2_client::node=warn,ros2_client::distributions=error",
            )
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc { child, name }
    }

    fn stdout(&mut self) -> BufReader<ChildStdout> {
        BufReader::new(self.child.stdout.take().expect("stdout taken once"))
    }

    /// Waits for exit (at most `limit`), returning status, stdout rest and stderr.
    fn finish(mut self, limit: Duration) -> (std::process::ExitStatus, String, String) {
        let start = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                break self.child.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut out = String::new();
        if let Some(mut o) = self.child.stdout.take() {
            let _ = o.read_to_string(&mut out);
        }
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        eprintln!("--- {} stderr ---\n{err}", self.name);
        (status, out, err)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn cyclone(args: &[&str]) -> Command {
    let mut c = Command::new(venv_python());
    c.arg(root().join("tests/fixtures/ros_cyclone.py")).args(args);
    c
}

/// Reads JSON lines until one satisfies `done` or the time is up.
fn read_json_lines(
    reader: &mut impl BufRead,
    limit: Duration,
    mut done: impl FnMut(&Value) -> bool,
) -> Vec<Value> {
    let start = Instant::now();
    let mut out = Vec::new();
    let mut line = String::new();
    while start.elapsed() < limit {
        line.clear();
        if reader.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        let v: Value = serde_json::from_str(line.trim()).unwrap_or(Value::Null);
        let stop = done(&v);
        out.push(v);
        if stop {
            break;
        }
    }
    out
}

fn sample_array(i: u32) -> DualGraspArray {
    let pose = |x: f64| {
        Pose::from(&dagdiff::geometry::pose_from_xyz_rpy(
            [x, 0.1 * f64::from(i), 0.3],
            [0.0, 3.0, 0.5],
        ))
    };
    DualGraspArray {
        header: Header {
            stamp: Time {
                sec: 1000 + i as i32,
                nanosec: 7,
            },
            frame_id: "world".into(),
        },
        grasps: vec![DualGrasp {
            arms: vec![
                ArmGrasp {
                    arm: "xarm7".into(),
                    tcp_pose: pose(0.1),
                    pregrasp_pose: pose(0.2),
                    width: 0.05,
                    joint_positions: vec![0.5; 7],
                    joint_names: (1..=7).map(|j| format!("joint{j}")).collect(),
                },
                ArmGrasp {
                    arm: "lite6".into(),
                    tcp_pose: pose(-0.1),
                    pregrasp_pose: pose(-0.2),
                    width: 0.03,
                    joint_positions: vec![-0.5; 6],
                    joint_names: (1..=6).map(|j| format!("joint{j}")).collect(),
                },
            ],
            score: 1.0 + i as f32,
            energy: f32::NAN,
            fc_probability: f32::NAN,
            collision_probability: f32::NAN,
            fc_margin: 0.5,
            force_closure: true,
        }],
        planner: "analytic".into(),
        planning_time: 0.125,
        candidates: 10 * i,
        object_mass: 0.25 * (i + 1) as f32,
        status: if i == 0 { 2 } else { 0 },
        message: if i == 0 {
            "none holds".into()
        } else {
            String::new()
        },
    }
}

#[test]
fn replay_reaches_a_cyclone_subscriber_and_echo_prints_ros2_yaml() {
    if !in_private_netns("replay_reaches_a_cyclone_subscriber_and_echo_prints_ros2_yaml") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("grasps");
    let mut w = BagWriter::create(&bag).unwrap();
    let ty = DualGraspArray::ros_type();
    w.add_topic(
        "/dual_grasps",
        &ty,
        &message_definition(&ty).unwrap(),
        &[OfferedQos::ROS_DEFAULT],
    )
    .unwrap();
    let t0 = 1_700_000_000_000_000_000u64;
    for i in 0..3 {
        let payload = cdr::encode(&sample_array(i)).unwrap();
        w.write("/dual_grasps", t0 + u64::from(i) * 200_000_000, &payload)
            .unwrap();
    }
    w.finish().unwrap();

    let mut listener = Proc::spawn(
        "cyclone listen",
        &mut cyclone(&["listen", "--count", "3", "--timeout", "30"]),
    );
    let mut lines = listener.stdout();
    let ready = read_json_lines(&mut lines, Duration::from_secs(20), |v| v["ready"] == true);
    assert!(
        ready.last().is_some_and(|v| v["ready"] == true),
        "listener never became ready"
    );
    let echo = Proc::spawn(
        "echo",
        Command::new(dagdiff_bin()).args(["echo", "/dual_grasps", "--once", "--timeout", "30"]),
    );
    let started = Instant::now();
    let replay = Proc::spawn(
        "replay",
        Command::new(dagdiff_bin())
            .arg("replay")
            .arg(&bag)
            // 3 s for discovery, as the node tests give it: in a fresh-clone CI run (session
            // 18) the Cyclone listener matched the replay's writer only after its first message
            // had gone out, 2 s in.
            .args(["--delay", "3.0"]),
    );
    let got = read_json_lines(&mut lines, Duration::from_secs(30), |v| {
        v["header"]["stamp"]["sec"] == 1002
    });
    let (status, _, _) = replay.finish(Duration::from_secs(30));
    assert!(status.success(), "replay: {status}");
    // Recorded gaps of 0.2 s: the three messages take at least 0.4 s after the 3 s delay.
    assert!(started.elapsed() >= Duration::from_millis(3400));
    let messages: Vec<&Value> = got.iter().filter(|v| v.get("header").is_some()).collect();
    assert_eq!(messages.len(), 3, "Cyclone received {got:?}");
    for (i, m) in messages.iter().enumerate() {
        let want = sample_array(i as u32);
        assert_eq!(m["header"]["stamp"]["sec"], want.header.stamp.sec);
        assert_eq!(m["header"]["frame_id"], "world");
        assert_eq!(m["candidates"], want.candidates);
        // The fields after candidates, positional in CDR: Cyclone decodes them from our bytes.
        assert_eq!(m["object_mass"].as_f64().unwrap(), want.object_mass as f64);
        assert_eq!(m["status"], want.status);
        assert_eq!(m["message"], want.message.as_str());
        assert_eq!(m["planner"], "analytic");
        let pair = &m["grasps"][0];
        assert_eq!(pair["arms"][0]["arm"], "xarm7");
        assert_eq!(pair["arms"][1]["joint_positions"].as_array().unwrap().len(), 6);
        assert_eq!(pair["arms"][1]["joint_names"][5], "joint6");
        assert_eq!(pair["energy"], "nan");
        assert_eq!(pair["force_closure"], true);
        let q = &pair["arms"][0]["tcp_pose"]["orientation"];
        let w = want.grasps[0].arms[0].tcp_pose.orientation;
        for (k, v) in [("x", w.x), ("y", w.y), ("z", w.z), ("w", w.w)] {
            assert!((q[k].as_f64().unwrap() - v).abs() < 1e-12, "{k}");
        }
    }
    let (status, out, _) = echo.finish(Duration::from_secs(30));
    assert!(status.success(), "echo: {status}");
    assert_eq!(out, to_echo_yaml(&sample_array(0)).unwrap());
}

#[test]
fn echo_times_out_with_an_error_when_nothing_arrives() {
    if !in_private_netns("echo_times_out_with_an_error_when_nothing_arrives") {
        return;
    }
    let echo = Proc::spawn(
        "echo",
        Command::new(dagdiff_bin()).args(["echo", "/nobody_here", "--once", "--timeout", "1"]),
    );
    let (status, out, err) = echo.finish(Duration::from_secs(20));
    assert!(!status.success());
    assert!(out.is_empty());
    assert!(err.contains("no message on /nobody_here"), "{err}");
}
