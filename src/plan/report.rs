//! A plan's result as JSON (fields mirror dagdiff_msgs/DualGraspArray) and as a text table.

use serde::Serialize;

use super::verify::GraspReject;
use super::{ArmGrasp, PlanReport, RankedPair, MIN_CLOUD_POINTS};
use crate::geometry::{quat_xyzw, Pose};

/// How many candidate pairs each verification stage tested, kept and dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PairCounts {
    /// Pairs given the wrench test (the grippers cleared each other).
    pub tested: usize,
    /// Pairs that passed it with the configured load safety.
    pub passing: usize,
    /// Pairs the grippers would hold but the arms cannot carry (their payloads).
    pub refused: usize,
    /// Of those, the pairs each arm's carry bound alone refuses.
    pub refused_by: [usize; 2],
    /// Passing pairs dropped as fragile: they stop holding when a gripper lands slightly off
    /// pose, or their closure margin is below `verification.min_closure_margin`.
    pub fragile: usize,
    /// Passing, robust pairs no assignment of the arms reaches by IK.
    pub unreachable: usize,
    /// Passing, robust pairs the arms reach (all robust ones without reachability).
    pub reachable: usize,
}

/// geometry_msgs/Pose in JSON form.
#[derive(Debug, Serialize)]
pub struct PoseJson {
    /// geometry_msgs/Pose.position: [x, y, z], m.
    pub position: [f64; 3],
    /// [qx, qy, qz, qw]
    pub orientation: [f64; 4],
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        let t = p.translation.vector;
        PoseJson {
            position: [t.x, t.y, t.z],
            orientation: quat_xyzw(p),
        }
    }
}

/// dagdiff_msgs/ArmGrasp in JSON form.
#[derive(Debug, Serialize)]
pub struct ArmGraspJson {
    /// dagdiff_msgs/ArmGrasp.arm: arm name from the configuration.
    pub arm: String,
    /// dagdiff_msgs/ArmGrasp.tcp_pose: TCP pose in the array's frame.
    pub tcp_pose: PoseJson,
    /// dagdiff_msgs/ArmGrasp.pregrasp_pose: TCP backed off along its approach axis.
    pub pregrasp_pose: PoseJson,
    /// dagdiff_msgs/ArmGrasp.width: jaw opening at contact, m.
    pub width: f64,
    /// dagdiff_msgs/ArmGrasp.joint_positions: IK solution, in the arm URDF's joint order.
    pub joint_positions: Vec<f64>,
    /// dagdiff_msgs/ArmGrasp.joint_names: the URDF joint names of `joint_positions`.
    pub joint_names: Vec<String>,
}

/// dagdiff_msgs/DualGrasp in JSON form; unknown model outputs are null.
#[derive(Debug, Serialize)]
pub struct DualGraspJson {
    /// dagdiff_msgs/DualGrasp.score: ranking score, higher is better.
    pub score: f64,
    /// dagdiff_msgs/DualGrasp.energy: model energy, lower is better.
    pub energy: Option<f64>,
    /// dagdiff_msgs/DualGrasp.fc_probability: the model's force-closure head.
    pub fc_probability: Option<f64>,
    /// dagdiff_msgs/DualGrasp.collision_probability: collision head, the larger of the two grippers.
    pub collision_probability: Option<f64>,
    /// dagdiff_msgs/DualGrasp.fc_margin: wrench-test margin on the observed cloud.
    pub fc_margin: f64,
    /// dagdiff_msgs/DualGrasp.force_closure: the dual-arm wrench test passed on the observed cloud.
    pub force_closure: bool,
    /// dagdiff_msgs/DualGrasp.arms: one entry per arm, in configuration order.
    pub arms: Vec<ArmGraspJson>,
}

/// dagdiff_msgs/DualGraspArray in JSON form (the header's frame_id flattened).
#[derive(Debug, Serialize)]
pub struct DualGraspArrayJson {
    /// dagdiff_msgs/DualGraspArray.header.frame_id: the frame of every pose.
    pub frame_id: String,
    /// dagdiff_msgs/DualGraspArray.planner: "analytic" or "diffusion".
    pub planner: &'static str,
    /// dagdiff_msgs/DualGraspArray.planning_time: seconds from the cloud to the ranked list.
    pub planning_time: f64,
    /// dagdiff_msgs/DualGraspArray.candidates: pairs sampled before verification.
    pub candidates: usize,
    /// dagdiff_msgs/DualGraspArray.grasps: best first.
    pub grasps: Vec<DualGraspJson>,
    /// kg: the load every pair was verified for.
    pub object_mass: f64,
    /// DualGraspArray's status code ([`PlanStatus`]).
    pub status: u8,
    /// Why the array is empty, or what was degraded ("" when OK).
    pub message: String,
}

/// DualGraspArray's `status`: why a plan has no pairs, or what was degraded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// Pairs were planned.
    Ok = 0,
    /// Nothing left after the crop, table removal and clustering.
    NoObject = 1,
    /// An object, but no pair passed verification and reach.
    NoPairs = 2,
    /// Planned from one camera: the other is silent.
    CameraMissing = 3,
    /// ICP refused its correction: planned on the extrinsics as given.
    FusionRefused = 4,
    /// Planning failed.
    Error = 5,
}

impl PlanStatus {
    /// The message's code.
    pub fn code(self) -> u8 {
        self as u8
    }
}

fn arm_json(a: &ArmGrasp) -> ArmGraspJson {
    ArmGraspJson {
        arm: a.arm.clone(),
        tcp_pose: (&a.tcp).into(),
        pregrasp_pose: (&a.pregrasp).into(),
        width: a.width,
        joint_positions: a.joint_positions.clone(),
        joint_names: a.joint_names.clone(),
    }
}

fn pair_json(p: &RankedPair) -> DualGraspJson {
    DualGraspJson {
        score: p.score,
        energy: p.energy,
        fc_probability: p.fc_probability,
        collision_probability: p.collision_probability,
        fc_margin: p.fc_margin,
        force_closure: p.force_closure,
        arms: p.arms.iter().map(arm_json).collect(),
    }
}

impl PlanReport {
    /// The JSON object `dagdiff plan --json` prints.
    pub fn to_json(&self) -> DualGraspArrayJson {
        DualGraspArrayJson {
            frame_id: self.frame_id.clone(),
            planner: self.planner.name(),
            planning_time: self.planning_time,
            candidates: self.candidates,
            grasps: self.pairs.iter().map(pair_json).collect(),
            object_mass: self.object_mass,
            status: self.status().code(),
            message: self.why_empty().unwrap_or_default(),
        }
    }

    /// OK with pairs; otherwise NO_OBJECT or NO_PAIRS, as [`PlanReport::why_empty`] says.
    pub fn status(&self) -> PlanStatus {
        if !self.pairs.is_empty() {
            PlanStatus::Ok
        } else if self.cloud_points < MIN_CLOUD_POINTS {
            PlanStatus::NoObject
        } else {
            PlanStatus::NoPairs
        }
    }

    /// The stage that emptied the pool, in words; None when pairs were planned.
    pub fn why_empty(&self) -> Option<String> {
        if !self.pairs.is_empty() {
            return None;
        }
        let mass = self.object_mass;
        let why = if self.cloud_points < MIN_CLOUD_POINTS {
            format!(
                "no object: {} points left (at least {MIN_CLOUD_POINTS} needed)",
                self.cloud_points
            )
        } else if let Some(k) = (0..2).find(|&k| self.single_grasps[k] == 0) {
            self.why_no_single_grasp(k)
        } else if self.counts.tested == 0 {
            "none clear: every pair of single grasps collides or lies too close".into()
        } else if self.counts.passing == 0 && self.counts.refused > 0 {
            format!(
                "none the arms can carry: {} pairs the grippers hold at {mass} kg need more than the payloads ({} refuses {}, {} refuses {})",
                self.counts.refused,
                self.arms[0],
                self.counts.refused_by[0],
                self.arms[1],
                self.counts.refused_by[1]
            )
        } else if self.counts.passing == 0 {
            format!(
                "none holds: no pair of {} tested holds {mass} kg",
                self.counts.tested
            )
        } else if self.counts.unreachable == 0 {
            format!(
                "none robust: every holding pair ({}) fails when a gripper lands off pose, or has too little closure margin",
                self.counts.fragile
            )
        } else {
            format!(
                "none reachable: no arm assignment reaches the {} robust holding pairs by IK",
                self.counts.unreachable
            )
        };
        Some(why)
    }

    /// Why arm `k`'s gripper got no single grasp: no part its jaws fit, none its arm reaches,
    /// or the checks that refused what fitted, most refusals first.
    fn why_no_single_grasp(&self, k: usize) -> String {
        let arm = &self.arms[k];
        let search = &self.grasp_search[k];
        let refused: usize = search.rejected.iter().sum();
        if search.unreachable > 0 {
            return format!(
                "none reachable: {arm} reaches none of the {} single grasps verified for its gripper",
                search.unreachable
            );
        }
        if refused == 0 {
            let thin = if self.planner == super::PlannerKind::Analytic && search.fitting == 0 {
                ": no part of the object is thin enough between its jaws"
            } else {
                ""
            };
            return format!("no single grasp fits: none for {arm}'s gripper{thin}");
        }
        let mut reasons: Vec<(usize, GraspReject)> = GraspReject::ALL
            .iter()
            .map(|&r| (search.rejected[r as usize], r))
            .filter(|(n, _)| *n > 0)
            .collect();
        reasons.sort_by_key(|(n, _)| std::cmp::Reverse(*n));
        let listed: Vec<String> = reasons
            .iter()
            .map(|(n, r)| format!("{n} {}", r.describe()))
            .collect();
        format!(
            "no single grasp fits: none for {arm}'s gripper; of {refused} tried, {}",
            listed.join(", ")
        )
    }

    /// A human-readable summary and table of the ranked pairs.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "planner {} | frame {} | {} kg | {:.3} s | single grasps {} + {} | pairs sampled {} tested {} passing {} refused by payload {} ({} {}, {} {}) fragile {} unreachable {} reachable {}",
            self.planner.name(),
            self.frame_id,
            self.object_mass,
            self.planning_time,
            self.single_grasps[0],
            self.single_grasps[1],
            self.candidates,
            self.counts.tested,
            self.counts.passing,
            self.counts.refused,
            self.arms[0],
            self.counts.refused_by[0],
            self.arms[1],
            self.counts.refused_by[1],
            self.counts.fragile,
            self.counts.unreachable,
            self.counts.reachable,
        );
        if let Some(why) = self.why_empty() {
            let _ = writeln!(s, "no verified pair: {why}");
            return s;
        }
        let _ = writeln!(
            s,
            "{:>4} {:>7} {:>7} {:>7}  {:<8} {:>24} {:>7}",
            "rank", "score", "margin", "closure", "arm", "tcp xyz (m)", "width"
        );
        for (k, p) in self.pairs.iter().enumerate() {
            for (a, arm) in p.arms.iter().enumerate() {
                let t = arm.tcp.translation.vector;
                let xyz = format!("{:+.3} {:+.3} {:+.3}", t.x, t.y, t.z);
                if a == 0 {
                    let _ = writeln!(
                        s,
                        "{:>4} {:>7.3} {:>7.2} {:>7.4}  {:<8} {:>24} {:>7.4}",
                        k + 1,
                        p.score,
                        p.fc_margin,
                        p.closure_margin,
                        arm.arm,
                        xyz,
                        arm.width
                    );
                } else {
                    let _ = writeln!(
                        s,
                        "{:>4} {:>7} {:>7} {:>7}  {:<8} {:>24} {:>7.4}",
                        "", "", "", "", arm.arm, xyz, arm.width
                    );
                }
            }
        }
        s
    }
}
