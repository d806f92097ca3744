//! A camera's inputs from files: PNG images and camera_info YAML files, each named for its
//! camera on the command line or matched to one (a camera_info file by its `camera_name`, any
//! file when the tag-pose file has a single camera).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{CalibError, CameraInput, Frame};
use crate::calib::camera::Intrinsics;
use crate::calib::image::GrayImage;
use crate::calib::setup::TagSetup;

/// The inputs from image files and camera_info YAML files. Each `(camera, path)` names its
/// camera, or leaves it to be found: a camera_info file by its `camera_name`, and either kind
/// of file when the tag-pose file has a single camera.
pub fn inputs_from_files(
    setup: &TagSetup,
    images: &[(Option<String>, PathBuf)],
    infos: &[(Option<String>, PathBuf)],
) -> Result<Vec<CameraInput>, CalibError> {
    let cameras = SetupCameras::new(setup);
    let intrinsics = cameras.read_infos(infos)?;
    let frames = cameras.read_images(images)?;
    pair_up(intrinsics, frames)
}

/// The tag-pose file's cameras, which files are matched against.
struct SetupCameras<'a> {
    setup: &'a TagSetup,
    /// The camera, when there is only one.
    single: Option<String>,
}

impl<'a> SetupCameras<'a> {
    fn new(setup: &'a TagSetup) -> SetupCameras<'a> {
        let single = (setup.cameras.len() == 1)
            .then(|| setup.cameras.keys().next().cloned())
            .flatten();
        SetupCameras { setup, single }
    }

    fn contains(&self, name: &str) -> bool {
        self.setup.cameras.contains_key(name)
    }

    /// The cameras' names, for error messages.
    fn known(&self) -> String {
        self.setup.cameras.keys().cloned().collect::<Vec<_>>().join(", ")
    }

    /// `path` (through `what`) names a camera the tag-pose file lacks.
    fn unknown(&self, camera: &str, path: &Path, what: &str) -> CalibError {
        CalibError::MissingIntrinsics {
            camera: camera.into(),
            detail: format!(
                "{}: {what} names camera {camera:?}, which is not in the tag-pose file (cameras: {})",
                path.display(),
                self.known()
            ),
        }
    }

    /// Each camera's intrinsics, with the file they came from.
    fn read_infos(
        &self,
        infos: &[(Option<String>, PathBuf)],
    ) -> Result<BTreeMap<String, (Intrinsics, String)>, CalibError> {
        let mut intrinsics = BTreeMap::new();
        for (camera, path) in infos {
            let (k, camera_name) = Intrinsics::load_yaml(path)?;
            let name = match (camera, &camera_name, &self.single) {
                (Some(c), _, _) => c.clone(),
                (None, Some(c), _) if self.contains(c) => c.clone(),
                (None, _, Some(s)) => s.clone(),
                (None, Some(c), None) => return Err(self.unknown(c, path, "its camera_name")),
                (None, None, None) => {
                    return Err(CalibError::MissingIntrinsics {
                        camera: "?".into(),
                        detail: format!(
                            "{}: no camera_name and several cameras ({}): write --camera-info CAMERA={}",
                            path.display(),
                            self.known(),
                            path.display()
                        ),
                    })
                }
            };
            if !self.contains(&name) {
                return Err(self.unknown(&name, path, "--camera-info"));
            }
            intrinsics.insert(name, (k, path.display().to_string()));
        }
        Ok(intrinsics)
    }

    /// Each camera's frames, in the order given.
    fn read_images(
        &self,
        images: &[(Option<String>, PathBuf)],
    ) -> Result<BTreeMap<String, Vec<Frame>>, CalibError> {
        let mut frames: BTreeMap<String, Vec<Frame>> = BTreeMap::new();
        for (camera, path) in images {
            let name = match (camera, &self.single) {
                (Some(c), _) => c.clone(),
                (None, Some(s)) => s.clone(),
                (None, None) => {
                    return Err(CalibError::NoFrames {
                        camera: "?".into(),
                        detail: format!(
                            "{}: several cameras ({}): write --image CAMERA={}",
                            path.display(),
                            self.known(),
                            path.display()
                        ),
                    })
                }
            };
            if !self.contains(&name) {
                return Err(self.unknown(&name, path, "--image"));
            }
            frames.entry(name).or_default().push(Frame {
                origin: path.display().to_string(),
                image: GrayImage::read_png(path)?,
            });
        }
        Ok(frames)
    }
}

/// One input per camera with frames; each needs intrinsics, and intrinsics need frames.
fn pair_up(
    mut intrinsics: BTreeMap<String, (Intrinsics, String)>,
    frames: BTreeMap<String, Vec<Frame>>,
) -> Result<Vec<CameraInput>, CalibError> {
    let mut inputs = Vec::new();
    for (name, frames) in frames {
        let Some((k, origin)) = intrinsics.remove(&name) else {
            return Err(CalibError::MissingIntrinsics {
                camera: name.clone(),
                detail: format!(
                    "no --camera-info for it (give --camera-info {name}=FILE, a camera_info YAML)"
                ),
            });
        };
        inputs.push(CameraInput {
            name,
            intrinsics: k,
            intrinsics_origin: origin,
            frames,
        });
    }
    if let Some(name) = intrinsics.keys().next() {
        return Err(CalibError::NoFrames {
            camera: name.clone(),
            detail: "it has --camera-info but no --image".into(),
        });
    }
    Ok(inputs)
}
