//! One camera's pose from its frames: each frame is judged as it comes (tag found, right id,
//! fit within `max_frame_rms_px`), then the consistent frames' poses are averaged and the
//! average's reprojection RMS over all of them is what the file records.

use nalgebra::Point2;

use super::{CalibError, CalibrationParams, CameraCalibration, CameraInput, Frame, FrameCounts};
use crate::calib::apriltag::Detector;
use crate::calib::average::mean_pose;
use crate::calib::camera::Intrinsics;
use crate::calib::pnp::{reprojection_rms, tag_corners, tag_pose};
use crate::calib::setup::{to_pose, TagSetup};
use crate::geometry::Pose;

/// A kept frame: its corners and its own fit.
struct FrameFit {
    corners: [Point2<f64>; 4],
    world_from_image: Pose,
    rms_px: f64,
}

/// What one camera's frames gave so far, looked at one at a time: counts, the fits of the
/// frames kept and what the error messages need, no images.
#[derive(Default)]
pub(super) struct Tally {
    pub(super) counts: FrameCounts,
    other_ids: Vec<u32>,
    fits: Vec<FrameFit>,
    best_rejected: Option<f64>,
    /// The first frames' origins.
    origins: Vec<String>,
}

/// A camera as its frames are judged: its name and intrinsics, with where they came from.
pub(super) struct CameraModel<'a> {
    pub(super) name: &'a str,
    pub(super) k: &'a Intrinsics,
    pub(super) k_origin: &'a str,
}

impl Tally {
    /// Detects the tag in `frame` and fits its pose, or counts why the frame is dropped.
    pub(super) fn add(
        &mut self,
        camera: &CameraModel<'_>,
        frame: &Frame,
        setup: &TagSetup,
        detector: &mut Detector,
        settings: &CalibrationParams,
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

    /// Why no frame was kept: every fit too poor, only other tag ids, or no tag at all.
    fn failure(
        self,
        camera: &str,
        setup: &TagSetup,
        setup_origin: &str,
        settings: &CalibrationParams,
    ) -> CalibError {
        let origin = self.origin();
        let Tally {
            counts,
            mut other_ids,
            best_rejected,
            ..
        } = self;
        if counts.large_error > 0 {
            return CalibError::AllFramesDropped {
                camera: camera.to_owned(),
                id: setup.tag.id,
                frames: counts.large_error,
                best_px: best_rejected.unwrap_or(f64::INFINITY),
                limit_px: settings.max_frame_rms_px,
            };
        }
        if counts.wrong_id > 0 {
            other_ids.sort_unstable();
            other_ids.dedup();
            return CalibError::WrongTagId {
                camera: camera.to_owned(),
                family: setup.tag.family.clone(),
                expected: setup.tag.id,
                found: other_ids,
                origin,
                setup: setup_origin.into(),
            };
        }
        CalibError::TagNotFound {
            camera: camera.to_owned(),
            family: setup.tag.family.clone(),
            frames: counts.total,
            origin,
        }
    }
}

/// Judges every frame of `input`, then averages the camera's pose from those kept.
pub(super) fn calibrate_camera(
    setup: &TagSetup,
    setup_origin: &str,
    input: &CameraInput,
    detector: &mut Detector,
    settings: &CalibrationParams,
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

/// The error for a camera that got no frame at all.
pub(super) fn no_frames(camera: &str) -> CalibError {
    CalibError::NoFrames {
        camera: camera.into(),
        detail: "no --image given and no message on its image topic".into(),
    }
}

/// The camera's pose from its frames' fits: the consensus of the kept frames, averaged.
pub(super) fn finish_camera(
    setup: &TagSetup,
    setup_origin: &str,
    camera: &CameraModel<'_>,
    tally: Tally,
    settings: &CalibrationParams,
) -> Result<CameraCalibration, CalibError> {
    if tally.fits.is_empty() {
        return Err(tally.failure(camera.name, setup, setup_origin, settings));
    }
    let Tally { mut counts, fits, .. } = tally;
    let kept = consistent_fits(&fits, settings);
    counts.inconsistent = fits.len() - kept.len();
    counts.used = kept.len();
    let world_from_image =
        mean_pose(&kept.iter().map(|f| f.world_from_image).collect::<Vec<_>>()).expect("non-empty");
    let rms_px = averaged_rms(camera.k, setup, &world_from_image, &kept);
    let depth_to_image = to_pose(&setup.cameras[camera.name].depth_to_image);
    Ok(CameraCalibration {
        name: camera.name.to_owned(),
        world_from_depth: world_from_image * depth_to_image,
        world_from_image,
        rms_px,
        frame_rms_px: kept.iter().map(|f| f.rms_px).collect(),
        counts,
    })
}

/// The frames that agree with the consensus.
///
/// Frames far from the others (a flipped planar pose, a bumped camera, a bad lens model) are
/// dropped: the reference is the frame with the most others within the limits (a mean would be
/// dragged by the outliers it should reject), and the mean is taken over the frames within the
/// limits of it.
fn consistent_fits<'f>(fits: &'f [FrameFit], settings: &CalibrationParams) -> Vec<&'f FrameFit> {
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
    fits.iter().filter(|f| close(&fits[reference], f)).collect()
}

/// The RMS the file records: the averaged pose against every kept frame's corners.
fn averaged_rms(k: &Intrinsics, setup: &TagSetup, world_from_image: &Pose, kept: &[&FrameFit]) -> f64 {
    let camera_from_tag = world_from_image.inverse() * setup.world_from_tag();
    let object = tag_corners(setup.tag.size);
    let mut sum = 0.0;
    for f in kept {
        let r = reprojection_rms(k, &camera_from_tag, &object, &f.corners);
        sum += r * r;
    }
    (sum / kept.len() as f64).sqrt()
}
