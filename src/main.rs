//! The `dagdiff` command line: plan grasp pairs offline, check configuration, write test objects.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use dagdiff::calib::Extrinsics;
use dagdiff::cloud::io::read_cloud;
use dagdiff::cloud::prepare::prepare_object_cloud;
use dagdiff::config::Config;
use dagdiff::plan::Planner;

/// Dual-arm grasp-pair planning (DAGDiff) for an xArm7 + Lite 6 cell.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a configuration file and the extrinsics file it names; prints "ok" or the bad key.
    CheckConfig {
        /// Configuration file.
        #[arg(long, default_value = "config/dagdiff.yaml")]
        config: PathBuf,
    },
    /// Plan ranked grasp pairs on an object cloud and print them.
    Plan {
        /// Cloud file (.ply, .pcd or .npy); repeat to merge several clouds in one frame.
        #[arg(long, required = true)]
        cloud: Vec<PathBuf>,
        /// Configuration file.
        #[arg(long, default_value = "config/dagdiff.yaml")]
        config: PathBuf,
        /// Sampler producing the candidates.
        #[arg(long, value_enum, default_value_t = PlannerArg::Analytic)]
        planner: PlannerArg,
        /// Pairs to print (overrides planner.top_k).
        #[arg(long)]
        top_k: Option<usize>,
        /// Seed (overrides planner.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Frame the clouds are in; the world frame by default. Reachability and the workspace
        /// crop only apply to clouds in the world frame.
        #[arg(long)]
        frame: Option<String>,
        /// Skip reachability (IK) even for world-frame clouds.
        #[arg(long)]
        no_reach: bool,
        /// Print one JSON object mirroring dagdiff_msgs/DualGraspArray instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write the bundled parametric test objects: a mesh (.obj) and a sampled cloud (.ply) each.
    Objects {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Points sampled per object cloud.
        #[arg(long, default_value_t = 20_000)]
        points: usize,
        /// Sampling seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum PlannerArg {
    /// Antipodal grasps, every pair tested (the DG16M way).
    Analytic,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,k=warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::CheckConfig { config } => {
            let cfg = Config::load(&config)?;
            Extrinsics::load(&cfg.resolve(&cfg.extrinsics))?;
            println!("ok");
            Ok(())
        }
        Command::Plan {
            cloud,
            config,
            planner: PlannerArg::Analytic,
            top_k,
            seed,
            frame,
            no_reach,
            json,
        } => {
            let mut cfg = Config::load(&config)?;
            if let Some(k) = top_k {
                if k == 0 {
                    bail!("--top-k: expected at least 1");
                }
                cfg.planner.top_k = k;
            }
            if let Some(s) = seed {
                cfg.planner.seed = s;
            }
            let frame = frame.unwrap_or_else(|| cfg.world_frame.clone());
            let in_world = frame == cfg.world_frame;
            let object = load_object(&cloud, &frame, &cfg, in_world)?;
            let planner = Planner::new(cfg, in_world && !no_reach)?;
            let report = planner.plan(&object);
            if json {
                println!("{}", serde_json::to_string_pretty(&report.to_json())?);
            } else {
                print!("{}", report.to_text());
            }
            Ok(())
        }
        Command::Objects { out, points, seed } => {
            std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
            for (name, mesh) in dagdiff::objects::test_objects() {
                let obj = out.join(format!("{name}.obj"));
                dagdiff::objects::write_obj(&mesh, &obj)?;
                let cloud = dagdiff::objects::sample_surface(&mesh, points, seed);
                let ply = out.join(format!("{name}.ply"));
                dagdiff::cloud::io::write_ply(&ply, &cloud.points, Some(&cloud.normals), true)?;
                println!(
                    "{name}: {} and {} ({} points)",
                    obj.display(),
                    ply.display(),
                    cloud.len()
                );
            }
            Ok(())
        }
    }
}

/// Reads and merges the clouds, then prepares them for planning.
fn load_object(
    files: &[PathBuf],
    frame: &str,
    cfg: &Config,
    crop: bool,
) -> Result<dagdiff::cloud::ObjectCloud> {
    let mut points = Vec::new();
    let mut normals = Some(Vec::new());
    for f in files {
        let raw = read_cloud(f)?;
        if raw.points.is_empty() {
            bail!("{}: no valid points", f.display());
        }
        match (&mut normals, raw.normals) {
            (Some(all), Some(n)) => all.extend(n),
            _ => normals = None,
        }
        points.extend(raw.points);
    }
    let ws = crop.then_some(&cfg.workspace);
    let object = prepare_object_cloud(&points, normals.as_deref(), frame, &cfg.cloud, ws);
    if object.is_empty() {
        bail!(
            "{}: no points left after cropping to the workspace and filtering",
            display_all(files)
        );
    }
    tracing::info!(points = object.len(), "object cloud ready");
    Ok(object)
}

fn display_all(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|f: &PathBuf| Path::display(f).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
