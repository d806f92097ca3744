//! The cell as built: where each camera is (the AprilTag extrinsics file the node reads,
//! `config/extrinsics.yaml`, written by `dagdiff calibrate`) and which topic and frame it
//! publishes on. Every stage that places a camera's points in the world reads it from here.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::geometry::{pose_from_xyz_quat, Pose};
use crate::yaml::{load_yaml, ConfigError};

/// The tag that defines the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TagSpec {
    /// The AprilTag family's library name, e.g. `tag36h11`.
    pub family: String,
    /// The tag's id in its family.
    pub id: u32,
    /// Edge length of the tag's black square, m.
    pub size: f64,
}

/// One camera's calibrated pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraExtrinsics {
    /// The frame the camera's clouds carry (its depth optical frame).
    pub frame_id: String,
    /// Camera origin in the world frame, m.
    pub translation: [f64; 3],
    /// Camera orientation in the world frame, [qx, qy, qz, qw].
    pub rotation: [f64; 4],
    /// Reprojection error of the calibration, pixels.
    pub reprojection_rms_px: f64,
    /// When the calibration was made (RFC 3339), if recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated_at: Option<String>,
}

impl CameraExtrinsics {
    /// `world <- camera` transform.
    pub fn pose(&self) -> Pose {
        pose_from_xyz_quat(self.translation, self.rotation).expect("validated on load")
    }
}

/// The extrinsics file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsics {
    /// The world frame's name: the frame every camera pose is in.
    pub world_frame: String,
    /// The tag that defined the world frame at calibration.
    pub tag: TagSpec,
    /// Cameras by name (the names the node's config uses).
    pub cameras: BTreeMap<String, CameraExtrinsics>,
}

impl Extrinsics {
    /// Read and validate an extrinsics file.
    pub fn load(file: &Path) -> Result<Extrinsics, ConfigError> {
        let ext: Extrinsics = load_yaml(file)?;
        ext.validate(file)?;
        Ok(ext)
    }

    fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let invalid =
            |key: String, expected: &str, got: String| ConfigError::invalid(file, key, expected, got);
        if !(self.tag.size.is_finite() && self.tag.size > 0.0) {
            return Err(invalid(
                "tag.size".into(),
                "a tag edge length > 0 in metres",
                self.tag.size.to_string(),
            ));
        }
        if self.cameras.is_empty() {
            return Err(invalid("cameras".into(), "at least one camera", "none".into()));
        }
        for (name, cam) in &self.cameras {
            if cam.translation.iter().any(|v| !v.is_finite()) {
                return Err(invalid(
                    format!("cameras.{name}.translation"),
                    "three finite numbers",
                    format!("{:?}", cam.translation),
                ));
            }
            if pose_from_xyz_quat(cam.translation, cam.rotation).is_none()
                || cam.rotation.iter().any(|v| !v.is_finite())
            {
                return Err(invalid(
                    format!("cameras.{name}.rotation"),
                    "a non-zero quaternion [qx, qy, qz, qw]",
                    format!("{:?}", cam.rotation),
                ));
            }
            let q = cam.rotation;
            let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            if (n - 1.0).abs() > 1e-3 {
                return Err(invalid(
                    format!("cameras.{name}.rotation"),
                    "a unit quaternion (norm 1 within 1e-3)",
                    format!("norm {n:.6}"),
                ));
            }
            if !(cam.reprojection_rms_px.is_finite() && cam.reprojection_rms_px >= 0.0) {
                return Err(invalid(
                    format!("cameras.{name}.reprojection_rms_px"),
                    "a number >= 0",
                    cam.reprojection_rms_px.to_string(),
                ));
            }
        }
        Ok(())
    }

    /// The camera whose clouds carry `frame_id`.
    pub fn by_frame(&self, frame_id: &str) -> Option<(&str, &CameraExtrinsics)> {
        self.cameras
            .iter()
            .find(|(_, c)| c.frame_id == frame_id)
            .map(|(n, c)| (n.as_str(), c))
    }
}

/// One camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraParams {
    /// Key of this camera in the extrinsics file.
    pub name: String,
    /// PointCloud2 topic.
    pub topic: String,
    /// frame_id the clouds carry.
    pub frame_id: String,
}
