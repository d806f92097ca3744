use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "dagdiff", about = "Dual-arm grasp-pair planner (DAGDiff)")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Fuse camera clouds (each in its optical frame, camera1's first) into one object cloud.
    Fuse {
        /// One cloud file per camera of the configuration, in its order.
        #[arg(long = "cloud", required = true)]
        clouds: Vec<PathBuf>,
        /// AprilTag extrinsics file.
        #[arg(long)]
        extrinsics: PathBuf,
        #[arg(long, default_value = "config/dagdiff.yaml")]
        config: PathBuf,
        /// Write the fused cloud (world frame, with normals) here as PLY.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt().with_writer(std::io::stderr).init();
    match Cli::parse().command {
        Some(Command::Fuse {
            clouds,
            extrinsics,
            config,
            out,
        }) => {
            let cfg = dagdiff::config::Config::load(&config)?;
            let ext = dagdiff::calib::Extrinsics::load(&extrinsics)?;
            let fused = dagdiff::cloud::fusion::fuse_camera_files(&clouds, &ext, &cfg)?;
            for r in &fused.icp {
                let (t, q) = (
                    r.result.correction.translation.vector,
                    r.result.correction.rotation,
                );
                println!(
                    "{}: ICP correction t [{:.4}, {:.4}, {:.4}] m, rotation {:.3} deg, fitness {:.3}, rmse {:.4} m, {}",
                    r.frame_id,
                    t.x,
                    t.y,
                    t.z,
                    q.angle().to_degrees(),
                    r.result.fitness,
                    r.result.rmse,
                    r.rejection().map_or("applied".to_string(), |e| format!("not applied: {e}"))
                );
            }
            println!("{} object points", fused.cloud.len());
            if let Some(out) = out {
                dagdiff::cloud::io::write_ply(&out, &fused.cloud.points, Some(&fused.cloud.normals), true)?;
            }
        }
        None => {}
    }
    Ok(())
}
