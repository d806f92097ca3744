//! `dagdiff calibrate`: each camera's pose from AprilTag frames, from a bag or from image and
//! camera-info files, written as the node's extrinsics file.

use std::path::PathBuf;

use anyhow::{bail, Result};
use dagdiff::calib::calibrate::{
    calibrate, calibrate_bag, inputs_from_files, write_extrinsics, CalibrationParams, CameraCalibration,
    TagOverrides,
};
use dagdiff::calib::setup::TagSetup;
use dagdiff::calib::CameraExtrinsics;

use crate::CalibrateArgs;

/// Calibrates every camera, prints each one's result, writes the extrinsics file and prints
/// the static transforms it amounts to.
pub(crate) fn run(args: CalibrateArgs) -> Result<()> {
    let setup = tag_setup(&args)?;
    let settings = settings(&args)?;
    let shown = args.out.display().to_string();
    let setup_origin = args.tag_pose.display().to_string();
    let cal = match &args.bag {
        // A bag is read a message at a time, frames judged as they come.
        Some(bag) => calibrate_bag(&setup, &setup_origin, bag, &settings, &shown)?,
        None => {
            if args.images.is_empty() {
                bail!("calibrate: give --bag BAG, or --image [CAMERA=]FILE with --camera-info [CAMERA=]FILE");
            }
            let inputs = inputs_from_files(
                &setup,
                &named_paths(&args.images),
                &named_paths(&args.camera_infos),
            )?;
            calibrate(&setup, &setup_origin, &inputs, &settings, &shown)?
        }
    };
    for c in &cal.cameras {
        println!("{}", camera_line(c, &cal.extrinsics.cameras[&c.name]));
    }
    let command: Vec<String> = std::env::args().collect();
    write_extrinsics(&cal, &args.out, &command.join(" "))?;
    println!("wrote {shown}");
    // What `dagdiff node` publishes on /tf_static, for a cell run without it.
    for line in dagdiff::ros::tf::static_transform_commands(&cal.extrinsics) {
        println!("{line}");
    }
    Ok(())
}

/// The tag-pose file with the command line's tag overrides applied.
fn tag_setup(args: &CalibrateArgs) -> Result<TagSetup> {
    let mut setup = TagSetup::load(&args.tag_pose)?;
    TagOverrides {
        family: args.family.clone(),
        id: args.tag_id,
        size: args.tag_size,
    }
    .apply(&mut setup)?;
    Ok(setup)
}

/// The pass thresholds the command line sets, checked.
fn settings(args: &CalibrateArgs) -> Result<CalibrationParams> {
    let (max_rms, max_frame_rms) = (args.max_rms, args.max_frame_rms);
    for (flag, v) in [("--max-rms", max_rms), ("--max-frame-rms", max_frame_rms)] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{flag}: expected a number of pixels > 0, got {v}");
        }
    }
    Ok(CalibrationParams {
        max_rms_px: max_rms,
        max_frame_rms_px: max_frame_rms,
        ..CalibrationParams::default()
    })
}

/// One camera's frames used and dropped, its reprojection error and its pose as written.
fn camera_line(c: &CameraCalibration, e: &CameraExtrinsics) -> String {
    let n = &c.counts;
    format!(
        "{}: {} of {} frames used (dropped: {} no tag, {} wrong id, {} large error, {} inconsistent); \
         reprojection RMS {:.3} px; {} at [{:.4}, {:.4}, {:.4}] m, rotation [{:.6}, {:.6}, {:.6}, {:.6}]",
        c.name,
        n.used,
        n.total,
        n.no_tag,
        n.wrong_id,
        n.large_error,
        n.inconsistent,
        c.rms_px,
        e.frame_id,
        e.translation[0],
        e.translation[1],
        e.translation[2],
        e.rotation[0],
        e.rotation[1],
        e.rotation[2],
        e.rotation[3]
    )
}

/// `CAMERA=FILE` or `FILE` arguments as (camera, path).
fn named_paths(args: &[String]) -> Vec<(Option<String>, PathBuf)> {
    args.iter()
        .map(|a| match a.split_once('=') {
            Some((camera, file)) if !camera.is_empty() && !camera.contains('/') => {
                (Some(camera.to_string()), PathBuf::from(file))
            }
            _ => (None, PathBuf::from(a)),
        })
        .collect()
}
