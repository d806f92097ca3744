//! Simulated two-camera captures as rosbag2 bags: an object cloud in the world frame, seen by
//! each calibrated camera, written as that camera's PointCloud2 stream.
//!
//! Each camera keeps the object points whose outward normal faces it (what a depth camera sees of
//! a convex-ish object), moved into its optical frame with the inverse of its extrinsics, so that
//! the node's `world <- camera` transform brings them back. This is how `scripts/demo_ros.sh`, the
//! DDS tests and the benchmark make their input.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use crate::calib::Extrinsics;
use crate::cloud::pointcloud2::{encode_points, Header};
use crate::cloud::ObjectCloud;
use crate::config::CameraConfig;
use crate::ros::bag::{BagError, BagWriter, Durability, OfferedQos, Reliability};
use crate::ros::cdr;
use crate::ros::msgs::{message_definition, stamp_from_nanos, RosMessage};

/// The QoS realsense2_camera offers for its clouds (reliable, keep-last), so a replayed capture
/// behaves like the live camera.
const CAMERA_QOS: OfferedQos = OfferedQos {
    reliability: Reliability::Reliable,
    durability: Durability::Volatile,
    depth: Some(5),
};

/// One camera's view of a world-frame object: the points facing it, in its optical frame.
pub fn camera_view(object: &ObjectCloud, world_from_camera: &crate::geometry::Pose) -> Vec<Point3<f64>> {
    let centre = Point3::from(world_from_camera.translation.vector);
    let camera_from_world = world_from_camera.inverse();
    object
        .points
        .iter()
        .zip(&object.normals)
        .filter(|(p, n)| n.dot(&(centre - **p)) > 0.0)
        .map(|(p, _)| camera_from_world * p)
        .collect()
}

/// How a capture bag is timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureTiming {
    /// Frames per camera.
    pub frames: usize,
    /// Frame rate, Hz.
    pub rate: f64,
    /// Stamp of the first frame, ns since the epoch.
    pub start: u64,
    /// The second camera's stamp lag behind the first, ns (real cameras are not in lockstep).
    pub lag: u64,
}

/// Writes a bag with each camera's view of `object` on its topic, `timing.frames` frames each.
pub fn write_capture_bag(
    out: &Path,
    object: &ObjectCloud,
    extrinsics: &Extrinsics,
    cameras: &[CameraConfig],
    timing: CaptureTiming,
) -> Result<PathBuf, BagError> {
    let ty = crate::cloud::pointcloud2::PointCloud2::ros_type();
    let definition = message_definition(&ty).expect("PointCloud2 is known");
    let mut writer = BagWriter::create(out)?;
    let mut views = Vec::new();
    for cam in cameras {
        let ext = extrinsics
            .cameras
            .get(&cam.name)
            .ok_or_else(|| BagError::UnknownTopic {
                path: out.to_owned(),
                what: format!("camera {} (not in the extrinsics file)", cam.name),
            })?;
        writer.add_topic(&cam.topic, &ty, &definition, &[CAMERA_QOS])?;
        views.push(camera_view(object, &ext.pose()));
    }
    let period = (1e9 / timing.rate) as u64;
    for frame in 0..timing.frames {
        for (i, (cam, view)) in cameras.iter().zip(&views).enumerate() {
            let t = timing.start + frame as u64 * period + if i == 1 { timing.lag } else { 0 };
            let header = Header {
                stamp: stamp_from_nanos(t as i64),
                frame_id: cam.frame_id.clone(),
            };
            let payload = cdr::encode(&encode_points(view, header)).map_err(|e| BagError::Metadata {
                path: out.to_owned(),
                message: e.to_string(),
            })?;
            writer.write(&cam.topic, t, &payload)?;
        }
    }
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::bag::Bag;

    #[test]
    fn each_camera_sees_the_side_facing_it_and_the_bag_holds_both_streams() {
        let cfg = crate::config::Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/dagdiff.yaml"
        )))
        .unwrap();
        let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
        let mesh = crate::objects::parametric::box_object(0.2, 0.1, 0.1);
        let object = crate::objects::sample_surface(&mesh, 2000, 1);
        let a = camera_view(&object, &ext.cameras["camera1"].pose());
        let b = camera_view(&object, &ext.cameras["camera2"].pose());
        assert!(!a.is_empty() && !b.is_empty() && a.len() < object.len());
        // Cameras look at the object from in front: every seen point has positive depth.
        assert!(a.iter().chain(&b).all(|p| p.z > 0.5 && p.z < 2.0));

        let dir = tempfile::tempdir().unwrap();
        let timing = CaptureTiming {
            frames: 3,
            rate: 15.0,
            start: 1_000_000_000,
            lag: 4_000_000,
        };
        let bag_dir =
            write_capture_bag(&dir.path().join("cap"), &object, &ext, &cfg.cameras, timing).unwrap();
        let bag = Bag::open(&bag_dir).unwrap();
        assert_eq!(bag.topics.len(), 2);
        assert_eq!(bag.messages.len(), 6);
        assert_eq!(bag.messages[1].timestamp, 1_004_000_000);
        let last = bag.messages.last().unwrap().timestamp;
        assert_eq!(last, 1_000_000_000 + 2 * 66_666_666 + 4_000_000);
    }
}
