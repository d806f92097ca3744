//! The node's set-up on DDS: the node itself and its /rosout logger, the camera
//! subscriptions, the output publishers, the cell's static transforms and the action server.

use std::sync::{Arc, Mutex};

use anyhow::anyhow;
use futures::StreamExt;
use ros2_client::action::{ActionServerQosPolicies, AsyncActionServer};
use ros2_client::log::LogLevel;
use ros2_client::{ActionTypeName, Context, NodeName, NodeOptions, Publisher, ServiceMapping, Subscription};

use super::Outputs;
use crate::cell::Extrinsics;
use crate::config::Config;
use crate::plan::Planner;
use crate::ros::action::{
    serve, GoalSlot, PlanDualGraspsFeedback, PlanDualGraspsGoal, PlanDualGraspsResult, ACTION_NAME,
};
use crate::ros::cli::RosArgs;
use crate::ros::dds::{reliable_qos, sensor_data_qos, sensor_topic, tf_static_qos, topic_name};
use crate::ros::msgs::{DualGraspArray, MarkerArray, RosMessage, TFMessage};
use crate::ros::pointcloud2::PointCloud2;
use crate::ros::rosout::{logger_name, ros_log_level, rosout_qos, RosLog};
use crate::ros::tf::{cell_transforms, StaticTree, TF_STATIC};

/// The node `name` in `namespace`, its own /rosout writer and parameter services left off.
pub(super) fn create_node(
    context: &Context,
    name: &NodeName,
    node_name: &str,
) -> anyhow::Result<ros2_client::Node> {
    context
        .new_node(
            name.clone(),
            // The node's own /rosout writer, below, with ROS's QoS; its own parameter
            // services too (ros::params), in the layout Cyclone-based installs call.
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| anyhow!("cannot create node {node_name}: {e:?}"))
}

/// The node's logger: /rosout with ROS's QoS, under rcl's logger name, from the
/// `--log-level` given (info by default).
pub(super) fn ros_log(
    node: &mut ros2_client::Node,
    context: &Context,
    namespace: &str,
    node_name: &str,
    ros: &RosArgs,
) -> anyhow::Result<RosLog> {
    Ok(RosLog {
        rosout: Arc::new(
            node.create_publisher(&context.get_rosout_topic(), Some(rosout_qos()))
                .map_err(|e| anyhow!("/rosout publisher: {e:?}"))?,
        ),
        name: logger_name(namespace, node_name),
        min_level: ros
            .log_level
            .as_deref()
            .map_or(LogLevel::Info as u8, ros_log_level),
    })
}

/// One subscription per camera of the configuration, in its order, with the sensor-data QoS.
pub(super) fn subscribe_cameras(
    node: &mut ros2_client::Node,
    context: &Context,
    name: &NodeName,
    cfg: &Config,
) -> anyhow::Result<Vec<Subscription<PointCloud2>>> {
    let mut subscriptions = Vec::new();
    for cam in &cfg.cameras {
        let topic = sensor_topic(context, name, &cam.topic, PointCloud2::message_type_name())?;
        let sub = node
            .create_subscription::<PointCloud2>(&topic, Some(sensor_data_qos()))
            .map_err(|e| anyhow!("subscribe {}: {e:?}", cam.topic))?;
        subscriptions.push(sub);
    }
    Ok(subscriptions)
}

/// The output topics and their publishers.
pub(super) fn create_outputs(node: &mut ros2_client::Node, cfg: &Config) -> anyhow::Result<Outputs> {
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

/// The `plan_dual_grasps` action server (ROS 2's Cyclone DDS service layout), serving goals on
/// a task of its own.
pub(super) fn start_action_server(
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
pub(super) fn start_static_tf(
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
