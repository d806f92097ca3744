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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Point2;

use super::apriltag::{Detector, DetectorSettings, Family, FamilyKind};
use super::average::mean_pose;
use super::camera::{Intrinsics, IntrinsicsError};
use super::image::{GrayImage, ImageError};
use super::pnp::{reprojection_rms, tag_corners, tag_pose};
use super::setup::{to_pose, TagSetup};
use super::{CameraExtrinsics, Extrinsics, TagSpec};
use crate::geometry::{quat_xyzw, Pose};
use crate::ros::bag::{Bag, BagError};
use crate::ros::cdr;
use crate::ros::msgs::{CameraInfo, Image};
use crate::yaml::ConfigError;

/// Why a calibration failed. Each names the camera and the file, topic or field involved.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// The tag-pose file did not read or validate.
    #[error(transparent)]
    Setup(#[from] ConfigError),
    #[error(transparent)]
    Intrinsics(#[from] IntrinsicsError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error(transparent)]
    Bag(#[from] BagError),
    /// No intrinsics for a camera.
    #[error("camera {camera}: no intrinsics: {detail}")]
    MissingIntrinsics { camera: String, detail: String },
    /// A camera has no frames at all.
    #[error("camera {camera}: no images: {detail}")]
    NoFrames { camera: String, detail: String },
    /// A frame's size differs from its intrinsics' image size.
    #[error("camera {camera}: {frame} is {got}, but its camera info ({intrinsics}) says {expected}")]
    ImageSize {
        camera: String,
        frame: String,
        got: String,
        intrinsics: String,
        expected: String,
    },
    /// The tag was in none of a camera's frames.
    #[error("camera {camera}: no {family} tag found in any of its {frames} frames ({origin})")]
    TagNotFound {
        camera: String,
        family: String,
        frames: usize,
        origin: String,
    },
    /// Tags were found, but never the expected id.
    #[error("camera {camera}: tag id {expected} ({family}) not seen; the frames show id(s) {found:?} instead ({origin}); check tag.id in {setup}")]
    WrongTagId {
        camera: String,
        family: String,
        expected: u32,
        found: Vec<u32>,
        origin: String,
        setup: String,
    },
    /// Every frame that showed the tag fitted too badly.
    #[error("camera {camera}: all {frames} frames with tag {id} were dropped: reprojection RMS {best_px:.3} px at best, above the per-frame limit {limit_px} px")]
    AllFramesDropped {
        camera: String,
        id: u32,
        frames: usize,
        best_px: f64,
        limit_px: f64,
    },
    /// The averaged pose reprojects the corners too badly: the file is not written.
    #[error("camera {camera}: reprojection RMS {rms_px:.3} px over {frames} frames is above the limit {limit_px} px (--max-rms); {out} not written")]
    ReprojectionTooLarge {
        camera: String,
        rms_px: f64,
        limit_px: f64,
        frames: usize,
        out: String,
    },
    /// A bag message did not decode.
    #[error("{origin}: {detail}")]
    Decode { origin: String, detail: String },
    /// The extrinsics file could not be written.
    #[error("{path}: cannot write the extrinsics: {detail}")]
    Write { path: PathBuf, detail: String },
}

/// One image of a camera, with where it came from (file, or bag topic and stamp).
#[derive(Debug, Clone)]
pub struct Frame {
    pub origin: String,
    pub image: GrayImage,
}

/// Everything known about one camera before calibration.
#[derive(Debug, Clone)]
pub struct CameraInput {
    /// The camera's name in the tag-pose file.
    pub name: String,
    pub intrinsics: Intrinsics,
    /// Where the intrinsics came from.
    pub intrinsics_origin: String,
    pub frames: Vec<Frame>,
}

/// The calibration's limits and detector settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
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
    pub detector: DetectorSettings,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            max_frame_rms_px: 1.0,
            max_rms_px: 0.5,
            max_frame_offset_m: 0.01,
            max_frame_angle_deg: 1.0,
            detector: DetectorSettings::default(),
        }
    }
}

/// What happened to one camera's frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameCounts {
    pub total: usize,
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
    pub name: String,
    /// The depth optical frame in the world: what the extrinsics file gets.
    pub world_from_depth: Pose,
    /// The image (colour) optical frame in the world.
    pub world_from_image: Pose,
    /// RMS over all kept frames' corners of the averaged pose, pixels.
    pub rms_px: f64,
    /// Each kept frame's own RMS, pixels.
    pub frame_rms_px: Vec<f64>,
    pub counts: FrameCounts,
}

/// The calibration of every camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub extrinsics: Extrinsics,
    pub cameras: Vec<CameraCalibration>,
}

/// Overrides of the tag-pose file's tag from the command line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TagOverrides {
    pub family: Option<String>,
    pub id: Option<u32>,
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
    settings: &CalibrationSettings,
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

/// A camera's entry in the extrinsics file, if its RMS is within `settings.max_rms_px`.
fn extrinsics_entry(
    setup: &TagSetup,
    cal: &CameraCalibration,
    settings: &CalibrationSettings,
    out: &str,
    stamp: &str,
) -> Result<CameraExtrinsics, CalibError> {
    if cal.rms_px > settings.max_rms_px {
        return Err(CalibError::ReprojectionTooLarge {
            camera: cal.name.clone(),
            rms_px: cal.rms_px,
            limit_px: settings.max_rms_px,
            frames: cal.counts.used,
            out: out.into(),
        });
    }
    let t = cal.world_from_depth.translation.vector;
    Ok(CameraExtrinsics {
        frame_id: setup.cameras[&cal.name].frame_id.clone(),
        // A micrometre and 1e-9 are far below what a tag can resolve; rounding keeps the
        // file readable.
        translation: [t.x, t.y, t.z].map(|v| (v * 1e6).round() / 1e6),
        rotation: quat_xyzw(&cal.world_from_depth).map(|v| (v * 1e9).round() / 1e9),
        reprojection_rms_px: (cal.rms_px * 1e4).round() / 1e4,
        calibrated_at: Some(stamp.to_owned()),
    })
}

fn calibration(
    setup: &TagSetup,
    cameras: Vec<CameraCalibration>,
    written: BTreeMap<String, CameraExtrinsics>,
) -> Calibration {
    Calibration {
        extrinsics: Extrinsics {
            world_frame: setup.world_frame.clone(),
            tag: TagSpec {
                family: setup.tag.family.clone(),
                id: setup.tag.id,
                size: setup.tag.size,
            },
            cameras: written,
        },
        cameras,
    }
}

/// A kept frame: its corners and its own fit.
struct FrameFit {
    corners: [Point2<f64>; 4],
    world_from_image: Pose,
    rms_px: f64,
}

/// What one camera's frames gave so far, looked at one at a time: counts, the fits of the
/// frames kept and what the error messages need, no images.
#[derive(Default)]
struct Tally {
    counts: FrameCounts,
    other_ids: Vec<u32>,
    fits: Vec<FrameFit>,
    best_rejected: Option<f64>,
    /// The first frames' origins.
    origins: Vec<String>,
}

/// A camera as its frames are judged: its name and intrinsics, with where they came from.
struct CameraModel<'a> {
    name: &'a str,
    k: &'a Intrinsics,
    k_origin: &'a str,
}

impl Tally {
    /// Detects the tag in `frame` and fits its pose, or counts why the frame is dropped.
    fn add(
        &mut self,
        camera: &CameraModel<'_>,
        frame: &Frame,
        setup: &TagSetup,
        detector: &mut Detector,
        settings: &CalibrationSettings,
    ) -> Result<(), CalibError> {
        let (name, k) = (camera.name, camera.k);
        if (frame.image.width, frame.image.height) != (k.width, k.height) {
            return Err(CalibError::ImageSize {
                camera: name.into(),
                frame: frame.origin.clone(),
                got: format!("{} x {}", frame.image.width, frame.image.height),
                intrinsics: camera.k_origin.into(),
                expected: format!("{} x {}", k.width, k.height),
            });
        }
        self.counts.total += 1;
        if self.origins.len() < 3 {
            self.origins.push(frame.origin.clone());
        }
        let found = detector.detect(&frame.image);
        let Some(det) = found
            .iter()
            .filter(|d| d.id == setup.tag.id)
            .min_by_key(|d| d.hamming)
        else {
            if found.is_empty() {
                self.counts.no_tag += 1;
                tracing::info!(camera = %name, frame = %frame.origin, "no tag: frame dropped");
            } else {
                self.counts.wrong_id += 1;
                self.other_ids.extend(found.iter().map(|d| d.id));
                tracing::info!(camera = %name, frame = %frame.origin, ids = ?found.iter().map(|d| d.id).collect::<Vec<_>>(), "only other tag ids: frame dropped");
            }
            return Ok(());
        };
        match tag_pose(k, &det.corners, setup.tag.size) {
            Some(fit) if fit.rms_px <= settings.max_frame_rms_px => self.fits.push(FrameFit {
                corners: det.corners.map(|c| Point2::new(c[0], c[1])),
                world_from_image: setup.world_from_tag() * fit.camera_from_tag.inverse(),
                rms_px: fit.rms_px,
            }),
            other => {
                let rms = other.map_or(f64::INFINITY, |f| f.rms_px);
                self.best_rejected = Some(self.best_rejected.map_or(rms, |b| b.min(rms)));
                self.counts.large_error += 1;
                tracing::info!(camera = %name, frame = %frame.origin, rms_px = rms, "large reprojection error: frame dropped");
            }
        }
        Ok(())
    }

    /// The frames' origins, shortened for an error message.
    fn origin(&self) -> String {
        let mut names = self.origins.clone();
        if self.counts.total > names.len() {
            names.push("...".into());
        }
        names.join(", ")
    }
}

fn calibrate_camera(
    setup: &TagSetup,
    setup_origin: &str,
    input: &CameraInput,
    detector: &mut Detector,
    settings: &CalibrationSettings,
) -> Result<CameraCalibration, CalibError> {
    if input.frames.is_empty() {
        return Err(no_frames(&input.name));
    }
    let camera = CameraModel {
        name: &input.name,
        k: &input.intrinsics,
        k_origin: &input.intrinsics_origin,
    };
    let mut tally = Tally::default();
    for frame in &input.frames {
        tally.add(&camera, frame, setup, detector, settings)?;
    }
    finish_camera(setup, setup_origin, &camera, tally, settings)
}

fn no_frames(camera: &str) -> CalibError {
    CalibError::NoFrames {
        camera: camera.into(),
        detail: "no --image given and no message on its image topic".into(),
    }
}

/// The camera's pose from its frames' fits: the consensus of the kept frames, averaged.
fn finish_camera(
    setup: &TagSetup,
    setup_origin: &str,
    camera: &CameraModel<'_>,
    tally: Tally,
    settings: &CalibrationSettings,
) -> Result<CameraCalibration, CalibError> {
    let name = camera.name.to_owned();
    let origin = tally.origin();
    let Tally {
        mut counts,
        mut other_ids,
        fits,
        best_rejected,
        ..
    } = tally;
    let best_rejected = best_rejected.unwrap_or(f64::INFINITY);
    let k = camera.k;
    let size = setup.tag.size;
    let world_from_tag = setup.world_from_tag();
    if fits.is_empty() {
        if counts.large_error > 0 {
            return Err(CalibError::AllFramesDropped {
                camera: name.clone(),
                id: setup.tag.id,
                frames: counts.large_error,
                best_px: best_rejected,
                limit_px: settings.max_frame_rms_px,
            });
        }
        if counts.wrong_id > 0 {
            other_ids.sort_unstable();
            other_ids.dedup();
            return Err(CalibError::WrongTagId {
                camera: name.clone(),
                family: setup.tag.family.clone(),
                expected: setup.tag.id,
                found: other_ids,
                origin,
                setup: setup_origin.into(),
            });
        }
        return Err(CalibError::TagNotFound {
            camera: name.clone(),
            family: setup.tag.family.clone(),
            frames: counts.total,
            origin,
        });
    }
    // Frames far from the others (a flipped planar pose, a bumped camera, a bad lens model)
    // are dropped: the reference is the frame with the most others within the limits (a mean
    // would be dragged by the outliers it should reject), and the mean is taken over the frames
    // within the limits of it.
    let close = |a: &FrameFit, b: &FrameFit| {
        (a.world_from_image.translation.vector - b.world_from_image.translation.vector).norm()
            <= settings.max_frame_offset_m
            && a.world_from_image
                .rotation
                .angle_to(&b.world_from_image.rotation)
                .to_degrees()
                <= settings.max_frame_angle_deg
    };
    let reference = (0..fits.len())
        .max_by_key(|&i| {
            let near = fits.iter().filter(|f| close(&fits[i], f)).count();
            // Ties: the frame that fits its own corners best.
            (near, std::cmp::Reverse((fits[i].rms_px * 1e6) as u64))
        })
        .expect("non-empty");
    let kept: Vec<&FrameFit> = fits.iter().filter(|f| close(&fits[reference], f)).collect();
    counts.inconsistent = fits.len() - kept.len();
    counts.used = kept.len();
    let world_from_image =
        mean_pose(&kept.iter().map(|f| f.world_from_image).collect::<Vec<_>>()).expect("non-empty");
    // The RMS the file records: the averaged pose against every kept frame's corners.
    let camera_from_tag = world_from_image.inverse() * world_from_tag;
    let object = tag_corners(size);
    let mut sum = 0.0;
    for f in &kept {
        let r = reprojection_rms(k, &camera_from_tag, &object, &f.corners);
        sum += r * r;
    }
    let rms_px = (sum / kept.len() as f64).sqrt();
    let depth_to_image = to_pose(&setup.cameras[&name].depth_to_image);
    Ok(CameraCalibration {
        name: name.clone(),
        world_from_depth: world_from_image * depth_to_image,
        world_from_image,
        rms_px,
        frame_rms_px: kept.iter().map(|f| f.rms_px).collect(),
        counts,
    })
}

/// The extrinsics file text: a comment saying how it was made, then the YAML `Extrinsics::load`
/// reads.
pub fn extrinsics_text(cal: &Calibration, command: &str) -> Result<String, serde_yaml::Error> {
    let mut text = String::from(
        "# AprilTag calibration: each camera's depth optical frame in the world frame.\n\
         # Written by `dagdiff calibrate`; read by the node and by `dagdiff plan/fuse`.\n\
         # translation: metres; rotation: [qx, qy, qz, qw]; reprojection_rms_px: the tag corners'\n\
         # reprojection RMS of the averaged pose over the frames used, pixels.\n",
    );
    text.push_str(&format!("# command: {command}\n"));
    for c in &cal.cameras {
        let n = &c.counts;
        text.push_str(&format!(
            "# {}: {} of {} frames used (dropped: {} no tag, {} wrong id, {} large error, {} inconsistent)\n",
            c.name, n.used, n.total, n.no_tag, n.wrong_id, n.large_error, n.inconsistent
        ));
    }
    text.push_str(&serde_yaml::to_string(&cal.extrinsics)?);
    Ok(text)
}

/// Writes the extrinsics file (creating its folder).
pub fn write_extrinsics(cal: &Calibration, path: &Path, command: &str) -> Result<(), CalibError> {
    let write_err = |detail: String| CalibError::Write {
        path: path.into(),
        detail,
    };
    let text = extrinsics_text(cal, command).map_err(|e| write_err(e.to_string()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| write_err(e.to_string()))?;
    }
    std::fs::write(path, text).map_err(|e| write_err(e.to_string()))
}

/// The inputs of every camera of `setup` from a rosbag2 bag: each camera's image topic gives
/// its frames, its camera-info topic its intrinsics (the last message). This keeps every grey
/// frame in memory; [`calibrate_bag`] calibrates from a bag of any length without.
pub fn inputs_from_bag(bag_path: &Path, setup: &TagSetup) -> Result<Vec<CameraInput>, CalibError> {
    let bag = Bag::open(bag_path)?;
    let cameras = bag_topics(&bag, setup)?;
    let intrinsics = bag_intrinsics(&bag, &cameras)?;
    let mut frames: Vec<Vec<Frame>> = vec![Vec::new(); cameras.len()];
    for_each_bag_frame(&bag, &cameras, |c, frame| {
        frames[c].push(frame);
        Ok(())
    })?;
    Ok(cameras
        .into_iter()
        .zip(intrinsics)
        .zip(frames)
        .map(|((cam, (intrinsics, intrinsics_origin)), frames)| CameraInput {
            name: cam.name,
            intrinsics,
            intrinsics_origin,
            frames,
        })
        .collect())
}

/// [`calibrate`] on every camera of `setup` from a rosbag2 bag, read a message at a time: each
/// frame is judged as it is read and only its tag's corners and pose are kept, so memory does
/// not grow with the bag's length. Two passes: the cameras' intrinsics (the last camera-info
/// message of each), then the frames.
pub fn calibrate_bag(
    setup: &TagSetup,
    setup_origin: &str,
    bag_path: &Path,
    settings: &CalibrationSettings,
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

/// Each camera's intrinsics from the last message on its camera-info topic, with where they
/// came from (one pass over the bag, keeping one message per camera).
fn bag_intrinsics(bag: &Bag, cameras: &[BagCamera]) -> Result<Vec<(Intrinsics, String)>, CalibError> {
    let mut last: Vec<Option<Vec<u8>>> = vec![None; cameras.len()];
    for m in bag.messages()? {
        let m = m?;
        if let Some(c) = cameras.iter().position(|cam| cam.info_index == m.topic) {
            last[c] = Some(m.payload);
        }
    }
    let shown = bag.path.display();
    cameras
        .iter()
        .zip(last)
        .map(|(cam, payload)| {
            let origin = format!("{shown} {}", cam.info_topic);
            let payload = payload.ok_or_else(|| CalibError::MissingIntrinsics {
                camera: cam.name.clone(),
                detail: format!("{origin}: no message"),
            })?;
            let info: CameraInfo = cdr::decode(&payload).map_err(|e| CalibError::Decode {
                origin: origin.clone(),
                detail: e.to_string(),
            })?;
            Ok((Intrinsics::from_camera_info(&info, &origin)?, origin))
        })
        .collect()
}

/// Calls `f` with (camera index, frame) for each message on a camera's image topic, in bag
/// order, one decoded frame at a time.
fn for_each_bag_frame(
    bag: &Bag,
    cameras: &[BagCamera],
    mut f: impl FnMut(usize, Frame) -> Result<(), CalibError>,
) -> Result<(), CalibError> {
    let shown = bag.path.display();
    for m in bag.messages()? {
        let m = m?;
        let Some(c) = cameras.iter().position(|cam| cam.image_index == m.topic) else {
            continue;
        };
        let origin = format!("{shown} {} at {} ns", cameras[c].image_topic, m.timestamp);
        let msg: Image = cdr::decode(&m.payload).map_err(|e| CalibError::Decode {
            origin: origin.clone(),
            detail: e.to_string(),
        })?;
        let image = GrayImage::from_msg(&msg, &origin)?;
        f(c, Frame { origin, image })?;
    }
    Ok(())
}

/// A camera's topics in a bag.
struct BagCamera {
    name: String,
    info_topic: String,
    info_index: usize,
    image_topic: String,
    image_index: usize,
}

/// Each camera of `setup` with its topics' indexes in `bag`; a missing topic names the setup
/// field that chose it.
fn bag_topics(bag: &Bag, setup: &TagSetup) -> Result<Vec<BagCamera>, CalibError> {
    let shown = bag.path.display();
    let topic_list = || bag.topics.iter().map(|t| t.name.clone()).collect::<Vec<_>>();
    let mut cameras = Vec::new();
    for name in setup.cameras.keys() {
        let (image_topic, info_topic) = setup.topics(name).expect("camera of the setup");
        let Some(info_index) = bag.topic(&info_topic) else {
            return Err(CalibError::MissingIntrinsics {
                camera: name.clone(),
                detail: format!(
                    "{shown} has no topic {info_topic} (cameras.{name}.camera_info_topic); its topics: {:?}",
                    topic_list()
                ),
            });
        };
        let Some(image_index) = bag.topic(&image_topic) else {
            return Err(CalibError::NoFrames {
                camera: name.clone(),
                detail: format!(
                    "{shown} has no topic {image_topic} (cameras.{name}.image_topic); its topics: {:?}",
                    topic_list()
                ),
            });
        };
        cameras.push(BagCamera {
            name: name.clone(),
            info_topic,
            info_index,
            image_topic,
            image_index,
        });
    }
    Ok(cameras)
}

/// The inputs from image files and camera_info YAML files. Each `(camera, path)` names its
/// camera, or leaves it to be found: a camera_info file by its `camera_name`, and either kind
/// of file when the tag-pose file has a single camera.
pub fn inputs_from_files(
    setup: &TagSetup,
    images: &[(Option<String>, PathBuf)],
    infos: &[(Option<String>, PathBuf)],
) -> Result<Vec<CameraInput>, CalibError> {
    let single = (setup.cameras.len() == 1)
        .then(|| setup.cameras.keys().next().cloned())
        .flatten();
    let known = || setup.cameras.keys().cloned().collect::<Vec<_>>().join(", ");
    let unknown = |camera: &str, path: &Path, what: &str| CalibError::MissingIntrinsics {
        camera: camera.into(),
        detail: format!(
            "{}: {what} names camera {camera:?}, which is not in the tag-pose file (cameras: {})",
            path.display(),
            known()
        ),
    };
    let mut intrinsics: BTreeMap<String, (Intrinsics, String)> = BTreeMap::new();
    for (camera, path) in infos {
        let (k, camera_name) = Intrinsics::load_yaml(path)?;
        let name = match (camera, &camera_name, &single) {
            (Some(c), _, _) => c.clone(),
            (None, Some(c), _) if setup.cameras.contains_key(c) => c.clone(),
            (None, _, Some(s)) => s.clone(),
            (None, Some(c), None) => return Err(unknown(c, path, "its camera_name")),
            (None, None, None) => {
                return Err(CalibError::MissingIntrinsics {
                    camera: "?".into(),
                    detail: format!(
                        "{}: no camera_name and several cameras ({}): write --camera-info CAMERA={}",
                        path.display(),
                        known(),
                        path.display()
                    ),
                })
            }
        };
        if !setup.cameras.contains_key(&name) {
            return Err(unknown(&name, path, "--camera-info"));
        }
        intrinsics.insert(name, (k, path.display().to_string()));
    }
    let mut frames: BTreeMap<String, Vec<Frame>> = BTreeMap::new();
    for (camera, path) in images {
        let name = match (camera, &single) {
            (Some(c), _) => c.clone(),
            (None, Some(s)) => s.clone(),
            (None, None) => {
                return Err(CalibError::NoFrames {
                    camera: "?".into(),
                    detail: format!(
                        "{}: several cameras ({}): write --image CAMERA={}",
                        path.display(),
                        known(),
                        path.display()
                    ),
                })
            }
        };
        if !setup.cameras.contains_key(&name) {
            return Err(unknown(&name, path, "--image"));
        }
        frames.entry(name).or_default().push(Frame {
            origin: path.display().to_string(),
            image: GrayImage::read_png(path)?,
        });
    }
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

/// Now as RFC 3339 UTC, seconds precision (civil date from days since the epoch, Hinnant's
/// algorithm), so that no date crate is needed for one timestamp.
pub fn rfc3339_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    rfc3339(secs)
}

/// Seconds since the epoch as RFC 3339 UTC.
pub fn rfc3339(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_rfc3339() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_796_731_199), "2026-12-08T11:59:59Z");
    }
}
