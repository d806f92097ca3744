//! The node's configuration: `config/dagdiff.yaml`, typed and validated.
//!
//! Every key is documented, with its default, in the shipped file. Unknown keys are rejected so a
//! typo never silently falls back to a default; any error names the file, the key path and what
//! was expected.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::{pose_from_xyz_rpy, Pose};

/// What went wrong reading a configuration or extrinsics file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    /// The YAML did not parse or a key had the wrong type / was unknown.
    #[error("{file}: at `{key}`: {message}")]
    Parse {
        file: PathBuf,
        key: String,
        message: String,
    },
    /// The YAML parsed but a value is out of its allowed range.
    #[error("{file}: at `{key}`: expected {expected}, got {got}")]
    Invalid {
        file: PathBuf,
        key: String,
        expected: String,
        got: String,
    },
}

impl ConfigError {
    /// The value at `key` in `file` is not what was `expected`.
    pub fn invalid(
        file: impl Into<PathBuf>,
        key: impl Into<String>,
        expected: &str,
        got: impl std::fmt::Display,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: file.into(),
            key: key.into(),
            expected: expected.into(),
            got: got.to_string(),
        }
    }
}

/// Parse a YAML file into `T`, reporting the key path of the first error.
pub fn load_yaml<T: serde::de::DeserializeOwned>(file: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Io {
        file: file.to_owned(),
        source,
    })?;
    parse_yaml(&text, file)
}

/// Parse YAML text into `T`; `file` is only used in error messages.
pub fn parse_yaml<T: serde::de::DeserializeOwned>(text: &str, file: &Path) -> Result<T, ConfigError> {
    let de = serde_yaml::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let mut message = inner.to_string();
        if let Some(loc) = inner.location() {
            message = format!("{message} (line {}, column {})", loc.line(), loc.column());
        }
        ConfigError::Parse {
            file: file.to_owned(),
            key: if key.is_empty() { ".".into() } else { key },
            message,
        }
    })
}

/// A pose in the configuration: translation in metres and roll-pitch-yaw in radians
/// (URDF convention: about fixed X, then Y, then Z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseConfig {
    pub fn to_pose(&self) -> Pose {
        pose_from_xyz_rpy(self.xyz, self.rpy)
    }
}

/// A parallel-jaw gripper, in its TCP frame (docs/design.md: origin midway between the pads,
/// z = approach, y = closing axis). All lengths in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// Human name, e.g. "xArm Gripper".
    pub model: String,
    /// Flange to TCP along the flange z axis.
    pub tcp_offset: f64,
    /// Smallest jaw opening the gripper can hold an object at.
    pub min_opening: f64,
    /// Largest jaw opening.
    pub max_opening: f64,
    /// Finger length along z, from the palm face to the fingertip.
    pub finger_length: f64,
    /// Finger size along x (across the closing direction).
    pub finger_width: f64,
    /// Finger thickness along y (the closing direction).
    pub finger_thickness: f64,
    /// Pad length along z; the pad is centred on the TCP and ends at the fingertip.
    pub pad_length: f64,
    /// Palm (gripper body) box behind the fingers: [x, y, z] extents.
    pub palm: [f64; 3],
    /// The gripper's own mass, kg: part of what its arm carries.
    pub mass: f64,
    /// Largest force each jaw presses with, N: the bound on each of its contact forces.
    pub grip_force: f64,
}

/// One arm of the cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmConfig {
    /// Name used in published messages, e.g. "xarm7".
    pub name: String,
    /// URDF file, relative to the configuration file's folder when not absolute.
    pub urdf: PathBuf,
    /// Link whose frame is the flange the gripper mounts on.
    pub flange_link: String,
    /// Arm base in the world frame.
    pub base: PoseConfig,
    /// Joint configuration IK starts from (URDF joint order).
    pub home: Vec<f64>,
    /// Rated payload at the flange, kg, the gripper included (the vendor's figure).
    pub payload: f64,
    pub gripper: GripperConfig,
    /// The arm driver's prefix of this arm's link and joint names (xarm_ros2's dual driver:
    /// `L_` and `R_`): published joint names and the base's TF frame carry it.
    #[serde(default)]
    pub prefix: String,
}

impl ArmConfig {
    /// The force this arm can carry beyond its gripper's weight, N, under `gravity` (m/s^2):
    /// what is left of its payload for the object.
    pub fn carry_force(&self, gravity: f64) -> f64 {
        (self.payload - self.gripper.mass).max(0.0) * gravity
    }
}

/// One camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Key of this camera in the extrinsics file.
    pub name: String,
    /// PointCloud2 topic.
    pub topic: String,
    /// frame_id the clouds carry.
    pub frame_id: String,
}

/// Axis-aligned box in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl BoxConfig {
    pub fn min_point(&self) -> Point3<f64> {
        Point3::from(self.min)
    }
    pub fn max_point(&self) -> Point3<f64> {
        Point3::from(self.max)
    }
    /// Whether `p` lies in the box, its faces included.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Parameters of the physical checks every published pair passes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerificationConfig {
    /// Coulomb friction coefficient at the pads.
    pub friction: f64,
    /// Mass of the object a plan verifies pairs for, kg, unless the request names one
    /// (`--mass`, the node's `object_mass`).
    pub object_mass: f64,
    /// Gravitational acceleration, m/s^2, along world -z.
    pub gravity: f64,
    /// Height of the lift the pairs must survive, m ...
    pub lift_height: f64,
    /// ... and its duration, s, on a smoothstep profile: peak acceleration `6 h / T^2`
    /// ([`VerificationConfig::lift_acceleration`]).
    pub lift_time: f64,
    /// Clearance the grippers must keep from the observed cloud and from each other, m.
    pub collision_margin: f64,
    /// A published pair must hold this many times the object's weight on the observed cloud
    /// (>= 1): observed contacts are not the true ones, and the excess covers the difference.
    pub load_safety: f64,
    /// A published pair must also be in force closure by at least this Ferrari-Canny margin
    /// (unit contact forces, torques over the object's radius; `ranked.closure_margin`): the
    /// wrench test asks about gravity only, and a pair that barely resists other wrenches holds
    /// by contact details the cloud does not pin down.
    #[serde(default = "default_min_closure_margin")]
    pub min_closure_margin: f64,
}

fn default_min_closure_margin() -> f64 {
    0.001
}

impl VerificationConfig {
    /// Peak upward acceleration of the configured lift, m/s^2: a smoothstep of height h over
    /// time T, `h (3 s^2 - 2 s^3)`, peaks at `6 h / T^2` (0 without a lift).
    pub fn lift_acceleration(&self) -> f64 {
        if self.lift_time > 0.0 {
            6.0 * self.lift_height / (self.lift_time * self.lift_time)
        } else {
            0.0
        }
    }

    /// The force a pair must resist to lift `mass` kg with the configured lift, world frame, N:
    /// its weight plus the inertia of the lift's peak acceleration.
    pub fn lift_force(&self, mass: f64) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -mass * (self.gravity + self.lift_acceleration()))
    }
}

/// The analytic sampler (`sampling::analytic`): antipodal grasps wherever a jaw fits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyticConfig {
    /// First contacts: the cloud's points thinned to one per cubic voxel of this edge, m (at
    /// or below the cloud's spacing: every point).
    pub contact_spacing: f64,
    /// Most first contacts whose grasps are verified, per gripper, shared over the features
    /// (handles, rims, edges) the fitting contacts make: a thin part keeps its share.
    pub contact_budget: usize,
    /// Approaches tried per contact, turned about the closing axis.
    pub rolls: usize,
    /// Single-arm grasps kept per gripper after verification and reach, shared over features.
    pub max_grasps: usize,
    /// Approach path tested for collision from the grasp back to here, m (the space the open
    /// gripper sweeps, exactly): at least the pre-grasp's `planner.approach_distance`, which
    /// the arm starts its approach from.
    pub backoff_distance: f64,
    /// Pairs whose grasp centres are closer than this are not tried, m.
    pub min_pair_separation: f64,
    /// Most pairs given the wrench test per plan.
    pub pair_budget: usize,
}

/// Planner selection and shared parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Seed of every random choice a plan makes.
    pub seed: u64,
    /// Pairs published, best first.
    pub top_k: usize,
    /// Pre-grasp back-off along the approach axis, m.
    pub approach_distance: f64,
    /// Two pairs whose grasps all lie within this distance (and 20 degrees) of each other count
    /// as one; only the better is published, m.
    pub distinct_distance: f64,
    pub analytic: AnalyticConfig,
    /// The learned sampler (optional section; each key optional, defaults as documented).
    #[serde(default)]
    pub diffusion: DiffusionConfig,
    /// Each arm's capability map, for dropping single grasps no arm reaches before pairing
    /// (optional section; each key optional).
    #[serde(default)]
    pub capability: CapabilityConfig,
}

/// Reach first (`reach::CapabilityMap`): which TCP positions and approaches each arm's IK
/// reaches, built once from its URDF and cached on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CapabilityConfig {
    /// Drop single grasps the arm's map refuses before pairing (false: only the cheap wrist
    /// bound).
    pub enabled: bool,
    /// Folder of the cached maps, relative to the configuration's folder; `null`:
    /// `$XDG_CACHE_HOME/dagdiff`, else `~/.cache/dagdiff`.
    pub cache_dir: Option<PathBuf>,
    /// Edge of the TCP-position voxels, m.
    pub voxel_size: f64,
    /// Approach directions (bins on a Fibonacci sphere).
    pub directions: usize,
    /// Random IK starts per cell after the neighbours' solutions and home.
    pub ik_attempts: usize,
}

impl Default for CapabilityConfig {
    fn default() -> Self {
        CapabilityConfig {
            enabled: true,
            cache_dir: None,
            voxel_size: 0.05,
            directions: 100,
            ik_attempts: 2,
        }
    }
}

impl CapabilityConfig {
    /// The folder the maps are cached in (`config_dir`: the configuration's folder).
    pub fn cache_folder(&self, config_dir: &std::path::Path) -> PathBuf {
        if let Some(dir) = &self.cache_dir {
            return config_dir.join(dir);
        }
        let home_cache = || std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache"));
        std::env::var_os("XDG_CACHE_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(home_cache)
            .unwrap_or_else(std::env::temp_dir)
            .join("dagdiff")
    }
}

/// The guided diffusion sampler (`sampling::diffusion`). The defaults were chosen from the T
/// sweeps in docs/design.md; the paper's values are in the comments of config/dagdiff.yaml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffusionConfig {
    /// Model folder (manifest.yaml, encoder.onnx, step.onnx), relative to the configuration's
    /// folder; `null` (the default) plans with the analytic sampler. A named folder that does not
    /// exist stops start-up.
    pub model: Option<PathBuf>,
    /// ONNX Runtime intra-op threads per session.
    pub threads: usize,
    /// Threads the batch is split across, each stepping its share through its own step
    /// session; 0: one per core. The samples do not depend on it, but for float rounding.
    pub sampler_threads: usize,
    /// Pairs sampled per plan (B).
    pub batch: usize,
    /// Annealed Langevin steps from the largest noise level to the smallest (T).
    pub steps: usize,
    /// The last this many steps add the collision head's guidance (t_c).
    pub collision_steps: usize,
    /// How the annealed steps space the noise levels.
    pub schedule: NoiseSchedule,
    /// Noise-free steps at the smallest noise level after annealing.
    pub fit_steps: usize,
    /// Langevin step as a fraction of sigma^2 (the step moves by step_size/2 * sigma^2 * score).
    pub step_size: f64,
    /// Scale of the injected noise (1 = exact Langevin; less concentrates on the modes).
    pub noise_scale: f64,
    /// Weight of the force-closure head's gradient (times phase^2: strong early, none late).
    pub fc_scale: f64,
    /// Weight of the collision head's gradient in the last collision_steps.
    pub collision_scale: f64,
    /// Initial grasp positions: normal around the cloud's centroid with this deviation, m.
    pub init_translation_std: f64,
    /// When no sampled pair passes verification, plan again with the analytic sampler (the
    /// evaluation's diffusion rows never fall back).
    pub fallback_analytic: bool,
    /// A sampled grasp that fails the single-grasp checks moves to the nearest antipodal grasp
    /// that passes them (`sampling::analytic::snap_to_grasp`), keeping its approach as far as it
    /// can; the pair tests then run as for any other pair.
    pub snap: bool,
    /// Farthest a sampled TCP may be from the cloud and still be snapped, m.
    pub snap_radius: f64,
    /// Cloud points nearest a sampled TCP tried as the snapped grasp's first contact.
    pub snap_points: usize,
    /// Approaches tried per snapped contact: the sample's own, then turned 45 degrees either
    /// way about the closing axis, 90, ...
    pub snap_rolls: usize,
    /// Besides the sampled pairs, test this many pairs made across samples (one sample's grasp
    /// for the first arm with another's for the second), those whose two grasps straddle the
    /// centre of gravity most squarely first. 0: the sampled pairs only.
    pub cross_pairs: usize,
}

impl Default for DiffusionConfig {
    fn default() -> Self {
        DiffusionConfig {
            model: None,
            threads: 1,
            sampler_threads: 0,
            batch: 64,
            steps: 15,
            collision_steps: 10,
            schedule: NoiseSchedule::Geometric,
            fit_steps: 0,
            step_size: 0.5,
            noise_scale: 0.5,
            fc_scale: 1.0,
            collision_scale: 1.0,
            init_translation_std: 0.25,
            fallback_analytic: true,
            snap: true,
            snap_radius: 0.06,
            snap_points: 8,
            snap_rolls: 8,
            cross_pairs: 128,
        }
    }
}

impl DiffusionConfig {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        c.at_least("planner.diffusion.threads".into(), self.threads, 1)?;
        c.at_least("planner.diffusion.batch".into(), self.batch, 1)?;
        c.at_least("planner.diffusion.steps".into(), self.steps, 1)?;
        c.positive("planner.diffusion.snap_radius".into(), self.snap_radius)?;
        c.at_least("planner.diffusion.snap_points".into(), self.snap_points, 1)?;
        c.at_least("planner.diffusion.snap_rolls".into(), self.snap_rolls, 1)?;
        if self.collision_steps > self.steps {
            return Err(c.fail(
                "planner.diffusion.collision_steps".into(),
                "at most planner.diffusion.steps",
                self.collision_steps,
            ));
        }
        c.positive("planner.diffusion.step_size".into(), self.step_size)?;
        c.non_negative("planner.diffusion.noise_scale".into(), self.noise_scale)?;
        c.non_negative("planner.diffusion.fc_scale".into(), self.fc_scale)?;
        c.non_negative("planner.diffusion.collision_scale".into(), self.collision_scale)?;
        c.positive(
            "planner.diffusion.init_translation_std".into(),
            self.init_translation_std,
        )?;
        Ok(())
    }
}

/// How the sampler's annealed steps walk down the noise levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSchedule {
    /// Diffusion time evenly from 1 down to 1/T (the paper's code): sigma ~ sqrt(t), so most
    /// steps sit at large noise and the last annealed step is still at sigma(1/T).
    LinearTime,
    /// Noise levels evenly in log sigma from sigma(1) down to the model's smallest (annealed
    /// Langevin as in NCSN): as many steps per halving of the noise at the end as at the start.
    Geometric,
}

/// Point-cloud preprocessing before planning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudConfig {
    /// Voxel edge of the downsampling, m.
    pub voxel: f64,
    /// Neighbours used for normal estimation.
    pub normal_neighbours: usize,
    /// Statistical outlier removal: neighbours and standard-deviation ratio.
    pub outlier_neighbours: usize,
    pub outlier_std_ratio: f64,
}

/// Robust kernel that weights ICP residuals, so that wrong correspondences (parts one camera
/// sees and the other does not) pull less than right ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobustKernel {
    /// Tukey's biweight: weight `(1 - (r/c)^2)^2` inside `c`, zero outside (rejects outliers).
    Tukey,
    /// Huber: weight 1 inside `c`, `c/|r|` outside (bounds their pull, never rejects).
    Huber,
}

/// Point-to-plane ICP that refines one camera's extrinsics against another's (`cloud::icp`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpConfig {
    /// Most Gauss-Newton iterations.
    pub max_iterations: usize,
    /// Correspondence distance of the first iteration, m: at least the largest misalignment
    /// expected (a calibration off by 1.5 cm and 1.5 deg moves points about 5 cm at 1.2 m).
    pub initial_max_distance: f64,
    /// Correspondence distance it shrinks to (halving once an iteration's step is small), m;
    /// also the distance within which a point counts towards the fitness.
    pub final_max_distance: f64,
    /// Residual weighting; its width is the current correspondence distance.
    pub kernel: RobustKernel,
    /// Converged when a step at the final distance moves less than this, m ...
    pub convergence_translation: f64,
    /// ... and rotates less than this, rad.
    pub convergence_rotation: f64,
    /// Correspondences whose normals differ by more than this are ignored (when the moving
    /// points have normals), rad.
    pub max_normal_angle: f64,
    /// Weight of the prior that the extrinsics are right, per unit of match weight: the total
    /// correction (translation, and rotation times the cloud's radius) is penalised like this
    /// share of a match per metre, so directions the overlap barely constrains stay put.
    pub prior_weight: f64,
    /// Neighbours used for each target normal (PCA; computed only for matched target points).
    pub normal_neighbours: usize,
    /// The moving cloud is thinned to one point per voxel of this edge before ICP, m.
    pub source_voxel: f64,
    /// Gate: least share of moving points with a correspondence within `final_max_distance`.
    pub min_fitness: f64,
    /// Gate: largest RMS point-to-plane residual of those inliers, m.
    pub max_rmse: f64,
    /// Gate: largest correction translation trusted, m (a 1.5 cm, 1.5 deg calibration error
    /// moves the object by up to 5 cm).
    pub max_correction_translation: f64,
    /// Gate: largest correction rotation trusted, rad.
    pub max_correction_rotation: f64,
    /// Gate: least constraint on the weakest rigid motion: the smallest eigenvalue of the
    /// inlier normal equations (rotations scaled by the inliers' RMS radius) per inlier; 1/3
    /// for normals spread over the sphere, 0 for a plane, which cannot tell a slide along it.
    pub min_constraint: f64,
    /// Gate: least drop of the fit's truncated cost (the share of camera2 points, each counted
    /// by its squared residual over the final distance, unmatched as 1) from the extrinsics as
    /// they are to the correction, per cm the correction moves camera2's points (RMS; counted
    /// up to twice the final distance, past which the truncated cost can drop no further).
    /// Where the cameras share too little surface, ICP slides on the noise of plane normals:
    /// measured 0.028 per cm at most (1.4 cm for 0.041, 3.1 cm for 0.004); fixing a real
    /// calibration error of 0.5 to 1.5 deg dropped it by 0.05-0.32 per cm.
    pub min_cost_drop: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        IcpConfig {
            max_iterations: 40,
            initial_max_distance: 0.08,
            final_max_distance: 0.01,
            kernel: RobustKernel::Tukey,
            convergence_translation: 1e-4,
            convergence_rotation: 1e-4,
            max_normal_angle: std::f64::consts::FRAC_PI_6,
            prior_weight: 0.0002,
            normal_neighbours: 12,
            source_voxel: 0.01,
            min_fitness: 0.25,
            max_rmse: 0.006,
            max_correction_translation: 0.08,
            max_correction_rotation: 0.0873,
            min_constraint: 0.015,
            min_cost_drop: 0.04,
        }
    }
}

/// Fusing the two cameras' clouds into one object cloud (`cloud::fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Refine the second camera against the first by ICP (false: trust the extrinsics).
    pub refine: bool,
    /// Points lower than this above the world z = 0 plane are table candidates for RANSAC, m.
    pub table_band: f64,
    /// Points within this distance of the fitted table plane (or below it) are removed, m.
    pub table_threshold: f64,
    /// RANSAC planes tried for the table.
    pub table_iterations: usize,
    /// ICP uses the points within this margin (xy) of the first camera's object, m.
    pub icp_region_margin: f64,
    /// Object clustering: points closer than this are connected, m.
    pub cluster_tolerance: f64,
    /// Smallest cluster kept as the object, points.
    pub min_cluster_points: usize,
    /// Object normals: PCA of the fused points within this radius of each point, m (about a
    /// dozen 5 mm voxels on a surface).
    pub normal_radius: f64,
    /// Most camera2 points ICP matches (thinned evenly): a few thousand constrain a rigid
    /// motion as well as all of them, and ICP's time grows with the count.
    pub icp_max_points: usize,
    /// Point-to-plane ICP of camera2 against camera1.
    pub icp: IcpConfig,
    /// The table top's known outline, whose edge faces anchor ICP.
    pub table_top: TableTopConfig,
    /// What the cameras saw as free, for verification on the fused cloud.
    pub free_space: FreeSpaceConfig,
    /// The steadiness of pad contacts' normals, for verification on the fused cloud.
    pub contact_normals: ContactNormalConfig,
    /// On the fused cloud the centre of gravity is estimated from the seen sides only: pairs
    /// must hold with it anywhere within this distance across gravity (a square of this
    /// half-side about the estimate), m. 0: at the estimate only. A lopsided object seen from
    /// opposite sides is held within at least 1 cm of its estimate whatever this says
    /// (`plan::verify::observed_centre`).
    pub centre_tolerance: f64,
}

/// The table top the objects stand on, as the cell is built: its top is the world's z = 0
/// over an axis-aligned rectangle, and its four vertical edge faces reach `thickness` below.
/// With `anchor`, ICP matches camera2's view of those faces against them as well as against
/// camera1's points: a camera beyond the other corner of the table sees edge faces camera1
/// does not, and without them the two views share only horizontal planes (the table top, the
/// objects' tops), which fix neither the slides nor the yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableTopConfig {
    /// Match camera2's view of the edge faces against them (false: against camera1 alone).
    pub anchor: bool,
    /// Centre of the top's rectangle in the world xy plane, m.
    pub centre: [f64; 2],
    /// Its extent along world x and y, m.
    pub size: [f64; 2],
    /// Height of the edge faces below the top, m.
    pub thickness: f64,
}

impl Default for TableTopConfig {
    fn default() -> Self {
        TableTopConfig {
            anchor: true,
            centre: [0.0, 0.0],
            size: [1.2, 0.8],
            thickness: 0.04,
        }
    }
}

/// On a fused cloud, a pad contact counts only where its normal is the same at two scales
/// (`plan::verify::ContactNormalCheck`). Measured on opposite cameras with
/// `fusion.normal_radius: 0.02`: without it 15 pairs were published, 6 holding on the true mesh
/// (the drone frame's 7 all failing); with it at 40 deg, 8, 7 holding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactNormalConfig {
    /// Check it (false: the cloud's normal is trusted as it is).
    pub check: bool,
    /// The two PCA radii, m.
    pub radii: [f64; 2],
    /// Largest angle between the cloud's normal and the two PCA normals, any two, rad.
    pub max_angle: f64,
}

impl Default for ContactNormalConfig {
    fn default() -> Self {
        ContactNormalConfig {
            check: true,
            radii: [0.01, 0.02],
            max_angle: 40f64.to_radians(),
        }
    }
}

impl ContactNormalConfig {
    /// The check to run, when on.
    pub fn check(&self) -> Option<crate::plan::verify::ContactNormalCheck> {
        self.check.then_some(crate::plan::verify::ContactNormalCheck {
            radii: self.radii,
            max_angle: self.max_angle,
        })
    }
}

/// The free-space model of the cameras' views (`cloud::views`): on a fused cloud, every single
/// grasp's open gripper, at the grasp and along its approach back-off, and the space its pads
/// cross closing onto their contacts, must lie where some camera saw empty space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FreeSpaceConfig {
    /// Check grasps planned on fused camera clouds against the views (false: unseen space
    /// counts as free, as on a complete cloud).
    pub check: bool,
    /// Angle of a view's direction bins, rad: at least the camera's pixel pitch (a D455 at
    /// 848 x 480: 0.13 deg; decimated by 2: 0.26 deg), or bins between pixels stay empty.
    pub bin_angle: f64,
    /// Depth within this of an observed surface counts as at it, m: depth noise, and each
    /// bin's nearest of several noisy depths, put observed surfaces nearer than they are.
    pub margin: f64,
    /// A closing pad's travel must be seen empty up to this short of its contact, m.
    pub travel_stop: f64,
    /// A pad may press only a face some camera saw, from the pad's side, within this angle of
    /// the face's outward direction (towards the pad), rad: the underside of a part seen from
    /// above is where no camera looked, whatever the free-space margin lets through.
    pub face_angle: f64,
}

impl Default for FreeSpaceConfig {
    fn default() -> Self {
        FreeSpaceConfig {
            check: true,
            bin_angle: 0.4f64.to_radians(),
            margin: 0.01,
            travel_stop: 0.003,
            face_angle: 80f64.to_radians(),
        }
    }
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            refine: true,
            table_band: 0.04,
            table_threshold: 0.008,
            table_iterations: 100,
            icp_region_margin: 0.1,
            cluster_tolerance: 0.015,
            min_cluster_points: 50,
            normal_radius: 0.01,
            icp_max_points: 1500,
            icp: IcpConfig::default(),
            table_top: TableTopConfig::default(),
            free_space: FreeSpaceConfig::default(),
            contact_normals: ContactNormalConfig::default(),
            centre_tolerance: 0.0,
        }
    }
}

/// The ROS node (`dagdiff node`): topics, cloud pairing, markers. The whole section is optional;
/// each key defaults to the value documented in `config/dagdiff.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    /// ROS node name.
    pub name: String,
    /// Largest stamp difference between the two cameras' clouds planned together, s.
    pub slop: f64,
    /// A camera silent this long makes the node plan from the other alone (with a warning), s.
    /// A camera never heard from is timed from the first cloud of either camera.
    pub camera_timeout: f64,
    /// dagdiff_msgs/DualGraspArray output (reliable, keep-last 10); a relative name resolves
    /// under the node's namespace (`-r __ns:=/cell1`: /cell1/dual_grasps).
    pub grasps_topic: String,
    /// visualization_msgs/MarkerArray of the top pairs' grippers.
    pub markers_topic: String,
    /// sensor_msgs/PointCloud2 of the fused object cloud planned on.
    pub object_topic: String,
    /// Pairs drawn as markers, best first.
    pub marker_pairs: usize,
    /// Publish world -> each arm's base link on /tf_static beside the cameras' transforms. Off
    /// when the arm driver's own URDF already places the bases in the world frame.
    pub publish_arm_bases: bool,
    /// `stream`: plan every cloud pair; `on_request`: plan only for `plan_dual_grasps` goals.
    pub mode: NodeMode,
}

/// When the node plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeMode {
    /// Every cloud pair, published on the grasps topic (and goals answered as they come).
    Stream,
    /// Only the first cloud pair after each `plan_dual_grasps` goal.
    OnRequest,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            name: "dagdiff".into(),
            slop: 0.05,
            camera_timeout: 1.0,
            grasps_topic: "dual_grasps".into(),
            markers_topic: "dual_grasps/markers".into(),
            object_topic: "dual_grasps/object".into(),
            marker_pairs: 3,
            publish_arm_bases: true,
            mode: NodeMode::Stream,
        }
    }
}

impl NodeConfig {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        {
            return Err(c.fail(
                "node.name".into(),
                "a ROS node name (letters, digits, underscores)",
                &self.name,
            ));
        }
        c.non_negative("node.slop".into(), self.slop)?;
        c.positive("node.camera_timeout".into(), self.camera_timeout)?;
        for (key, topic) in [
            ("node.grasps_topic", &self.grasps_topic),
            ("node.markers_topic", &self.markers_topic),
            ("node.object_topic", &self.object_topic),
        ] {
            let valid = !topic.is_empty()
                && !topic.ends_with('/')
                && !topic.contains("//")
                && topic
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "_/".contains(ch));
            if !valid {
                return Err(c.fail(
                    key.into(),
                    "a topic name like dual_grasps (relative: under the node's namespace) or /dual_grasps",
                    topic,
                ));
            }
        }
        Ok(())
    }
}

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Frame every published pose is in.
    pub world_frame: String,
    /// AprilTag extrinsics file, relative to the configuration file's folder when not absolute.
    pub extrinsics: PathBuf,
    /// Exactly two arms.
    pub arms: Vec<ArmConfig>,
    /// One or two cameras.
    pub cameras: Vec<CameraConfig>,
    /// Points outside this box (world frame) are dropped before planning.
    pub workspace: BoxConfig,
    pub cloud: CloudConfig,
    pub verification: VerificationConfig,
    pub planner: PlannerConfig,
    /// Two-camera fusion (optional section; each key optional, defaults as documented).
    #[serde(default)]
    pub fusion: FusionConfig,
    /// The ROS node; optional, defaults as documented.
    #[serde(default)]
    pub node: NodeConfig,
    /// Folder the configuration was read from; relative paths resolve against it.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// Collects range errors with their key paths.
struct Check<'a> {
    file: &'a Path,
}

impl Check<'_> {
    fn fail(&self, key: String, expected: &str, got: impl std::fmt::Display) -> ConfigError {
        ConfigError::invalid(self.file, key, expected, got)
    }
    fn positive(&self, key: String, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, "a finite number > 0", v))
        }
    }
    fn non_negative(&self, key: String, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, "a finite number >= 0", v))
        }
    }
    fn at_least(&self, key: String, v: usize, min: usize) -> Result<(), ConfigError> {
        if v >= min {
            Ok(())
        } else {
            Err(self.fail(key, &format!("an integer >= {min}"), v))
        }
    }
    fn finite(&self, key: String, v: &[f64]) -> Result<(), ConfigError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.fail(key, "finite numbers", format!("{v:?}")))
        }
    }
}

impl VerificationConfig {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        c.positive("verification.friction".into(), self.friction)?;
        c.positive("verification.object_mass".into(), self.object_mass)?;
        c.non_negative("verification.gravity".into(), self.gravity)?;
        c.non_negative("verification.lift_height".into(), self.lift_height)?;
        c.non_negative("verification.lift_time".into(), self.lift_time)?;
        if self.lift_height > 0.0 && self.lift_time <= 0.0 {
            return Err(c.fail(
                "verification.lift_time".into(),
                "a duration above 0 s for a lift_height above 0",
                self.lift_time,
            ));
        }
        c.non_negative("verification.collision_margin".into(), self.collision_margin)?;
        if !(self.load_safety.is_finite() && self.load_safety >= 1.0) {
            return Err(c.fail(
                "verification.load_safety".into(),
                "a finite number >= 1",
                self.load_safety,
            ));
        }
        c.non_negative("verification.min_closure_margin".into(), self.min_closure_margin)?;
        Ok(())
    }
}

impl ArmConfig {
    fn validate(&self, c: &Check, key: &str) -> Result<(), ConfigError> {
        if self.name.trim().is_empty() {
            return Err(c.fail(format!("{key}.name"), "a non-empty name", "\"\""));
        }
        c.finite(format!("{key}.base.xyz"), &self.base.xyz)?;
        c.finite(format!("{key}.base.rpy"), &self.base.rpy)?;
        c.finite(format!("{key}.home"), &self.home)?;
        self.gripper.validate(c, &format!("{key}.gripper"))?;
        if !(self.payload.is_finite() && self.payload > self.gripper.mass) {
            return Err(c.fail(
                format!("{key}.payload"),
                "a payload in kg above the gripper's mass (arms[].gripper.mass)",
                self.payload,
            ));
        }
        Ok(())
    }
}

impl GripperConfig {
    fn validate(&self, c: &Check, key: &str) -> Result<(), ConfigError> {
        for (name, v) in [
            ("tcp_offset", self.tcp_offset),
            ("max_opening", self.max_opening),
            ("finger_length", self.finger_length),
            ("finger_width", self.finger_width),
            ("finger_thickness", self.finger_thickness),
            ("pad_length", self.pad_length),
        ] {
            c.positive(format!("{key}.{name}"), v)?;
        }
        c.non_negative(format!("{key}.min_opening"), self.min_opening)?;
        if self.min_opening >= self.max_opening {
            return Err(c.fail(
                format!("{key}.min_opening"),
                "less than max_opening",
                self.min_opening,
            ));
        }
        if self.pad_length > self.finger_length {
            return Err(c.fail(
                format!("{key}.pad_length"),
                "at most finger_length",
                self.pad_length,
            ));
        }
        for (i, v) in self.palm.iter().enumerate() {
            c.positive(format!("{key}.palm[{i}]"), *v)?;
        }
        c.non_negative(format!("{key}.mass"), self.mass)?;
        c.positive(format!("{key}.grip_force"), self.grip_force)?;
        Ok(())
    }
}

impl FusionConfig {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        c.positive("fusion.table_band".into(), self.table_band)?;
        c.positive("fusion.table_threshold".into(), self.table_threshold)?;
        c.at_least("fusion.table_iterations".into(), self.table_iterations, 1)?;
        c.non_negative("fusion.icp_region_margin".into(), self.icp_region_margin)?;
        c.positive("fusion.cluster_tolerance".into(), self.cluster_tolerance)?;
        c.at_least("fusion.min_cluster_points".into(), self.min_cluster_points, 1)?;
        c.positive("fusion.normal_radius".into(), self.normal_radius)?;
        c.at_least("fusion.icp_max_points".into(), self.icp_max_points, 6)?;
        let i = &self.icp;
        c.at_least("fusion.icp.max_iterations".into(), i.max_iterations, 1)?;
        c.positive("fusion.icp.final_max_distance".into(), i.final_max_distance)?;
        if !(i.initial_max_distance.is_finite() && i.initial_max_distance >= i.final_max_distance) {
            return Err(c.fail(
                "fusion.icp.initial_max_distance".into(),
                "a finite number >= fusion.icp.final_max_distance",
                i.initial_max_distance,
            ));
        }
        c.positive(
            "fusion.icp.convergence_translation".into(),
            i.convergence_translation,
        )?;
        c.positive("fusion.icp.convergence_rotation".into(), i.convergence_rotation)?;
        c.positive("fusion.icp.max_normal_angle".into(), i.max_normal_angle)?;
        c.non_negative("fusion.icp.prior_weight".into(), i.prior_weight)?;
        c.at_least("fusion.icp.normal_neighbours".into(), i.normal_neighbours, 3)?;
        c.positive("fusion.icp.source_voxel".into(), i.source_voxel)?;
        for (key, v, what) in [
            ("min_fitness", i.min_fitness, "a share in [0, 1]"),
            ("min_constraint", i.min_constraint, "a share in [0, 1]"),
            // The truncated cost is a share of camera2's points, so a drop per cm is one too.
            ("min_cost_drop", i.min_cost_drop, "a cost drop per cm in [0, 1]"),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(c.fail(format!("fusion.icp.{key}"), what, v));
            }
        }
        c.positive("fusion.icp.max_rmse".into(), i.max_rmse)?;
        c.non_negative(
            "fusion.icp.max_correction_translation".into(),
            i.max_correction_translation,
        )?;
        c.non_negative(
            "fusion.icp.max_correction_rotation".into(),
            i.max_correction_rotation,
        )?;
        let t = &self.table_top;
        c.finite("fusion.table_top.centre".into(), &t.centre)?;
        for (i, v) in t.size.iter().enumerate() {
            c.positive(format!("fusion.table_top.size[{i}]"), *v)?;
        }
        c.positive("fusion.table_top.thickness".into(), t.thickness)?;
        let f = &self.free_space;
        if !(f.bin_angle > 0.0 && f.bin_angle <= 0.1) {
            return Err(c.fail(
                "fusion.free_space.bin_angle".into(),
                "an angle in (0, 0.1] rad",
                f.bin_angle,
            ));
        }
        c.non_negative("fusion.free_space.margin".into(), f.margin)?;
        c.non_negative("fusion.free_space.travel_stop".into(), f.travel_stop)?;
        if !(f.face_angle > 0.0 && f.face_angle <= std::f64::consts::FRAC_PI_2) {
            return Err(c.fail(
                "fusion.free_space.face_angle".into(),
                "an angle in (0, pi/2] rad",
                f.face_angle,
            ));
        }
        c.non_negative("fusion.centre_tolerance".into(), self.centre_tolerance)?;
        let n = &self.contact_normals;
        for (i, r) in n.radii.iter().enumerate() {
            c.positive(format!("fusion.contact_normals.radii[{i}]"), *r)?;
        }
        if !(n.max_angle > 0.0 && n.max_angle <= std::f64::consts::FRAC_PI_2) {
            return Err(c.fail(
                "fusion.contact_normals.max_angle".into(),
                "an angle in (0, pi/2] rad",
                n.max_angle,
            ));
        }
        Ok(())
    }
}

impl Config {
    /// Read and validate a configuration file.
    pub fn load(file: &Path) -> Result<Config, ConfigError> {
        let mut cfg: Config = load_yaml(file)?;
        cfg.base_dir = file.parent().map(Path::to_owned).unwrap_or_default();
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// Parse and validate configuration text (tests, embedded defaults).
    pub fn from_yaml(text: &str, file: &Path) -> Result<Config, ConfigError> {
        let mut cfg: Config = parse_yaml(text, file)?;
        cfg.base_dir = file.parent().map(Path::to_owned).unwrap_or_default();
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// A path from the file, resolved against the configuration's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_owned()
        } else {
            self.base_dir.join(p)
        }
    }

    fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let c = Check { file };
        if self.world_frame.trim().is_empty() {
            return Err(c.fail("world_frame".into(), "a non-empty frame name", "\"\""));
        }
        if self.arms.len() != 2 {
            return Err(c.fail(
                "arms".into(),
                "exactly two arms",
                format!("{} arms", self.arms.len()),
            ));
        }
        if self.arms[0].name == self.arms[1].name {
            return Err(c.fail(
                "arms[1].name".into(),
                "a name different from arms[0].name",
                &self.arms[1].name,
            ));
        }
        for (i, arm) in self.arms.iter().enumerate() {
            arm.validate(&c, &format!("arms[{i}]"))?;
        }
        if self.cameras.is_empty() || self.cameras.len() > 2 {
            return Err(c.fail(
                "cameras".into(),
                "one or two cameras",
                format!("{} cameras", self.cameras.len()),
            ));
        }
        for (i, cam) in self.cameras.iter().enumerate() {
            if !cam.topic.starts_with('/') {
                return Err(c.fail(
                    format!("cameras[{i}].topic"),
                    "an absolute topic name starting with '/'",
                    &cam.topic,
                ));
            }
            if cam.frame_id.is_empty() {
                return Err(c.fail(format!("cameras[{i}].frame_id"), "a non-empty frame id", "\"\""));
            }
        }
        self.planner.diffusion.validate(&c)?;
        c.finite("workspace.min".into(), &self.workspace.min)?;
        c.finite("workspace.max".into(), &self.workspace.max)?;
        for i in 0..3 {
            if self.workspace.min[i] >= self.workspace.max[i] {
                return Err(c.fail(
                    format!("workspace.max[{i}]"),
                    "greater than workspace.min",
                    self.workspace.max[i],
                ));
            }
        }
        c.positive("cloud.voxel".into(), self.cloud.voxel)?;
        c.at_least("cloud.normal_neighbours".into(), self.cloud.normal_neighbours, 3)?;
        c.at_least(
            "cloud.outlier_neighbours".into(),
            self.cloud.outlier_neighbours,
            1,
        )?;
        c.positive("cloud.outlier_std_ratio".into(), self.cloud.outlier_std_ratio)?;
        self.verification.validate(&c)?;
        let p = &self.planner;
        c.at_least("planner.top_k".into(), p.top_k, 1)?;
        c.non_negative("planner.approach_distance".into(), p.approach_distance)?;
        c.non_negative("planner.distinct_distance".into(), p.distinct_distance)?;
        let a = &p.analytic;
        c.positive("planner.analytic.contact_spacing".into(), a.contact_spacing)?;
        c.at_least("planner.analytic.contact_budget".into(), a.contact_budget, 1)?;
        c.at_least("planner.analytic.rolls".into(), a.rolls, 1)?;
        c.at_least("planner.analytic.max_grasps".into(), a.max_grasps, 2)?;
        c.non_negative("planner.analytic.backoff_distance".into(), a.backoff_distance)?;
        if a.backoff_distance < p.approach_distance {
            // The arm approaches from the pre-grasp: an unchecked stretch of it may be in the object.
            return Err(c.fail(
                "planner.analytic.backoff_distance".into(),
                "at least planner.approach_distance (the approach from the pre-grasp is checked)",
                a.backoff_distance,
            ));
        }
        c.non_negative(
            "planner.analytic.min_pair_separation".into(),
            a.min_pair_separation,
        )?;
        c.at_least("planner.analytic.pair_budget".into(), a.pair_budget, 1)?;
        let m = &p.capability;
        c.positive("planner.capability.voxel_size".into(), m.voxel_size)?;
        c.at_least("planner.capability.directions".into(), m.directions, 1)?;
        self.fusion.validate(&c)?;
        self.node.validate(&c)?;
        Ok(())
    }
}
