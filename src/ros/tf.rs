//! The cell's frames on `/tf_static`, and the static tree other nodes publish there.
//!
//! At start-up the node publishes where the calibration put each camera and where the config
//! puts each arm's base: world -> `<camera>_link` for a camera whose clouds carry
//! `<camera>_depth_optical_frame` (realsense2_camera's names), so the driver's own static tree
//! (link -> depth and colour frames -> their optical frames) hangs below it, and world ->
//! `<prefix><root link>` per arm. It also listens to `/tf_static`, so a cloud in any frame
//! that tree connects to a camera's depth optical frame (the colour optical frame, with
//! `align_depth`) is taken as that camera's.

use std::collections::HashMap;

use nalgebra::{Quaternion, Translation3, UnitQuaternion};

use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::config::Config;
use crate::geometry::Pose;
use crate::reach::Cell;
use crate::ros::msgs::{TFMessage, Transform, TransformStamped};
use crate::ros::pointcloud2::{Header, Time};

/// The static transforms' topic.
pub const TF_STATIC: &str = "/tf_static";

/// What realsense2_camera names a camera's depth optical frame: `<camera>` + this.
const DEPTH_OPTICAL_SUFFIX: &str = "_depth_optical_frame";

/// Longest chain of frames followed up to a root: a deeper chain is taken as a loop.
const MAX_DEPTH: usize = 64;

/// `link_from_optical`: a REP 103 body frame (x forward, y left, z up) to its optical frame
/// (z forward, x right, y down). For a D455 the depth frame is the camera link itself (depth is
/// the driver's base stream), so this is also realsense's link -> depth optical transform.
pub fn link_from_optical() -> Pose {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(0.5, -0.5, 0.5, -0.5));
    Pose::from_parts(Translation3::identity(), q)
}

/// The body frame realsense2_camera roots a camera's tree at, for its depth optical frame
/// (`camera1_depth_optical_frame` -> `camera1_link`); `None` for frames not named that way.
fn camera_link(optical_frame: &str) -> Option<String> {
    optical_frame
        .strip_suffix(DEPTH_OPTICAL_SUFFIX)
        .filter(|name| !name.is_empty())
        .map(|name| format!("{name}_link"))
}

/// The frame the cell places for a calibrated camera and where, in the world: its realsense
/// link (so the driver's own tree hangs below it), or its optical frame when not named that way.
fn camera_placement(e: &CameraExtrinsics) -> (String, Pose) {
    let world_from_optical = e.pose();
    match camera_link(&e.frame_id) {
        Some(link) => (link, world_from_optical * link_from_optical().inverse()),
        None => (e.frame_id.clone(), world_from_optical),
    }
}

fn stamped(parent: &str, child: &str, parent_from_child: &Pose, stamp: Time) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp,
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: Transform::from(parent_from_child),
    }
}

/// The cell's static transforms: world -> each configured camera's link (or straight to its
/// optical frame when that is not named as realsense names it), and, when `cell` is given,
/// world -> each arm's base link.
pub fn cell_transforms(cfg: &Config, extrinsics: &Extrinsics, cell: Option<&Cell>, stamp: Time) -> TFMessage {
    let world = cfg.world_frame.as_str();
    let mut transforms = Vec::new();
    for cam in &cfg.cameras {
        let Some(e) = extrinsics.cameras.get(&cam.name) else {
            continue;
        };
        let (child, world_from_child) = camera_placement(e);
        transforms.push(stamped(world, &child, &world_from_child, stamp));
    }
    for (arm, arm_cfg) in cell.iter().flat_map(|c| c.arms.iter()).zip(&cfg.arms) {
        let frame = format!("{}{}", arm_cfg.prefix, arm.root_link());
        transforms.push(stamped(world, &frame, arm.base(), stamp));
    }
    TFMessage { transforms }
}

/// Static transforms heard on `/tf_static`, child -> (parent, parent_from_child). A frame has
/// one parent; a newer transform for it replaces the older one, as tf2 does.
#[derive(Debug, Clone, Default)]
pub struct StaticTree {
    parent_of: HashMap<String, (String, Pose)>,
}

impl StaticTree {
    /// Adds a message's transforms; ones with an unusable rotation are skipped.
    pub fn insert(&mut self, msg: &TFMessage) {
        for t in &msg.transforms {
            if let Some(pose) = t.transform.to_isometry() {
                self.parent_of
                    .insert(t.child_frame_id.clone(), (t.header.frame_id.clone(), pose));
            }
        }
    }

    /// `frame`'s root and root_from_frame.
    fn to_root<'a>(&'a self, mut frame: &'a str) -> Option<(&'a str, Pose)> {
        let mut root_from_frame = Pose::identity();
        for _ in 0..MAX_DEPTH {
            match self.parent_of.get(frame) {
                None => return Some((frame, root_from_frame)),
                Some((parent, parent_from_frame)) => {
                    root_from_frame = parent_from_frame * root_from_frame;
                    frame = parent;
                }
            }
        }
        None
    }

    /// `target_from_source`, when both frames hang in one tree (identity for a frame to itself).
    pub fn lookup(&self, target: &str, source: &str) -> Option<Pose> {
        let (root_t, root_from_target) = self.to_root(target)?;
        let (root_s, root_from_source) = self.to_root(source)?;
        (root_t == root_s).then(|| root_from_target.inverse() * root_from_source)
    }
}

/// One `ros2 run tf2_ros static_transform_publisher` line per camera of an extrinsics file:
/// the transforms the node publishes, for a cell run without it.
pub fn static_transform_commands(extrinsics: &Extrinsics) -> Vec<String> {
    extrinsics
        .cameras
        .values()
        .map(|e| {
            let (child, pose) = camera_placement(e);
            let t = pose.translation.vector;
            let q = pose.rotation.quaternion();
            format!(
                "ros2 run tf2_ros static_transform_publisher --x {:.6} --y {:.6} --z {:.6} \
                 --qx {:.9} --qy {:.9} --qz {:.9} --qw {:.9} --frame-id {} --child-frame-id {child}",
                t.x, t.y, t.z, q.i, q.j, q.k, q.w, extrinsics.world_frame
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn the_optical_frame_looks_along_the_links_x_with_image_x_to_its_right() {
        let r = link_from_optical().rotation;
        assert!(
            (r * Vector3::z() - Vector3::x()).norm() < 1e-12,
            "optical z = link x"
        );
        assert!(
            (r * Vector3::x() + Vector3::y()).norm() < 1e-12,
            "optical x = link -y"
        );
        assert!(
            (r * Vector3::y() + Vector3::z()).norm() < 1e-12,
            "optical y = link -z"
        );
        assert_eq!(
            camera_link("camera1_depth_optical_frame").as_deref(),
            Some("camera1_link")
        );
        assert_eq!(camera_link("_depth_optical_frame"), None);
        assert_eq!(camera_link("kinect"), None);
    }

    fn tf(parent: &str, child: &str, pose: Pose) -> TransformStamped {
        stamped(parent, child, &pose, Time::default())
    }

    #[test]
    fn lookups_compose_through_the_common_root_and_fail_across_trees() {
        let world_link = Pose::from_parts(
            Translation3::new(1.0, 2.0, 0.5),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 2.0),
        );
        let link_colour = Pose::from_parts(Translation3::new(0.0, 0.059, 0.0), UnitQuaternion::identity());
        let mut tree = StaticTree::default();
        tree.insert(&TFMessage {
            transforms: vec![
                tf("world", "cam_link", world_link),
                tf("cam_link", "cam_depth_optical_frame", link_from_optical()),
                tf("cam_link", "cam_color_frame", link_colour),
                tf("cam_color_frame", "cam_color_optical_frame", link_from_optical()),
                tf("elsewhere", "lonely", Pose::identity()),
            ],
        });
        let depth_from_colour = tree
            .lookup("cam_depth_optical_frame", "cam_color_optical_frame")
            .unwrap();
        // A point 1 m in front of the colour lens is 1 m in front of the depth lens, 5.9 cm to
        // the left (-x in the optical frame).
        let p = depth_from_colour * Point3::new(0.0, 0.0, 1.0);
        assert!((p - Point3::new(-0.059, 0.0, 1.0)).norm() < 1e-12, "{p}");
        let world_from_depth = tree.lookup("world", "cam_depth_optical_frame").unwrap();
        let want = world_link * link_from_optical();
        assert!((world_from_depth.to_homogeneous() - want.to_homogeneous()).norm() < 1e-12);
        assert!(tree.lookup("world", "lonely").is_none());
        assert!(tree.lookup("world", "unheard_of").is_none());
        assert!(tree.lookup("world", "world").is_some());
        // A loop is no tree.
        let mut looped = StaticTree::default();
        looped.insert(&TFMessage {
            transforms: vec![tf("a", "b", Pose::identity()), tf("b", "a", Pose::identity())],
        });
        assert!(looped.lookup("a", "b").is_none());
    }
}
