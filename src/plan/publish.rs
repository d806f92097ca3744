//! Publishing: candidate pairs from any sampler verified, ranked and assigned to the arms.

use nalgebra::Point3;

use super::verify::{backed_off, holds_when_displaced, verify_pair, CloudScene, Grasp, PairVerdict};
use super::{ArmGrasp, ModelScore, PairCounts, Planner, Published, RankedPair};
use crate::quality::margin::ferrari_canny;
use crate::reach::GraspTarget;
use crate::sampling::analytic::AnalyticCandidates;

/// Distinct passing pairs scored per published pair.
const RANK_POOL_FACTOR: usize = 2;

/// Candidate pairs given the wrench test per core before the passing ones are ranked: once the
/// ranking pool is full, the rest are left untested.
const PAIR_CHUNK_PER_THREAD: usize = 256;

/// Edges of the friction cones linearised for the closure margin.
const CLOSURE_CONE_EDGES: usize = 8;

impl Planner {
    /// Verifies and ranks candidate pairs from any sampler by the pipeline's rules: gripper
    /// clearance and the wrench test with the load safety, distinct pairs, the displacement test,
    /// scoring and arm assignment; the best `top_k` are published.
    pub fn publish(&self, scene: &CloudScene, cands: &AnalyticCandidates) -> Published {
        self.publish_scored(scene, cands, None)
    }

    /// [`Planner::publish`] with the model's scores, one per entry of `cands.pairs`.
    ///
    /// The candidates are taken in their order (the samplers put the likeliest first), a chunk
    /// at a time: each chunk's pairs get the wrench test on every core, its passing pairs are
    /// ranked, and once the ranking pool is full the remaining candidates are left untested.
    pub fn publish_scored(
        &self,
        scene: &CloudScene,
        cands: &AnalyticCandidates,
        scores: Option<&[ModelScore]>,
    ) -> Published {
        let p = &self.cfg.planner;
        let mut out = Published::default();
        let pool = p.top_k.saturating_mul(RANK_POOL_FACTOR);
        let mut kept: Vec<RankedPair> = Vec::new();
        let chunk = PAIR_CHUNK_PER_THREAD * crate::parallel::threads();
        for (c, pairs) in cands.pairs.chunks(chunk.max(1)).enumerate() {
            let mut passing = self.test_pairs(scene, cands, pairs, c * chunk, &mut out.counts);
            out.counts.passing += passing.len();
            // Best wrench-test margin first; reachability and the closure margin then decide
            // the order among the pairs kept.
            passing.sort_by(|a, b| b.0.total_cmp(&a.0));
            self.rank_passing(scene, cands, scores, &passing, pool, &mut kept, &mut out.counts);
            if kept.len() >= pool {
                break;
            }
        }
        kept.sort_by(|a, b| b.score.total_cmp(&a.score));
        kept.truncate(p.top_k);
        out.pairs = kept;
        tracing::debug!(
            candidates = cands.pairs.len(),
            tested = out.counts.tested,
            passing = out.counts.passing,
            refused = out.counts.refused,
            fragile = out.counts.fragile,
            reachable = out.counts.reachable,
            published = out.pairs.len(),
            "pairs verified"
        );
        out
    }

    /// The wrench test of `pairs` (entries `first..` of the candidates) on every core, counted
    /// into `counts`: the passing ones as (load factor, i, j, candidate index).
    fn test_pairs(
        &self,
        scene: &CloudScene,
        cands: &AnalyticCandidates,
        pairs: &[(usize, usize)],
        first: usize,
        counts: &mut PairCounts,
    ) -> Vec<(f64, usize, usize, usize)> {
        let v = &self.cfg.verification;
        let grippers = [&self.grippers[0], &self.grippers[1]];
        let verdicts = crate::parallel::map(pairs, crate::parallel::threads(), |&(i, j)| {
            let pair = [&cands.grasps[0][i], &cands.grasps[1][j]];
            verify_pair(
                pair,
                grippers,
                scene,
                &self.wrench,
                v.collision_margin,
                v.load_safety,
            )
        });
        let mut passing = Vec::new();
        for (n, (&(i, j), verdict)) in pairs.iter().zip(verdicts).enumerate() {
            match verdict {
                PairVerdict::GrippersCollide => {}
                PairVerdict::Fails => counts.tested += 1,
                PairVerdict::ArmsCannotCarry(by) => {
                    counts.tested += 1;
                    counts.refused += 1;
                    for (count, refused) in counts.refused_by.iter_mut().zip(by) {
                        *count += usize::from(refused);
                    }
                }
                PairVerdict::Holds(load) => {
                    counts.tested += 1;
                    passing.push((load, i, j, first + n));
                }
            }
        }
        passing
    }

    /// Ranks `passing` (best load first) into `kept` until it holds `pool` pairs.
    ///
    /// A pool a few times larger than top_k lets the closure margin and reachability reorder
    /// what the wrench test put first, without scoring every passing pair. Taking the pairs in
    /// order, one that repeats a kept pair is skipped, one that fails when displaced or has too
    /// little closure margin is fragile, one the arms cannot reach is dropped. Each pair costs
    /// milliseconds (the displacement test, the closure hull, IK), so they are scored a batch at
    /// a time on every core and then taken in order as above: the same pool as one by one.
    #[allow(clippy::too_many_arguments)]
    fn rank_passing(
        &self,
        scene: &CloudScene,
        cands: &AnalyticCandidates,
        scores: Option<&[ModelScore]>,
        passing: &[(f64, usize, usize, usize)],
        pool: usize,
        kept: &mut Vec<RankedPair>,
        counts: &mut PairCounts,
    ) {
        let v = &self.cfg.verification;
        let p = &self.cfg.planner;
        let grippers = [&self.grippers[0], &self.grippers[1]];
        let threads = crate::parallel::threads();
        let mut queue = passing.iter();
        while kept.len() < pool {
            let mut batch = Vec::new();
            let wanted = (pool - kept.len()).max(threads);
            for &(load, i, j, n) in queue.by_ref() {
                let grasps = [cands.grasps[0][i].clone(), cands.grasps[1][j].clone()];
                if !kept
                    .iter()
                    .any(|k| same_pair(&k.grasps, &grasps, p.distinct_distance))
                {
                    batch.push((load, grasps, n));
                    if batch.len() == wanted {
                        break;
                    }
                }
            }
            if batch.is_empty() {
                break;
            }
            let scored = crate::parallel::map_in_blocks(&batch, threads, 1, |(load, grasps, _)| {
                if !holds_when_displaced([&grasps[0], &grasps[1]], grippers, scene, &self.wrench) {
                    return Err(());
                }
                match self.rank_pair(grasps.clone(), *load, scene) {
                    Some(ranked) if ranked.closure_margin < v.min_closure_margin => Err(()),
                    ranked => Ok(ranked),
                }
            });
            for ((_, grasps, n), verdict) in batch.iter().zip(scored) {
                if kept.len() >= pool {
                    break;
                }
                // A repeat of a pair kept from earlier in this batch.
                if kept
                    .iter()
                    .any(|k| same_pair(&k.grasps, grasps, p.distinct_distance))
                {
                    continue;
                }
                let Ok(ranked) = verdict else {
                    counts.fragile += 1;
                    continue;
                };
                let Some(mut ranked) = ranked else {
                    counts.unreachable += 1;
                    continue;
                };
                if let Some(score) = scores.and_then(|s| s.get(*n)) {
                    ranked.energy = Some(score.energy);
                    ranked.fc_probability = Some(score.fc_probability);
                    ranked.collision_probability = Some(score.collision_probability);
                }
                counts.reachable += 1;
                kept.push(ranked);
            }
        }
    }

    /// Scores a passing pair and assigns it to the arms; None if no assignment reaches it.
    fn rank_pair(&self, grasps: [Grasp; 2], load_factor: f64, scene: &CloudScene) -> Option<RankedPair> {
        let p = &self.cfg.planner;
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
                    joint_names: Vec::new(),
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
                        // The names the arm's driver uses: its prefix on the URDF's.
                        joint_names: cell.arms[a.arm_for_grasp[g]]
                            .joint_names()
                            .into_iter()
                            .map(|j| format!("{}{j}", self.cfg.arms[a.arm_for_grasp[g]].prefix))
                            .collect(),
                    }
                };
                ([arm(0), arm(1)], Some(a.score))
            }
        };
        // The closure hull costs milliseconds, IK tens of microseconds: reach first.
        let contacts = crate::gripper::pair_contacts(&grasps[0].contacts, &grasps[1].contacts);
        let closure = ferrari_canny(
            &contacts,
            &scene.centre,
            self.cfg.verification.friction,
            CLOSURE_CONE_EDGES,
            scene.radius,
        );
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
