//! rosbag2 bags against the `rosbags` Python library (an independent implementation): bags it
//! writes (MCAP and sqlite3, every compression) read back by our reader, and bags we write read
//! by it.

use std::path::Path;
use std::process::Command;

use dagdiff::ros::bag::{Bag, BagCompression, BagWriter, OfferedQos, Reliability, Storage};
use dagdiff::ros::cdr;
use dagdiff::ros::msgs::{message_definition, ArmGrasp, DualGrasp, DualGraspArray, Pose, RosMessage};
use dagdiff::ros::pointcloud2::{decode_points, encode_points, Header, PointCloud2, Time};
use nalgebra::Point3;
use serde_json::Value;

mod common;
use common::venv_python;

fn fixture(args: &[&str]) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ros_bags.py");
    let out = Command::new(venv_python())
        .arg(script)
        .args(args)
        .output()
        .expect("run the rosbags fixture script");
    assert!(
        out.status.success(),
        "ros_bags.py {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("fixture prints JSON")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn check_rosbags_bag(storage: &str, compression: &str) {
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = dir.path().join(format!("{storage}_{compression}"));
    let expected = fixture(&[
        "write",
        bag_dir.to_str().unwrap(),
        "--storage",
        storage,
        "--compression",
        compression,
    ]);
    let expected = expected.as_array().unwrap();
    let bag = Bag::open(&bag_dir).unwrap_or_else(|e| panic!("{storage}/{compression}: {e}"));
    assert_eq!(
        bag.storage,
        if storage == "mcap" {
            Storage::Mcap
        } else {
            Storage::Sqlite3
        }
    );
    let want_compression = match compression {
        "file" => BagCompression::File,
        "message" => BagCompression::Message,
        _ => BagCompression::None,
    };
    assert_eq!(bag.compression, want_compression);
    let messages: Vec<_> = bag
        .messages()
        .and_then(|m| m.collect::<Result<Vec<_>, _>>())
        .unwrap_or_else(|e| panic!("{storage}/{compression}: {e}"));
    assert_eq!(messages.len(), expected.len());
    let clouds = bag.topic("/camera1/camera1/depth/color/points").unwrap();
    let t = &bag.topics[clouds];
    assert_eq!(t.ros_type, "sensor_msgs/msg/PointCloud2");
    assert_eq!(t.serialization_format, "cdr");
    assert_eq!(t.replay_qos().reliability, Reliability::BestEffort);
    assert_eq!(t.replay_qos().depth, Some(5));
    let chatter = &bag.topics[bag.topic("/chatter").unwrap()];
    assert_eq!(chatter.ros_type, "std_msgs/msg/String");
    for (m, e) in messages.iter().zip(expected) {
        assert_eq!(bag.topics[m.topic].name, e["topic"].as_str().unwrap());
        assert_eq!(m.timestamp, e["timestamp"].as_u64().unwrap());
        assert_eq!(hex(&m.payload), e["payload"].as_str().unwrap(), "payload bytes");
        if let Some(xyz) = e.get("xyz") {
            let msg: PointCloud2 = cdr::decode(&m.payload).unwrap();
            assert_eq!(msg.header.frame_id, "camera1_depth_optical_frame");
            assert_eq!(msg.point_step, 20);
            // Our encoder gives rosbags' bytes back: the field order is the wire format.
            assert_eq!(cdr::encode(&msg).unwrap(), m.payload);
            let points = decode_points(&msg).unwrap();
            let want: Vec<Vec<f64>> = serde_json::from_value(xyz.clone()).unwrap();
            // rosbags' first point of cloud 0 is (0, 0, 1): not the (0,0,0) sentinel, kept.
            assert_eq!(points.len(), want.len());
            for (p, w) in points.iter().zip(&want) {
                assert!((p - Point3::new(w[0], w[1], w[2])).norm() < 1e-6);
            }
        }
    }
}

#[test]
fn rosbags_mcap_bags_read_back_uncompressed_and_with_zstd_chunks() {
    check_rosbags_bag("mcap", "none");
    check_rosbags_bag("mcap", "storage");
}

#[test]
fn rosbags_mcap_bags_read_back_with_file_and_message_compression() {
    check_rosbags_bag("mcap", "file");
    check_rosbags_bag("mcap", "message");
}

#[test]
fn rosbags_sqlite3_bags_read_back_with_every_compression() {
    check_rosbags_bag("sqlite3", "none");
    check_rosbags_bag("sqlite3", "file");
    check_rosbags_bag("sqlite3", "message");
}

fn grasps() -> DualGraspArray {
    let pose = |x: f64| {
        Pose::from(&dagdiff::geometry::pose_from_xyz_rpy(
            [x, 0.2, 0.3],
            [0.1, 0.2, 0.3],
        ))
    };
    DualGraspArray {
        header: Header {
            stamp: Time { sec: 17, nanosec: 42 },
            frame_id: "world".into(),
        },
        grasps: vec![DualGrasp {
            arms: vec![
                ArmGrasp {
                    arm: "xarm7".into(),
                    tcp_pose: pose(0.1),
                    pregrasp_pose: pose(0.0),
                    width: 0.04,
                    joint_positions: vec![0.1, -0.2, 0.3, 0.0, 0.5, 0.6, -0.7],
                    joint_names: (1..=7).map(|j| format!("joint{j}")).collect(),
                },
                ArmGrasp {
                    arm: "lite6".into(),
                    tcp_pose: pose(-0.1),
                    pregrasp_pose: pose(-0.2),
                    width: 0.02,
                    joint_positions: vec![0.0; 6],
                    joint_names: (1..=6).map(|j| format!("joint{j}")).collect(),
                },
            ],
            score: 0.75,
            energy: f32::NAN,
            fc_probability: f32::NAN,
            collision_probability: f32::NAN,
            fc_margin: 1.5,
            force_closure: true,
        }],
        planner: "analytic".into(),
        planning_time: 0.25,
        candidates: 123,
        object_mass: 0.5,
        status: 0,
        message: String::new(),
    }
}

#[test]
fn our_mcap_bags_read_in_rosbags() {
    let dir = tempfile::tempdir().unwrap();
    let bag_dir = dir.path().join("ours");
    let mut w = BagWriter::create(&bag_dir).unwrap();
    let cloud_type = PointCloud2::ros_type();
    let sensor = OfferedQos {
        reliability: Reliability::BestEffort,
        ..OfferedQos::ROS_DEFAULT
    };
    w.add_topic(
        "/camera2/camera2/depth/color/points",
        &cloud_type,
        &message_definition(&cloud_type).unwrap(),
        &[sensor],
    )
    .unwrap();
    let grasp_type = DualGraspArray::ros_type();
    w.add_topic(
        "/dual_grasps",
        &grasp_type,
        &message_definition(&grasp_type).unwrap(),
        &[OfferedQos::ROS_DEFAULT],
    )
    .unwrap();
    let points = [Point3::new(0.5, -0.25, 1.0), Point3::new(0.125, 0.0, 2.0)];
    let header = Header {
        stamp: Time { sec: 3, nanosec: 4 },
        frame_id: "camera2_depth_optical_frame".into(),
    };
    w.write(
        "/camera2/camera2/depth/color/points",
        1_000,
        &cdr::encode(&encode_points(&points, header)).unwrap(),
    )
    .unwrap();
    w.write("/dual_grasps", 2_000, &cdr::encode(&grasps()).unwrap())
        .unwrap();
    w.finish().unwrap();

    let read = fixture(&["read", bag_dir.to_str().unwrap()]);
    let topics = &read["topics"];
    assert_eq!(topics["/dual_grasps"]["type"], "dagdiff_msgs/msg/DualGraspArray");
    assert_eq!(topics["/dual_grasps"]["count"], 1);
    assert_eq!(topics["/dual_grasps"]["qos"][0]["reliability"], "RELIABLE");
    assert_eq!(topics["/dual_grasps"]["qos"][0]["depth"], 10);
    let cam = &topics["/camera2/camera2/depth/color/points"];
    assert_eq!(cam["qos"][0]["reliability"], "BEST_EFFORT");
    let messages = read["messages"].as_array().unwrap();
    assert_eq!(messages.len(), 2);
    let cloud = &messages[0]["message"];
    assert_eq!(messages[0]["timestamp"], 1_000);
    assert_eq!(cloud["header"]["frame_id"], "camera2_depth_optical_frame");
    assert_eq!(cloud["width"], 2);
    assert_eq!(cloud["point_step"], 16);
    let data: Vec<u8> = serde_json::from_value(cloud["data"].clone()).unwrap();
    assert_eq!(&data[16..20], &0.125f32.to_le_bytes());
    let g = &messages[1]["message"];
    assert_eq!(g["header"]["stamp"]["sec"], 17);
    assert_eq!(g["planner"], "analytic");
    assert_eq!(g["candidates"], 123);
    let pair = &g["grasps"][0];
    assert_eq!(pair["energy"], "nan");
    assert_eq!(pair["force_closure"], true);
    assert_eq!(pair["arms"][0]["arm"], "xarm7");
    assert_eq!(pair["arms"][0]["joint_positions"].as_array().unwrap().len(), 7);
    assert_eq!(pair["arms"][0]["joint_names"][6], "joint7");
    assert_eq!(pair["arms"][1]["arm"], "lite6");
    let want = grasps().grasps[0].arms[0].tcp_pose;
    let q = &pair["arms"][0]["tcp_pose"]["orientation"];
    assert!((q["w"].as_f64().unwrap() - want.orientation.w).abs() < 1e-12);
    assert!((pair["fc_margin"].as_f64().unwrap() - 1.5).abs() < 1e-9);
}
