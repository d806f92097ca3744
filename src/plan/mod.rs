//! The planning pipeline: candidates, verification on the observed cloud, reachability, ranking.
//!
//! The ROS node, `dagdiff plan`, bag replay and the evaluation harness all call
//! [`Planner::plan`]; only the edges differ.

pub mod report;
pub mod verify;

use std::time::Instant;

use nalgebra::Point3;
use serde::Serialize;

use crate::cloud::index::PointIndex;
use crate::cloud::ObjectCloud;
use crate::config::Config;
use crate::geometry::Pose;
use crate::gripper::Gripper;
use crate::quality::margin::ferrari_canny;
use crate::quality::wrench::WrenchTest;
use crate::reach::{Cell, GraspTarget, ReachError};
use crate::sampling::analytic::{self, AnalyticCandidates};
use verify::{backed_off, holds_when_displaced, verify_pair, CloudScene, Grasp, PairVerdict};

/// Which sampler produced the candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    Analytic,
}

impl PlannerKind {
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Analytic => "analytic",
        }
    }
}

/// Distinct passing pairs scored per published pair.
const RANK_POOL_FACTOR: usize = 4;

/// Edges of the friction cones linearised for the closure margin.
const CLOSURE_CONE_EDGES: usize = 8;

/// One arm's part of a published pair.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmGrasp {
    /// Arm name from the configuration.
    pub arm: String,
    pub tcp: Pose,
    /// TCP backed off along its approach by `planner.approach_distance`.
    pub pregrasp: Pose,
    /// Jaw opening at contact, m.
    pub width: f64,
    /// IK solution at the grasp, URDF joint order (empty when reachability is off).
    pub joint_positions: Vec<f64>,
    /// IK solution at the pre-grasp (empty when reachability is off).
    pub pregrasp_joint_positions: Vec<f64>,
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
    pub frame_id: String,
    pub planner: PlannerKind,
    /// Seconds from the cloud handed in to the ranked list.
    pub planning_time: f64,
    /// Pairs sampled before verification.
    pub candidates: usize,
    /// Single-arm grasps found per arm.
    pub single_grasps: [usize; 2],
    /// Pairs given the wrench test.
    pub pairs_tested: usize,
    /// Pairs that passed it with the configured load safety.
    pub pairs_passing: usize,
    /// Passing pairs dropped because they stop holding when a gripper lands slightly off pose.
    pub pairs_fragile: usize,
    /// Passing, robust pairs the arms reach.
    pub pairs_reachable: usize,
    /// Best first, at most `top_k`.
    pub pairs: Vec<RankedPair>,
}

/// What verification made of a set of candidate pairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Published {
    /// Pairs given the wrench test (the grippers cleared each other).
    pub pairs_tested: usize,
    /// Pairs that passed it with the configured load safety.
    pub pairs_passing: usize,
    /// Passing pairs dropped for not holding when a gripper lands slightly off pose.
    pub pairs_fragile: usize,
    /// Passing, robust pairs the arms reach (all robust ones without reachability).
    pub pairs_reachable: usize,
    /// Best first, at most `top_k`.
    pub pairs: Vec<RankedPair>,
}

/// Errors building a planner.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Reach(#[from] ReachError),
}

/// The planner: configuration, gripper models, tests and (optionally) the arms.
pub struct Planner {
    pub cfg: Config,
    pub grippers: [Gripper; 2],
    pub wrench: WrenchTest,
    /// The arms for reachability; None plans without it (a cloud not in the cell's frame).
    pub cell: Option<Cell>,
}

impl Planner {
    /// Builds the planner; `with_reach` loads both arms' URDFs.
    pub fn new(cfg: Config, with_reach: bool) -> Result<Planner, PlanError> {
        let grippers = [
            Gripper::new(&cfg.arms[0].gripper),
            Gripper::new(&cfg.arms[1].gripper),
        ];
        let wrench = WrenchTest::from_config(&cfg.verification);
        let cell = if with_reach {
            Some(Cell::from_config(&cfg)?)
        } else {
            None
        };
        Ok(Planner {
            cfg,
            grippers,
            wrench,
            cell,
        })
    }

    /// Plans ranked pairs on an object cloud (points with outward normals).
    pub fn plan(&self, cloud: &ObjectCloud) -> PlanReport {
        let started = Instant::now();
        let mut report = PlanReport {
            frame_id: cloud.frame_id.clone(),
            planner: PlannerKind::Analytic,
            planning_time: 0.0,
            candidates: 0,
            single_grasps: [0, 0],
            pairs_tested: 0,
            pairs_passing: 0,
            pairs_fragile: 0,
            pairs_reachable: 0,
            pairs: Vec::new(),
        };
        if cloud.len() < 10 || cloud.normals.len() != cloud.len() {
            tracing::warn!(
                points = cloud.len(),
                "cloud too small or without normals: nothing to plan on"
            );
            report.planning_time = started.elapsed().as_secs_f64();
            return report;
        }
        let index = PointIndex::new(&cloud.points);
        // The world origin is on the table top (DESIGN.md): grasps from under it are impossible.
        let table_z = (cloud.frame_id == self.cfg.world_frame).then_some(0.0);
        let scene = CloudScene::new(cloud, &index, table_z);
        let v = &self.cfg.verification;
        let p = &self.cfg.planner;

        let cands = analytic::sample(
            &scene,
            &self.grippers,
            v.friction,
            v.collision_margin,
            &p.analytic,
            p.seed,
        );
        report.candidates = cands.pairs.len();
        report.single_grasps = [cands.grasps[0].len(), cands.grasps[1].len()];
        let published = self.publish(&scene, &cands);
        report.pairs_tested = published.pairs_tested;
        report.pairs_passing = published.pairs_passing;
        report.pairs_fragile = published.pairs_fragile;
        report.pairs_reachable = published.pairs_reachable;
        report.pairs = published.pairs;
        report.planning_time = started.elapsed().as_secs_f64();
        report
    }

    /// Verifies and ranks candidate pairs from any sampler by the pipeline's rules: gripper
    /// clearance and the wrench test with the load safety, distinct pairs, the displacement test,
    /// scoring and arm assignment; the best `top_k` are published.
    pub fn publish(&self, scene: &CloudScene, cands: &AnalyticCandidates) -> Published {
        let v = &self.cfg.verification;
        let p = &self.cfg.planner;
        let grippers = [&self.grippers[0], &self.grippers[1]];
        let mut out = Published::default();
        let mut passing: Vec<(f64, usize, usize)> = Vec::new();
        for &(i, j) in &cands.pairs {
            let pair = [&cands.grasps[0][i], &cands.grasps[1][j]];
            match verify_pair(pair, grippers, scene, &self.wrench, v.collision_margin) {
                PairVerdict::GrippersCollide => {}
                PairVerdict::Tested(outcome) => {
                    out.pairs_tested += 1;
                    if outcome.passed && outcome.load_factor >= v.load_safety {
                        passing.push((outcome.load_factor, i, j));
                    }
                }
            }
        }
        out.pairs_passing = passing.len();
        // Best wrench-test margin first; reachability and the closure margin then decide the order
        // among the pairs kept.
        passing.sort_by(|a, b| b.0.total_cmp(&a.0));

        // Rank a pool a few times larger than top_k, so the closure margin and reachability can
        // reorder what the wrench test put first, without scoring every passing pair.
        let pool = p.top_k.saturating_mul(RANK_POOL_FACTOR);
        let mut kept: Vec<RankedPair> = Vec::new();
        for &(load, i, j) in &passing {
            if kept.len() >= pool {
                break;
            }
            let grasps = [cands.grasps[0][i].clone(), cands.grasps[1][j].clone()];
            if kept
                .iter()
                .any(|k| same_pair(&k.grasps, &grasps, p.distinct_distance))
            {
                continue;
            }
            if !holds_when_displaced([&grasps[0], &grasps[1]], grippers, scene, &self.wrench) {
                out.pairs_fragile += 1;
                continue;
            }
            let Some(ranked) = self.rank_pair(grasps, load, scene) else {
                continue;
            };
            out.pairs_reachable += 1;
            kept.push(ranked);
        }
        kept.sort_by(|a, b| b.score.total_cmp(&a.score));
        kept.truncate(p.top_k);
        out.pairs = kept;
        out
    }

    /// Scores a passing pair and assigns it to the arms; None if no assignment reaches it.
    fn rank_pair(&self, grasps: [Grasp; 2], load_factor: f64, scene: &CloudScene) -> Option<RankedPair> {
        let p = &self.cfg.planner;
        let contacts = crate::gripper::pair_contacts(&grasps[0].contacts, &grasps[1].contacts);
        let closure = ferrari_canny(
            &contacts,
            &scene.centre,
            self.cfg.verification.friction,
            CLOSURE_CONE_EDGES,
            scene.radius,
        );
        let names = [self.cfg.arms[0].name.clone(), self.cfg.arms[1].name.clone()];
        let (arms, reach_score) = match &self.cell {
            None => {
                let arm = |k: usize| ArmGrasp {
                    arm: names[k].clone(),
                    tcp: grasps[k].tcp,
                    pregrasp: backed_off(&grasps[k].tcp, p.approach_distance),
                    width: grasps[k].width,
                    joint_positions: Vec::new(),
                    pregrasp_joint_positions: Vec::new(),
                };
                ([arm(0), arm(1)], None)
            }
            Some(cell) => {
                let targets = [
                    GraspTarget {
                        tcp: grasps[0].tcp,
                        width: grasps[0].width,
                    },
                    GraspTarget {
                        tcp: grasps[1].tcp,
                        width: grasps[1].width,
                    },
                ];
                // Each grasp was sampled and checked with its own arm's gripper: keep that
                // assignment.
                let a = cell.assign_as(&targets, [0, 1], p.approach_distance)?;
                let arm = |g: usize| {
                    ArmGrasp {
                        arm: names[g].clone(),
                        // The pose the joints reach: the grasp or its pi roll about the approach.
                        tcp: a.grasp_tcp[g],
                        pregrasp: a.pregrasp[g],
                        width: grasps[g].width,
                        joint_positions: a.joints[g].clone(),
                        pregrasp_joint_positions: a.pregrasp_joints[g].clone(),
                    }
                };
                ([arm(0), arm(1)], Some(a.score))
            }
        };
        // Score: the pair's robustness to any disturbance (closure margin) plus how much spare
        // load it carries under gravity, weighted by how comfortably the arms reach it.
        let robustness = closure + 0.1 * (load_factor - 1.0).clamp(0.0, 10.0);
        let score = robustness * reach_score.map_or(1.0, |r| 0.5 + 0.5 * r.clamp(0.0, 1.0));
        Some(RankedPair {
            arms,
            grasps,
            score,
            energy: None,
            fc_probability: None,
            collision_probability: None,
            fc_margin: load_factor - 1.0,
            closure_margin: closure,
            force_closure: true,
            reach_score,
        })
    }
}

/// Two pairs are the same grasp pair when each grasp of one is within `distance` of a grasp of
/// the other (either order): publishing both tells the arms nothing new.
fn same_pair(a: &[Grasp; 2], b: &[Grasp; 2], distance: f64) -> bool {
    let near = |x: &Grasp, y: &Grasp| {
        let px: Point3<f64> = x.tcp.translation.vector.into();
        let py: Point3<f64> = y.tcp.translation.vector.into();
        (px - py).norm() < distance && x.tcp.rotation.angle_to(&y.tcp.rotation) < 0.35
    };
    (near(&a[0], &b[0]) && near(&a[1], &b[1])) || (near(&a[0], &b[1]) && near(&a[1], &b[0]))
}
