//! `dagdiff node`: the ROS 2 node.
//!
//! DDS side (tokio tasks): each camera's PointCloud2 is checked and decoded as it arrives (a
//! malformed cloud, or one from a frame the extrinsics do not know, is logged and dropped), then
//! paired by stamp ([`CloudPairer`]). A ready pair goes into a one-slot mailbox
//! ([`LatestSlot`]): the newest pair wins and nothing queues. A worker thread takes it, fuses
//! the clouds ([`crate::cloud::fusion::fuse`]: to the world frame by the extrinsics, ICP, table
//! removal, object cluster, normals), plans, and publishes the verified pairs on
//! `/dual_grasps`, their grippers on `/dual_grasps/markers` and the cloud planned on on
//! `/dual_grasps/object`. Planning never runs on the DDS side, so a slow plan only makes the
//! node skip stale pairs. SIGINT or SIGTERM stop it cleanly.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use futures::StreamExt;
use nalgebra::Point3;
use ros2_client::action::{ActionServerQosPolicies, AsyncActionServer};
use ros2_client::log::LogLevel;
use ros2_client::{ActionTypeName, NodeName, NodeOptions, Publisher, ServiceMapping};

use crate::cell::{CameraExtrinsics, Extrinsics};
use crate::cloud::fusion::{fuse, FusionError, FusionSettings};
use crate::cloud::pointcloud2::{encode_points, Header, PointCloud2};
use crate::config::{Config, NodeMode};
use crate::plan::report::PlanStatus;
use crate::plan::{Planner, Sampler};
use crate::ros::action::{
    serve, take_goal_for, GoalEvent, GoalSlot, PendingGoal, PlanDualGraspsFeedback, PlanDualGraspsGoal,
    PlanDualGraspsResult, PlanRequest, PlannerChoice, ACTION_NAME,
};
use crate::ros::camera_cloud::{check_cloud, CameraCloud};
use crate::ros::cli::{NodeArgs, RosArgs};
use crate::ros::dds::{reliable_qos, sensor_data_qos, sensor_topic, tf_static_qos, topic_name, DdsSettings};
use crate::ros::markers::grasp_markers;
use crate::ros::msgs::{stamp_from_nanos, stamp_nanos, DualGraspArray, MarkerArray, RosMessage, TFMessage};
use crate::ros::rosout::{logger_name, ros_log_level, rosout_qos, RosLog};
use crate::ros::sync::{CloudPairer, LatestSlot, Ready, Stamped};
use crate::ros::tf::{cell_transforms, StaticTree, TF_STATIC};

/// The node's publishers, used from the planning worker.
struct Outputs {
    grasps: Publisher<DualGraspArray>,
    markers: Publisher<MarkerArray>,
    object: Publisher<PointCloud2>,
}

/// Reads the configuration with the `-p` / `--params-file` overrides applied.
pub fn load_config(file: &Path, ros: &RosArgs) -> anyhow::Result<Config> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("{}: cannot read the configuration", file.display()))?;
    let text = ros.apply_params(&text, file)?;
    Ok(Config::from_yaml(&text, file)?)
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
    if let Err(e) = out.object.publish(encode_points(&object, header)) {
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
    let captures: Vec<(&[Point3<f64>], &CameraExtrinsics)> = clouds
        .iter()
        .map(|c| (c.points.as_slice(), &extrinsics.cameras[&c.camera]))
        .collect();
    let fused = match fuse(&captures, &FusionSettings::from_config(cfg)) {
        Ok(f) => f,
        Err(e) => {
            // Nothing in the workspace, or only the table: the scene has no object. Anything
            // else is a failure of the plan itself.
            let (status, said) = match e {
                FusionError::EmptyAfterCrop { .. } | FusionError::NoObject { .. } => {
                    (PlanStatus::NoObject, format!("no object: {e}"))
                }
                _ => (
                    PlanStatus::Error,
                    format!("fusion of {} failed: {e}", names(&clouds)),
                ),
            };
            log.warn(&format!("{said}; publishing no pairs"));
            return (failed_plan(planner, status, said, &degraded), Vec::new());
        }
    };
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
    let request = goal.map(|g| &g.request);
    let object = match request.and_then(|r| r.region.as_ref()) {
        Some(region) => {
            let inside = region.crop(&fused.cloud);
            if inside.is_empty() {
                let said = format!(
                    "no object: none of the object's {} points lies in the goal's region",
                    fused.cloud.len()
                );
                log.warn(&said);
                return (
                    failed_plan(planner, PlanStatus::NoObject, said, &degraded),
                    Vec::new(),
                );
            }
            inside
        }
        None => fused.cloud,
    };
    let sampler = match request.map(|r| r.planner) {
        Some(PlannerChoice::Analytic) => Sampler::Analytic,
        // Diffusion when a model is loaded; the action refused diffusion goals on a node
        // without one when they arrived.
        _ => planner.default_sampler(),
    };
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

/// The configuration as the node runs it: overrides applied, topics remapped, and each camera
/// checked against the extrinsics file.
fn node_config(file: &Path, ros: &RosArgs) -> anyhow::Result<(Config, Extrinsics)> {
    let mut cfg = load_config(file, ros)?;
    for cam in &mut cfg.cameras {
        cam.topic = ros.remap(&cam.topic);
    }
    cfg.node.grasps_topic = ros.remap(&cfg.node.grasps_topic);
    cfg.node.markers_topic = ros.remap(&cfg.node.markers_topic);
    cfg.node.object_topic = ros.remap(&cfg.node.object_topic);
    let extrinsics = Extrinsics::load(&cfg.resolve(&cfg.extrinsics))?;
    for cam in &cfg.cameras {
        match extrinsics.cameras.get(&cam.name) {
            Some(e) if e.frame_id == cam.frame_id => {}
            Some(e) => anyhow::bail!(
                "camera {}: config frame_id {:?} but the extrinsics file has {:?}",
                cam.name,
                cam.frame_id,
                e.frame_id
            ),
            None => anyhow::bail!("camera {}: not in the extrinsics file", cam.name),
        }
    }
    Ok((cfg, extrinsics))
}

/// The output topics and their publishers.
fn create_outputs(node: &mut ros2_client::Node, cfg: &Config) -> anyhow::Result<Outputs> {
    let reliable = reliable_qos(10);
    let make_topic = |node: &mut ros2_client::Node, name: &str, ty, qos| {
        node.create_topic(&topic_name(name)?, ty, qos)
            .map_err(|e| anyhow!("topic {name}: {e:?}"))
    };
    let grasps_topic = make_topic(
        node,
        &cfg.node.grasps_topic,
        DualGraspArray::message_type_name(),
        &reliable,
    )?;
    let markers_topic = make_topic(
        node,
        &cfg.node.markers_topic,
        MarkerArray::message_type_name(),
        &reliable,
    )?;
    let object_topic = make_topic(
        node,
        &cfg.node.object_topic,
        PointCloud2::message_type_name(),
        &reliable,
    )?;
    Ok(Outputs {
        grasps: node
            .create_publisher(&grasps_topic, Some(reliable.clone()))
            .map_err(|e| anyhow!("publisher: {e:?}"))?,
        markers: node
            .create_publisher(&markers_topic, Some(reliable.clone()))
            .map_err(|e| anyhow!("publisher: {e:?}"))?,
        object: node
            .create_publisher(&object_topic, Some(reliable_qos(1)))
            .map_err(|e| anyhow!("publisher: {e:?}"))?,
    })
}

/// Every 50 ms: plans from one camera when the other has been silent too long, and warns when
/// both stream but their stamps never pair.
fn spawn_pairing_poll(
    pairer: Arc<Mutex<CloudPairer<CameraCloud>>>,
    slot: Arc<LatestSlot<Ready<CameraCloud>>>,
    log: RosLog,
    cfg: &Config,
) -> tokio::task::JoinHandle<()> {
    let names: Vec<String> = cfg.cameras.iter().map(|c| c.name.clone()).collect();
    let slop = cfg.node.slop;
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(50));
        loop {
            tick.tick().await;
            let (ready, stall) = {
                let mut pairer = pairer.lock().unwrap_or_else(|e| e.into_inner());
                let now = Instant::now();
                (pairer.poll(now), pairer.stalled(now))
            };
            if let Some(ready) = ready {
                slot.put(ready);
            }
            if let Some(stall) = stall {
                log.warn(&format!(
                    "{} and {} both stream but no two clouds have paired for {:.1} s: the newest \
                             clouds' stamps were {:.3} s apart ({} minus {}), more than node.slop ({slop} \
                             s). Pairing keeps only each camera's newest cloud: are the cameras' clocks \
                             synchronised, and do their clouds arrive within node.slop of each other?",
                    names[0], names[1], stall.seconds, stall.gap, names[1], names[0]
                ));
            }
        }
    })
}

/// The planning worker: plans each ready pair it takes (in `on_request` mode only those a goal
/// waits for) and publishes the result, answering the goal with it.
fn spawn_planner(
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

/// The `plan_dual_grasps` action server (ROS 2's Cyclone DDS service layout), serving goals on
/// a task of its own.
fn start_action_server(
    node: &mut ros2_client::Node,
    ros: &RosArgs,
    goals: &GoalSlot,
    model_loaded: bool,
    log: &RosLog,
) -> anyhow::Result<tokio::task::JoinHandle<()>> {
    let name = ros.remap(ACTION_NAME);
    let services = reliable_qos(10);
    let qos = ActionServerQosPolicies {
        goal_service: services.clone(),
        result_service: services.clone(),
        cancel_service: services,
        feedback_publisher: reliable_qos(10),
        // rcl's action status profile: late joiners get the goals' states.
        status_publisher: tf_static_qos(1),
    };
    let server = node
        .create_action_server::<PlanDualGraspsGoal, PlanDualGraspsResult, PlanDualGraspsFeedback>(
            ServiceMapping::Cyclone,
            &topic_name(&name)?,
            &ActionTypeName::new("dagdiff_msgs", "PlanDualGrasps"),
            qos,
        )
        .map_err(|e| anyhow!("action {name}: {e:?}"))?;
    let server = Arc::new(AsyncActionServer::new(server));
    let said = log.clone();
    log.info(&format!("action {name} ready"));
    Ok(tokio::spawn(serve(
        server,
        goals.clone(),
        model_loaded,
        move |m| said.info(m),
    )))
}

/// Publishes the cell's frames on /tf_static and keeps the static tree every node publishes
/// there (the camera drivers' link -> optical frames) up to date in the returned tree. The
/// publisher must live as long as the node: late joiners get the transforms from it.
fn start_static_tf(
    node: &mut ros2_client::Node,
    cfg: &Config,
    extrinsics: &Extrinsics,
    planner: &Planner,
    log: &RosLog,
) -> anyhow::Result<(Publisher<TFMessage>, Arc<Mutex<StaticTree>>)> {
    let topic = node
        .create_topic(
            &topic_name(TF_STATIC)?,
            TFMessage::message_type_name(),
            &tf_static_qos(1),
        )
        .map_err(|e| anyhow!("topic {TF_STATIC}: {e:?}"))?;
    let publisher = node
        .create_publisher::<TFMessage>(&topic, Some(tf_static_qos(1)))
        .map_err(|e| anyhow!("publisher {TF_STATIC}: {e:?}"))?;
    let cell = planner.cell.as_ref().filter(|_| cfg.node.publish_arm_bases);
    let ours = cell_transforms(cfg, extrinsics, cell, crate::ros::msgs::now_stamp());
    let tree = Arc::new(Mutex::new(StaticTree::default()));
    tree.lock().unwrap_or_else(|e| e.into_inner()).insert(&ours);
    let frames: Vec<&str> = ours
        .transforms
        .iter()
        .map(|t| t.child_frame_id.as_str())
        .collect();
    log.info(&format!(
        "{TF_STATIC}: {} -> {}",
        cfg.world_frame,
        frames.join(", ")
    ));
    publisher
        .publish(ours)
        .map_err(|e| anyhow!("cannot publish {TF_STATIC}: {e:?}"))?;
    let sub = node
        .create_subscription::<TFMessage>(&topic, Some(tf_static_qos(100)))
        .map_err(|e| anyhow!("subscribe {TF_STATIC}: {e:?}"))?;
    let (heard, log) = (tree.clone(), log.clone());
    tokio::spawn(async move {
        let mut stream = Box::pin(sub.async_stream());
        while let Some(item) = stream.next().await {
            match item {
                Ok((msg, _)) => heard.lock().unwrap_or_else(|e| e.into_inner()).insert(&msg),
                Err(e) => log.warn(&format!("{TF_STATIC}: undecodable message dropped: {e:?}")),
            }
        }
    });
    Ok((publisher, tree))
}

/// Runs `dagdiff node` until SIGINT or SIGTERM.
pub fn run(args: NodeArgs) -> anyhow::Result<()> {
    let node_name_default = "dagdiff";
    let ros = RosArgs::parse(&args.ros_args.clone().unwrap_or_default(), node_name_default)?;
    let (cfg, extrinsics) = node_config(&args.config, &ros)?;
    let settings = DdsSettings::from_env()?;
    let planner = Planner::from_config(cfg.clone(), true)?;
    let node_name = ros.node_name.clone().unwrap_or_else(|| cfg.node.name.clone());
    let namespace = ros.namespace.clone().unwrap_or_else(|| "/".into());

    let runtime = crate::ros::dds::runtime()?;
    runtime.block_on(async move {
        let context = settings.context()?;
        let ros_name = NodeName::new(&namespace, &node_name).map_err(|e| anyhow!("node name: {e}"))?;
        let mut node = context
            .new_node(
                ros_name.clone(),
                // The node's own /rosout writer, below, with ROS's QoS; its own parameter
                // services too (ros::params), in the layout Cyclone-based installs call.
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .map_err(|e| anyhow!("cannot create node {node_name}: {e:?}"))?;
        let log = RosLog {
            rosout: Arc::new(
                node.create_publisher(&context.get_rosout_topic(), Some(rosout_qos()))
                    .map_err(|e| anyhow!("/rosout publisher: {e:?}"))?,
            ),
            name: logger_name(&namespace, &node_name),
            min_level: ros.log_level.as_deref().map_or(LogLevel::Info as u8, ros_log_level),
        };
        let outputs = create_outputs(&mut node, &cfg)?;
        let (_tf_static, tree) = start_static_tf(&mut node, &cfg, &extrinsics, &planner, &log)?;
        let goals: GoalSlot = Arc::default();
        let action = start_action_server(&mut node, &ros, &goals, planner.model.is_some(), &log)?;
        let mut subscriptions = Vec::new();
        for cam in &cfg.cameras {
            let topic = sensor_topic(&context, &ros_name, &cam.topic, PointCloud2::message_type_name())?;
            let sub = node
                .create_subscription::<PointCloud2>(&topic, Some(sensor_data_qos()))
                .map_err(|e| anyhow!("subscribe {}: {e:?}", cam.topic))?;
            subscriptions.push(sub);
        }
        let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
        tokio::spawn(spinner.spin());

        let extrinsics = Arc::new(extrinsics);
        let slot: Arc<LatestSlot<Ready<CameraCloud>>> = Arc::new(LatestSlot::default());
        let pairer = Arc::new(Mutex::new(CloudPairer::<CameraCloud>::new(
            cfg.cameras.len(),
            Duration::from_secs_f64(cfg.node.slop),
            Duration::from_secs_f64(cfg.node.camera_timeout),
        )));
        let worker = spawn_planner(
            planner,
            cfg.clone(),
            extrinsics.clone(),
            (slot.clone(), goals.clone()),
            outputs,
            log.clone(),
        )?;
        if ros.use_sim_time {
            // Every stamp the node publishes is its clouds' own, so a bag played with its
            // clock plans on that clock; only the waits for a silent camera and
            // planning_time run on this machine's clock.
            log.info("use_sim_time: stamps are the clouds' own; camera_timeout and planning_time use the wall clock");
        }
        log.info(&format!(
            "listening on {}; publishing {}, {}, {}",
            cfg.cameras
                .iter()
                .map(|c| c.topic.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            cfg.node.grasps_topic,
            cfg.node.markers_topic,
            cfg.node.object_topic
        ));

        let receive = |index: usize, sub: ros2_client::Subscription<PointCloud2>| {
            let (pairer, slot, log, extrinsics, tree) = (
                pairer.clone(),
                slot.clone(),
                log.clone(),
                extrinsics.clone(),
                tree.clone(),
            );
            let topic = cfg.cameras[index].topic.clone();
            async move {
                let mut stream = Box::pin(sub.async_stream());
                while let Some(item) = stream.next().await {
                    let arrived = Instant::now();
                    let msg = match item {
                        Ok((msg, _info)) => msg,
                        Err(e) => {
                            log.warn(&format!("{topic}: undecodable message dropped: {e:?}"));
                            continue;
                        }
                    };
                    let checked = check_cloud(&msg, &extrinsics, &tree.lock().unwrap_or_else(|e| e.into_inner()));
                    match checked {
                        Ok(cloud) => {
                            let stamped = Stamped {
                                stamp: stamp_nanos(&msg.header.stamp),
                                arrived,
                                cloud,
                            };
                            let ready = pairer
                                .lock()
                                .unwrap_or_else(|e| e.into_inner())
                                .offer(index, stamped);
                            if let Some(ready) = ready {
                                slot.put(ready);
                            }
                        }
                        Err(why) => log.warn(&format!(
                            "{topic}: cloud (frame {:?}, {}x{}, point_step {}) dropped: {why}",
                            msg.header.frame_id, msg.width, msg.height, msg.point_step
                        )),
                    }
                }
            }
        };
        let mut tasks = vec![action];
        let full_name = crate::ros::cli::qualified_name(&namespace, &node_name);
        tasks.extend(crate::ros::params::serve_parameters(&mut node, &full_name, &cfg)?);
        for (i, sub) in subscriptions.into_iter().enumerate() {
            tasks.push(tokio::spawn(receive(i, sub)));
        }
        let poll = spawn_pairing_poll(pairer.clone(), slot.clone(), log.clone(), &cfg);
        tasks.push(poll);

        let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("SIGTERM handler")?;
        let why = tokio::select! {
            _ = tokio::signal::ctrl_c() => "SIGINT",
            _ = sigterm.recv() => "SIGTERM",
        };
        log.info(&format!("{why}: shutting down"));
        for t in &tasks {
            t.abort();
        }
        slot.close();
        // The worker finishes the plan in hand (publishing it) and exits.
        let joined = tokio::task::spawn_blocking(move || worker.join()).await;
        if !matches!(joined, Ok(Ok(()))) {
            tracing::error!("planner thread panicked");
        }
        node.stop_spinner();
        drop(node);
        drop(context);
        anyhow::Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_documents_the_node_defaults() {
        let cfg = Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/dagdiff.yaml"
        )))
        .unwrap();
        assert_eq!(cfg.node, crate::config::NodeConfig::default());
        let ros = RosArgs::parse(
            &[
                "-p".into(),
                "node.slop:=0.2".into(),
                "-p".into(),
                "node.camera_timeout:=0".into(),
            ],
            "dagdiff",
        )
        .unwrap();
        let err = load_config(
            Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/dagdiff.yaml")),
            &ros,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("node.camera_timeout"), "{err}");
    }
}
