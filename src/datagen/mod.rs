//! Training data for the learned model (docs/model-contract.md): per library object, its
//! complete cloud, grasp pairs labelled by the dual-arm wrench test on the mesh, perturbed
//! single grasps labelled by mesh collision, and signed-distance samples near the surface.
//!
//! Every label comes from the mesh, not a cloud: the model must learn what is true of the
//! object, and verification on the observed cloud stays the pipeline's job.

mod npz;

use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::cloud::index::PointIndex;
use crate::config::Config;
use crate::eval::metrics::surface_centroid;
use crate::eval::SplitArg;
use crate::geometry::Pose;
use crate::gripper::GripperParams;
use crate::gripper::{close_on_mesh, pair_contacts, query_points, Contact, Gripper};
use crate::objects::library::{self, objects_in, LibraryError, Object};
use crate::objects::{sample_surface, Split};
use crate::quality::collision::{gripper_hits_mesh, grippers_collide, MeshShape, MeshShapeError};
use crate::quality::wrench::WrenchTest;
use crate::sampling::analytic::AnalyticParams;
use crate::sampling::analytic::{self, SampleLimits};
use crate::verify::VerificationParams;
use crate::verify::{lowest_point, CloudScene};
use crate::yaml::ConfigError;
use npz::{write_npz, NpyArray};

/// Version of the shard layout; bumped when a field changes meaning.
const FORMAT: u32 = 1;

/// What went wrong generating data.
#[derive(Debug, thiserror::Error)]
pub enum DatagenError {
    /// The configuration file (grippers, verification) did not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A family asked for is not in the object library, or an object failed to build.
    #[error(transparent)]
    Library(#[from] LibraryError),
    /// An object's mesh cannot be queried for collision and signed distance.
    #[error("object {family} seed {seed}: {source}")]
    Mesh {
        /// Library family of the object.
        family: String,
        /// The object's seed within its family.
        seed: u64,
        /// Why the mesh was refused.
        source: MeshShapeError,
    },
    /// Creating the output folder, or writing or reading back a file in it, failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file or folder written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Writing a shard's `.npz` archive failed.
    #[error("writing {path}: {source}")]
    Zip {
        /// The shard written.
        path: PathBuf,
        /// The zip writer's error.
        source: zip::result::ZipError,
    },
    /// No object of the split matched the families asked for (the count is `--objects`).
    #[error("the split has no objects (objects per family: {0})")]
    NoObjects(usize),
}

/// `dagdiff datagen`'s arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DatagenArgs {
    /// Library split to generate.
    #[arg(long, value_enum)]
    pub split: SplitArg,
    /// Folder for the shards and manifest.json (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Objects per family.
    #[arg(long, default_value_t = 8)]
    pub objects: usize,
    /// Only these families (comma separated); all of the split by default.
    #[arg(long, value_delimiter = ',')]
    pub family: Vec<String>,
    /// Seed of every random choice (combined with each object's seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Points in each object's complete cloud (the model's input size).
    #[arg(long, default_value_t = 1024)]
    pub points: usize,
    /// Single-arm grasps kept per gripper and object (spread over the surface).
    #[arg(long, default_value_t = 120)]
    pub grasps: usize,
    /// Most force-closure pairs kept per object; as many failing pairs are drawn.
    #[arg(long, default_value_t = 1500)]
    pub max_passing: usize,
    /// Failing pairs kept per object even when few pairs pass (the energy learns from both).
    #[arg(long, default_value_t = 200)]
    pub min_failing: usize,
    /// Perturbed poses per single grasp for the collision labels.
    #[arg(long, default_value_t = 4)]
    pub perturbations: usize,
    /// Signed-distance samples per object.
    #[arg(long, default_value_t = 2048)]
    pub sdf_points: usize,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Configuration file (grippers and verification settings).
    #[arg(long, default_value = "config/dagdiff.yaml")]
    pub config: PathBuf,
}

/// The settings [`generate`] needs, without the command line (see [`DatagenArgs`]).
#[derive(Debug, Clone)]
struct DatagenParams {
    points: usize,
    grasps: usize,
    max_passing: usize,
    min_failing: usize,
    perturbations: usize,
    sdf_points: usize,
}

impl From<&DatagenArgs> for DatagenParams {
    fn from(a: &DatagenArgs) -> Self {
        DatagenParams {
            points: a.points,
            grasps: a.grasps,
            max_passing: a.max_passing,
            min_failing: a.min_failing,
            perturbations: a.perturbations,
            sdf_points: a.sdf_points,
        }
    }
}

/// One labelled grasp pair: first gripper's TCP, second's.
#[derive(Debug, Clone)]
struct LabelledPair {
    tcps: [Pose; 2],
    /// Passes the wrench test on the mesh at the object's weight (the paper's FCE).
    force_closure: bool,
    /// Times its weight the pair holds (0 when it fails).
    load: f64,
}

/// One single-gripper pose with its collision label.
#[derive(Debug, Clone)]
struct LabelledGrasp {
    tcp: Pose,
    /// Which gripper (0 = first, 1 = second).
    gripper: u8,
    /// The open gripper intersects the mesh or goes below the table.
    collides: bool,
}

/// Everything generated for one object.
#[derive(Debug, Clone)]
struct ObjectData {
    /// The complete cloud on the mesh, object frame, m, with outward normals.
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    /// Labelled pairs, balanced between passing and failing.
    pairs: Vec<LabelledPair>,
    /// Single grasps and their perturbations, labelled by collision.
    collision: Vec<LabelledGrasp>,
    /// Points near and around the mesh with their signed distance, m (negative inside).
    sdf: Vec<(Point3<f64>, f64)>,
    /// Pairs tested before balancing, and how many of them passed.
    pairs_tested: usize,
    pairs_passing_found: usize,
}

/// Dense surface sample the single grasps are searched on (the labels come from the mesh).
const GRASP_CLOUD_POINTS: usize = 6000;
/// Near-surface signed-distance samples: offset along a random direction by N(0, this).
const SDF_NEAR_STD: f64 = 0.01;
/// The uniform SDF samples fill the mesh's box grown by this, m.
const SDF_BOX_MARGIN: f64 = 0.05;

/// Generates one object's data. Deterministic in (object, seed).
fn generate(
    object: &Object,
    grippers: &[Gripper; 2],
    verification: &VerificationParams,
    analytic_cfg: &AnalyticParams,
    settings: &DatagenParams,
    seed: u64,
) -> Result<ObjectData, DatagenError> {
    let mesh_err = |source| DatagenError::Mesh {
        family: object.family.to_owned(),
        seed: object.seed,
        source,
    };
    let shape = MeshShape::new(&object.mesh).map_err(mesh_err)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cloud = sample_surface(&object.mesh, settings.points, rng.random());
    let dense_seed = rng.random();
    let singles = mesh_grasps(
        object,
        &shape,
        grippers,
        verification,
        analytic_cfg,
        settings.grasps,
        dense_seed,
    );
    let (passing, failing) = labelled_pairs(object, grippers, analytic_cfg, &singles);
    let pairs_tested = passing.len() + failing.len();
    let pairs_passing_found = passing.len();
    let pairs = balanced(passing, failing, settings, &mut rng);
    let collision = collision_labels(grippers, &singles, &shape, settings.perturbations, &mut rng);
    let sdf = sdf_samples(&shape, &cloud.points, settings.sdf_points, &mut rng);
    Ok(ObjectData {
        points: cloud.points,
        normals: cloud.normals,
        pairs,
        collision,
        sdf,
        pairs_tested,
        pairs_passing_found,
    })
}

/// A single-arm grasp on the mesh: its TCP and where its pads touch.
type MeshGrasp = (Pose, [Contact; 2]);

/// Single-arm grasps per gripper, at most `max_grasps` each: antipodal on a dense sample
/// (seeded by `dense_seed`), then kept only if they close on the mesh with both pads and the
/// open gripper clears the mesh.
fn mesh_grasps(
    object: &Object,
    shape: &MeshShape,
    grippers: &[Gripper; 2],
    verification: &VerificationParams,
    analytic_cfg: &AnalyticParams,
    max_grasps: usize,
    dense_seed: u64,
) -> Vec<Vec<MeshGrasp>> {
    let dense = sample_surface(&object.mesh, GRASP_CLOUD_POINTS, dense_seed);
    let index = PointIndex::new(&dense.points);
    let scene = CloudScene::new(&dense, &index, Some(0.0));
    let search = AnalyticParams {
        max_grasps,
        contact_budget: analytic_cfg.contact_budget.max(1500),
        ..*analytic_cfg
    };
    let limits = SampleLimits {
        friction: verification.friction,
        collision_margin: verification.collision_margin,
        reachable: None,
    };
    let found = analytic::sample(&scene, grippers, limits, &search);
    found
        .grasps
        .iter()
        .zip(grippers)
        .map(|(grasps, g)| {
            grasps
                .iter()
                .filter(|grasp| !gripper_hits_mesh(g, &grasp.tcp, g.max_opening(), shape, 0.0))
                .filter_map(|grasp| {
                    close_on_mesh(g, &grasp.tcp, shape)
                        .ok()
                        .map(|j| (grasp.tcp, j.contacts))
                })
                .collect()
        })
        .collect()
}

/// Every pair of the two grippers' grasps the planner would consider, judged on the mesh:
/// the passing pairs, then the failing ones.
///
/// The labels are DG16M's (its 6 kg at 60 N per contact), whatever mass the cell plans for:
/// the model's contract (docs/model-contract.md) is trained on them.
fn labelled_pairs(
    object: &Object,
    grippers: &[Gripper; 2],
    analytic_cfg: &AnalyticParams,
    singles: &[Vec<MeshGrasp>],
) -> (Vec<LabelledPair>, Vec<LabelledPair>) {
    let test = WrenchTest::DG16M;
    let centre = surface_centroid(&object.mesh);
    let min_sep2 = analytic_cfg.min_pair_separation.powi(2);
    let (mut passing, mut failing) = (Vec::new(), Vec::new());
    for (ta, ca) in &singles[0] {
        for (tb, cb) in &singles[1] {
            if (ta.translation.vector - tb.translation.vector).norm_squared() < min_sep2 {
                continue;
            }
            let [ga, gb] = grippers;
            if grippers_collide(ga, ta, ga.max_opening(), gb, tb, gb.max_opening(), 0.0) {
                continue;
            }
            let outcome = test.evaluate(&pair_contacts(ca, cb), &centre);
            let pair = LabelledPair {
                tcps: [*ta, *tb],
                force_closure: outcome.passed,
                load: if outcome.passed { outcome.load_factor } else { 0.0 },
            };
            if outcome.passed {
                passing.push(pair);
            } else {
                failing.push(pair);
            }
        }
    }
    (passing, failing)
}

/// The pairs balanced as DG16M keeps them: all passing pairs (up to a cap), as many failing
/// ones (at least `min_failing`), each drawn at random.
fn balanced(
    mut passing: Vec<LabelledPair>,
    mut failing: Vec<LabelledPair>,
    settings: &DatagenParams,
    rng: &mut ChaCha8Rng,
) -> Vec<LabelledPair> {
    passing.shuffle(rng);
    passing.truncate(settings.max_passing);
    failing.shuffle(rng);
    failing.truncate(passing.len().max(settings.min_failing));
    let mut pairs = passing;
    pairs.append(&mut failing);
    pairs
}

/// Collision labels: each good grasp (clear), followed by `perturbations` copies of it turned
/// about its approach, tilted and pushed in, labelled by the mesh and the table.
fn collision_labels(
    grippers: &[Gripper; 2],
    singles: &[Vec<MeshGrasp>],
    shape: &MeshShape,
    perturbations: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<LabelledGrasp> {
    let mut collision = Vec::new();
    for (k, (g, grasps)) in grippers.iter().zip(singles).enumerate() {
        for (tcp, _) in grasps {
            collision.push(LabelledGrasp {
                tcp: *tcp,
                gripper: k as u8,
                collides: false,
            });
            for _ in 0..perturbations {
                let moved = perturb_grasp(tcp, rng);
                let collides = gripper_hits_mesh(g, &moved, g.max_opening(), shape, 0.0)
                    || lowest_point(g, &moved) < 0.0;
                collision.push(LabelledGrasp {
                    tcp: moved,
                    gripper: k as u8,
                    collides,
                });
            }
        }
    }
    collision
}

/// The perturbation of docs/design.md (the method): a turn about the approach axis in
/// (-pi, pi), a tilt about the closing axis in (-30, 30) degrees, a push of 0-2 cm along the
/// approach.
fn perturb_grasp(tcp: &Pose, rng: &mut ChaCha8Rng) -> Pose {
    use std::f64::consts::PI;
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-PI..PI));
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.random_range(-PI / 6.0..PI / 6.0));
    let push = Translation3::new(0.0, 0.0, rng.random_range(0.0..0.02));
    tcp * push * Pose::from_parts(Translation3::identity(), turn * tilt)
}

/// Half the samples near the surface, half uniform in the mesh's grown box, with signed distances.
fn sdf_samples(
    shape: &MeshShape,
    surface: &[Point3<f64>],
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<(Point3<f64>, f64)> {
    let (lo, hi) = shape.bounds();
    let grow = Vector3::repeat(SDF_BOX_MARGIN);
    let (lo, hi) = (lo - grow, hi + grow);
    let normal = rand_distr::Normal::new(0.0, SDF_NEAR_STD).expect("positive std");
    (0..n)
        .map(|i| {
            let p = if i % 2 == 0 && !surface.is_empty() {
                let base = surface[rng.random_range(0..surface.len())];
                base + Vector3::from_fn(|_, _| rng.sample(normal))
            } else {
                Point3::from(Vector3::from_fn(|k, _| rng.random_range(lo[k]..hi[k])))
            };
            (p, shape.signed_distance(&p))
        })
        .collect()
}

/// Writes `data` as the shard `path` and returns its sha256 (hex).
fn write_shard(path: &Path, data: &ObjectData) -> Result<String, DatagenError> {
    let io = |source| DatagenError::Io {
        path: path.to_owned(),
        source,
    };
    let f32s = |it: &mut dyn Iterator<Item = f64>| it.map(|v| v as f32).collect::<Vec<f32>>();
    let points = f32s(
        &mut data
            .points
            .iter()
            .flat_map(|p| p.coords.iter().copied().collect::<Vec<_>>()),
    );
    let normals = f32s(
        &mut data
            .normals
            .iter()
            .flat_map(|n| n.iter().copied().collect::<Vec<_>>()),
    );
    let matrix = |p: &Pose| {
        p.to_homogeneous()
            .transpose()
            .iter()
            .copied()
            .collect::<Vec<f64>>()
    };
    let pair_tcp = f32s(
        &mut data
            .pairs
            .iter()
            .flat_map(|p| [matrix(&p.tcps[0]), matrix(&p.tcps[1])].concat()),
    );
    let pair_fc: Vec<u8> = data.pairs.iter().map(|p| p.force_closure as u8).collect();
    let pair_load = f32s(&mut data.pairs.iter().map(|p| p.load));
    let coll_tcp = f32s(&mut data.collision.iter().flat_map(|g| matrix(&g.tcp)));
    let coll_gripper: Vec<u8> = data.collision.iter().map(|g| g.gripper).collect();
    let coll_label: Vec<u8> = data.collision.iter().map(|g| g.collides as u8).collect();
    let sdf_points = f32s(
        &mut data
            .sdf
            .iter()
            .flat_map(|(p, _)| p.coords.iter().copied().collect::<Vec<_>>()),
    );
    let sdf = f32s(&mut data.sdf.iter().map(|(_, d)| *d));
    let (n, p, g, s) = (
        data.points.len(),
        data.pairs.len(),
        data.collision.len(),
        data.sdf.len(),
    );
    let f = |shape: Vec<usize>, data| NpyArray::F32 { shape, data };
    let u = |shape: Vec<usize>, data| NpyArray::U8 { shape, data };
    let arrays = [
        ("points", f(vec![n, 3], &points)),
        ("normals", f(vec![n, 3], &normals)),
        ("pair_tcp", f(vec![p, 2, 4, 4], &pair_tcp)),
        ("pair_fc", u(vec![p], &pair_fc)),
        ("pair_load", f(vec![p], &pair_load)),
        ("coll_tcp", f(vec![g, 4, 4], &coll_tcp)),
        ("coll_gripper", u(vec![g], &coll_gripper)),
        ("coll_label", u(vec![g], &coll_label)),
        ("sdf_points", f(vec![s, 3], &sdf_points)),
        ("sdf", f(vec![s], &sdf)),
    ];
    let file = File::create(path).map_err(io)?;
    write_npz(BufWriter::new(file), &arrays).map_err(|source| DatagenError::Zip {
        path: path.to_owned(),
        source,
    })?;
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(io)?;
    Ok(hex(&Sha256::digest(&bytes)))
}

/// Lower-case hex of `bytes`.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// One shard's entry in the manifest.
#[derive(Debug, Clone, Serialize)]
struct ShardEntry {
    /// Library family and seed of the object.
    family: String,
    seed: u64,
    /// Shard file name, relative to the manifest.
    file: String,
    /// sha256 of the shard file (hex).
    sha256: String,
    /// Pairs stored, and how many of them pass the wrench test.
    pairs: usize,
    pairs_passing: usize,
    /// Pairs tested before balancing, and how many of them passed.
    pairs_tested: usize,
    pairs_passing_found: usize,
    /// Collision samples stored, and how many of them collide.
    collision: usize,
    collision_positive: usize,
    /// Signed-distance samples stored.
    sdf: usize,
}

/// A gripper as the manifest describes it to the training code.
#[derive(Debug, Clone, Serialize)]
struct GripperEntry {
    /// Arm name from the configuration.
    arm: String,
    /// The gripper model's name.
    model: String,
    /// The gripper's configuration as given.
    spec: GripperParams,
    /// TCP frame, metres (gripper::query_points).
    query_points: Vec<[f64; 3]>,
}

/// `manifest.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    /// Shard layout version ([`FORMAT`]).
    format: u32,
    /// Library split the objects come from.
    split: String,
    /// The run's `--seed`.
    seed: u64,
    /// Points in each object's complete cloud.
    points: usize,
    /// "dagdiff" and the crate version that wrote the data.
    generator: String,
    /// The load the pairs are labelled at.
    verification: LabelLoad,
    /// Both grippers, in configuration order (a collision sample's `gripper` indexes it).
    grippers: Vec<GripperEntry>,
    /// One entry per shard, in generation order.
    objects: Vec<ShardEntry>,
    /// Sums over the shards.
    pub totals: Totals,
    /// sha256 over the shards' sha256 strings in manifest order.
    pub content_hash: String,
}

/// The load every pair is labelled at: DG16M's ([`WrenchTest::DG16M`]).
#[derive(Debug, Clone, Serialize)]
struct LabelLoad {
    /// Coulomb friction at the pads.
    friction: f64,
    /// Bound on each contact force, N.
    force_per_contact: f64,
    /// The object's mass, kg, under `gravity`.
    object_mass: f64,
    /// m/s^2.
    gravity: f64,
}

impl LabelLoad {
    fn dg16m() -> Self {
        let t = WrenchTest::DG16M;
        Self {
            friction: t.friction,
            force_per_contact: t.force_bound,
            object_mass: 6.0,
            gravity: -t.external_force.z / 6.0,
        }
    }
}

/// What the whole data set holds: sums of the shards' counts.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Totals {
    /// Objects (one shard each).
    pub objects: usize,
    /// Labelled pairs stored.
    pub pairs: usize,
    /// Of those, the pairs that pass the wrench test.
    pub pairs_passing: usize,
    /// Collision samples stored.
    pub collision: usize,
    /// Of those, the samples that collide.
    pub collision_positive: usize,
    /// Signed-distance samples stored.
    pub sdf: usize,
}

/// `dagdiff datagen`: generates the split's objects in parallel and writes shards + manifest.
pub fn run(args: &DatagenArgs) -> Result<Manifest, DatagenError> {
    let config = Config::load(&args.config)?;
    let split: Split = args.split.into();
    let objects = datagen_objects(split, args)?;
    std::fs::create_dir_all(&args.out).map_err(|source| DatagenError::Io {
        path: args.out.clone(),
        source,
    })?;
    let grippers = [
        Gripper::new(&config.arms[0].gripper),
        Gripper::new(&config.arms[1].gripper),
    ];
    let entries = make_shards(&objects, split, args, &config, &grippers)?;
    let manifest = manifest(split, args, &config, &grippers, entries);
    let path = args.out.join("manifest.json");
    let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    std::fs::write(&path, text + "\n").map_err(|source| DatagenError::Io { path, source })?;
    Ok(manifest)
}

/// The split's objects (family, seed) of the families asked for.
fn datagen_objects(split: Split, args: &DatagenArgs) -> Result<Vec<(&'static str, u64)>, DatagenError> {
    let mut objects = objects_in(split, args.objects);
    if !args.family.is_empty() {
        for f in &args.family {
            library::family(f)?;
        }
        objects.retain(|(f, _)| args.family.iter().any(|g| g == f));
    }
    if objects.is_empty() {
        return Err(DatagenError::NoObjects(args.objects));
    }
    Ok(objects)
}

/// Every object's shard, on `--threads` workers taking the next object as they finish one;
/// the entries in `objects`' order, whichever worker made them.
fn make_shards(
    objects: &[(&'static str, u64)],
    split: Split,
    args: &DatagenArgs,
    config: &Config,
    grippers: &[Gripper; 2],
) -> Result<Vec<ShardEntry>, DatagenError> {
    let settings = DatagenParams::from(args);
    let threads = if args.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        args.threads
    };
    let bar = indicatif::ProgressBar::new(objects.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} objects, {elapsed} (eta {eta})",
        )
        .expect("static template"),
    );
    bar.set_message(format!("datagen {}", split.name()));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<ShardEntry, DatagenError>>>> =
        Mutex::new((0..objects.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.min(objects.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(family, object_seed)) = objects.get(i) else {
                    break;
                };
                let entry = make_shard(family, object_seed, args, config, grippers, &settings);
                results.lock().expect("no worker panics holding the lock")[i] = Some(entry);
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    let mut entries = Vec::with_capacity(objects.len());
    for r in results.into_inner().expect("workers done") {
        entries.push(r.expect("every object was generated")?);
    }
    Ok(entries)
}

/// The manifest of the shards `entries`: the run's settings, the grippers as the training
/// code sees them, the totals and the content hash.
fn manifest(
    split: Split,
    args: &DatagenArgs,
    config: &Config,
    grippers: &[Gripper; 2],
    entries: Vec<ShardEntry>,
) -> Manifest {
    let mut totals = Totals::default();
    let mut hasher = Sha256::new();
    for e in &entries {
        totals.objects += 1;
        totals.pairs += e.pairs;
        totals.pairs_passing += e.pairs_passing;
        totals.collision += e.collision;
        totals.collision_positive += e.collision_positive;
        totals.sdf += e.sdf;
        hasher.update(e.sha256.as_bytes());
    }
    Manifest {
        format: FORMAT,
        split: split.name().to_owned(),
        seed: args.seed,
        points: args.points,
        generator: format!("dagdiff {}", env!("CARGO_PKG_VERSION")),
        verification: LabelLoad::dg16m(),
        grippers: config
            .arms
            .iter()
            .zip(grippers)
            .map(|(arm, g)| GripperEntry {
                arm: arm.name.clone(),
                model: g.model().to_owned(),
                spec: arm.gripper.clone(),
                query_points: query_points(g).iter().map(|p| [p.x, p.y, p.z]).collect(),
            })
            .collect(),
        objects: entries,
        totals,
        content_hash: hex(&hasher.finalize()),
    }
}

/// Builds one library object, generates its data and writes its shard.
fn make_shard(
    family: &str,
    object_seed: u64,
    args: &DatagenArgs,
    config: &Config,
    grippers: &[Gripper; 2],
    settings: &DatagenParams,
) -> Result<ShardEntry, DatagenError> {
    let object = library::build(family, object_seed)?;
    // Each object's stream depends on the run seed and the object, not on the thread order.
    let seed = args.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ object_seed ^ fnv(family);
    let data = generate(
        &object,
        grippers,
        &config.verification,
        &config.planner.analytic,
        settings,
        seed,
    )?;
    let file = format!("{family}_{object_seed}.npz");
    let sha256 = write_shard(&args.out.join(&file), &data)?;
    Ok(ShardEntry {
        family: family.to_owned(),
        seed: object_seed,
        file,
        sha256,
        pairs: data.pairs.len(),
        pairs_passing: data.pairs.iter().filter(|p| p.force_closure).count(),
        pairs_tested: data.pairs_tested,
        pairs_passing_found: data.pairs_passing_found,
        collision: data.collision.len(),
        collision_positive: data.collision.iter().filter(|g| g.collides).count(),
        sdf: data.sdf.len(),
    })
}

/// FNV-1a of a name: a stable per-family seed offset.
fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_distance_of_a_box() {
        let shape = MeshShape::new(&crate::objects::Mesh::cuboid(
            Point3::origin(),
            Vector3::repeat(0.1),
        ))
        .unwrap();
        assert!((shape.signed_distance(&Point3::new(0.0, 0.0, 0.05)) + 0.05).abs() < 1e-6);
        assert!((shape.signed_distance(&Point3::new(0.3, 0.0, 0.0)) - 0.2).abs() < 1e-6);
    }

    #[test]
    fn signed_distance_is_negative_inside_thin_walls() {
        for family in ["tray", "bucket", "crate"] {
            let object = library::build(family, 0).unwrap();
            let shape = MeshShape::new(&object.mesh).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let cloud = sample_surface(&object.mesh, 500, 2);
            let s = sdf_samples(&shape, &cloud.points, 2000, &mut rng);
            let inside = s.iter().filter(|(_, d)| *d < 0.0).count();
            eprintln!(
                "{family}: closed {} inside {inside}/2000",
                shape.is_single_closed_surface()
            );
            assert!(inside > 20, "{family}: {inside} of 2000 samples inside");
        }
    }
}
