//! `dagdiff fuse`: the camera clouds fused into one world-frame object cloud.

use anyhow::Result;
use dagdiff::cell::Extrinsics;
use dagdiff::cloud::fusion::{fuse_camera_files, FusionSetup, IcpReport};
use dagdiff::config::Config;

use crate::FuseArgs;

/// Fuses the clouds, prints each camera's ICP correction and the object's size, and writes the
/// cloud when `--out` names a file.
pub(crate) fn run(args: FuseArgs) -> Result<()> {
    let cfg = Config::load(&args.config)?;
    let ext = Extrinsics::load(&args.extrinsics)?;
    let fused = fuse_camera_files(&args.clouds, &ext, &FusionSetup::from_config(&cfg))?;
    for r in &fused.icp {
        println!("{}", icp_line(r));
    }
    println!("{} object points", fused.cloud.len());
    if let Some(out) = args.out {
        dagdiff::cloud::io::write_ply(&out, &fused.cloud.points, Some(&fused.cloud.normals), true)?;
    }
    Ok(())
}

/// One camera's ICP correction, how well it fits, and whether it was applied.
fn icp_line(r: &IcpReport) -> String {
    let (t, q) = (
        r.result.correction.translation.vector,
        r.result.correction.rotation,
    );
    format!(
        "{}: ICP correction t [{:.4}, {:.4}, {:.4}] m, rotation {:.3} deg, fitness {:.3}, rmse {:.4} m, \
         moves the points {:.1} mm, cost {:.4} with the extrinsics -> {:.4}, {}",
        r.frame_id,
        t.x,
        t.y,
        t.z,
        q.angle().to_degrees(),
        r.result.fitness,
        r.result.rmse,
        r.result.moved * 1e3,
        r.result.extrinsics_cost,
        r.result.cost,
        r.rejection()
            .map_or("applied".to_string(), |e| format!("not applied: {e}"))
    )
}
