//! Fusion from cloud files: one file per configured camera, paired with its extrinsics.

use std::path::{Path, PathBuf};

use nalgebra::Point3;

use super::params::FusionSetup;
use super::{fuse, FusionError, FusionResult};
use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::cloud::io::read_cloud;

/// Reads one cloud file per camera of `settings.cameras` (in that order: camera1's file first;
/// the points in that camera's optical frame), looks each camera up in `extrinsics` by name,
/// and fuses them.
pub fn fuse_camera_files(
    files: &[PathBuf],
    extrinsics: &Extrinsics,
    settings: &FusionSetup,
) -> Result<FusionResult, FusionError> {
    let cameras_in_order = &settings.cameras;
    if files.len() > cameras_in_order.len() {
        return Err(FusionError::Cameras {
            detail: format!(
                "{} cloud files but the configuration names {} cameras",
                files.len(),
                cameras_in_order.len()
            ),
        });
    }
    let mut clouds = Vec::with_capacity(files.len());
    let mut cameras = Vec::with_capacity(files.len());
    for (file, camera) in files.iter().zip(cameras_in_order) {
        let ext = extrinsics
            .cameras
            .get(&camera.name)
            .ok_or_else(|| FusionError::Cameras {
                detail: format!(
                    "{}: camera {:?} is not in the extrinsics file (it has {:?})",
                    file.display(),
                    camera.name,
                    extrinsics.cameras.keys().collect::<Vec<_>>()
                ),
            })?;
        clouds.push(read_cloud(Path::new(file))?.points);
        cameras.push(ext);
    }
    let captures: Vec<(&[Point3<f64>], &CameraExtrinsics)> = clouds
        .iter()
        .map(Vec::as_slice)
        .zip(cameras.iter().copied())
        .collect();
    fuse(&captures, settings)
}
