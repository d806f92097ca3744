//! Plan reports as messages: `From<&PlanReport>` for dagdiff_msgs/DualGraspArray.

use crate::plan::PlanReport;
use crate::ros::msgs::{ArmGrasp, DualGrasp, DualGraspArray, Pose};
use crate::ros::pointcloud2::{Header, Time};

fn nan_if_none(v: Option<f64>) -> f32 {
    v.map_or(f32::NAN, |x| x as f32)
}

impl From<&crate::plan::ArmGrasp> for ArmGrasp {
    fn from(a: &crate::plan::ArmGrasp) -> ArmGrasp {
        ArmGrasp {
            arm: a.arm.clone(),
            tcp_pose: Pose::from(&a.tcp),
            pregrasp_pose: Pose::from(&a.pregrasp),
            width: a.width as f32,
            joint_positions: a.joint_positions.clone(),
            joint_names: a.joint_names.clone(),
        }
    }
}

impl From<&crate::plan::RankedPair> for DualGrasp {
    fn from(p: &crate::plan::RankedPair) -> DualGrasp {
        DualGrasp {
            arms: p.arms.iter().map(ArmGrasp::from).collect(),
            score: p.score as f32,
            energy: nan_if_none(p.energy),
            fc_probability: nan_if_none(p.fc_probability),
            collision_probability: nan_if_none(p.collision_probability),
            fc_margin: p.fc_margin as f32,
            force_closure: p.force_closure,
        }
    }
}

impl From<&PlanReport> for DualGraspArray {
    /// The report as a message with a zero stamp (the node sets the clouds' stamp); values the
    /// plan does not have (the model heads of the analytic planner) become NaN.
    fn from(r: &PlanReport) -> DualGraspArray {
        DualGraspArray {
            header: Header {
                stamp: Time::default(),
                frame_id: r.frame_id.clone(),
            },
            grasps: r.pairs.iter().map(DualGrasp::from).collect(),
            planner: r.planner.name().to_string(),
            planning_time: r.planning_time as f32,
            candidates: u32::try_from(r.candidates).unwrap_or(u32::MAX),
            object_mass: r.object_mass as f32,
            status: r.status().code(),
            message: r.why_empty().unwrap_or_default(),
        }
    }
}
