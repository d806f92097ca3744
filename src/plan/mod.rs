//! The planning pipeline: candidates, verification on the observed cloud, reachability, ranking.
//!
//! The ROS node, `dagdiff plan`, bag replay and the evaluation harness all call
//! [`Planner::plan`]; only the edges differ.

mod publish;
pub mod report;
pub use crate::verify;

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud::fusion::FusionParams;
use crate::cloud::index::PointIndex;
use crate::cloud::prepare::CloudParams;
use crate::cloud::views::FreeSpace;
use crate::cloud::ObjectCloud;
use crate::geometry::Aabb;
use crate::geometry::Pose;
use crate::gripper::Gripper;
use crate::model::{GraspModel, ModelError};
use crate::quality::wrench::WrenchTest;
use crate::reach::{ArmParams, CapabilityFilterParams};
use crate::reach::{CapabilityParams, Cell, ReachError};
use crate::sampling::analytic::AnalyticParams;
use crate::sampling::analytic::{self, AnalyticCandidates, ReachTest, SampleLimits};
use crate::sampling::diffusion::DiffusionParams;
use crate::sampling::diffusion::{self, DiffusionSample, Guidance};
use crate::verify::VerificationParams;
pub use report::PairCounts;
pub use verify::cell_wrench_test;
use verify::{CloudScene, Grasp, GraspReject};

/// Planner selection and shared parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerParams {
    /// Seed of every random choice a plan makes.
    pub seed: u64,
    /// Pairs published, best first.
    pub top_k: usize,
    /// Pre-grasp back-off along the approach axis, m.
    pub approach_distance: f64,
    /// Two pairs whose grasps all lie within this distance (and 20 degrees) of each other count
    /// as one; only the better is published, m.
    pub distinct_distance: f64,
    /// The analytic sampler: where jaws fit and how many grasps and pairs it keeps.
    pub analytic: AnalyticParams,
    /// The learned sampler (optional section; each key optional, defaults as documented).
    #[serde(default)]
    pub diffusion: DiffusionParams,
    /// Each arm's capability map, for dropping single grasps no arm reaches before pairing
    /// (optional section; each key optional).
    #[serde(default)]
    pub capability: CapabilityFilterParams,
}

/// The shipped values (`config/dagdiff.yaml`'s `planner` section).
impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams {
            seed: 0,
            top_k: 10,
            approach_distance: 0.10,
            distinct_distance: 0.02,
            analytic: AnalyticParams::default(),
            diffusion: DiffusionParams::default(),
            capability: CapabilityFilterParams::default(),
        }
    }
}

/// Everything a plan needs from the configuration file: the cell's arms and workspace, cloud
/// preparation, verification, the samplers, and the fused-cloud checks. `config::Config`
/// converts into it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanParams {
    /// Frame every published pose is in.
    pub world_frame: String,
    /// The two arms, each with its gripper.
    pub arms: Vec<ArmParams>,
    /// Points outside this box (world frame) are dropped before planning.
    pub workspace: Aabb,
    /// Cloud preparation.
    pub cloud: CloudParams,
    /// The physical checks every published pair passes.
    pub verification: VerificationParams,
    /// The samplers and ranking.
    pub planner: PlannerParams,
    /// The free-space and contact-normal checks of fused camera clouds.
    pub fusion: FusionParams,
    /// Folder relative paths (the model, the capability cache) resolve against.
    pub base_dir: PathBuf,
}

impl PlanParams {
    /// A path from the configuration, resolved against its folder.
    pub fn resolve(&self, p: &std::path::Path) -> PathBuf {
        crate::yaml::resolve_path(&self.base_dir, p)
    }
}

/// Which sampler produced the candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// The analytic (DG16M-style) antipodal sampler.
    Analytic,
    /// The learned diffusion model.
    Diffusion,
}

impl PlannerKind {
    /// The name reports and DualGraspArray.planner give it: "analytic" or "diffusion".
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Analytic => "analytic",
            PlannerKind::Diffusion => "diffusion",
        }
    }
}

/// The sampler a plan uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampler {
    /// Antipodal grasps, every pair within the budget (DG16M).
    Analytic,
    /// The learned model with these guidance terms.
    Diffusion(Guidance),
}

impl Sampler {
    /// The planner a report names for this sampler.
    pub fn kind(self) -> PlannerKind {
        match self {
            Sampler::Analytic => PlannerKind::Analytic,
            Sampler::Diffusion(_) => PlannerKind::Diffusion,
        }
    }
}

/// What the model said about a candidate pair (diffusion only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelScore {
    /// Energy at the smallest noise level (lower is better).
    pub energy: f64,
    /// Force-closure head, sigmoid of its logit.
    pub fc_probability: f64,
    /// Collision head, the larger of the two grippers' probabilities.
    pub collision_probability: f64,
}

/// Fewest object points a plan samples on: below it there is no object to grasp.
pub const MIN_CLOUD_POINTS: usize = 10;

/// One arm's part of a published pair.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmGrasp {
    /// Arm name from the configuration.
    pub arm: String,
    /// TCP pose at the grasp, in the plan's frame.
    pub tcp: Pose,
    /// TCP backed off along its approach by `planner.approach_distance`.
    pub pregrasp: Pose,
    /// Jaw opening at contact, m.
    pub width: f64,
    /// IK solution at the grasp, URDF joint order (empty when reachability is off).
    pub joint_positions: Vec<f64>,
    /// IK solution at the pre-grasp (empty when reachability is off).
    pub pregrasp_joint_positions: Vec<f64>,
    /// The names of the joints above, same order: the arm's `prefix` and the URDF's names
    /// (empty when reachability is off).
    pub joint_names: Vec<String>,
}

/// A verified, ranked pair.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedPair {
    /// One entry per arm, in configuration order.
    pub arms: [ArmGrasp; 2],
    /// The two grasps as sampled (contacts included), index = arm index.
    pub grasps: [Grasp; 2],
    /// Ranking score, higher is better.
    pub score: f64,
    /// Model energy (None for the analytic planner).
    pub energy: Option<f64>,
    /// Force-closure head (None for the analytic planner).
    pub fc_probability: Option<f64>,
    /// Collision head, larger of the two grippers (None for the analytic planner).
    pub collision_probability: Option<f64>,
    /// Wrench-test margin: times the object's weight the pair holds, minus one.
    pub fc_margin: f64,
    /// Ferrari-Canny epsilon of the four contacts (torque scaled by the object radius).
    pub closure_margin: f64,
    /// The dual-arm wrench test passed on the observed cloud.
    pub force_closure: bool,
    /// Reachability score of the chosen arm assignment (None when reachability is off).
    pub reach_score: Option<f64>,
}

/// What a plan did and what it found.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Frame of every pose in the report: the cloud's frame.
    pub frame_id: String,
    /// Which sampler produced the candidates.
    pub planner: PlannerKind,
    /// The object mass every pair was verified for, kg.
    pub object_mass: f64,
    /// The two arms' names, in configuration order.
    pub arms: [String; 2],
    /// Points of the object cloud planned on.
    pub cloud_points: usize,
    /// Seconds from the cloud handed in to the ranked list.
    pub planning_time: f64,
    /// Pairs sampled before verification.
    pub candidates: usize,
    /// Single-arm grasps found per arm.
    pub single_grasps: [usize; 2],
    /// Per arm, what the single-grasp search found and refused: what says why none was found.
    pub grasp_search: [GraspSearch; 2],
    /// What verification kept and dropped.
    pub counts: PairCounts,
    /// Best first, at most `top_k`.
    pub pairs: Vec<RankedPair>,
}

/// What the single-grasp search found for one arm's gripper and why it refused the rest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GraspSearch {
    /// First contacts across a part this gripper's jaws fit (the analytic sampler's jaw-fit
    /// stage; a learned sampler's proposals are not counted here).
    pub fitting: usize,
    /// Grasps refused by the single-grasp checks, by reason (`GraspReject as usize`).
    pub rejected: [usize; GraspReject::COUNT],
    /// Verified grasps the arm cannot reach.
    pub unreachable: usize,
}

impl PlanReport {
    /// The report of a plan on `cloud` that has found nothing yet.
    pub fn empty(planner: &Planner, cloud: &ObjectCloud) -> PlanReport {
        PlanReport {
            frame_id: cloud.frame_id.clone(),
            planner: PlannerKind::Analytic,
            object_mass: planner.cfg.verification.object_mass,
            arms: [0, 1].map(|k| planner.cfg.arms[k].name.clone()),
            cloud_points: cloud.len(),
            planning_time: 0.0,
            candidates: 0,
            single_grasps: [0, 0],
            grasp_search: [GraspSearch::default(); 2],
            counts: PairCounts::default(),
            pairs: Vec::new(),
        }
    }

    /// Records the single grasps of `cands` and what verification made of their pairs.
    pub fn record(&mut self, cands: &AnalyticCandidates, published: Published) {
        self.single_grasps = [cands.grasps[0].len(), cands.grasps[1].len()];
        self.grasp_search = [0, 1].map(|k| GraspSearch {
            fitting: cands.fitting[k],
            rejected: cands.rejected[k],
            unreachable: cands.unreachable[k],
        });
        self.counts = published.counts;
        self.pairs = published.pairs;
    }
}

/// What verification made of a set of candidate pairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Published {
    /// What verification kept and dropped.
    pub counts: PairCounts,
    /// Best first, at most `top_k`.
    pub pairs: Vec<RankedPair>,
}

/// Errors building a planner.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// An arm's URDF, chain or capability map did not load.
    #[error(transparent)]
    Reach(#[from] ReachError),
    /// The learned model did not load or failed to run.
    #[error("planner.diffusion.model: {0}")]
    Model(#[from] ModelError),
    /// The configured model file does not exist.
    #[error(
        "planner.diffusion.model: {0} does not exist (set it to null to plan with the analytic sampler)"
    )]
    ModelMissing(PathBuf),
}

/// The planner: configuration, gripper models, tests and (optionally) the arms.
pub struct Planner {
    /// What the plan needs from the configuration file.
    pub cfg: PlanParams,
    /// Each arm's gripper, in configuration order.
    pub grippers: [Gripper; 2],
    /// The dual-arm wrench test every pair passes, [`cell_wrench_test`] for the configured mass.
    pub wrench: WrenchTest,
    /// The arms for reachability; None plans without it (a cloud not in the cell's frame).
    pub cell: Option<Cell>,
    /// The learned model, when one is loaded (ONNX Runtime sessions need exclusive use).
    pub model: Option<Mutex<GraspModel>>,
}

impl Planner {
    /// Builds the planner; `with_reach` loads both arms' URDFs.
    pub fn new(cfg: impl Into<PlanParams>, with_reach: bool) -> Result<Planner, PlanError> {
        let cfg: PlanParams = cfg.into();
        let grippers = [
            Gripper::new(&cfg.arms[0].gripper),
            Gripper::new(&cfg.arms[1].gripper),
        ];
        let wrench = cell_wrench_test(&cfg.arms, &cfg.verification, cfg.verification.object_mass);
        let cell = if with_reach {
            let mut cell = Cell::new(&cfg.arms, &cfg.base_dir, cfg.verification.collision_margin)?;
            let m = &cfg.planner.capability;
            if m.enabled {
                let w = &cfg.workspace;
                let params = CapabilityParams {
                    voxel_size: m.voxel_size,
                    directions: m.directions,
                    ik_attempts: m.ik_attempts,
                    region: [w.min, w.max],
                    ..CapabilityParams::default()
                };
                cell.load_capability_maps(&params, &m.cache_folder(&cfg.base_dir))?;
            }
            Some(cell)
        } else {
            None
        };
        Ok(Planner {
            cfg,
            grippers,
            wrench,
            cell,
            model: None,
        })
    }

    /// Plans from now on verify pairs for an object of `mass` kg (the request's mass).
    pub fn set_object_mass(&mut self, mass: f64) {
        self.cfg.verification.object_mass = mass;
        self.wrench = cell_wrench_test(&self.cfg.arms, &self.cfg.verification, mass);
    }

    /// Builds the planner with the model `planner.diffusion.model` names, so plans use the
    /// diffusion sampler; without a configured model, the analytic one. A configured model
    /// that is missing or does not load is an error: silently planning another way would hide
    /// it.
    pub fn from_config(cfg: impl Into<PlanParams>, with_reach: bool) -> Result<Planner, PlanError> {
        let cfg: PlanParams = cfg.into();
        let model_dir = cfg.planner.diffusion.model.as_ref().map(|p| cfg.resolve(p));
        let threads = cfg.planner.diffusion.threads;
        let steppers = match cfg.planner.diffusion.sampler_threads {
            0 => crate::parallel::threads(),
            n => n,
        };
        let mut planner = Planner::new(cfg, with_reach)?;
        if let Some(dir) = model_dir {
            if !dir.join("manifest.yaml").exists() {
                return Err(PlanError::ModelMissing(dir));
            }
            let model = GraspModel::load(&dir, threads, steppers)?;
            planner.check_model_grippers(&model);
            planner.model = Some(Mutex::new(model));
        }
        Ok(planner)
    }

    /// Warns when the configured grippers are not the ones the model was trained for: its
    /// samples then need more verification to survive, but they are still verified.
    fn check_model_grippers(&self, model: &GraspModel) {
        for (k, (g, trained)) in self.grippers.iter().zip(&model.manifest.grippers).enumerate() {
            // The model may use a subset of the gripper's query points; each must be one of ours.
            let ours = crate::gripper::query_points(g);
            let same = !trained.query_points.is_empty()
                && trained
                    .query_points
                    .iter()
                    .all(|b| ours.iter().any(|a| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-4)));
            if !same {
                tracing::warn!(
                    arm = %self.cfg.arms[k].name,
                    model = %model.dir.display(),
                    "the model was trained for another gripper geometry on this arm"
                );
            }
        }
    }

    /// The sampler plans use by default: diffusion when a model is loaded.
    pub fn default_sampler(&self) -> Sampler {
        if self.model.is_some() {
            Sampler::Diffusion(Guidance::FULL)
        } else {
            Sampler::Analytic
        }
    }

    /// Plans ranked pairs on an object cloud (points with outward normals) with the default
    /// sampler.
    pub fn plan(&self, cloud: &ObjectCloud) -> PlanReport {
        self.plan_with(cloud, self.default_sampler())
    }

    /// Plans with `sampler`. A diffusion plan whose model fails at run time falls back to the
    /// analytic sampler with an error logged; the report says which ran. The cloud is taken
    /// to be complete (every side sampled): gravity at its centroid, unseen space free.
    pub fn plan_with(&self, cloud: &ObjectCloud, sampler: Sampler) -> PlanReport {
        self.plan_scene(cloud, sampler, false, None)
    }

    /// Plans with `sampler` on a cloud fused from cameras that saw the object from some sides
    /// only: gravity at the observed footprint's centre (`verify::observed_centre`), and with
    /// `free_space` (from `cloud::fusion::fuse`) every single grasp's open gripper, at the grasp
    /// and along its approach, must be where some camera saw empty space.
    pub fn plan_observed(
        &self,
        cloud: &ObjectCloud,
        free_space: Option<&FreeSpace>,
        sampler: Sampler,
    ) -> PlanReport {
        self.plan_scene(cloud, sampler, true, free_space)
    }

    fn plan_scene(
        &self,
        cloud: &ObjectCloud,
        sampler: Sampler,
        partial: bool,
        free_space: Option<&FreeSpace>,
    ) -> PlanReport {
        let started = Instant::now();
        let mut report = PlanReport::empty(self, cloud);
        if cloud.len() < MIN_CLOUD_POINTS || cloud.normals.len() != cloud.len() {
            tracing::warn!(
                points = cloud.len(),
                "cloud too small or without normals: nothing to plan on"
            );
            report.planning_time = started.elapsed().as_secs_f64();
            return report;
        }
        let index = PointIndex::new(&cloud.points);
        let scene = self.scene(cloud, &index, partial, free_space);
        let p = &self.cfg.planner;

        let learned = match sampler {
            Sampler::Diffusion(guidance) => match self.sample_diffusion(cloud, guidance, p.seed) {
                Ok(sample) => Some(sample),
                Err(e) => {
                    tracing::error!(error = %e, "diffusion sampler failed; planning with the analytic sampler");
                    None
                }
            },
            Sampler::Analytic => None,
        };
        let (cands, scores) = match learned {
            Some(sample) => {
                report.planner = PlannerKind::Diffusion;
                report.candidates = sample.pairs.len();
                self.diffusion_candidates(&scene, &sample)
            }
            None => {
                let cands = self.sample_analytic(&scene);
                report.candidates = cands.pairs.len();
                (cands, None)
            }
        };
        let mut published = self.publish_scored(&scene, &cands, scores.as_deref());
        if published.pairs.is_empty()
            && report.planner == PlannerKind::Diffusion
            && p.diffusion.fallback_analytic
        {
            // The model missed on this object: a grasp the exhaustive search finds is better
            // than none. The report (and /dual_grasps) then says analytic.
            tracing::info!(
                sampled = report.candidates,
                "no diffusion pair passed verification; planning with the analytic sampler"
            );
            let fallback = self.sample_analytic(&scene);
            report.planner = PlannerKind::Analytic;
            report.candidates += fallback.pairs.len();
            published = self.publish(&scene, &fallback);
            report.record(&fallback, published);
        } else {
            report.record(&cands, published);
        }
        report.planning_time = started.elapsed().as_secs_f64();
        report
    }

    /// Runs the analytic sampler with the configured budgets, dropping the grasps each arm
    /// cannot reach when the planner has the arms.
    pub fn sample_analytic(&self, scene: &CloudScene) -> AnalyticCandidates {
        let v = &self.cfg.verification;
        // Reach first: a grasp its arm cannot take is dropped before pairing, not after the
        // wrench test has spent its time on it.
        let reach = self
            .cell
            .as_ref()
            .map(|cell| move |k: usize, tcp: &Pose| cell.arms[k].may_reach(tcp) && cell.may_take(k, tcp));
        let limits = SampleLimits {
            friction: v.friction,
            collision_margin: v.collision_margin,
            reachable: reach.as_ref().map(|r| r as &ReachTest),
        };
        analytic::sample(scene, &self.grippers, limits, &self.cfg.planner.analytic)
    }

    /// The scene the samplers and tests see. A `partial` view (fused camera clouds) takes the
    /// observed footprint's centre of gravity, the free-space check and the contact-normal
    /// check; a complete cloud its centroid and none of them.
    pub fn scene<'a>(
        &self,
        cloud: &'a ObjectCloud,
        index: &'a PointIndex,
        partial: bool,
        free_space: Option<&'a FreeSpace>,
    ) -> CloudScene<'a> {
        // The world origin is on the table top (docs/design.md): grasps from under it are impossible.
        let table_z = (cloud.frame_id == self.cfg.world_frame).then_some(0.0);
        if partial {
            CloudScene::observed(cloud, index, table_z, free_space)
                .with_contact_normals(self.cfg.fusion.contact_normals.check())
                .with_centre_tolerance(self.cfg.fusion.centre_tolerance)
        } else {
            CloudScene::new(cloud, index, table_z)
        }
    }

    /// Runs the diffusion sampler on the loaded model.
    pub fn sample_diffusion(
        &self,
        cloud: &ObjectCloud,
        guidance: Guidance,
        seed: u64,
    ) -> Result<DiffusionSample, PlanError> {
        let model = self
            .model
            .as_ref()
            .ok_or_else(|| PlanError::ModelMissing(PathBuf::from("(none configured)")))?;
        // A poisoned lock only means another plan panicked mid-call; the sessions are stateless.
        let mut model = model.lock().unwrap_or_else(|e| e.into_inner());
        Ok(diffusion::sample(
            &mut model,
            cloud,
            &self.cfg.planner.diffusion,
            guidance,
            seed,
        )?)
    }

    /// The sampled pairs as verification candidates: each arm takes the sampled grasp nearer
    /// its base, each grasp is closed on the cloud and checked as a single grasp (contacts,
    /// width, clearance along the approach, table) and, when it fails and the snap is on,
    /// replaced by the nearest grasp that passes; pairs whose two grasps both pass go on to the
    /// pair tests, with the model's scores, followed by up to `cross_pairs` pairs of passing
    /// grasps from different samples (no scores: the model did not propose them together).
    pub fn diffusion_candidates(
        &self,
        scene: &CloudScene,
        sample: &DiffusionSample,
    ) -> (AnalyticCandidates, Option<Vec<ModelScore>>) {
        let assigned = self.assign_arms(scene, sample);
        let verdicts = self.check_sampled(scene, &assigned);
        let (mut cands, scores) = sampled_candidates(sample, verdicts);
        // A sample whose other grasp failed, or whose partner is poor, still placed a good grasp:
        // the samples' grasps pair up across samples too.
        let cross = cross_pairs(
            &cands.grasps,
            &cands.pairs,
            &scene.centre,
            &self.wrench.external_force,
            self.cfg.planner.analytic.min_pair_separation,
            self.cfg.planner.diffusion.cross_pairs,
        );
        let sampled = cands.pairs.len();
        cands.pairs.extend(cross);
        cands.pairs_available = cands.pairs.len();
        tracing::debug!(
            sampled = sample.pairs.len(),
            pairs = sampled,
            cross = cands.pairs.len() - sampled,
            rejected = ?cands.rejected,
            "diffusion candidates checked"
        );
        (cands, Some(scores))
    }

    /// The sampled pairs' TCPs in arm order. The model places a pair's two grasps on the object;
    /// which arm takes which is the cell's business (training turned every object about z, so
    /// the model knows no arm's side): each arm takes the grasp nearer its base. The bases are
    /// in the world frame; a cloud in another frame keeps the model's order.
    fn assign_arms(&self, scene: &CloudScene, sample: &DiffusionSample) -> Vec<[Pose; 2]> {
        let in_world = scene.cloud.frame_id == self.cfg.world_frame;
        let bases = [0, 1].map(|k| Vector3::from(self.cfg.arms[k].base.xyz));
        sample
            .pairs
            .iter()
            .map(|pair| {
                let [a, b] = pair.tcps.map(|t| t.translation.vector);
                let kept = (a - bases[0]).norm() + (b - bases[1]).norm();
                let swapped = (b - bases[0]).norm() + (a - bases[1]).norm();
                if in_world && swapped < kept {
                    [pair.tcps[1], pair.tcps[0]]
                } else {
                    pair.tcps
                }
            })
            .collect()
    }

    /// Each sampled grasp closed on the cloud and checked on its own as its arm's single grasp
    /// (and, when it fails and the snap is on, snapped to the nearest that passes): on every
    /// core, in order.
    fn check_sampled(
        &self,
        scene: &CloudScene,
        assigned: &[[Pose; 2]],
    ) -> Vec<[Result<Grasp, GraspReject>; 2]> {
        let v = &self.cfg.verification;
        let d = &self.cfg.planner.diffusion;
        let search = analytic::SnapSearch {
            radius: d.snap_radius,
            points: d.snap_points,
            rolls: d.snap_rolls,
        };
        crate::parallel::map(assigned, crate::parallel::threads(), |tcps| {
            [0, 1].map(|k| {
                let g = &self.grippers[k];
                let analytic = &self.cfg.planner.analytic;
                if d.snap {
                    let (friction, margin) = (v.friction, v.collision_margin);
                    analytic::snap_to_grasp(scene, g, &tcps[k], friction, margin, analytic, search)
                } else {
                    verify::grasp_on_cloud(
                        scene,
                        g,
                        &tcps[k],
                        None,
                        v.collision_margin,
                        analytic.backoff_distance,
                    )
                }
            })
        })
    }
}

/// The sampled pairs as candidates: every grasp that passed kept for its arm (the others
/// counted by why they failed), and the pairs whose two grasps both passed, with the model's
/// scores.
fn sampled_candidates(
    sample: &DiffusionSample,
    verdicts: Vec<[Result<Grasp, GraspReject>; 2]>,
) -> (AnalyticCandidates, Vec<ModelScore>) {
    let mut cands = AnalyticCandidates::default();
    let mut scores = Vec::new();
    for (pair, checked) in sample.pairs.iter().zip(verdicts) {
        let mut index = [None, None];
        for (k, c) in checked.into_iter().enumerate() {
            match c {
                Ok(grasp) => {
                    index[k] = Some(cands.grasps[k].len());
                    cands.grasps[k].push(grasp);
                }
                Err(why) => cands.rejected[k][why as usize] += 1,
            }
        }
        if let [Some(i), Some(j)] = index {
            cands.pairs.push((i, j));
            scores.push(ModelScore {
                energy: pair.energy,
                fc_probability: pair.fc_probability,
                collision_probability: pair.collision_probability,
            });
        }
    }
    (cands, scores)
}

/// Up to `budget` pairs made across samples: `grasps[0][i]` with `grasps[1][j]` where no sample
/// proposed the two together, at least `min_separation` apart, those whose grasps straddle the
/// centre of gravity most squarely first (distance, across gravity, from the centre to the
/// segment between the two TCPs): two pinches resist little torque about the line through
/// them, so the weight must hang close to it. Grasps that several samples snapped to the same
/// pose (within a millimetre) count once.
fn cross_pairs(
    grasps: &[Vec<Grasp>; 2],
    sampled: &[(usize, usize)],
    centre: &Point3<f64>,
    gravity: &Vector3<f64>,
    min_separation: f64,
    budget: usize,
) -> Vec<(usize, usize)> {
    if budget == 0 {
        return Vec::new();
    }
    let down = gravity.try_normalize(1e-12).unwrap_or_else(|| -Vector3::z());
    let distinct = |list: &[Grasp]| -> Vec<usize> {
        let mut kept: Vec<usize> = Vec::new();
        for (i, g) in list.iter().enumerate() {
            let same = |k: &usize| {
                let o = &list[*k];
                (o.tcp.translation.vector - g.tcp.translation.vector).norm() < 1e-3
                    && o.tcp.rotation.angle_to(&g.tcp.rotation) < 1e-2
            };
            if !kept.iter().any(same) {
                kept.push(i);
            }
        }
        kept
    };
    let taken: std::collections::HashSet<(usize, usize)> = sampled.iter().copied().collect();
    let mut scored = Vec::new();
    for i in distinct(&grasps[0]) {
        let a = grasps[0][i].tcp.translation.vector;
        for j in distinct(&grasps[1]) {
            let b = grasps[1][j].tcp.translation.vector;
            if taken.contains(&(i, j)) || (a - b).norm() < min_separation {
                continue;
            }
            scored.push((
                analytic::straddle(&Point3::from(a), &Point3::from(b), centre, &down),
                i,
                j,
            ));
        }
    }
    scored.sort_by(|x, y| x.0.total_cmp(&y.0));
    scored.truncate(budget);
    scored.into_iter().map(|(_, i, j)| (i, j)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gripper::Contact;

    fn grasp_at(x: f64, y: f64) -> Grasp {
        let contact = Contact {
            point: Point3::new(x, y, 0.0),
            normal: Vector3::y(),
        };
        Grasp {
            tcp: Pose::translation(x, y, 0.1),
            width: 0.01,
            contacts: [contact, contact],
        }
    }

    #[test]
    fn cross_pairs_straddle_the_centre_first_and_skip_what_was_sampled() {
        // Arm 0's grasps on the -x side, arm 1's on the +x side; the centre at the origin.
        let grasps = [
            vec![
                grasp_at(-0.2, 0.0),
                grasp_at(-0.2, 0.1),
                grasp_at(-0.2, 0.0),
                grasp_at(-0.05, 0.0),
            ],
            vec![grasp_at(0.2, 0.0), grasp_at(0.2, -0.1), grasp_at(0.2, 0.3)],
        ];
        let centre = Point3::new(0.0, 0.0, 0.05);
        let down = Vector3::new(0.0, 0.0, -60.0);
        let pairs = cross_pairs(&grasps, &[(0, 0)], &centre, &down, 0.1, 100);
        // (0, 0) was sampled and arm 0's grasp 2 repeats grasp 0: neither appears.
        assert!(!pairs.iter().any(|&(i, _)| i == 2), "{pairs:?}");
        assert!(!pairs.contains(&(0, 0)), "{pairs:?}");
        // The other 8 of the 3 x 3 distinct pairs are all at least 10 cm apart. Grasp 3 is 5 cm
        // from the centre: with arm 1's at (0.2, 0) the segment passes through the centre, as
        // that of (1, 1) does, so those two lead.
        assert_eq!(pairs.len(), 8, "{pairs:?}");
        assert!(cross_pairs(&grasps, &[(0, 0)], &centre, &down, 0.3, 100).len() < 8);
        let lead: std::collections::HashSet<_> = pairs[..2].iter().copied().collect();
        assert_eq!(lead, [(1, 1), (3, 0)].into_iter().collect(), "{pairs:?}");
        // Distances only grow down the list, across gravity: the height of the centre is moot.
        let distance = |&(i, j): &(usize, usize)| {
            let (a, b) = (
                grasps[0][i].tcp.translation.vector.xy(),
                grasps[1][j].tcp.translation.vector.xy(),
            );
            let (ab, ac) = (b - a, centre.coords.xy() - a);
            let t = (ac.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            (ac - ab * t).norm()
        };
        for w in pairs.windows(2) {
            assert!(distance(&w[0]) <= distance(&w[1]) + 1e-12, "{pairs:?}");
        }
        assert_eq!(cross_pairs(&grasps, &[], &centre, &down, 0.1, 2).len(), 2);
        assert!(cross_pairs(&grasps, &[], &centre, &down, 0.1, 0).is_empty());
    }
}
