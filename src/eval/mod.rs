//! The evaluation harness: each planner on the library objects' clouds, each output pair judged
//! on the object's MESH with the paper's metrics (FCE, GSR by physics, GCR, contact, latency,
//! diversity), raw output and published top_k apart, as a Table I in Markdown and JSON.
//!
//! `dagdiff eval` calls [`run`]; [`evaluate`] is the same without the command line's edges.

pub mod baselines;
mod harness;
pub mod metrics;
pub mod physics;
pub mod plots;
pub mod report;

use serde::Serialize;
use std::path::{Path, PathBuf};

use crate::cell::Extrinsics;
use crate::cloud::fusion::{fuse, FusionError, FusionSetup};
use crate::cloud::prepare::prepare_object_cloud;
use crate::cloud::views::FreeSpace;
use crate::cloud::ObjectCloud;
use crate::config::Config;
use crate::geometry::Pose;
use crate::objects::library::{self, objects_in, LibraryError};
use crate::objects::{sample_surface, Mesh, Split};
use crate::plan::PlanError;
use crate::sampling::diffusion::Guidance;
use crate::scene::{scene_surface, surface_cloud, Capture, SceneBox, SceneError, SurfaceParams, TsdfParams};
use crate::sim::capture::{capture, CaptureError, CaptureParams, CaptureScene};
use crate::yaml::ConfigError;
use metrics::JudgeError;
use report::{ObjectResult, Row};

/// Points sampled from a mesh for a complete cloud (before voxel downsampling).
pub const COMPLETE_CLOUD_POINTS: usize = 20_000;

/// A planner the harness evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The pipeline: analytic antipodal grasps, every pair within the budget tested (DG16M).
    Analytic,
    /// Random antipodal single grasps, paired at random.
    Random,
    /// CGDF's farthest-region heuristic.
    Farthest,
    /// The learned model's guided diffusion sampler (planner.diffusion.model).
    Diffusion,
    /// Ablation: diffusion without force-closure guidance.
    #[serde(rename = "diffusion-no-fc")]
    #[value(name = "diffusion-no-fc")]
    DiffusionNoFc,
    /// Ablation: diffusion without collision guidance.
    #[serde(rename = "diffusion-no-collision")]
    #[value(name = "diffusion-no-collision")]
    DiffusionNoCollision,
}

impl Method {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Analytic => "analytic",
            Method::Random => "random",
            Method::Farthest => "farthest",
            Method::Diffusion => "diffusion",
            Method::DiffusionNoFc => "diffusion-no-fc",
            Method::DiffusionNoCollision => "diffusion-no-collision",
        }
    }

    /// The guidance a diffusion method runs with; None for the other samplers.
    pub fn guidance(self) -> Option<Guidance> {
        match self {
            Method::Diffusion => Some(Guidance::FULL),
            Method::DiffusionNoFc => Some(Guidance {
                force_closure: false,
                collision: true,
            }),
            Method::DiffusionNoCollision => Some(Guidance {
                force_closure: true,
                collision: false,
            }),
            _ => None,
        }
    }
}

/// What the planners see of two simulated captures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum CaptureObject {
    /// The fused object cloud (`cloud::fusion`), as the node plans on it.
    Points,
    /// The surface extracted from the TSDF volume both captures integrate into (`scene`), at
    /// the cameras' poses after ICP.
    Surface,
}

/// The load the paper-style metrics (the FCE column and the physics trial's GSR) are judged at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Load {
    /// DG16M's: 6 kg under g = 10 at 60 N per contact, friction 0.4, so the tables compare with
    /// the paper.
    Dg16m,
    /// The planned mass with the cell's limits: each gripper's grip force, each arm's payload,
    /// the configured lift.
    Cell,
}

impl Load {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Load::Dg16m => "dg16m",
            Load::Cell => "cell",
        }
    }
}

/// Which objects of the library to evaluate on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SplitArg {
    /// Training objects.
    Train,
    /// Validation objects.
    Val,
    /// Test objects.
    Test,
    /// The held-out families.
    Heldout,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Split {
        match s {
            SplitArg::Train => Split::Train,
            SplitArg::Val => Split::Val,
            SplitArg::Test => Split::Test,
            SplitArg::Heldout => Split::HeldOut,
        }
    }
}

/// `dagdiff eval`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Planners to evaluate (comma separated or repeated).
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Method::Analytic, Method::Random, Method::Farthest])]
    pub planner: Vec<Method>,
    /// Library split.
    #[arg(long, value_enum, default_value_t = SplitArg::Test)]
    pub split: SplitArg,
    /// Objects per family.
    #[arg(long, default_value_t = 1)]
    pub objects: usize,
    /// Only these families (comma separated); all of the split by default.
    #[arg(long, value_delimiter = ',')]
    pub family: Vec<String>,
    /// Evaluate the meshes (.obj, .stl; metres, standing on z = 0) in this folder instead of the
    /// library split, e.g. what `dagdiff objects` wrote or real objects' meshes. Each file's stem
    /// is its name in the report.
    #[arg(long, value_name = "DIR")]
    pub mesh_dir: Option<PathBuf>,
    /// Raw candidate pairs judged per object (a seeded random sample).
    #[arg(long, default_value_t = 20)]
    pub pairs: usize,
    /// Plan on two simulated D455 captures fused, instead of a complete surface sample.
    #[arg(long)]
    pub capture: bool,
    /// Camera poses of the simulated captures, also the extrinsics they are fused with
    /// (overrides the configuration's extrinsics file), e.g. config/extrinsics-opposite.yaml.
    #[arg(long, value_name = "FILE", requires = "capture")]
    pub extrinsics: Option<PathBuf>,
    /// What the planners see of the captures: the fused points (the node's path) or the
    /// surface of the TSDF volume they integrate into. The free-space check uses the cameras'
    /// views either way.
    #[arg(long, value_enum, default_value_t = CaptureObject::Points, requires = "capture")]
    pub object: CaptureObject,
    /// Mass of the object the planners verify pairs for, kg (overrides
    /// verification.object_mass); the "FCE cell" column judges at it too.
    #[arg(long, value_name = "KG")]
    pub mass: Option<f64>,
    /// Load of the FCE column and the physics trial: dg16m (the paper's, for Tables I and II)
    /// or cell (the planned mass with the cell's limits).
    #[arg(long, value_enum, default_value_t = Load::Dg16m)]
    pub load: Load,
    /// Print the report as JSON instead of Markdown.
    #[arg(long)]
    pub json: bool,
    /// Write results.md (stamped, with its PNG figures) and results.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seed of the planners, the clouds and the raw samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Diffusion steps T (overrides planner.diffusion.steps), for the T sweep.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Diffusion batch B (overrides planner.diffusion.batch).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Model folder for the diffusion methods (overrides planner.diffusion.model).
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Verify the sampled grasps as they are, without snapping rejected ones to the nearest
    /// verified grasp (planner.diffusion.snap = false).
    #[arg(long)]
    pub no_snap: bool,
    /// Configuration file.
    #[arg(long, default_value = "config/dagdiff.yaml")]
    pub config: PathBuf,
}

/// What to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalParams {
    /// Planners.
    pub methods: Vec<Method>,
    /// Library split.
    pub split: Split,
    /// Objects per family.
    pub objects_per_family: usize,
    /// Only these families (all of the split when empty).
    pub families: Vec<String>,
    /// Meshes to evaluate instead of the library split.
    pub mesh_dir: Option<PathBuf>,
    /// Raw pairs judged per object.
    pub raw_pairs: usize,
    /// Plan on simulated captures (true) or complete clouds.
    pub capture: bool,
    /// What the planners see of the captures.
    pub object: CaptureObject,
    /// Seed of everything random.
    pub seed: u64,
    /// Load of the FCE column and the physics trial.
    pub load: Load,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Split name.
    pub split: String,
    /// Cloud source: "complete" or "capture".
    pub cloud: String,
    /// Seed.
    pub seed: u64,
    /// Objects per method.
    pub objects: usize,
    /// The mass the planners verified pairs for, kg (the "FCE cell" column's too).
    pub object_mass: f64,
    /// The load of the FCE column and the physics trial.
    pub load: Load,
    /// Table I rows: per method, raw then published.
    pub table: Vec<Row>,
    /// The same per family.
    pub per_family: Vec<Row>,
    /// Every object's result.
    pub results: Vec<ObjectResult>,
}

impl EvalReport {
    /// The report as Markdown.
    pub fn to_markdown(&self) -> String {
        let load = match self.load {
            Load::Dg16m => "DG16M's 6 kg at 60 N".to_string(),
            Load::Cell => format!("{} kg with the cell's limits", self.object_mass),
        };
        let title = format!(
            "{} split, {} objects, {} clouds, seed {}; planned for {} kg; FCE and GSR at {load}, FCE cell at {} kg with the cell's limits",
            self.split, self.objects, self.cloud, self.seed, self.object_mass, self.object_mass
        );
        report::markdown(&title, &self.table, &self.per_family) + &report::reasons_markdown(&self.results)
    }
}

/// What can stop an evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The configuration or extrinsics file is bad.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A family name is unknown.
    #[error(transparent)]
    Library(#[from] LibraryError),
    /// The --mesh-dir folder could not be listed.
    #[error("{path}: cannot list the folder: {source}")]
    MeshDir {
        /// The folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A mesh of --mesh-dir could not be read.
    #[error(transparent)]
    Mesh(#[from] crate::objects::ExternalMeshError),
    /// The planner could not be built.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A mesh could not be judged.
    #[error("{family} seed {seed}: {source}")]
    Judge {
        /// Family.
        family: String,
        /// Seed.
        seed: u64,
        /// Why.
        source: JudgeError,
    },
    /// A simulated capture failed.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// Fusing the captures failed.
    #[error(transparent)]
    Fusion(#[from] FusionError),
    /// The captures' volume gave no object surface.
    #[error("scene: {0}")]
    Scene(#[from] SceneError),
    /// `--mass` is not a mass.
    #[error("--mass: expected a mass in kg above 0, got {0}")]
    Mass(f64),
    /// Nothing to evaluate.
    #[error("no objects: split {split} with families {families:?} and {per_family} per family")]
    NoObjects {
        /// Split.
        split: String,
        /// Family filter.
        families: Vec<String>,
        /// Objects per family asked for.
        per_family: usize,
    },
    /// The output folder or a file in it could not be written.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// Folder or file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The report could not be put into JSON.
    #[error("cannot write the report as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// A complete cloud of `mesh` (world frame, on the table) as the planner gets it: a
/// `COMPLETE_CLOUD_POINTS` surface sample with exact normals, prepared by the configuration.
pub fn complete_cloud(mesh: &Mesh, cfg: &Config, seed: u64) -> ObjectCloud {
    let s = sample_surface(mesh, COMPLETE_CLOUD_POINTS, seed);
    prepare_object_cloud(
        &s.points,
        Some(&s.normals),
        &cfg.world_frame,
        &cfg.cloud,
        Some(&cfg.workspace),
    )
}

/// The object's cloud: a complete surface sample, or two simulated captures fused (then with
/// what the cameras saw as free, when `fusion.free_space.check` is on), as the fused points or
/// as the surface of their volume.
pub fn object_cloud(
    mesh: &Mesh,
    cfg: &Config,
    cameras: Option<&Extrinsics>,
    seed: u64,
    object: CaptureObject,
) -> Result<(ObjectCloud, Option<FreeSpace>), EvalError> {
    match cameras {
        None => Ok((complete_cloud(mesh, cfg, seed), None)),
        Some(ext) => {
            let scene = CaptureScene::new(mesh)?;
            // The simulated table is the one the configuration says fusion anchors on.
            let capture_cfg = CaptureParams {
                table: Some((&cfg.fusion.table_top).into()),
                ..CaptureParams::default()
            };
            let mut shots = Vec::new();
            for (i, camera) in cfg.cameras.iter().enumerate() {
                let Some(e) = ext.cameras.get(&camera.name) else {
                    return Err(FusionError::Cameras {
                        detail: format!("camera {:?} is not in the extrinsics file", camera.name),
                    }
                    .into());
                };
                let shot = capture(&scene, &e.pose(), &capture_cfg, seed.wrapping_add(i as u64))?;
                shots.push((shot.points, e));
            }
            let captures: Vec<_> = shots.iter().map(|(p, e)| (p.as_slice(), *e)).collect();
            let fused = fuse(&captures, &FusionSetup::from_config(cfg))?;
            let cloud = match object {
                CaptureObject::Points => fused.cloud,
                CaptureObject::Surface => {
                    // Each camera at the pose fusion used (camera2 after ICP's correction).
                    let poses =
                        std::iter::once(shots[0].1.pose()).chain(fused.icp.iter().map(|r| r.camera_pose));
                    let views: Vec<Capture> = shots
                        .iter()
                        .zip(poses)
                        .map(|((p, _), pose)| (p.as_slice(), pose))
                        .collect();
                    let bounds = SceneBox {
                        min: cfg.workspace.min_point(),
                        max: cfg.workspace.max_point(),
                    };
                    let (_, surface) =
                        scene_surface(&views, bounds, &TsdfParams::default(), &SurfaceParams::default())?;
                    surface_cloud(&surface, &fused.cloud.frame_id)
                }
            };
            Ok((cloud, fused.free_space))
        }
    }
}

/// Evaluates `opts.methods` on the objects of the split with configuration `cfg`.
pub fn evaluate(cfg: &Config, opts: &EvalParams) -> Result<EvalReport, EvalError> {
    let objects = eval_objects(opts)?;
    let harness = harness::Harness::new(cfg, opts)?;
    let bar = harness::progress_bar(opts.progress, (objects.len() * opts.methods.len()) as u64);
    let mut results = Vec::new();
    for (family, object_seed, mesh) in &objects {
        results.extend(harness.evaluate_object(family, *object_seed, mesh, &bar)?);
    }
    bar.finish_and_clear();
    Ok(harness.report(objects.len(), results))
}

/// The objects to evaluate on, each with its name (family or file stem) and seed: the meshes
/// of `--mesh-dir`, or the split's objects of the families asked for.
fn eval_objects(opts: &EvalParams) -> Result<Vec<(String, u64, Mesh)>, EvalError> {
    for f in &opts.families {
        library::family(f)?;
    }
    let objects: Vec<(String, u64, Mesh)> = match &opts.mesh_dir {
        Some(dir) => meshes_in(dir)?,
        None => objects_in(opts.split, opts.objects_per_family)
            .into_iter()
            .filter(|(f, _)| opts.families.is_empty() || opts.families.iter().any(|x| x == f))
            .map(|(f, seed)| Ok((f.to_string(), seed, library::build(f, seed)?.mesh)))
            .collect::<Result<_, EvalError>>()?,
    };
    if objects.is_empty() {
        return Err(EvalError::NoObjects {
            split: opts.split.name().into(),
            families: opts.families.clone(),
            per_family: opts.objects_per_family,
        });
    }
    Ok(objects)
}

/// The meshes of a folder (.obj and .stl, sorted by name), named by their file stems.
fn meshes_in(dir: &Path) -> Result<Vec<(String, u64, Mesh)>, EvalError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| EvalError::MeshDir {
            path: dir.to_path_buf(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("obj") || e.eq_ignore_ascii_case("stl"))
        })
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let mesh = crate::objects::load_mesh(&f, 1.0, &Pose::identity())?;
            Ok((name, 0, mesh))
        })
        .collect()
}

/// `dagdiff eval`: evaluates, prints the Markdown table (or JSON) and writes both to `--out`.
pub fn run(args: &EvalArgs) -> Result<(), EvalError> {
    let mut cfg = Config::load(&args.config)?;
    if let Some(t) = args.steps {
        cfg.planner.diffusion.steps = t.max(1);
        cfg.planner.diffusion.collision_steps = cfg.planner.diffusion.collision_steps.min(t.max(1));
    }
    if let Some(b) = args.batch {
        cfg.planner.diffusion.batch = b.max(1);
    }
    if let Some(m) = args.mass {
        if !(m.is_finite() && m > 0.0) {
            return Err(EvalError::Mass(m));
        }
        cfg.verification.object_mass = m;
    }
    if args.no_snap {
        cfg.planner.diffusion.snap = false;
    }
    let absolute = |path: &PathBuf| {
        std::path::absolute(path).map_err(|source| EvalError::Io {
            path: path.clone(),
            source,
        })
    };
    if let Some(dir) = &args.model {
        cfg.planner.diffusion.model = Some(absolute(dir)?);
    }
    if let Some(file) = &args.extrinsics {
        cfg.extrinsics = absolute(file)?;
    }
    let opts = EvalParams {
        methods: args.planner.clone(),
        split: args.split.into(),
        objects_per_family: args.objects,
        families: args.family.clone(),
        mesh_dir: args.mesh_dir.clone(),
        raw_pairs: args.pairs,
        capture: args.capture,
        object: args.object,
        seed: args.seed,
        load: args.load,
        progress: true,
    };
    let report = evaluate(&cfg, &opts)?;
    let stamp = report::Stamp::now(&args.config);
    let written = report::write_report(&report, &stamp, args.out.as_deref())?;
    if args.json {
        println!("{}", written.json);
    } else {
        print!("{}", written.markdown);
    }
    Ok(())
}
