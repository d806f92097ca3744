//! A camera's PointCloud2 as the node takes it: from a calibrated camera's frame (or one the
//! static tree joins to it), decodable, with at least one valid point; anything else is dropped
//! with the reason.

use nalgebra::Point3;

use crate::cell::Extrinsics;
use crate::ros::pointcloud2::{decode_points, PointCloud2};
use crate::ros::tf::StaticTree;

/// One camera's decoded cloud, in its optical frame, ready to fuse.
#[derive(Debug, Clone)]
pub struct CameraCloud {
    /// Camera name (the extrinsics key).
    pub camera: String,
    /// Valid points (NaN and (0, 0, 0) dropped), in the camera's frame.
    pub points: Vec<Point3<f64>>,
}

/// Why an incoming cloud was dropped.
#[derive(Debug, thiserror::Error)]
pub enum CloudRejection {
    /// Its header.frame_id is no calibrated camera's, nor joined to one by the static tree.
    #[error("frame {0:?} is neither a camera's in the extrinsics file nor joined to one on /tf_static")]
    UnknownFrame(String),
    /// Its fields or data do not decode as xyz points; the decoder's reason.
    #[error("undecodable: {0}")]
    Malformed(String),
    /// It decoded, but no point is both finite and other than (0, 0, 0).
    #[error("no valid points (empty, or all NaN / zero)")]
    NoPoints,
}

/// Checks and decodes a camera's cloud: its frame must be a calibrated camera's, or one `tree`
/// joins to a camera's optical frame (the points are then moved into that frame), its layout
/// decodable, and at least one point valid.
pub fn check_cloud(
    msg: &PointCloud2,
    extrinsics: &Extrinsics,
    tree: &StaticTree,
) -> Result<CameraCloud, CloudRejection> {
    let frame = &msg.header.frame_id;
    let (name, optical_from_frame) = match extrinsics.by_frame(frame) {
        Some((name, _)) => (name, None),
        None => extrinsics
            .cameras
            .iter()
            .find_map(|(name, e)| Some((name.as_str(), Some(tree.lookup(&e.frame_id, frame)?))))
            .ok_or_else(|| CloudRejection::UnknownFrame(frame.clone()))?,
    };
    let mut points = decode_points(msg).map_err(|e| CloudRejection::Malformed(e.to_string()))?;
    if points.is_empty() {
        return Err(CloudRejection::NoPoints);
    }
    if let Some(t) = optical_from_frame {
        points.iter_mut().for_each(|p| *p = t * *p);
    }
    Ok(CameraCloud {
        camera: name.to_string(),
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::ros::msgs::TFMessage;
    use crate::ros::pointcloud2::{encode_points, Header, PointField, Time};
    use nalgebra::{Translation3, UnitQuaternion};
    use std::path::Path;

    fn extrinsics() -> Extrinsics {
        Extrinsics::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/extrinsics.yaml"
        )))
        .unwrap()
    }

    fn cloud(frame: &str, points: &[Point3<f64>]) -> PointCloud2 {
        encode_points(
            points,
            Header {
                stamp: Time { sec: 1, nanosec: 0 },
                frame_id: frame.into(),
            },
        )
    }

    #[test]
    fn clouds_are_attributed_to_their_camera_by_frame() {
        let ext = extrinsics();
        let p = Point3::new(0.1, -0.05, 1.2);
        let c = check_cloud(
            &cloud("camera2_depth_optical_frame", &[p]),
            &ext,
            &StaticTree::default(),
        )
        .unwrap();
        assert_eq!(c.camera, "camera2");
        assert!(
            (c.points[0] - p).norm() < 1e-6,
            "kept in the camera frame for fusion"
        );
    }

    /// With `align_depth` the driver's clouds carry the colour optical frame: the static tree
    /// the driver publishes joins it to the depth optical frame the calibration knows.
    #[test]
    fn clouds_in_a_frame_the_static_tree_joins_to_a_camera_are_that_cameras() {
        use crate::ros::tf::link_from_optical;
        let ext = extrinsics();
        let colour = Pose::from_parts(Translation3::new(0.0, 0.059, 0.0), UnitQuaternion::identity());
        let at = |parent: &str, child: &str, pose: &Pose| crate::ros::msgs::TransformStamped {
            header: Header {
                stamp: Time::default(),
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: pose.into(),
        };
        let mut tree = StaticTree::default();
        tree.insert(&TFMessage {
            transforms: vec![
                at(
                    "camera1_link",
                    "camera1_depth_optical_frame",
                    &link_from_optical(),
                ),
                at("camera1_link", "camera1_color_frame", &colour),
                at(
                    "camera1_color_frame",
                    "camera1_color_optical_frame",
                    &link_from_optical(),
                ),
            ],
        });
        let p = Point3::new(0.0, 0.0, 1.0);
        let c = check_cloud(&cloud("camera1_color_optical_frame", &[p]), &ext, &tree).unwrap();
        assert_eq!(c.camera, "camera1");
        assert!(
            (c.points[0] - Point3::new(-0.059, 0.0, 1.0)).norm() < 1e-6,
            "{}",
            c.points[0]
        );
        let e = check_cloud(&cloud("camera2_color_optical_frame", &[p]), &ext, &tree).unwrap_err();
        assert!(e.to_string().contains("/tf_static"), "{e}");
    }

    #[test]
    fn bad_clouds_are_rejected_with_the_reason() {
        let ext = extrinsics();
        let none = StaticTree::default();
        let p = [Point3::new(0.0, 0.0, 1.0)];
        let unknown = check_cloud(&cloud("kinect", &p), &ext, &none).unwrap_err();
        assert!(matches!(unknown, CloudRejection::UnknownFrame(_)), "{unknown}");
        let empty = check_cloud(&cloud("camera1_depth_optical_frame", &[]), &ext, &none).unwrap_err();
        assert!(matches!(empty, CloudRejection::NoPoints), "{empty}");
        let mut nan = cloud("camera1_depth_optical_frame", &p);
        nan.data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(matches!(
            check_cloud(&nan, &ext, &none),
            Err(CloudRejection::NoPoints)
        ));
        let mut short = cloud("camera1_depth_optical_frame", &p);
        short.data.truncate(6);
        assert!(matches!(
            check_cloud(&short, &ext, &none),
            Err(CloudRejection::Malformed(_))
        ));
        let mut step = cloud("camera1_depth_optical_frame", &p);
        step.point_step = 4;
        assert!(matches!(
            check_cloud(&step, &ext, &none),
            Err(CloudRejection::Malformed(_))
        ));
        let mut kind = cloud("camera1_depth_optical_frame", &p);
        kind.fields[0] = PointField::new("x", 0, 42);
        assert!(matches!(
            check_cloud(&kind, &ext, &none),
            Err(CloudRejection::Malformed(_))
        ));
    }
}
