//! The tag-pose file (`config/tag_pose.yaml`): what the calibration needs besides images and
//! intrinsics. It says which tag defines the world frame and where that tag lies in it, and for
//! each camera the frame its clouds carry, where its images are in a bag, and the transform
//! between the stream the tag is seen in (the colour stream) and the depth optical frame the
//! clouds are in.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::apriltag::FamilyKind;
use crate::geometry::{pose_from_xyz_quat, Pose};
use crate::yaml::load_yaml;
use crate::yaml::ConfigError;

/// A rigid transform in the file: translation in metres, quaternion [qx, qy, qz, qw].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformSpec {
    /// Translation, m.
    pub translation: [f64; 3],
    /// Rotation as a quaternion [qx, qy, qz, qw] (normalised on use).
    pub rotation: [f64; 4],
}

/// The world-defining tag.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagPoseSpec {
    /// Library family name. Default `tag36h11`.
    #[serde(default = "default_family")]
    pub family: String,
    /// The tag's id in its family.
    pub id: u32,
    /// Edge of the black square, m.
    pub size: f64,
    /// The tag frame in the world (origin at the tag centre, x to the printed tag's right, y to
    /// its top, z out of its face).
    pub pose: TransformSpec,
}

fn default_family() -> String {
    "tag36h11".into()
}

/// One camera to calibrate.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSetup {
    /// The frame its clouds carry (its depth optical frame).
    pub frame_id: String,
    /// Bag topic of its sensor_msgs/Image frames. Default `/NAME/NAME/color/image_raw`.
    #[serde(default)]
    pub image_topic: Option<String>,
    /// Bag topic of its sensor_msgs/CameraInfo. Default `/NAME/NAME/color/camera_info`.
    #[serde(default)]
    pub camera_info_topic: Option<String>,
    /// The depth optical frame's pose in the optical frame of the images
    /// (`p_image = R p_depth + t`): for a D455's colour images, realsense2_camera's `extrinsics/depth_to_color`
    /// (rotation converted to a quaternion); identity for images of the depth module's own
    /// left infrared stream.
    pub depth_to_image: TransformSpec,
}

/// The tag-pose file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSetup {
    /// The world frame's name, written to the extrinsics file. Default `world`.
    #[serde(default = "default_world")]
    pub world_frame: String,
    /// The tag that defines the world frame, and its pose in it.
    pub tag: TagPoseSpec,
    /// Cameras by name (the names the node's config uses).
    pub cameras: BTreeMap<String, CameraSetup>,
}

fn default_world() -> String {
    "world".into()
}

impl TagSetup {
    /// Reads and checks a tag-pose file.
    pub fn load(file: &Path) -> Result<TagSetup, ConfigError> {
        let setup: TagSetup = load_yaml(file)?;
        setup.validate(file)?;
        Ok(setup)
    }

    fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let invalid =
            |key: String, expected: &str, got: String| ConfigError::invalid(file, key, expected, got);
        if FamilyKind::from_name(&self.tag.family).is_none() {
            return Err(invalid(
                "tag.family".into(),
                FamilyKind::NAMES,
                self.tag.family.clone(),
            ));
        }
        if !(self.tag.size.is_finite() && self.tag.size > 0.0) {
            return Err(invalid(
                "tag.size".into(),
                "the black square's edge > 0, m",
                self.tag.size.to_string(),
            ));
        }
        check_transform(&self.tag.pose, "tag.pose", file)?;
        if self.cameras.is_empty() {
            return Err(invalid("cameras".into(), "at least one camera", "none".into()));
        }
        for (name, cam) in &self.cameras {
            check_transform(
                &cam.depth_to_image,
                &format!("cameras.{name}.depth_to_image"),
                file,
            )?;
        }
        Ok(())
    }

    /// The tag's pose in the world (`world <- tag`).
    pub fn world_from_tag(&self) -> Pose {
        to_pose(&self.tag.pose)
    }

    /// The bag topics of a camera: images, camera info.
    pub fn topics(&self, name: &str) -> Option<(String, String)> {
        let cam = self.cameras.get(name)?;
        Some((
            cam.image_topic
                .clone()
                .unwrap_or_else(|| format!("/{name}/{name}/color/image_raw")),
            cam.camera_info_topic
                .clone()
                .unwrap_or_else(|| format!("/{name}/{name}/color/camera_info")),
        ))
    }
}

/// The pose of a transform (validated on load).
pub fn to_pose(t: &TransformSpec) -> Pose {
    pose_from_xyz_quat(t.translation, t.rotation).expect("validated on load")
}

fn check_transform(t: &TransformSpec, key: &str, file: &Path) -> Result<(), ConfigError> {
    let invalid = |key: String, expected: &str, got: String| ConfigError::invalid(file, key, expected, got);
    if t.translation.iter().any(|v| !v.is_finite()) {
        return Err(invalid(
            format!("{key}.translation"),
            "three finite numbers",
            format!("{:?}", t.translation),
        ));
    }
    let q = t.rotation;
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !n.is_finite() || (n - 1.0).abs() > 1e-3 {
        return Err(invalid(
            format!("{key}.rotation"),
            "a unit quaternion [qx, qy, qz, qw] (norm 1 within 1e-3)",
            format!("{q:?} (norm {n:.6})"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_tag_pose_file_loads() {
        let setup = TagSetup::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/tag_pose.yaml"
        )))
        .unwrap();
        assert_eq!(setup.tag.family, "tag36h11");
        assert_eq!(setup.cameras.len(), 2);
        assert_eq!(
            setup.topics("camera1").unwrap().0,
            "/camera1/camera1/color/image_raw"
        );
    }

    #[test]
    fn bad_values_name_their_key() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.yaml");
        let text = "tag: {id: 0, size: 0.16, pose: {translation: [0, 0, 0], rotation: [0, 0, 0, 1]}}\n\
                    cameras:\n  camera1:\n    frame_id: f\n    depth_to_image: {translation: [0, 0, 0], rotation: [0, 0, 0, 2]}\n";
        std::fs::write(&file, text).unwrap();
        let err = TagSetup::load(&file).unwrap_err().to_string();
        assert!(err.contains("cameras.camera1.depth_to_image.rotation"), "{err}");
        std::fs::write(&file, text.replace("depth_to_image", "depth_to_colour")).unwrap();
        let err = TagSetup::load(&file).unwrap_err().to_string();
        assert!(err.contains("t.yaml") && err.contains("depth_to_colour"), "{err}");
        std::fs::write(&file, text.replace("id: 0,", "id: 0, family: tag99,")).unwrap();
        let err = TagSetup::load(&file).unwrap_err().to_string();
        assert!(err.contains("tag.family"), "{err}");
    }
}
