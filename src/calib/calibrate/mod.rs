//! The calibration: for each camera, detect the tag in every frame, estimate and refine its
//! pose, drop the frames that miss it or fit badly, average the rest, compose with the tag's
//! world pose and the colour-to-depth transform, and write the extrinsics file the node reads.
//!
//! Chain of frames: `world <- depth = (world <- tag) (tag <- image) (image <- depth)`, where
//! `image <- tag` is what the tag's corners give (the images are the colour stream) and
//! `image <- depth` is the tag-pose file's `depth_to_image`. The written pose is the depth
//! optical frame's, because that is the frame the clouds are in.
//!
//! Frames are judged one by one (no tag, only other ids, reprojection RMS above
//! `max_frame_rms_px`, or a pose far from the others') and counted; the file is written
//! only when every camera has a pose whose reprojection RMS over all kept frames is within
//! `max_rms_px`.
//!
//! One stage a file: `files` and `bag` gather each camera's frames and intrinsics, `solve`
//! judges the frames and averages one camera's pose, `report` makes the extrinsics file's
//! entries and text. This file holds the types they share and the two drivers, [`calibrate`]
//! (inputs in memory) and [`calibrate_bag`] (a bag read a message at a time).

mod bag;
mod files;
mod report;
mod solve;

pub use bag::inputs_from_bag;
pub use files::inputs_from_files;
pub use report::{extrinsics_text, rfc3339, rfc3339_now, write_extrinsics};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::apriltag::{Detector, DetectorParams, Family, FamilyKind};
use super::camera::{Intrinsics, IntrinsicsError};
use super::image::{GrayImage, ImageError};
use super::setup::TagSetup;
use super::Extrinsics;
use crate::geometry::Pose;
use crate::ros::bag::{Bag, BagError};
use crate::yaml::ConfigError;
use bag::{bag_intrinsics, bag_topics, for_each_bag_frame};
use report::{calibration, extrinsics_entry};
use solve::{calibrate_camera, finish_camera, no_frames, CameraModel, Tally};

/// Why a calibration failed. Each names the camera and the file, topic or field involved.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The tag-pose file did not read or validate.
    #[error(transparent)]
    Setup(#[from] ConfigError),
    /// A camera_info file or CameraInfo message gave unusable intrinsics.
    #[error(transparent)]
    Intrinsics(#[from] IntrinsicsError),
    /// An image file or Image message did not read.
    #[error(transparent)]
    Image(#[from] ImageError),
    /// The bag did not open or read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// No intrinsics for a camera.
    #[error("camera {camera}: no intrinsics: {detail}")]
    MissingIntrinsics {
        /// The camera's name in the tag-pose file (`?` when it could not be told).
        camera: String,
        /// What is missing and how to give it (option, topic or file).
        detail: String,
    },
    /// A camera has no frames at all.
    #[error("camera {camera}: no images: {detail}")]
    NoFrames {
        /// The camera's name in the tag-pose file (`?` when it could not be told).
        camera: String,
        /// What is missing and how to give it (option, topic or file).
        detail: String,
    },
    /// A frame's size differs from its intrinsics' image size.
    #[error("camera {camera}: {frame} is {got}, but its camera info ({intrinsics}) says {expected}")]
    ImageSize {
        /// The camera's name in the tag-pose file.
        camera: String,
        /// Where the frame came from (file, or bag topic and stamp).
        frame: String,
        /// The frame's size, `W x H` pixels.
        got: String,
        /// Where the intrinsics came from.
        intrinsics: String,
        /// The intrinsics' image size, `W x H` pixels.
        expected: String,
    },
    /// The tag was in none of a camera's frames.
    #[error("camera {camera}: no {family} tag found in any of its {frames} frames ({origin})")]
    TagNotFound {
        /// The camera's name in the tag-pose file.
        camera: String,
        /// The tag family searched for.
        family: String,
        /// How many frames were searched.
        frames: usize,
        /// The first frames' origins, shortened.
        origin: String,
    },
    /// Tags were found, but never the expected id.
    #[error("camera {camera}: tag id {expected} ({family}) not seen; the frames show id(s) {found:?} instead ({origin}); check tag.id in {setup}")]
    WrongTagId {
        /// The camera's name in the tag-pose file.
        camera: String,
        /// The tag family searched for.
        family: String,
        /// The tag id the tag-pose file names.
        expected: u32,
        /// The ids the frames show instead, sorted, each once.
        found: Vec<u32>,
        /// The first frames' origins, shortened.
        origin: String,
        /// The tag-pose file.
        setup: String,
    },
    /// Every frame that showed the tag fitted too badly.
    #[error("camera {camera}: all {frames} frames with tag {id} were dropped: reprojection RMS {best_px:.3} px at best, above the per-frame limit {limit_px} px")]
    AllFramesDropped {
        /// The camera's name in the tag-pose file.
        camera: String,
        /// The tag id.
        id: u32,
        /// How many frames were dropped for their reprojection error.
        frames: usize,
        /// The best dropped frame's reprojection RMS, pixels.
        best_px: f64,
        /// `max_frame_rms_px`, pixels.
        limit_px: f64,
    },
    /// The averaged pose reprojects the corners too badly: the file is not written.
    #[error("camera {camera}: reprojection RMS {rms_px:.3} px over {frames} frames is above the limit {limit_px} px (--max-rms); {out} not written")]
    ReprojectionTooLarge {
        /// The camera's name in the tag-pose file.
        camera: String,
        /// The averaged pose's RMS over all kept frames' corners, pixels.
        rms_px: f64,
        /// `max_rms_px`, pixels.
        limit_px: f64,
        /// How many frames were kept.
        frames: usize,
        /// The extrinsics file that was not written.
        out: String,
    },
    /// A bag message did not decode.
    #[error("{origin}: {detail}")]
    Decode {
        /// The message's topic and stamp.
        origin: String,
        /// The CDR decoder's error.
        detail: String,
    },
    /// The extrinsics file could not be written.
    #[error("{path}: cannot write the extrinsics: {detail}")]
    Write {
        /// The extrinsics file.
        path: PathBuf,
        /// The I/O error.
        detail: String,
    },
}

/// One image of a camera, with where it came from (file, or bag topic and stamp).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Where the image came from: its file, or its bag topic and stamp.
    pub origin: String,
    /// The image the tag is looked for in (the colour stream, reduced to grey).
    pub image: GrayImage,
}

/// Everything known about one camera before calibration.
#[derive(Debug, Clone)]
pub struct CameraInput {
    /// The camera's name in the tag-pose file.
    pub name: String,
    /// Intrinsics of the images the tag is seen in.
    pub intrinsics: Intrinsics,
    /// Where the intrinsics came from.
    pub intrinsics_origin: String,
    /// The camera's images, in the order they were given or recorded.
    pub frames: Vec<Frame>,
}

/// The calibration's limits and detector settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationParams {
    /// A frame whose own reprojection RMS is above this is dropped, pixels. Default 1.0.
    pub max_frame_rms_px: f64,
    /// The camera's final RMS (averaged pose, all kept frames) must not exceed this, pixels;
    /// otherwise nothing is written. Default 0.5.
    pub max_rms_px: f64,
    /// A frame whose camera position is this far from the frames' consensus is dropped, m.
    /// Default 0.01.
    pub max_frame_offset_m: f64,
    /// ... or whose orientation is this far from it, degrees. Default 1.
    pub max_frame_angle_deg: f64,
    /// The AprilTag detector's settings.
    pub detector: DetectorParams,
}

impl Default for CalibrationParams {
    fn default() -> Self {
        CalibrationParams {
            max_frame_rms_px: 1.0,
            max_rms_px: 0.5,
            max_frame_offset_m: 0.01,
            max_frame_angle_deg: 1.0,
            detector: DetectorParams::default(),
        }
    }
}

/// What happened to one camera's frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameCounts {
    /// Frames looked at.
    pub total: usize,
    /// Frames kept for the average.
    pub used: usize,
    /// No tag of the family at all.
    pub no_tag: usize,
    /// Tags, but not the expected id.
    pub wrong_id: usize,
    /// Reprojection RMS above `max_frame_rms_px` (or the pose could not be estimated).
    pub large_error: usize,
    /// Pose too far from the other frames' consensus.
    pub inconsistent: usize,
}

/// One camera's result.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    /// The camera's name in the tag-pose file.
    pub name: String,
    /// The depth optical frame in the world: what the extrinsics file gets.
    pub world_from_depth: Pose,
    /// The image (colour) optical frame in the world.
    pub world_from_image: Pose,
    /// RMS over all kept frames' corners of the averaged pose, pixels.
    pub rms_px: f64,
    /// Each kept frame's own RMS, pixels.
    pub frame_rms_px: Vec<f64>,
    /// What happened to the camera's frames.
    pub counts: FrameCounts,
}

/// The calibration of every camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The extrinsics file's contents.
    pub extrinsics: Extrinsics,
    /// Each camera's result, in the tag-pose file's order.
    pub cameras: Vec<CameraCalibration>,
}

/// Overrides of the tag-pose file's tag from the command line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TagOverrides {
    /// `--family`: the tag family's library name.
    pub family: Option<String>,
    /// `--tag-id`: the tag id.
    pub id: Option<u32>,
    /// `--tag-size`: the black square's edge, m.
    pub size: Option<f64>,
}

impl TagOverrides {
    /// Applies the overrides to `setup`, checking them as the file's values are checked.
    pub fn apply(&self, setup: &mut TagSetup) -> Result<(), ConfigError> {
        let invalid = |key: &str, expected: &str, got: String| {
            ConfigError::invalid("(command line)", key, expected, got)
        };
        if let Some(f) = &self.family {
            if FamilyKind::from_name(f).is_none() {
                return Err(invalid("--family", FamilyKind::NAMES, f.clone()));
            }
            setup.tag.family = f.clone();
        }
        if let Some(id) = self.id {
            setup.tag.id = id;
        }
        if let Some(s) = self.size {
            if !(s.is_finite() && s > 0.0) {
                return Err(invalid(
                    "--tag-size",
                    "the black square's edge > 0, m",
                    s.to_string(),
                ));
            }
            setup.tag.size = s;
        }
        Ok(())
    }
}

/// Calibrates every camera of `inputs` (each must be in `setup.cameras`); `setup_origin` names
/// the tag-pose file in errors and `out` the file that would be written.
pub fn calibrate(
    setup: &TagSetup,
    setup_origin: &str,
    inputs: &[CameraInput],
    settings: &CalibrationParams,
    out: &str,
) -> Result<Calibration, CalibError> {
    let kind = FamilyKind::from_name(&setup.tag.family).expect("validated on load");
    let mut detector = Detector::new(Family::new(kind), &settings.detector);
    let mut cameras = Vec::new();
    let mut written = BTreeMap::new();
    let stamp = rfc3339_now();
    for name in setup.cameras.keys() {
        if !inputs.iter().any(|i| &i.name == name) {
            tracing::warn!(camera = %name, "in the tag-pose file but given no frames: left out of the written file");
        }
    }
    for input in inputs {
        if !setup.cameras.contains_key(&input.name) {
            return Err(CalibError::MissingIntrinsics {
                camera: input.name.clone(),
                detail: format!("camera not in the tag-pose file {setup_origin}"),
            });
        }
        let cal = calibrate_camera(setup, setup_origin, input, &mut detector, settings)?;
        written.insert(
            input.name.clone(),
            extrinsics_entry(setup, &cal, settings, out, &stamp)?,
        );
        cameras.push(cal);
    }
    Ok(calibration(setup, cameras, written))
}

/// [`calibrate`] on every camera of `setup` from a rosbag2 bag, read a message at a time: each
/// frame is judged as it is read and only its tag's corners and pose are kept, so memory does
/// not grow with the bag's length. Two passes: the cameras' intrinsics (the last camera-info
/// message of each), then the frames.
pub fn calibrate_bag(
    setup: &TagSetup,
    setup_origin: &str,
    bag_path: &Path,
    settings: &CalibrationParams,
    out: &str,
) -> Result<Calibration, CalibError> {
    let bag = Bag::open(bag_path)?;
    let cameras = bag_topics(&bag, setup)?;
    let intrinsics = bag_intrinsics(&bag, &cameras)?;
    let models: Vec<CameraModel<'_>> = cameras
        .iter()
        .zip(&intrinsics)
        .map(|(cam, (k, k_origin))| CameraModel {
            name: &cam.name,
            k,
            k_origin,
        })
        .collect();
    let kind = FamilyKind::from_name(&setup.tag.family).expect("validated on load");
    let mut detector = Detector::new(Family::new(kind), &settings.detector);
    let mut tallies: Vec<Tally> = models.iter().map(|_| Tally::default()).collect();
    for_each_bag_frame(&bag, &cameras, |c, frame| {
        tallies[c].add(&models[c], &frame, setup, &mut detector, settings)
    })?;
    let stamp = rfc3339_now();
    let mut written = BTreeMap::new();
    let mut calibrated = Vec::new();
    for (camera, tally) in models.iter().zip(tallies) {
        if tally.counts.total == 0 {
            return Err(no_frames(camera.name));
        }
        let cal = finish_camera(setup, setup_origin, camera, tally, settings)?;
        written.insert(
            cal.name.clone(),
            extrinsics_entry(setup, &cal, settings, out, &stamp)?,
        );
        calibrated.push(cal);
    }
    Ok(calibration(setup, calibrated, written))
}
