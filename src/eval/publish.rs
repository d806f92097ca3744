//! Verification and ranking of any sampler's candidate pairs: the pipeline's steps after
//! sampling, so that baselines are published by exactly the rules the analytic planner is.
//!
//! [`crate::plan::Planner::plan`] runs these steps inline on the analytic sampler's output and
//! keeps its ranking private; this module runs the same sequence (gripper-gripper clearance and
//! wrench test via [`verify_pair`], the load-safety cut, distinct pairs, the displacement test
//! via [`holds_when_displaced`], closure margin and arm assignment) on given candidates. A test
//! checks that for the analytic sampler it publishes exactly what `plan` publishes.

use nalgebra::Point3;

use crate::plan::verify::{backed_off, holds_when_displaced, verify_pair, CloudScene, Grasp, PairVerdict};
use crate::plan::{ArmGrasp, Planner, RankedPair};
use crate::quality::margin::ferrari_canny;
use crate::reach::GraspTarget;
use crate::sampling::analytic::AnalyticCandidates;

/// Distinct passing pairs scored per published pair (as the pipeline).
const RANK_POOL_FACTOR: usize = 4;
/// Edges of the friction cones linearised for the closure margin (as the pipeline).
const CLOSURE_CONE_EDGES: usize = 8;
/// Largest rotation between two grasps that count as the same, rad (as the pipeline).
const SAME_GRASP_ANGLE: f64 = 0.35;

/// What verification made of a set of candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct Published {
    /// Pairs given the wrench test (the grippers cleared each other).
    pub pairs_tested: usize,
    /// Pairs that passed it with the configured load safety.
    pub pairs_passing: usize,
    /// Passing pairs dropped for not holding when a gripper lands slightly off pose.
    pub pairs_fragile: usize,
    /// Passing, robust pairs the arms reach (or all robust ones without reachability).
    pub pairs_reachable: usize,
    /// Best first, at most `planner.top_k`.
    pub pairs: Vec<RankedPair>,
}

/// Verifies and ranks `cands` on `scene` with the planner's grippers, tests, arms and settings.
pub fn verify_and_rank(planner: &Planner, scene: &CloudScene, cands: &AnalyticCandidates) -> Published {
    let v = &planner.cfg.verification;
    let p = &planner.cfg.planner;
    let grippers = [&planner.grippers[0], &planner.grippers[1]];
    let mut out = Published {
        pairs_tested: 0,
        pairs_passing: 0,
        pairs_fragile: 0,
        pairs_reachable: 0,
        pairs: Vec::new(),
    };
    let mut passing: Vec<(f64, usize, usize)> = Vec::new();
    for &(i, j) in &cands.pairs {
        let pair = [&cands.grasps[0][i], &cands.grasps[1][j]];
        if let PairVerdict::Tested(outcome) =
            verify_pair(pair, grippers, scene, &planner.wrench, v.collision_margin)
        {
            out.pairs_tested += 1;
            if outcome.passed && outcome.load_factor >= v.load_safety {
                passing.push((outcome.load_factor, i, j));
            }
        }
    }
    out.pairs_passing = passing.len();
    passing.sort_by(|a, b| b.0.total_cmp(&a.0));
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
        if !holds_when_displaced([&grasps[0], &grasps[1]], grippers, scene, &planner.wrench) {
            out.pairs_fragile += 1;
            continue;
        }
        let Some(ranked) = rank_pair(planner, grasps, load, scene) else {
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

/// Scores a passing pair and assigns it to the arms (each grasp to the arm whose gripper it was
/// sampled with); None when the arms do not reach it.
fn rank_pair(
    planner: &Planner,
    grasps: [Grasp; 2],
    load_factor: f64,
    scene: &CloudScene,
) -> Option<RankedPair> {
    let p = &planner.cfg.planner;
    let contacts = [
        grasps[0].contacts[0],
        grasps[0].contacts[1],
        grasps[1].contacts[0],
        grasps[1].contacts[1],
    ];
    let closure = ferrari_canny(
        &contacts,
        &scene.centre,
        planner.cfg.verification.friction,
        CLOSURE_CONE_EDGES,
        scene.radius,
    );
    let name = |k: usize| planner.cfg.arms[k].name.clone();
    let (arms, reach_score) = match &planner.cell {
        None => {
            let arm = |k: usize| ArmGrasp {
                arm: name(k),
                tcp: grasps[k].tcp,
                pregrasp: backed_off(&grasps[k].tcp, p.approach_distance),
                width: grasps[k].width,
                joint_positions: Vec::new(),
                pregrasp_joint_positions: Vec::new(),
            };
            ([arm(0), arm(1)], None)
        }
        Some(cell) => {
            let targets = [0, 1].map(|k| GraspTarget {
                tcp: grasps[k].tcp,
                width: grasps[k].width,
            });
            let a = cell.assign_as(&targets, [0, 1], p.approach_distance)?;
            let arm = |k: usize| ArmGrasp {
                arm: name(k),
                tcp: a.grasp_tcp[k],
                pregrasp: a.pregrasp[k],
                width: grasps[k].width,
                joint_positions: a.joints[k].clone(),
                pregrasp_joint_positions: a.pregrasp_joints[k].clone(),
            };
            ([arm(0), arm(1)], Some(a.score))
        }
    };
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

/// Two pairs are the same when each grasp of one is within `distance` (and 20 degrees) of a
/// grasp of the other, in either order.
fn same_pair(a: &[Grasp; 2], b: &[Grasp; 2], distance: f64) -> bool {
    let near = |x: &Grasp, y: &Grasp| {
        let px: Point3<f64> = x.tcp.translation.vector.into();
        let py: Point3<f64> = y.tcp.translation.vector.into();
        (px - py).norm() < distance && x.tcp.rotation.angle_to(&y.tcp.rotation) < SAME_GRASP_ANGLE
    };
    (near(&a[0], &b[0]) && near(&a[1], &b[1])) || (near(&a[0], &b[1]) && near(&a[1], &b[0]))
}
