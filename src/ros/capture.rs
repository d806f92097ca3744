//! Simulated two-camera captures as rosbag2 bags: each calibrated camera's view, in its optical
//! frame, written as that camera's PointCloud2 stream.
//!
//! Two kinds of view: [`camera_captures`] simulates each D455 (`sim::capture`: ray-cast depth
//! of the mesh, the table and the floor, noise, dropouts), which is what the node meets in a
//! cell and what `scripts/demo_ros.sh` and the benchmark send; [`camera_view`] keeps the points
//! of a sampled object cloud that face the camera, a light input for tests about the node's
//! plumbing rather than its perception.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use crate::cell::CameraParams;
use crate::cell::Extrinsics;
use crate::cloud::ObjectCloud;
use crate::objects::Mesh;
use crate::ros::bag::{BagError, BagWriter, Durability, OfferedQos, Reliability};
use crate::ros::cdr;
use crate::ros::msgs::{message_definition, stamp_from_nanos, RosMessage};
use crate::ros::pointcloud2::{encode_points, Header};
use crate::sim::capture::{capture, CaptureError, CaptureParams, CaptureScene};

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

/// Each configured camera's simulated capture of `mesh` standing on the table, in its optical
/// frame, at the camera's pose in `extrinsics` (the cameras' order; camera `i` seeded `seed + i`).
pub fn camera_captures(
    mesh: &Mesh,
    extrinsics: &Extrinsics,
    cameras: &[CameraParams],
    cfg: &CaptureParams,
    seed: u64,
) -> Result<Vec<Vec<Point3<f64>>>, CaptureError> {
    let scene = CaptureScene::new(mesh)?;
    cameras
        .iter()
        .enumerate()
        .map(|(i, cam)| {
            let ext = extrinsics
                .cameras
                .get(&cam.name)
                .ok_or_else(|| CaptureError::InvalidParameter {
                    field: "cameras",
                    expected: "every configured camera in the extrinsics file",
                    got: format!("no entry for {}", cam.name),
                })?;
            Ok(capture(&scene, &ext.pose(), cfg, seed.wrapping_add(i as u64))?.points)
        })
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

/// Writes a bag with `views[i]` (camera `i`'s points in its optical frame) on camera `i`'s
/// topic, `timing.frames` frames each.
pub fn write_capture_bag(
    out: &Path,
    views: &[Vec<Point3<f64>>],
    cameras: &[CameraParams],
    timing: CaptureTiming,
) -> Result<PathBuf, BagError> {
    let ty = crate::ros::pointcloud2::PointCloud2::ros_type();
    let definition = message_definition(&ty).expect("PointCloud2 is known");
    if views.len() != cameras.len() {
        return Err(BagError::UnknownTopic {
            path: out.to_owned(),
            what: format!("{} views for {} cameras", views.len(), cameras.len()),
        });
    }
    let mut writer = BagWriter::create(out)?;
    for cam in cameras {
        writer.add_topic(&cam.topic, &ty, &definition, &[CAMERA_QOS])?;
    }
    let period = (1e9 / timing.rate) as u64;
    for frame in 0..timing.frames {
        for (i, (cam, view)) in cameras.iter().zip(views).enumerate() {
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

    /// The shipped configuration and its camera extrinsics.
    fn shipped() -> (crate::config::Config, Extrinsics) {
        let cfg = crate::config::Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/dagdiff.yaml"
        )))
        .unwrap();
        let ext = Extrinsics::load(&cfg.resolve(&cfg.extrinsics)).unwrap();
        (cfg, ext)
    }

    #[test]
    fn each_camera_sees_the_side_facing_it_and_the_bag_holds_both_streams() {
        let (cfg, ext) = shipped();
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
        let bag_dir = write_capture_bag(&dir.path().join("cap"), &[a, b], &cfg.cameras, timing).unwrap();
        let bag = Bag::open(&bag_dir).unwrap();
        assert_eq!(bag.topics.len(), 2);
        let messages: Vec<_> = bag.messages().unwrap().map(Result::unwrap).collect();
        assert_eq!(messages.len(), 6);
        assert_eq!(messages[1].timestamp, 1_004_000_000);
        let last = messages.last().unwrap().timestamp;
        assert_eq!(last, 1_000_000_000 + 2 * 66_666_666 + 4_000_000);
    }

    #[test]
    fn simulated_captures_see_the_object_the_table_and_the_floor() {
        let (cfg, ext) = shipped();
        let mesh = crate::objects::parametric::box_object(0.2, 0.1, 0.1);
        // Decimation 4 at most: coarser, neighbouring pixels on the far floor differ by more than
        // the simulated depth-edge jump and drop out as edges.
        let shot = CaptureParams {
            decimation: 4,
            ..CaptureParams::default()
        };
        let views = camera_captures(&mesh, &ext, &cfg.cameras, &shot, 0).unwrap();
        assert_eq!(views.len(), 2);
        for (cam, view) in cfg.cameras.iter().zip(&views) {
            let pose = ext.cameras[&cam.name].pose();
            let world: Vec<Point3<f64>> = view.iter().map(|p| pose * p).collect();
            let on_box = world
                .iter()
                .filter(|p| p.z > 0.01 && p.x.abs() < 0.12 && p.y.abs() < 0.07)
                .count();
            let table = world.iter().filter(|p| p.z.abs() < 0.01).count();
            let floor = world.iter().filter(|p| (p.z + 0.75).abs() < 0.1).count();
            assert!(
                on_box > 10 && table > 100 && floor > 100,
                "{on_box} {table} {floor}"
            );
        }
        let mut missing = cfg.cameras.clone();
        missing[1].name = "camera9".into();
        let err = camera_captures(&mesh, &ext, &missing, &shot, 0).unwrap_err();
        assert!(err.to_string().contains("camera9"), "{err}");
    }
}
