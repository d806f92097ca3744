//! The `dagdiff` command line: plan grasp pairs offline, fuse camera clouds, simulate captures,
//! calibrate the cameras, write objects, check configuration.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};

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
    CheckConfig(CheckConfigArgs),
    /// Plan ranked grasp pairs on an object cloud and print them.
    Plan(PlanArgs),
    /// Fuse camera clouds (each in its optical frame, camera1's first) into one object cloud.
    Fuse(FuseArgs),
    /// Simulate the two D455 captures of a mesh on the table: cam1.ply, cam2.ply (optical
    /// frames) and the extrinsics.yaml to fuse them with.
    Capture(CaptureArgs),
    /// Write objects: a mesh (.obj) and a sampled cloud (.ply) each. Without --family, the five
    /// bundled test objects; with it, one object of the library (plus its parameters, .yaml).
    Objects(ObjectsArgs),
    /// AprilTag calibration: each camera's depth optical frame in the world, written as the
    /// extrinsics file the node reads.
    Calibrate(CalibrateArgs),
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

/// `dagdiff check-config`.
#[derive(Args)]
struct CheckConfigArgs {
    /// Configuration file.
    #[arg(long, default_value = "config/dagdiff.yaml")]
    config: PathBuf,
}

/// `dagdiff plan`.
#[derive(Args)]
struct PlanArgs {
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
    // Fused captures are in the world frame by construction: a --frame beside them would be
    // silently ignored, so clap refuses the pair.
    #[arg(long, conflicts_with = "extrinsics")]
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
}

/// `dagdiff fuse`.
#[derive(Args)]
struct FuseArgs {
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
}

/// `dagdiff capture`.
#[derive(Args)]
struct CaptureArgs {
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
}

/// `dagdiff objects`.
#[derive(Args)]
struct ObjectsArgs {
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
}

/// `dagdiff calibrate`.
#[derive(Args)]
struct CalibrateArgs {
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
    init_logging(&cli.command);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// Logs to stderr: at the node's `--ros-args --log-level LEVEL`, as ROS nodes' does; at
/// RUST_LOG otherwise.
fn init_logging(command: &Command) {
    let node_level = match command {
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

/// Runs the subcommand the command line names.
fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Eval(args) => Ok(dagdiff::eval::run(&args)?),
        Command::Datagen(args) => cli::datagen::run(&args),
        Command::CheckConfig(args) => dagdiff::check::run(&args.config),
        Command::Plan(args) => cli::plan::run(args),
        Command::Fuse(args) => cli::fuse::run(args),
        Command::Capture(args) => cli::capture::run(args),
        Command::Objects(args) => cli::objects::run(args),
        Command::Calibrate(args) => cli::calibrate::run(args),
        Command::Node(args) => dagdiff::ros::node::run(args),
        Command::Replay(args) => dagdiff::ros::replay::run(args),
        Command::Echo(args) => dagdiff::ros::echo::run(args),
    }
}
