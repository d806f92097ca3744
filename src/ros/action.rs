//! The on-demand interface: the `plan_dual_grasps` action (dagdiff_msgs/action/PlanDualGrasps).
//!
//! A pick pipeline sends a goal (the object's mass, a region the object lies in, top_k, the
//! planner) and waits for the answer, as gpd_ros's `detect_grasps` allows. The action task
//! accepts one goal at a time and leaves it in a [`GoalSlot`]; the planning worker takes it
//! with the first cloud pair that arrived after the goal, reports its stages back over a
//! channel, and hands the DualGraspArray it would publish back as the result. A cancel before
//! that takes the goal out of the slot.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use futures::FutureExt as _;
use nalgebra::Vector3;
use ros2_client::action::{AsyncActionServer, GoalEndStatus, NewGoalHandle};
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

use crate::cloud::ObjectCloud;
use crate::geometry;
use crate::ros::msgs::{self, DualGraspArray, Pose};

/// The action's name, relative: `-r __ns:=/cell1` moves it to /cell1/plan_dual_grasps.
pub const ACTION_NAME: &str = "plan_dual_grasps";

/// PlanDualGrasps goal, in the .action file's field order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanDualGraspsGoal {
    /// PlanDualGrasps.object_mass: kg the pairs must lift; 0: the node's
    /// verification.object_mass.
    pub object_mass: f32,
    /// PlanDualGrasps.region_center: the box's pose in the world frame.
    pub region_center: Pose,
    /// PlanDualGrasps.region_size: the box's edges, m; all zero: no region.
    pub region_size: msgs::Vector3,
    /// PlanDualGrasps.top_k: pairs at most; 0: the node's planner.top_k.
    pub top_k: u32,
    /// PlanDualGrasps.planner: `auto`, `analytic` or `diffusion`; `""`: auto.
    pub planner: String,
}

/// PlanDualGrasps result.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanDualGraspsResult {
    /// PlanDualGrasps result.grasps: what /dual_grasps would carry; its status says why when
    /// empty.
    pub grasps: DualGraspArray,
}

/// PlanDualGrasps feedback.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanDualGraspsFeedback {
    /// PlanDualGrasps feedback.stage: waiting for clouds, fusing, planning.
    pub stage: String,
}

impl ros2_client::Message for PlanDualGraspsGoal {}
impl ros2_client::Message for PlanDualGraspsResult {}
impl ros2_client::Message for PlanDualGraspsFeedback {}

/// The server type the node runs.
type PlanServer = AsyncActionServer<PlanDualGraspsGoal, PlanDualGraspsResult, PlanDualGraspsFeedback>;

/// The planner a goal asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerChoice {
    /// The node's default: diffusion when a model is loaded, else analytic.
    Auto,
    /// The analytic sampler, even when a model is loaded.
    Analytic,
    /// The diffusion sampler; refused on a node with no model.
    Diffusion,
}

/// An oriented box in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// The box's frame in the world frame: its centre and axes.
    world_from_box: geometry::Pose,
    /// Half the box's edges along its own axes, m.
    half_size: Vector3<f64>,
}

impl Region {
    /// Whether `p` (world frame) lies inside the box, faces included.
    fn contains(&self, p: &nalgebra::Point3<f64>) -> bool {
        let q = self.world_from_box.inverse_transform_point(p);
        (0..3).all(|i| q[i].abs() <= self.half_size[i])
    }

    /// The object's points (and their normals) inside the region.
    pub fn crop(&self, object: &ObjectCloud) -> ObjectCloud {
        let (points, normals) = object
            .points
            .iter()
            .zip(&object.normals)
            .filter(|(p, _)| self.contains(p))
            .map(|(p, n)| (*p, *n))
            .unzip();
        ObjectCloud {
            frame_id: object.frame_id.clone(),
            points,
            normals,
            // The surface sample's mean was of the whole object.
            surface_centroid: None,
        }
    }
}

/// A goal as the planner takes it: `None` keeps the node's configured value.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// kg the pairs must lift, in place of verification.object_mass.
    pub object_mass: Option<f64>,
    /// The box the object's points are cropped to.
    pub region: Option<Region>,
    /// Pairs at most, in place of planner.top_k.
    pub top_k: Option<usize>,
    /// The planner the goal asks for.
    pub planner: PlannerChoice,
    /// When the goal was accepted: it plans on clouds that arrived after.
    pub after: Instant,
}

impl PlanRequest {
    /// Reads a goal; the error names the field and what was expected.
    fn from_goal(goal: &PlanDualGraspsGoal, after: Instant) -> Result<PlanRequest, String> {
        let mass = f64::from(goal.object_mass);
        if !mass.is_finite() || mass < 0.0 {
            return Err(format!(
                "object_mass: expected kg >= 0 (0: the node's), got {mass}"
            ));
        }
        let s = goal.region_size;
        let size = Vector3::new(s.x, s.y, s.z);
        if size.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(format!("region_size: expected edges >= 0 m, got {size:?}"));
        }
        let region = if size == Vector3::zeros() {
            None
        } else {
            let world_from_box = goal
                .region_center
                .to_isometry()
                .ok_or("region_center: expected a unit quaternion")?;
            Some(Region {
                world_from_box,
                half_size: 0.5 * size,
            })
        };
        let planner = match goal.planner.as_str() {
            "" | "auto" => PlannerChoice::Auto,
            "analytic" => PlannerChoice::Analytic,
            "diffusion" => PlannerChoice::Diffusion,
            other => {
                return Err(format!(
                    "planner: expected auto, analytic or diffusion, got {other:?}"
                ))
            }
        };
        Ok(PlanRequest {
            object_mass: (mass > 0.0).then_some(mass),
            region,
            top_k: (goal.top_k > 0).then_some(goal.top_k as usize),
            planner,
            after,
        })
    }

    /// Whether the node can plan the goal as asked: a goal for the diffusion planner on a node
    /// with no model is refused when it arrives, not after it has waited for clouds.
    fn check_planner(&self, model_loaded: bool) -> Result<(), String> {
        if self.planner == PlannerChoice::Diffusion && !model_loaded {
            return Err("planner: diffusion asked, and this node has no model loaded \
                        (planner.diffusion.model): ask for analytic or auto"
                .into());
        }
        Ok(())
    }
}

/// What the planning worker tells the action task about the goal it took.
#[derive(Debug, Clone)]
pub enum GoalEvent {
    /// The stage the worker has reached, sent as feedback.
    Stage(&'static str),
    /// The array the worker would publish: the goal's result.
    Done(DualGraspArray),
}

/// A goal waiting for its clouds, with the channel its events go back on.
#[derive(Debug)]
pub struct PendingGoal {
    /// The goal as the planner takes it.
    pub request: PlanRequest,
    /// Where the goal's stages and result go back to the action task.
    events: mpsc::UnboundedSender<GoalEvent>,
}

impl PendingGoal {
    /// Tells the action task about a stage; a goal cancelled meanwhile just does not listen.
    pub fn say(&self, event: GoalEvent) {
        let _ = self.events.send(event);
    }
}

/// The one goal the worker may take next.
pub type GoalSlot = Arc<Mutex<Option<PendingGoal>>>;

/// Takes the slot's goal when `arrived` (the cloud pair's last arrival) is after it.
pub fn take_goal_for(slot: &GoalSlot, arrived: Instant) -> Option<PendingGoal> {
    let mut slot = slot.lock().unwrap_or_else(|e| e.into_inner());
    match &*slot {
        Some(g) if arrived >= g.request.after => slot.take(),
        _ => None,
    }
}

/// Serves goals until the task is aborted: one at a time (a goal while another waits is
/// rejected), each answered with its plan, or cancelled.
pub async fn serve(
    server: Arc<PlanServer>,
    slot: GoalSlot,
    model_loaded: bool,
    say: impl Fn(&str) + Send + Sync + 'static,
) {
    let say = Arc::new(say);
    loop {
        let handle = match server.receive_new_goal().await {
            Ok(h) => h,
            Err(e) => {
                say(&format!("{ACTION_NAME}: goal not received: {e:?}"));
                continue;
            }
        };
        let goal = server.get_new_goal(handle.clone()).unwrap_or_default();
        let busy = slot.lock().unwrap_or_else(|e| e.into_inner()).is_some();
        let request = PlanRequest::from_goal(&goal, Instant::now())
            .and_then(|r| r.check_planner(model_loaded).map(|()| r));
        match request {
            Ok(_) if busy => {
                say(&format!(
                    "{ACTION_NAME}: goal rejected: another goal waits for clouds"
                ));
                let _ = server.reject_goal(handle.clone()).await;
            }
            Ok(request) => {
                tokio::spawn(run_goal(
                    server.clone(),
                    handle,
                    request,
                    slot.clone(),
                    say.clone(),
                ));
            }
            Err(why) => {
                say(&format!("{ACTION_NAME}: goal rejected: {why}"));
                let _ = server.reject_goal(handle.clone()).await;
            }
        }
    }
}

/// One accepted goal, from acceptance to its result.
async fn run_goal(
    server: Arc<PlanServer>,
    handle: NewGoalHandle<PlanDualGraspsGoal>,
    request: PlanRequest,
    slot: GoalSlot,
    say: Arc<impl Fn(&str) + Send + Sync + 'static>,
) {
    let Ok(accepted) = server.accept_goal(handle).await else {
        return;
    };
    let Ok(goal) = server.start_executing_goal(accepted).await else {
        return;
    };
    let (events, mut heard) = mpsc::unbounded_channel();
    let id = goal.goal_id();
    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some(PendingGoal { request, events });
    let feedback = |stage: &str| PlanDualGraspsFeedback { stage: stage.into() };
    let _ = server
        .publish_feedback(goal.clone(), feedback("waiting for clouds"))
        .await;
    let (status, result) = loop {
        futures::select! {
            event = heard.recv().fuse() => match event {
                Some(GoalEvent::Stage(stage)) => {
                    let _ = server.publish_feedback(goal.clone(), feedback(stage)).await;
                }
                Some(GoalEvent::Done(grasps)) => break (GoalEndStatus::Succeeded, grasps),
                None => break (GoalEndStatus::Aborted, DualGraspArray::default()),
            },
            cancel = server.receive_cancel_request().fuse() => {
                let Ok(cancel) = cancel else { continue };
                if !cancel.contains_goal(&id) {
                    let _ = server.respond_to_cancel_requests(&cancel, std::iter::empty()).await;
                    continue;
                }
                // Taken out before the worker takes it; once taken, the plan finishes and its
                // result goes back as the cancelled goal's.
                let waiting = slot.lock().unwrap_or_else(|e| e.into_inner()).take();
                let _ = server.respond_to_cancel_requests(&cancel, std::iter::once(id)).await;
                say(&format!("{ACTION_NAME}: goal cancelled"));
                if waiting.is_some() {
                    break (GoalEndStatus::Canceled, DualGraspArray::default());
                }
            }
        }
    };
    if let Err(e) = server
        .send_result_response(goal.clone(), status, PlanDualGraspsResult { grasps: result })
        .await
    {
        say(&format!("{ACTION_NAME}: result not sent: {e:?}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn goals_read_with_the_nodes_defaults_for_zero_and_name_bad_fields() {
        let now = Instant::now();
        let plain = PlanRequest::from_goal(&PlanDualGraspsGoal::default(), now).unwrap();
        assert_eq!(
            (plain.object_mass, plain.region, plain.top_k, plain.planner),
            (None, None, None, PlannerChoice::Auto)
        );
        let goal = PlanDualGraspsGoal {
            object_mass: 0.2,
            region_center: Pose {
                position: msgs::Point {
                    x: 0.5,
                    y: 0.0,
                    z: 0.1,
                },
                ..Pose::default()
            },
            region_size: msgs::Vector3 {
                x: 0.2,
                y: 0.2,
                z: 0.2,
            },
            top_k: 2,
            planner: "analytic".into(),
        };
        let r = PlanRequest::from_goal(&goal, now).unwrap();
        assert_eq!(r.object_mass.map(|m| (m * 1e6).round()), Some(0.2e6_f64.round()));
        assert_eq!((r.top_k, r.planner), (Some(2), PlannerChoice::Analytic));
        let region = r.region.unwrap();
        assert!(region.contains(&Point3::new(0.55, -0.05, 0.19)));
        assert!(!region.contains(&Point3::new(0.0, 0.0, 0.1)));
        for (bad, field) in [
            (
                PlanDualGraspsGoal {
                    object_mass: -1.0,
                    ..goal.clone()
                },
                "object_mass",
            ),
            (
                PlanDualGraspsGoal {
                    planner: "magic".into(),
                    ..goal.clone()
                },
                "planner",
            ),
            (
                PlanDualGraspsGoal {
                    region_size: msgs::Vector3 {
                        x: -0.1,
                        y: 0.1,
                        z: 0.1,
                    },
                    ..goal.clone()
                },
                "region_size",
            ),
        ] {
            let e = PlanRequest::from_goal(&bad, now).unwrap_err();
            assert!(e.starts_with(field), "{e}");
        }
    }

    #[test]
    fn a_goal_is_taken_only_with_clouds_that_arrived_after_it() {
        let before = Instant::now();
        let slot: GoalSlot = Arc::default();
        let (events, _heard) = mpsc::unbounded_channel();
        let request = PlanRequest::from_goal(&PlanDualGraspsGoal::default(), Instant::now()).unwrap();
        *slot.lock().unwrap() = Some(PendingGoal { request, events });
        assert!(
            take_goal_for(&slot, before).is_none(),
            "clouds from before the goal"
        );
        assert!(take_goal_for(&slot, Instant::now()).is_some());
        assert!(slot.lock().unwrap().is_none(), "taken once");
    }

    #[test]
    fn a_diffusion_goal_is_refused_on_a_node_without_a_model() {
        let goal = PlanDualGraspsGoal {
            planner: "diffusion".into(),
            ..PlanDualGraspsGoal::default()
        };
        let r = PlanRequest::from_goal(&goal, Instant::now()).unwrap();
        assert!(r.check_planner(true).is_ok());
        let e = r.check_planner(false).unwrap_err();
        assert!(
            e.starts_with("planner") && e.contains("planner.diffusion.model"),
            "{e}"
        );
        let auto = PlanRequest::from_goal(&PlanDualGraspsGoal::default(), Instant::now()).unwrap();
        assert!(auto.check_planner(false).is_ok(), "auto falls back to analytic");
    }
}
