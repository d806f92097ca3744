//! What the calibration writes: each camera's entry in the extrinsics file (rounded, stamped,
//! refused above `max_rms_px`), the file's text with how it was made, and the timestamp.

use std::collections::BTreeMap;
use std::path::Path;

use super::{CalibError, Calibration, CalibrationParams, CameraCalibration};
use crate::calib::setup::TagSetup;
use crate::cell::{CameraExtrinsics, Extrinsics, TagSpec};
use crate::geometry::quat_xyzw;

/// A camera's entry in the extrinsics file, if its RMS is within `settings.max_rms_px`.
pub(super) fn extrinsics_entry(
    setup: &TagSetup,
    cal: &CameraCalibration,
    settings: &CalibrationParams,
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

/// The calibration's result: the extrinsics file's content and each camera's details.
pub(super) fn calibration(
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
