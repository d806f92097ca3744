//! `dagdiff capture`: the two simulated D455 captures of a mesh, and the extrinsics to fuse them.

use anyhow::Result;
use dagdiff::cell::Extrinsics;
use dagdiff::sim::capture::{write_camera_captures, CaptureParams, ExtrinsicsError};

use crate::CaptureArgs;

/// Writes each camera's cloud and the (perturbed) extrinsics file, printing each path.
pub(crate) fn run(args: CaptureArgs) -> Result<()> {
    let mesh = dagdiff::objects::load_mesh(&args.mesh, 1.0, &dagdiff::geometry::Pose::identity())?;
    let ext = Extrinsics::load(&args.extrinsics)?;
    let error = ExtrinsicsError {
        translation: args.extrinsics_error_mm * 1e-3,
        rotation: args.extrinsics_error_deg.to_radians(),
    };
    let cfg = CaptureParams {
        decimation: args.decimation,
        ..Default::default()
    };
    let written = write_camera_captures(&mesh, &ext, &args.out, &cfg, args.seed, &error)?;
    for (f, n) in written.clouds.iter().zip(&written.point_counts) {
        println!("{} ({n} points)", f.display());
    }
    println!("{}", written.extrinsics.display());
    Ok(())
}
