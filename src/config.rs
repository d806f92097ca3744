//! The node's configuration: `config/dagdiff.yaml`, typed and validated.
//!
//! Every key is documented, with its default, in the shipped file. Unknown keys are rejected so a
//! typo never silently falls back to a default; any error names the file, the key path and what
//! was expected.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::cell::CameraParams;
pub use crate::cloud::fusion::{ContactNormalParams, FusionParams, TableTopParams};
pub use crate::cloud::icp::{IcpParams, RobustKernel};
pub use crate::cloud::prepare::CloudParams;
pub use crate::cloud::views::FreeSpaceParams;
pub use crate::geometry::{Aabb, XyzRpy};
pub use crate::gripper::GripperParams;
pub use crate::plan::PlannerParams;
pub use crate::reach::{ArmParams, CapabilityFilterParams};
pub use crate::sampling::analytic::AnalyticParams;
pub use crate::sampling::diffusion::{DiffusionParams, NoiseSchedule};
pub use crate::verify::VerificationParams;
pub use crate::yaml::{load_yaml, parse_yaml, ConfigError};

impl DiffusionParams {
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

/// The ROS node (`dagdiff node`): topics, cloud pairing, markers. The whole section is optional;
/// each key defaults to the value documented in `config/dagdiff.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeParams {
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

impl Default for NodeParams {
    fn default() -> Self {
        NodeParams {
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

impl NodeParams {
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
    pub arms: Vec<ArmParams>,
    /// One or two cameras.
    pub cameras: Vec<CameraParams>,
    /// Points outside this box (world frame) are dropped before planning.
    pub workspace: Aabb,
    /// Point-cloud preprocessing before planning.
    pub cloud: CloudParams,
    /// How pairs are verified: friction, object mass, the lift they must survive, clearances.
    pub verification: VerificationParams,
    /// Which planner runs, and its parameters.
    pub planner: PlannerParams,
    /// Two-camera fusion (optional section; each key optional, defaults as documented).
    #[serde(default)]
    pub fusion: FusionParams,
    /// The ROS node; optional, defaults as documented.
    #[serde(default)]
    pub node: NodeParams,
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

impl VerificationParams {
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

impl ArmParams {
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

impl GripperParams {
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

impl FusionParams {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        c.positive("fusion.table_band".into(), self.table_band)?;
        c.positive("fusion.table_threshold".into(), self.table_threshold)?;
        c.at_least("fusion.table_iterations".into(), self.table_iterations, 1)?;
        c.non_negative("fusion.icp_region_margin".into(), self.icp_region_margin)?;
        c.positive("fusion.cluster_tolerance".into(), self.cluster_tolerance)?;
        c.at_least("fusion.min_cluster_points".into(), self.min_cluster_points, 1)?;
        c.positive("fusion.normal_radius".into(), self.normal_radius)?;
        c.at_least("fusion.icp_max_points".into(), self.icp_max_points, 6)?;
        self.icp.validate(c)?;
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
        self.contact_normals.validate(c)?;
        Ok(())
    }
}

impl IcpParams {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        let i = self;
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
        Ok(())
    }
}

impl ContactNormalParams {
    fn validate(&self, c: &Check) -> Result<(), ConfigError> {
        let n = self;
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
        crate::yaml::resolve_path(&self.base_dir, p)
    }

    fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        // In the file's order, so the first bad key reported is the first in the file.
        let c = Check { file };
        self.validate_cell(&c)?;
        self.planner.diffusion.validate(&c)?;
        self.validate_cloud(&c)?;
        self.verification.validate(&c)?;
        self.validate_planner(&c)?;
        self.fusion.validate(&c)?;
        self.node.validate(&c)?;
        Ok(())
    }

    /// The world frame, the two arms and the cameras.
    fn validate_cell(&self, c: &Check) -> Result<(), ConfigError> {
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
            arm.validate(c, &format!("arms[{i}]"))?;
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
        Ok(())
    }

    /// The workspace box and the cloud preparation.
    fn validate_cloud(&self, c: &Check) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// The planner's shared keys, the analytic sampler and the capability maps.
    fn validate_planner(&self, c: &Check) -> Result<(), ConfigError> {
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
        Ok(())
    }
}

impl From<Config> for crate::plan::PlanParams {
    fn from(cfg: Config) -> Self {
        crate::plan::PlanParams {
            world_frame: cfg.world_frame,
            arms: cfg.arms,
            workspace: cfg.workspace,
            cloud: cfg.cloud,
            verification: cfg.verification,
            planner: cfg.planner,
            fusion: cfg.fusion,
            base_dir: cfg.base_dir,
        }
    }
}

impl crate::reach::Cell {
    /// Load both arms of a configuration (URDF paths resolve against its folder).
    pub fn from_config(cfg: &Config) -> Result<crate::reach::Cell, crate::reach::ReachError> {
        crate::reach::Cell::new(&cfg.arms, &cfg.base_dir, cfg.verification.collision_margin)
    }
}

impl crate::cloud::fusion::FusionSetup {
    /// The settings a configuration file gives.
    pub fn from_config(cfg: &Config) -> Self {
        crate::cloud::fusion::FusionSetup {
            world_frame: cfg.world_frame.clone(),
            workspace: cfg.workspace,
            cloud: cfg.cloud,
            fusion: cfg.fusion,
            cameras: cfg.cameras.clone(),
        }
    }
}
