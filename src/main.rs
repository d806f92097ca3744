//! The `dagdiff` command line: plan grasp pairs offline, fuse camera clouds, simulate captures,
//! calibrate the cameras, write objects, check configuration.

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
    /// Validate a configuration file and load every file it names (both arms' URDFs, the
    /// extrinsics, the diffusion model); prints "ok" or each problem with its key.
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
        /// Sampler producing the candidates: auto is diffusion when planner.diffusion.model names
        /// a model, else analytic.
        #[arg(long, value_enum, default_value_t = PlannerArg::Auto)]
        planner: PlannerArg,
        /// Pairs to print (overrides planner.top_k).
        #[arg(long)]
        top_k: Option<usize>,
        /// Mass of the object to lift, kg: every pair is verified for it, within each arm's
        /// payload and grip (overrides verification.object_mass).
        #[arg(long, value_name = "KG")]
        mass: Option<f64>,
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
        /// The --cloud files are camera captures, in the configuration's camera order, each in
        /// its optical frame: fuse them into one world-frame object cloud with this AprilTag
        /// extrinsics file first.
        #[arg(long)]
        extrinsics: Option<PathBuf>,
        /// Model folder for the diffusion sampler (overrides planner.diffusion.model), e.g.
        /// models/dagdiff-small.
        #[arg(long, value_name = "DIR")]
        model: Option<PathBuf>,
        /// Print one JSON object mirroring dagdiff_msgs/DualGraspArray instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Fuse camera clouds (each in its optical frame, camera1's first) into one object cloud.
    Fuse {
        /// One cloud file per camera of the configuration, in its order.
        #[arg(long = "cloud", required = true)]
        clouds: Vec<PathBuf>,
        /// AprilTag extrinsics file.
        #[arg(long)]
        extrinsics: PathBuf,
        /// Configuration file (workspace, cloud and fusion sections).
        #[arg(long, default_value = "config/dagdiff.yaml")]
        config: PathBuf,
        /// Write the fused cloud (world frame, with normals) here as PLY.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Simulate the two D455 captures of a mesh on the table: cam1.ply, cam2.ply (optical
    /// frames) and the extrinsics.yaml to fuse them with.
    Capture {
        /// Object mesh (.obj, .stl or .ply), metres, standing on z = 0 of the world frame.
        #[arg(long)]
        mesh: PathBuf,
        /// True camera poses.
        #[arg(long, default_value = "config/extrinsics.yaml")]
        extrinsics: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Noise and dropout seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Calibration error put on camera2 in the written extrinsics.yaml: translation, mm ...
        #[arg(long, default_value_t = 0.0)]
        extrinsics_error_mm: f64,
        /// ... and rotation, degrees.
        #[arg(long, default_value_t = 0.0)]
        extrinsics_error_deg: f64,
        /// Keep one pixel in this many along each axis of the 848 x 480 depth image, as
        /// realsense's decimation filter does (2: 424 x 240).
        #[arg(long, default_value_t = 1)]
        decimation: u32,
    },
    /// Write objects: a mesh (.obj) and a sampled cloud (.ply) each. Without --family, the five
    /// bundled test objects; with it, one object of the library (plus its parameters, .yaml).
    Objects {
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Library family (tray, bucket, saucepan, frying_pan, tote_box, monitor, stool, chair,
        /// table, drone_frame, ironing_board, bar, basin, crate, stock_pot, cooler_box,
        /// jerry_can, ladder, shelf_unit, shoe_rack, sawhorse, picture_frame, pipe_section,
        /// cable_reel).
        #[arg(long)]
        family: Option<String>,
        /// Points sampled per object cloud.
        #[arg(long, default_value_t = 20_000)]
        points: usize,
        /// Sampling seed; with --family also the object's parameters.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// AprilTag calibration: each camera's depth optical frame in the world, written as the
    /// extrinsics file the node reads.
    Calibrate {
        /// rosbag2 bag (MCAP or sqlite3) with each camera's sensor_msgs/Image and CameraInfo
        /// on the topics the tag-pose file names.
        #[arg(long, conflicts_with_all = ["images", "camera_infos"])]
        bag: Option<PathBuf>,
        /// A PNG frame, as CAMERA=FILE (just FILE with a single camera); repeat for more frames
        /// and cameras.
        #[arg(long = "image", value_name = "[CAMERA=]FILE")]
        images: Vec<String>,
        /// A camera_info YAML (ROS format), as CAMERA=FILE or FILE (then matched by its
        /// camera_name); one per camera.
        #[arg(long = "camera-info", value_name = "[CAMERA=]FILE")]
        camera_infos: Vec<String>,
        /// Tag-pose file: the tag, its world pose, each camera's frame id, topics and
        /// depth-to-image transform.
        #[arg(long, default_value = "config/tag_pose.yaml")]
        tag_pose: PathBuf,
        /// Extrinsics file to write (only when every camera passes).
        #[arg(long)]
        out: PathBuf,
        /// Tag family (overrides the tag-pose file).
        #[arg(long)]
        family: Option<String>,
        /// Expected tag id (overrides the tag-pose file).
        #[arg(long)]
        tag_id: Option<u32>,
        /// Black square's edge, m (overrides the tag-pose file).
        #[arg(long)]
        tag_size: Option<f64>,
        /// Largest reprojection RMS of a camera's averaged pose, pixels; above it nothing is
        /// written.
        #[arg(long, default_value_t = 0.5)]
        max_rms: f64,
        /// Frames whose own reprojection RMS is above this are dropped, pixels.
        #[arg(long, default_value_t = 1.0)]
        max_frame_rms: f64,
    },
    /// Run the ROS 2 node: camera clouds in, ranked grasp pairs out on /dual_grasps.
    Node(dagdiff::ros::cli::NodeArgs),
    /// Play a rosbag2 bag (MCAP or sqlite3) with its timing and QoS, like `ros2 bag play`.
    Replay(dagdiff::ros::cli::ReplayArgs),
    /// Print dagdiff_msgs/DualGraspArray messages as `ros2 topic echo` does.
    Echo(dagdiff::ros::cli::EchoArgs),
    /// Write training data for the learned model: labelled pairs, collision and SDF samples.
    Datagen(dagdiff::datagen::DatagenArgs),
    /// Evaluate planners on the library objects: FCE, GSR (physics), GCR, contact, latency.
    Eval(dagdiff::eval::EvalArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum PlannerArg {
    /// Diffusion when a model is configured, else analytic.
    Auto,
    /// Antipodal grasps, every pair tested (the DG16M way).
    Analytic,
    /// The learned model's guided diffusion sampler (needs planner.diffusion.model).
    Diffusion,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The node's `--ros-args --log-level LEVEL` sets its level, as ROS nodes' does; RUST_LOG
    // otherwise.
    let node_level = match &cli.command {
        Command::Node(args) => args.log_level(),
        _ => None,
    };
    let filter = match node_level {
        Some(level) => {
            let level = if level == "fatal" { "error".into() } else { level };
            tracing_subscriber::EnvFilter::new(format!("{level},k=warn"))
        }
        None => tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,k=warn")),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, `: `-separated, leaving out a cause whose text the message before
/// it already carries (the library's errors name their source in their own message).
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Eval(args) => Ok(dagdiff::eval::run(&args)?),
        Command::Datagen(args) => {
            let m = dagdiff::datagen::run(&args)?;
            let t = &m.totals;
            println!(
                "{} objects, {} pairs ({} passing), {} collision samples ({} colliding), {} sdf samples -> {}",
                t.objects,
                t.pairs,
                t.pairs_passing,
                t.collision,
                t.collision_positive,
                t.sdf,
                args.out.join("manifest.json").display()
            );
            println!("content hash {}", m.content_hash);
            Ok(())
        }
        Command::CheckConfig { config } => dagdiff::check::run(&config),
        Command::Plan {
            cloud,
            config,
            planner: planner_arg,
            top_k,
            mass,
            seed,
            frame,
            no_reach,
            extrinsics,
            model,
            json,
        } => {
            let mut cfg = Config::load(&config)?;
            if let Some(m) = mass {
                if !(m.is_finite() && m > 0.0) {
                    bail!("--mass: expected a mass in kg above 0, got {m}");
                }
                cfg.verification.object_mass = m;
            }
            if let Some(dir) = model {
                // Relative to where the command runs, not to the configuration's folder.
                cfg.planner.diffusion.model = Some(std::path::absolute(&dir)?);
            }
            if let Some(k) = top_k {
                if k == 0 {
                    bail!("--top-k: expected at least 1");
                }
                cfg.planner.top_k = k;
            }
            if let Some(s) = seed {
                cfg.planner.seed = s;
            }
            // Camera clouds are partial views: `fused` carries what the cameras saw as free.
            let (object, fused, in_world) = match extrinsics {
                Some(file) => {
                    let ext = Extrinsics::load(&file)?;
                    let fused = dagdiff::cloud::fusion::fuse_camera_files(
                        &cloud,
                        &ext,
                        &dagdiff::cloud::fusion::FusionSettings::from_config(&cfg),
                    )?;
                    (fused.cloud.clone(), Some(fused), true)
                }
                None => {
                    let frame = frame.unwrap_or_else(|| cfg.world_frame.clone());
                    let in_world = frame == cfg.world_frame;
                    (load_object(&cloud, &frame, &cfg, in_world)?, None, in_world)
                }
            };
            let with_reach = in_world && !no_reach;
            let planner = match planner_arg {
                PlannerArg::Analytic => Planner::new(cfg, with_reach)?,
                PlannerArg::Auto | PlannerArg::Diffusion => {
                    if matches!(planner_arg, PlannerArg::Diffusion) && cfg.planner.diffusion.model.is_none() {
                        bail!(
                            "--planner diffusion: planner.diffusion.model is null in {} (give --model DIR)",
                            config.display()
                        );
                    }
                    Planner::from_config(cfg, with_reach)?
                }
            };
            let report = match &fused {
                Some(f) => planner.plan_observed(&object, f.free_space.as_ref(), planner.default_sampler()),
                None => planner.plan(&object),
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&report.to_json())?);
            } else {
                print!("{}", report.to_text());
            }
            Ok(())
        }
        Command::Fuse {
            clouds,
            extrinsics,
            config,
            out,
        } => {
            let cfg = Config::load(&config)?;
            let ext = Extrinsics::load(&extrinsics)?;
            let fused = dagdiff::cloud::fusion::fuse_camera_files(
                &clouds,
                &ext,
                &dagdiff::cloud::fusion::FusionSettings::from_config(&cfg),
            )?;
            for r in &fused.icp {
                let (t, q) = (
                    r.result.correction.translation.vector,
                    r.result.correction.rotation,
                );
                println!(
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
                    r.rejection().map_or("applied".to_string(), |e| format!("not applied: {e}"))
                );
            }
            println!("{} object points", fused.cloud.len());
            if let Some(out) = out {
                dagdiff::cloud::io::write_ply(&out, &fused.cloud.points, Some(&fused.cloud.normals), true)?;
            }
            Ok(())
        }
        Command::Capture {
            mesh,
            extrinsics,
            out,
            seed,
            extrinsics_error_mm,
            extrinsics_error_deg,
            decimation,
        } => {
            let mesh = dagdiff::objects::load_mesh(&mesh, 1.0, &dagdiff::geometry::Pose::identity())?;
            let ext = Extrinsics::load(&extrinsics)?;
            let error = dagdiff::objects::capture::ExtrinsicsError {
                translation: extrinsics_error_mm * 1e-3,
                rotation: extrinsics_error_deg.to_radians(),
            };
            let cfg = dagdiff::objects::capture::CaptureConfig {
                decimation,
                ..Default::default()
            };
            let written =
                dagdiff::objects::capture::write_camera_captures(&mesh, &ext, &out, &cfg, seed, &error)?;
            for (f, n) in written.clouds.iter().zip(&written.point_counts) {
                println!("{} ({n} points)", f.display());
            }
            println!("{}", written.extrinsics.display());
            Ok(())
        }
        Command::Objects {
            out,
            family: Some(family),
            points,
            seed,
        } => {
            let w = dagdiff::objects::write_object(&family, seed, points, &out)?;
            println!(
                "{family} seed {seed} ({:?}): {}, {}, {}",
                w.split,
                w.mesh.display(),
                w.cloud.display(),
                w.parameters.display()
            );
            Ok(())
        }
        Command::Objects {
            out,
            family: None,
            points,
            seed,
        } => {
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
        Command::Calibrate {
            bag,
            images,
            camera_infos,
            tag_pose,
            out,
            family,
            tag_id,
            tag_size,
            max_rms,
            max_frame_rms,
        } => {
            use dagdiff::calib::calibrate::{
                calibrate, calibrate_bag, inputs_from_files, write_extrinsics, CalibrationSettings,
                TagOverrides,
            };
            let mut setup = dagdiff::calib::setup::TagSetup::load(&tag_pose)?;
            TagOverrides {
                family,
                id: tag_id,
                size: tag_size,
            }
            .apply(&mut setup)?;
            for (flag, v) in [("--max-rms", max_rms), ("--max-frame-rms", max_frame_rms)] {
                if !(v.is_finite() && v > 0.0) {
                    bail!("{flag}: expected a number of pixels > 0, got {v}");
                }
            }
            let settings = CalibrationSettings {
                max_rms_px: max_rms,
                max_frame_rms_px: max_frame_rms,
                ..CalibrationSettings::default()
            };
            let shown = out.display().to_string();
            let setup_origin = tag_pose.display().to_string();
            let cal = match bag {
                // A bag is read a message at a time, frames judged as they come.
                Some(bag) => calibrate_bag(&setup, &setup_origin, &bag, &settings, &shown)?,
                None => {
                    if images.is_empty() {
                        bail!("calibrate: give --bag BAG, or --image [CAMERA=]FILE with --camera-info [CAMERA=]FILE");
                    }
                    let inputs =
                        inputs_from_files(&setup, &named_paths(&images), &named_paths(&camera_infos))?;
                    calibrate(&setup, &setup_origin, &inputs, &settings, &shown)?
                }
            };
            for c in &cal.cameras {
                let n = &c.counts;
                let e = &cal.extrinsics.cameras[&c.name];
                println!(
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
                );
            }
            let command: Vec<String> = std::env::args().collect();
            write_extrinsics(&cal, &out, &command.join(" "))?;
            println!("wrote {shown}");
            // What `dagdiff node` publishes on /tf_static, for a cell run without it.
            for line in dagdiff::ros::tf::static_transform_commands(&cal.extrinsics) {
                println!("{line}");
            }
            Ok(())
        }
        Command::Node(args) => dagdiff::ros::node::run(args),
        Command::Replay(args) => dagdiff::ros::replay::run(args),
        Command::Echo(args) => dagdiff::ros::echo::run(args),
    }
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
