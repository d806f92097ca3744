//! A plan's result as JSON (fields mirror dagdiff_msgs/DualGraspArray) and as a text table.

use serde::Serialize;

use super::{ArmGrasp, PlanReport, RankedPair};
use crate::geometry::{quat_xyzw, Pose};

/// geometry_msgs/Pose in JSON form.
#[derive(Debug, Serialize)]
pub struct PoseJson {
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
    pub arm: String,
    pub tcp_pose: PoseJson,
    pub pregrasp_pose: PoseJson,
    pub width: f64,
    pub joint_positions: Vec<f64>,
}

/// dagdiff_msgs/DualGrasp in JSON form; unknown model outputs are null.
#[derive(Debug, Serialize)]
pub struct DualGraspJson {
    pub score: f64,
    pub energy: Option<f64>,
    pub fc_probability: Option<f64>,
    pub collision_probability: Option<f64>,
    pub fc_margin: f64,
    pub force_closure: bool,
    pub arms: Vec<ArmGraspJson>,
}

/// dagdiff_msgs/DualGraspArray in JSON form (the header's frame_id flattened).
#[derive(Debug, Serialize)]
pub struct DualGraspArrayJson {
    pub frame_id: String,
    pub planner: &'static str,
    pub planning_time: f64,
    pub candidates: usize,
    pub grasps: Vec<DualGraspJson>,
}

fn arm_json(a: &ArmGrasp) -> ArmGraspJson {
    ArmGraspJson {
        arm: a.arm.clone(),
        tcp_pose: (&a.tcp).into(),
        pregrasp_pose: (&a.pregrasp).into(),
        width: a.width,
        joint_positions: a.joint_positions.clone(),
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
        }
    }

    /// A human-readable summary and table of the ranked pairs.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "planner {} | frame {} | {:.3} s | single grasps {} + {} | pairs sampled {} tested {} passing {} fragile {} reachable {}",
            self.planner.name(),
            self.frame_id,
            self.planning_time,
            self.single_grasps[0],
            self.single_grasps[1],
            self.candidates,
            self.pairs_tested,
            self.pairs_passing,
            self.pairs_fragile,
            self.pairs_reachable,
        );
        if self.pairs.is_empty() {
            let _ = writeln!(s, "no verified pair found");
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
