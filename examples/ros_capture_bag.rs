//! Write a two-camera rosbag2 bag (MCAP) of a bundled test object or a library object, as the
//! config's two cameras would record it: each camera's simulated D455 capture (the object on
//! the table, the floor beyond), in its optical frame, at a fixed rate.
//!
//! `cargo run --release --example ros_capture_bag -- --out out/tray_bag --object tray`
//! `cargo run --release --example ros_capture_bag -- --out out/stool_bag --object stool:11 \
//!     --extrinsics config/extrinsics-near.yaml`

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Parser;
use dagdiff::calib::Extrinsics;
use dagdiff::config::Config;
use dagdiff::ros::capture::{camera_captures, write_capture_bag, CaptureTiming};
use dagdiff::sim::capture::CaptureParams;

/// Two-camera capture bag of a test object.
#[derive(Parser)]
struct Args {
    /// Bag folder to create (must not exist).
    #[arg(long)]
    out: PathBuf,
    /// Object: a bundled test object (box, tray, bucket, cylinder or plank), or a library
    /// object as FAMILY:SEED (e.g. stool:11).
    #[arg(long, default_value = "tray")]
    object: String,
    /// Configuration (cameras, extrinsics).
    #[arg(long, default_value = "config/dagdiff.yaml")]
    config: PathBuf,
    /// Camera poses, instead of the configuration's extrinsics file.
    #[arg(long)]
    extrinsics: Option<PathBuf>,
    /// Frames per camera.
    #[arg(long, default_value_t = 15)]
    frames: usize,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 15.0)]
    rate: f64,
    /// Decimation of the 848 x 480 depth image (realsense's decimation filter): 2 gives
    /// 424 x 240, about 100 000 points a cloud.
    #[arg(long, default_value_t = 2)]
    decimation: u32,
    /// Noise and dropout seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cfg = Config::load(&args.config)?;
    let layout = args
        .extrinsics
        .clone()
        .unwrap_or_else(|| cfg.resolve(&cfg.extrinsics));
    let ext = Extrinsics::load(&layout)?;
    let mesh = match args.object.split_once(':') {
        Some((family, seed)) => {
            let seed: u64 = seed
                .parse()
                .with_context(|| format!("--object {}: expected FAMILY:SEED with a whole seed", args.object))?;
            dagdiff::objects::library::build(family, seed)?.mesh
        }
        None => dagdiff::objects::test_objects()
            .into_iter()
            .find(|(n, _)| *n == args.object)
            .map(|(_, m)| m)
            .with_context(|| {
                format!(
                    "--object {}: not a bundled test object (box, tray, bucket, cylinder, plank) nor FAMILY:SEED",
                    args.object
                )
            })?,
    };
    let shot = CaptureParams {
        decimation: args.decimation,
        ..CaptureParams::default()
    };
    let views = camera_captures(&mesh, &ext, &cfg.cameras, &shot, args.seed)?;
    let start = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)?
        .as_nanos() as u64;
    let timing = CaptureTiming {
        frames: args.frames,
        rate: args.rate,
        start,
        lag: 4_000_000,
    };
    let dir = write_capture_bag(&args.out, &views, &cfg.cameras, timing)?;
    println!("{}", dir.display());
    Ok(())
}
