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
//!
//! Here: the start, the receive loop, pairing and the stop; the DDS set-up is in `setup`, the
//! worker's fusing, planning and publishing in `planning`.

mod planning;
mod setup;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use futures::StreamExt;
use ros2_client::{NodeName, Publisher, Subscription};

use crate::cell::Extrinsics;
use crate::config::Config;
use crate::plan::Planner;
use crate::ros::action::GoalSlot;
use crate::ros::camera_cloud::{check_cloud, CameraCloud};
use crate::ros::cli::{NodeArgs, RosArgs};
use crate::ros::dds::DdsParams;
use crate::ros::msgs::{stamp_nanos, DualGraspArray, MarkerArray};
use crate::ros::pointcloud2::PointCloud2;
use crate::ros::rosout::RosLog;
use crate::ros::sync::{CloudPairer, LatestSlot, Ready, Stamped};
use crate::ros::tf::StaticTree;

/// The node's publishers, used from the planning worker.
struct Outputs {
    grasps: Publisher<DualGraspArray>,
    markers: Publisher<MarkerArray>,
    object: Publisher<PointCloud2>,
}

/// Reads the configuration with the `-p` / `--params-file` overrides applied.
fn load_config(file: &Path, ros: &RosArgs) -> anyhow::Result<Config> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("{}: cannot read the configuration", file.display()))?;
    let text = ros.apply_params(&text, file)?;
    Ok(Config::from_yaml(&text, file)?)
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

/// What the node starts from, read before DDS starts: its ROS arguments, the configuration as it
/// runs it, the extrinsics and the planner.
struct NodeStart {
    ros: RosArgs,
    cfg: Config,
    extrinsics: Extrinsics,
    planner: Planner,
}

/// Runs `dagdiff node` until SIGINT or SIGTERM.
pub fn run(args: NodeArgs) -> anyhow::Result<()> {
    let ros = RosArgs::parse(&args.ros_args.clone().unwrap_or_default(), "dagdiff")?;
    let (cfg, extrinsics) = node_config(&args.config, &ros)?;
    let settings = DdsParams::from_env()?;
    let planner = Planner::from_config(cfg.clone(), true)?;
    let start = NodeStart {
        ros,
        cfg,
        extrinsics,
        planner,
    };
    let runtime = crate::ros::dds::runtime()?;
    runtime.block_on(run_node(start, settings))
}

/// The node on DDS: set up (node, logger, publishers, static transforms, action server,
/// subscriptions), the planning worker started, each camera's clouds received and paired
/// until a signal, then a clean stop.
async fn run_node(start: NodeStart, settings: DdsParams) -> anyhow::Result<()> {
    let NodeStart {
        ros,
        cfg,
        extrinsics,
        planner,
    } = start;
    let node_name = ros.node_name.clone().unwrap_or_else(|| cfg.node.name.clone());
    let namespace = ros.namespace.clone().unwrap_or_else(|| "/".into());
    let context = settings.context()?;
    let ros_name = NodeName::new(&namespace, &node_name).map_err(|e| anyhow!("node name: {e}"))?;
    let mut node = setup::create_node(&context, &ros_name, &node_name)?;
    let log = setup::ros_log(&mut node, &context, &namespace, &node_name, &ros)?;
    let outputs = setup::create_outputs(&mut node, &cfg)?;
    let (_tf_static, tree) = setup::start_static_tf(&mut node, &cfg, &extrinsics, &planner, &log)?;
    let goals: GoalSlot = Arc::default();
    let action = setup::start_action_server(&mut node, &ros, &goals, planner.model.is_some(), &log)?;
    let subscriptions = setup::subscribe_cameras(&mut node, &context, &ros_name, &cfg)?;
    let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
    tokio::spawn(spinner.spin());

    let intake = CloudIntake::new(&cfg, extrinsics, tree, log.clone());
    let worker = planning::spawn_planner(
        planner,
        cfg.clone(),
        intake.extrinsics.clone(),
        (intake.slot.clone(), goals.clone()),
        outputs,
        log.clone(),
    )?;
    log_started(&log, &cfg, ros.use_sim_time);

    let mut tasks = vec![action];
    let full_name = crate::ros::cli::qualified_name(&namespace, &node_name);
    tasks.extend(crate::ros::params::serve_parameters(&mut node, &full_name, &cfg)?);
    for (i, sub) in subscriptions.into_iter().enumerate() {
        let topic = cfg.cameras[i].topic.clone();
        tasks.push(tokio::spawn(intake.clone().receive(i, topic, sub)));
    }
    let poll = spawn_pairing_poll(intake.pairer.clone(), intake.slot.clone(), log.clone(), &cfg);
    tasks.push(poll);

    let why = shutdown_signal().await?;
    log.info(&format!("{why}: shutting down"));
    for t in &tasks {
        t.abort();
    }
    intake.slot.close();
    // The worker finishes the plan in hand (publishing it) and exits.
    let joined = tokio::task::spawn_blocking(move || worker.join()).await;
    if !matches!(joined, Ok(Ok(()))) {
        tracing::error!("planner thread panicked");
    }
    node.stop_spinner();
    drop(node);
    drop(context);
    anyhow::Ok(())
}

/// Says which clock the stamps follow under use_sim_time, and what the node listens on and
/// publishes.
fn log_started(log: &RosLog, cfg: &Config, use_sim_time: bool) {
    if use_sim_time {
        // Every stamp the node publishes is its clouds' own, so a bag played with its
        // clock plans on that clock; only the waits for a silent camera and
        // planning_time run on this machine's clock.
        log.info(
            "use_sim_time: stamps are the clouds' own; camera_timeout and planning_time use the wall clock",
        );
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
}

/// Which of SIGINT and SIGTERM came first.
async fn shutdown_signal() -> anyhow::Result<&'static str> {
    let mut sigterm = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("SIGTERM handler")?;
    Ok(tokio::select! {
        _ = tokio::signal::ctrl_c() => "SIGINT",
        _ = sigterm.recv() => "SIGTERM",
    })
}

/// Where the cameras' receive tasks put what they take in: each cloud checked against the
/// extrinsics and the static tree, then offered to the pairer; a ready pair goes to the
/// planner's one-slot mailbox.
#[derive(Clone)]
struct CloudIntake {
    pairer: Arc<Mutex<CloudPairer<CameraCloud>>>,
    slot: Arc<LatestSlot<Ready<CameraCloud>>>,
    log: RosLog,
    extrinsics: Arc<Extrinsics>,
    tree: Arc<Mutex<StaticTree>>,
}

impl CloudIntake {
    /// An empty pairer for the configuration's cameras, slop and camera timeout.
    fn new(cfg: &Config, extrinsics: Extrinsics, tree: Arc<Mutex<StaticTree>>, log: RosLog) -> Self {
        CloudIntake {
            pairer: Arc::new(Mutex::new(CloudPairer::<CameraCloud>::new(
                cfg.cameras.len(),
                Duration::from_secs_f64(cfg.node.slop),
                Duration::from_secs_f64(cfg.node.camera_timeout),
            ))),
            slot: Arc::new(LatestSlot::default()),
            log,
            extrinsics: Arc::new(extrinsics),
            tree,
        }
    }

    /// Camera `index`'s receive loop on `topic`: each message stamped with its arrival, an
    /// undecodable one logged and dropped.
    async fn receive(self, index: usize, topic: String, sub: Subscription<PointCloud2>) {
        let mut stream = Box::pin(sub.async_stream());
        while let Some(item) = stream.next().await {
            let arrived = Instant::now();
            match item {
                Ok((msg, _info)) => self.offer(index, &topic, &msg, arrived),
                Err(e) => self
                    .log
                    .warn(&format!("{topic}: undecodable message dropped: {e:?}")),
            }
        }
    }

    /// Checks one cloud and offers it to the pairer, a pair it completes to the planner; a
    /// cloud that fails the check is logged and dropped.
    fn offer(&self, index: usize, topic: &str, msg: &PointCloud2, arrived: Instant) {
        let checked = check_cloud(
            msg,
            &self.extrinsics,
            &self.tree.lock().unwrap_or_else(|e| e.into_inner()),
        );
        match checked {
            Ok(cloud) => {
                let stamped = Stamped {
                    stamp: stamp_nanos(&msg.header.stamp),
                    arrived,
                    cloud,
                };
                let ready = self
                    .pairer
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .offer(index, stamped);
                if let Some(ready) = ready {
                    self.slot.put(ready);
                }
            }
            Err(why) => self.log.warn(&format!(
                "{topic}: cloud (frame {:?}, {}x{}, point_step {}) dropped: {why}",
                msg.header.frame_id, msg.width, msg.height, msg.point_step
            )),
        }
    }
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
        assert_eq!(cfg.node, crate::config::NodeParams::default());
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
