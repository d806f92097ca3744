//! The node's planning worker: each ready set of clouds fused, planned on and published, a
//! failed plan too, with what was degraded said beside the pairs.

use std::sync::Arc;

use anyhow::Context as _;
use nalgebra::Point3;

use super::Outputs;
use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::cloud::fusion::{fuse, FusionError, FusionResult, FusionSetup};
use crate::cloud::ObjectCloud;
use crate::config::{Config, NodeMode};
use crate::plan::report::PlanStatus;
use crate::plan::{Planner, Sampler};
use crate::ros::action::{take_goal_for, GoalEvent, GoalSlot, PendingGoal, PlanRequest, PlannerChoice};
use crate::ros::camera_cloud::CameraCloud;
use crate::ros::markers::grasp_markers;
use crate::ros::msgs::{stamp_from_nanos, DualGraspArray};
use crate::ros::pointcloud2::{encode_points, Header};
use crate::ros::rosout::RosLog;
use crate::ros::sync::{LatestSlot, Ready};

/// The planning worker: plans each ready pair it takes (in `on_request` mode only those a goal
/// waits for) and publishes the result, answering the goal with it.
pub(super) fn spawn_planner(
    mut planner: Planner,
    cfg: Config,
    extrinsics: Arc<Extrinsics>,
    (slot, goals): (Arc<LatestSlot<Ready<CameraCloud>>>, GoalSlot),
    outputs: Outputs,
    log: RosLog,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("dagdiff-planner".into())
        .spawn(move || {
            while let Some(ready) = slot.take() {
                let goal = take_goal_for(&goals, ready.last_arrival());
                if goal.is_none() && cfg.node.mode == NodeMode::OnRequest {
                    continue;
                }
                if let Ready::Single {
                    camera,
                    silent: Some(s),
                    ..
                } = &ready
                {
                    log.warn(&format!(
                        "camera {} silent for more than {} s: planning from {} alone",
                        cfg.cameras[*s].name, cfg.node.camera_timeout, cfg.cameras[*camera].name
                    ));
                }
                let published = plan_and_publish(
                    &mut planner,
                    &cfg,
                    &extrinsics,
                    ready,
                    &outputs,
                    &log,
                    goal.as_ref(),
                );
                if let Some(n) = published {
                    tracing::debug!("published {n} pairs");
                }
            }
        })
        .context("planner thread")
}

/// Plans on one ready set of clouds and publishes the result, a failed plan too (an empty
/// array whose status says why, and markers that clear the last plan's). Returns the number of
/// pairs published, or `None` when nothing could be published.
fn plan_and_publish(
    planner: &mut Planner,
    cfg: &Config,
    extrinsics: &Extrinsics,
    ready: Ready<CameraCloud>,
    out: &Outputs,
    log: &RosLog,
    goal: Option<&PendingGoal>,
) -> Option<usize> {
    let arrival = ready.last_arrival();
    let header = Header {
        stamp: stamp_from_nanos(ready.stamp()),
        frame_id: cfg.world_frame.clone(),
    };
    let (mut msg, object) = plan_ready(planner, cfg, extrinsics, ready, log, goal);
    msg.header = header.clone();
    msg.planning_time = arrival.elapsed().as_secs_f32();
    if let Some(goal) = goal {
        goal.say(GoalEvent::Done(msg.clone()));
    }
    publish(out, cfg, msg, &object, header, log)
}

/// Publishes the pairs, their grippers' markers and the cloud planned on; the number of pairs,
/// or `None` when the pairs could not be published.
fn publish(
    out: &Outputs,
    cfg: &Config,
    msg: DualGraspArray,
    object: &[Point3<f64>],
    header: Header,
    log: &RosLog,
) -> Option<usize> {
    let n = msg.grasps.len();
    let markers = grasp_markers(&msg, cfg.node.marker_pairs, |arm| {
        cfg.arms.iter().find(|a| a.name == arm).map(|a| &a.gripper)
    });
    if let Err(e) = out.grasps.publish(msg) {
        log.error(&format!("cannot publish {}: {e:?}", cfg.node.grasps_topic));
        return None;
    }
    if let Err(e) = out.markers.publish(markers) {
        log.warn(&format!("cannot publish {}: {e:?}", cfg.node.markers_topic));
    }
    // An empty cloud after a failed plan, so the last plan's object does not linger either.
    if let Err(e) = out.object.publish(encode_points(object, header)) {
        log.warn(&format!("cannot publish {}: {e:?}", cfg.node.object_topic));
    }
    Some(n)
}

/// Fuses the ready clouds and plans on them: the array to publish (its header and timing still
/// to set) and the object's points, none when fusion failed (the array then says how).
fn plan_ready(
    planner: &mut Planner,
    cfg: &Config,
    extrinsics: &Extrinsics,
    ready: Ready<CameraCloud>,
    log: &RosLog,
    goal: Option<&PendingGoal>,
) -> (DualGraspArray, Vec<Point3<f64>>) {
    let say = |stage| {
        if let Some(g) = goal {
            g.say(GoalEvent::Stage(stage));
        }
    };
    say("fusing");
    // What was degraded, said in the message beside the pairs.
    let mut degraded: Vec<(PlanStatus, String)> = camera_missing(&ready, cfg).into_iter().collect();
    // Camera order is the config's: camera1 first, the reference ICP refines the others against.
    let clouds: Vec<CameraCloud> = match ready {
        Ready::Pair([a, b]) => vec![a.cloud, b.cloud],
        Ready::Single { cloud, .. } => vec![cloud.cloud],
    };
    let fused = match fuse_clouds(&clouds, extrinsics, cfg) {
        Ok(f) => f,
        Err((status, said)) => {
            log.warn(&format!("{said}; publishing no pairs"));
            return (failed_plan(planner, status, said, &degraded), Vec::new());
        }
    };
    degraded.extend(untrusted_icp(&fused, log));
    let request = goal.map(|g| &g.request);
    let object = match in_goal_region(fused.cloud, request, log) {
        Ok(object) => object,
        Err(said) => {
            return (
                failed_plan(planner, PlanStatus::NoObject, said, &degraded),
                Vec::new(),
            )
        }
    };
    let sampler = goal_sampler(planner, request);
    say("planning");
    // The cameras saw the object from some sides: grasps must stay where they saw free space.
    // An empty object plans nothing, and the report says so (NO_OBJECT).
    let mut report = with_request(planner, request, |planner| {
        planner.plan_observed(&object, fused.free_space.as_ref(), sampler)
    });
    // Only pairs that passed the dual-arm wrench test on the observed cloud go out.
    report.pairs.retain(|p| p.force_closure && p.score.is_finite());
    let mut msg = DualGraspArray::from(&report);
    if let Some(why) = report.why_empty() {
        log.warn(&format!("no pairs from {}: {why}", names(&clouds)));
    }
    say_degraded(&mut msg, &degraded);
    (msg, object.points)
}

/// The clouds fused in the world frame, or the status and words of why they could not be:
/// nothing in the workspace, or only the table, is a scene with no object; anything else is a
/// failure of the plan itself.
fn fuse_clouds(
    clouds: &[CameraCloud],
    extrinsics: &Extrinsics,
    cfg: &Config,
) -> Result<FusionResult, (PlanStatus, String)> {
    let captures: Vec<(&[Point3<f64>], &CameraExtrinsics)> = clouds
        .iter()
        .map(|c| (c.points.as_slice(), &extrinsics.cameras[&c.camera]))
        .collect();
    fuse(&captures, &FusionSetup::from_config(cfg)).map_err(|e| match e {
        FusionError::EmptyAfterCrop { .. } | FusionError::NoObject { .. } => {
            (PlanStatus::NoObject, format!("no object: {e}"))
        }
        _ => (
            PlanStatus::Error,
            format!("fusion of {} failed: {e}", names(clouds)),
        ),
    })
}

/// Logs each camera whose ICP correction was not applied; where its extrinsics did not fit as
/// well, the plan is degraded (FUSION_REFUSED) and says why.
fn untrusted_icp(fused: &FusionResult, log: &RosLog) -> Vec<(PlanStatus, String)> {
    let mut degraded = Vec::new();
    for icp in fused.icp.iter().filter(|r| !r.applied) {
        match icp.rejection() {
            Some(why) if why.extrinsics_fit_as_well() => {
                log.info(&format!("ICP for {}: {why}; using its extrinsics", icp.frame_id))
            }
            Some(why) => {
                let said = format!(
                    "ICP for {} not trusted ({why}): using its extrinsics",
                    icp.frame_id
                );
                log.warn(&said);
                degraded.push((PlanStatus::FusionRefused, said));
            }
            None => {}
        }
    }
    degraded
}

/// The object inside the goal's region when the goal names one; when none of it lies there,
/// the words of why there is no object.
fn in_goal_region(
    cloud: ObjectCloud,
    request: Option<&PlanRequest>,
    log: &RosLog,
) -> Result<ObjectCloud, String> {
    let Some(region) = request.and_then(|r| r.region.as_ref()) else {
        return Ok(cloud);
    };
    let inside = region.crop(&cloud);
    if inside.is_empty() {
        let said = format!(
            "no object: none of the object's {} points lies in the goal's region",
            cloud.len()
        );
        log.warn(&said);
        return Err(said);
    }
    Ok(inside)
}

/// The sampler a goal asks for; the planner's own without a goal.
fn goal_sampler(planner: &Planner, request: Option<&PlanRequest>) -> Sampler {
    match request.map(|r| r.planner) {
        Some(PlannerChoice::Analytic) => Sampler::Analytic,
        // Diffusion when a model is loaded; the action refused diffusion goals on a node
        // without one when they arrived.
        _ => planner.default_sampler(),
    }
}

/// An empty array saying why a plan failed, for the planner's mass: why it is empty first,
/// then what else was degraded (a silent camera).
fn failed_plan(
    planner: &Planner,
    status: PlanStatus,
    said: String,
    degraded: &[(PlanStatus, String)],
) -> DualGraspArray {
    let mut failed = DualGraspArray {
        planner: planner.default_sampler().kind().name().to_string(),
        object_mass: planner.cfg.verification.object_mass as f32,
        status: status.code(),
        message: said,
        ..DualGraspArray::default()
    };
    say_degraded(&mut failed, degraded);
    failed
}

/// Runs `plan` with a goal's mass and top_k in place of the configured ones, then restores them.
fn with_request<T>(
    planner: &mut Planner,
    request: Option<&PlanRequest>,
    plan: impl FnOnce(&Planner) -> T,
) -> T {
    let (mass, top_k) = (planner.cfg.verification.object_mass, planner.cfg.planner.top_k);
    if let Some(m) = request.and_then(|r| r.object_mass) {
        planner.set_object_mass(m);
    }
    if let Some(k) = request.and_then(|r| r.top_k) {
        planner.cfg.planner.top_k = k;
    }
    let out = plan(planner);
    if request.and_then(|r| r.object_mass).is_some() {
        planner.set_object_mass(mass);
    }
    planner.cfg.planner.top_k = top_k;
    out
}

/// CAMERA_MISSING, with why, when `ready` is one camera's cloud because the other is silent.
fn camera_missing(ready: &Ready<CameraCloud>, cfg: &Config) -> Option<(PlanStatus, String)> {
    let Ready::Single {
        camera,
        silent: Some(silent),
        ..
    } = ready
    else {
        return None;
    };
    let said = format!(
        "planned from {} alone: {} is silent",
        cfg.cameras[*camera].name, cfg.cameras[*silent].name
    );
    Some((PlanStatus::CameraMissing, said))
}

/// Adds what was degraded to the message: its words after why it is empty, and, when it has
/// pairs, the first degradation's status in place of OK.
fn say_degraded(msg: &mut DualGraspArray, degraded: &[(PlanStatus, String)]) {
    let said: Vec<&str> = std::iter::once(msg.message.as_str())
        .chain(degraded.iter().map(|(_, m)| m.as_str()))
        .filter(|m| !m.is_empty())
        .collect();
    msg.message = said.join("; ");
    if msg.status == PlanStatus::Ok.code() {
        if let Some((status, _)) = degraded.first() {
            msg.status = status.code();
        }
    }
}

fn names(clouds: &[CameraCloud]) -> String {
    clouds
        .iter()
        .map(|c| c.camera.as_str())
        .collect::<Vec<_>>()
        .join(" + ")
}
