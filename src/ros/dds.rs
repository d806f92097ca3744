//! DDS participant set-up the way ROS 2 does it: domain from `ROS_DOMAIN_ID`, discovery range
//! from `ROS_AUTOMATIC_DISCOVERY_RANGE` / `ROS_LOCALHOST_ONLY`, and ROS's QoS profiles.
//!
//! ros2-client reads neither variable itself, and its default QoS differ from ROS's
//! (docs/design.md, Messages), so both are set here explicitly.

use std::net::{IpAddr, Ipv4Addr};

use ros2_client::qos::{History, WhenFull};
use ros2_client::{Context, Name, QosProfile};

/// What went wrong setting up DDS.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// An environment variable has a value ROS 2 does not accept.
    #[error("environment variable {name}={value:?}: expected {expected}")]
    Env {
        /// The variable, e.g. `ROS_DOMAIN_ID`.
        name: &'static str,
        /// Its value.
        value: String,
        /// The values ROS 2 accepts.
        expected: &'static str,
    },
    /// A topic name that is not an absolute ROS name.
    #[error("topic name {name:?}: expected an absolute ROS name like /a/b ({message})")]
    TopicName {
        /// The topic name as given.
        name: String,
        /// What is wrong with it.
        message: String,
    },
    /// RustDDS refused to create the participant or an entity.
    #[error("DDS: {0}")]
    Create(String),
}

/// Where DDS discovery may look for peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this machine: discovery and data on 127.0.0.1, no multicast.
    Localhost,
    /// The default: every interface, multicast discovery.
    Subnet,
}

/// How this process joins the ROS graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DdsParams {
    /// `ROS_DOMAIN_ID`, 0 when unset.
    pub domain_id: u16,
    /// From `ROS_AUTOMATIC_DISCOVERY_RANGE`, or `ROS_LOCALHOST_ONLY` when that is unset.
    pub range: DiscoveryRange,
}

impl DdsParams {
    /// Reads `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` (Iron and later) and
    /// `ROS_LOCALHOST_ONLY` (Humble) from the environment.
    pub fn from_env() -> Result<DdsParams, DdsError> {
        Self::from_vars(|name| std::env::var(name).ok())
    }

    /// As [`Self::from_env`], with the variables looked up by `var` (tests).
    fn from_vars(var: impl Fn(&str) -> Option<String>) -> Result<DdsParams, DdsError> {
        let domain_id = match var("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
            None => 0,
            Some(v) => match v.trim().parse::<u16>() {
                // 232 is the largest id whose ports fit (rmw's bound on Linux).
                Ok(id) if id <= 232 => id,
                _ => {
                    return Err(DdsError::Env {
                        name: "ROS_DOMAIN_ID",
                        value: v,
                        expected: "an integer from 0 to 232",
                    })
                }
            },
        };
        let range = match var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .map(|v| v.trim().to_ascii_uppercase())
            .filter(|v| !v.is_empty())
        {
            // OFF keeps a node to itself in ROS; the nearest RustDDS can do is loopback only.
            Some(v) if v == "LOCALHOST" || v == "OFF" => DiscoveryRange::Localhost,
            Some(v) if v == "SUBNET" || v == "SYSTEM_DEFAULT" => DiscoveryRange::Subnet,
            Some(v) => {
                return Err(DdsError::Env {
                    name: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    value: v,
                    expected: "LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT",
                })
            }
            None => match var("ROS_LOCALHOST_ONLY").as_deref().map(str::trim) {
                Some("1") => DiscoveryRange::Localhost,
                _ => DiscoveryRange::Subnet,
            },
        };
        Ok(DdsParams { domain_id, range })
    }

    /// A ros2-client context on a RustDDS participant with these settings.
    pub fn context(&self) -> Result<Context, DdsError> {
        let mut builder = rustdds::DomainParticipantBuilder::new(self.domain_id);
        if self.range == DiscoveryRange::Localhost {
            builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        let participant = builder
            .build()
            .map_err(|e| DdsError::Create(format!("domain participant: {e}")))?;
        Context::from_domain_participant(participant)
            .map_err(|e| DdsError::Create(format!("ROS context: {e}")))
    }
}

/// The tokio runtime the DDS edges run on: one worker is enough for a handful of topics and
/// leaves the other core to the planner.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    use anyhow::Context;
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("tokio runtime")
}

/// ROS's default profile: reliable, volatile, keep-last `depth`.
pub fn reliable_qos(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth })
}

/// tf2's static profile: reliable, transient local, so a node that starts later still gets
/// every static transform; keep-last `depth` (tf2's broadcaster: 1 message with them all).
pub fn tf_static_qos(depth: usize) -> QosProfile {
    reliable_qos(depth).durability(ros2_client::qos::Durability::TransientLocal)
}

/// ROS's sensor-data profile: best-effort, volatile, keep-last 5. A best-effort reader also
/// matches a reliable writer, which is what realsense2_camera offers by default.
pub fn sensor_data_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 5 })
}

/// A sensor-data topic (best effort, keep-last 5) whose DDS cache holds only those 5 samples.
///
/// RustDDS keeps up to 64 samples in every topic's cache unless the topic's QoS sets resource
/// limits, which ros2-client's `QosProfile` cannot express: with two cameras sending 848 x 480
/// clouds (about 4 MB each) that is over 500 MB held for nothing. Created on the participant
/// directly, with the limits, under the ROS topic's DDS name (`rt/...`) and type.
pub fn sensor_topic(
    context: &Context,
    node: &ros2_client::NodeName,
    name: &str,
    type_name: ros2_client::MessageTypeName,
) -> Result<rustdds::Topic, DdsError> {
    let depth = match sensor_data_qos().history {
        History::KeepLast { depth } => depth as i32,
        History::KeepAll => 1,
    };
    let limits = rustdds::QosPolicyBuilder::new()
        .resource_limits(rustdds::policy::ResourceLimits {
            max_samples: depth,
            max_instances: 1,
            max_samples_per_instance: depth,
        })
        .build();
    let qos = rustdds::QosPolicies::from(sensor_data_qos()).modify_by(&limits);
    let dds_name = topic_name(name)?.to_dds_name("rt", node, "");
    context
        .domain_participant()
        .create_topic(
            dds_name,
            type_name.dds_msg_type(),
            &qos,
            rustdds::TopicKind::NoKey,
        )
        .map_err(|e| DdsError::Create(format!("topic {name}: {e}")))
}

/// An absolute topic name (`/a/b/c`) as ros2-client's namespace + base name.
pub fn topic_name(name: &str) -> Result<Name, DdsError> {
    let bad = |message: &str| DdsError::TopicName {
        name: name.into(),
        message: message.into(),
    };
    if !name.starts_with('/') {
        return Err(bad("it does not start with '/'"));
    }
    let (namespace, base) = name.rsplit_once('/').ok_or_else(|| bad("no base name"))?;
    let namespace = if namespace.is_empty() { "/" } else { namespace };
    Name::new(namespace, base).map_err(|e| bad(&e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn settings(vars: &[(&str, &str)]) -> Result<DdsParams, DdsError> {
        let map: HashMap<String, String> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        DdsParams::from_vars(|k| map.get(k).cloned())
    }

    #[test]
    fn environment_selects_domain_and_range() {
        let s = settings(&[]).unwrap();
        assert_eq!((s.domain_id, s.range), (0, DiscoveryRange::Subnet));
        let s = settings(&[("ROS_DOMAIN_ID", "42"), ("ROS_LOCALHOST_ONLY", "1")]).unwrap();
        assert_eq!((s.domain_id, s.range), (42, DiscoveryRange::Localhost));
        let s = settings(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]).unwrap();
        assert_eq!(s.range, DiscoveryRange::Localhost);
        // The newer variable wins over the older one.
        let s = settings(&[
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
            ("ROS_LOCALHOST_ONLY", "1"),
        ])
        .unwrap();
        assert_eq!(s.range, DiscoveryRange::Subnet);
    }

    #[test]
    fn bad_environment_values_name_the_variable() {
        let e = settings(&[("ROS_DOMAIN_ID", "300")]).unwrap_err().to_string();
        assert!(e.contains("ROS_DOMAIN_ID") && e.contains("0 to 232"), "{e}");
        let e = settings(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LAN")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("ROS_AUTOMATIC_DISCOVERY_RANGE"), "{e}");
    }

    #[test]
    fn topic_names_split_into_namespace_and_base() {
        let n = topic_name("/camera1/camera1/depth/color/points").unwrap();
        assert_eq!(n.to_string(), "/camera1/camera1/depth/color/points");
        assert_eq!(topic_name("/dual_grasps").unwrap().to_string(), "/dual_grasps");
        assert!(topic_name("dual_grasps").is_err());
        assert!(topic_name("/a/").is_err());
    }

    #[test]
    fn profiles_match_ros() {
        use ros2_client::qos::Reliability;
        let s = sensor_data_qos();
        assert_eq!(s.reliability, Reliability::BestEffort);
        assert_eq!(s.history, History::KeepLast { depth: 5 });
        let r = reliable_qos(10);
        assert!(matches!(r.reliability, Reliability::Reliable { .. }));
        assert_eq!(r.history, History::KeepLast { depth: 10 });
    }
}
