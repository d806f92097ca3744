//! `dagdiff plan`: ranked grasp pairs on object clouds read from files, printed as a table or
//! as JSON.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use dagdiff::cell::Extrinsics;
use dagdiff::cloud::fusion::{fuse_camera_files, FusionResult, FusionSetup};
use dagdiff::cloud::io::read_cloud;
use dagdiff::cloud::prepare::prepare_object_cloud;
use dagdiff::cloud::ObjectCloud;
use dagdiff::config::Config;
use dagdiff::plan::Planner;

use crate::{PlanArgs, PlannerArg};

/// The cloud to plan on, as the command line gave it.
enum Observed {
    /// Camera captures fused with `--extrinsics`: partial views, whose fusion carries what the
    /// cameras saw as free.
    Fused(Box<FusionResult>),
    /// Cloud files merged as they are, in `--frame`.
    Files { object: ObjectCloud, in_world: bool },
}

impl Observed {
    /// Whether the cloud is in the world frame, where reachability and the workspace apply.
    fn in_world(&self) -> bool {
        match self {
            Observed::Fused(_) => true,
            Observed::Files { in_world, .. } => *in_world,
        }
    }
}

/// Plans on the clouds and prints the report.
pub(crate) fn run(args: PlanArgs) -> Result<()> {
    let cfg = configure(&args)?;
    let observed = observe(&args, &cfg)?;
    let with_reach = observed.in_world() && !args.no_reach;
    let planner = build_planner(args.planner, cfg, with_reach, &args.config)?;
    let report = match &observed {
        Observed::Fused(f) => {
            planner.plan_observed(&f.cloud, f.free_space.as_ref(), planner.default_sampler())
        }
        Observed::Files { object, .. } => planner.plan(object),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report.to_json())?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

/// The configuration with the command line's overrides (mass, model, top-k, seed) applied.
fn configure(args: &PlanArgs) -> Result<Config> {
    let mut cfg = Config::load(&args.config)?;
    if let Some(m) = args.mass {
        if !(m.is_finite() && m > 0.0) {
            bail!("--mass: expected a mass in kg above 0, got {m}");
        }
        cfg.verification.object_mass = m;
    }
    if let Some(dir) = &args.model {
        // Relative to where the command runs, not to the configuration's folder.
        cfg.planner.diffusion.model = Some(std::path::absolute(dir)?);
    }
    if let Some(k) = args.top_k {
        if k == 0 {
            bail!("--top-k: expected at least 1");
        }
        cfg.planner.top_k = k;
    }
    if let Some(s) = args.seed {
        cfg.planner.seed = s;
    }
    Ok(cfg)
}

/// The object cloud: the captures fused by the extrinsics when `--extrinsics` names them, else
/// the files merged in their frame.
fn observe(args: &PlanArgs, cfg: &Config) -> Result<Observed> {
    Ok(match &args.extrinsics {
        Some(file) => {
            let ext = Extrinsics::load(file)?;
            Observed::Fused(Box::new(fuse_camera_files(
                &args.cloud,
                &ext,
                &FusionSetup::from_config(cfg),
            )?))
        }
        None => {
            let frame = args.frame.clone().unwrap_or_else(|| cfg.world_frame.clone());
            let in_world = frame == cfg.world_frame;
            let object = load_object(&args.cloud, &frame, cfg, in_world)?;
            Observed::Files { object, in_world }
        }
    })
}

/// The planner `--planner` asks for; diffusion only with a model configured.
fn build_planner(choice: PlannerArg, cfg: Config, with_reach: bool, config: &Path) -> Result<Planner> {
    Ok(match choice {
        PlannerArg::Analytic => Planner::new(cfg, with_reach)?,
        PlannerArg::Auto | PlannerArg::Diffusion => {
            if matches!(choice, PlannerArg::Diffusion) && cfg.planner.diffusion.model.is_none() {
                bail!(
                    "--planner diffusion: planner.diffusion.model is null in {} (give --model DIR)",
                    config.display()
                );
            }
            Planner::from_config(cfg, with_reach)?
        }
    })
}

/// Reads and merges the clouds, then prepares them for planning.
fn load_object(files: &[PathBuf], frame: &str, cfg: &Config, crop: bool) -> Result<ObjectCloud> {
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
    // Under the binary's name rather than this module's path: the line reads `dagdiff: ...`.
    tracing::info!(target: "dagdiff", points = object.len(), "object cloud ready");
    Ok(object)
}

fn display_all(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|f: &PathBuf| Path::display(f).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
