//! The configuration as read-only ROS parameters: `ros2 param list /dagdiff` and `ros2 param get`
//! show every leaf of the configuration the node runs with, by its dotted key path
//! (`planner.top_k`, `arms.0.payload`).
//!
//! The node serves rcl_interfaces' parameter services itself, in rmw_cyclonedds's service
//! layout: ros2-client's own parameter services use another request layout, which a
//! Cyclone-based ROS installation cannot call. Setting a parameter is refused: the
//! configuration is fixed at start-up (`-p`, `--params-file`, the YAML file).

use serde::{Deserialize, Serialize};

use crate::config::Config;

/// rcl_interfaces/ParameterType values.
mod kind {
    pub const NOT_SET: u8 = 0;
    pub const BOOL: u8 = 1;
    pub const INTEGER: u8 = 2;
    pub const DOUBLE: u8 = 3;
    pub const STRING: u8 = 4;
    pub const INTEGER_ARRAY: u8 = 7;
    pub const DOUBLE_ARRAY: u8 = 8;
    pub const STRING_ARRAY: u8 = 9;
}

/// rcl_interfaces/ParameterValue.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct ParameterValue {
    #[serde(rename = "type")]
    kind: u8,
    bool_value: bool,
    integer_value: i64,
    double_value: f64,
    string_value: String,
    byte_array_value: Vec<u8>,
    bool_array_value: Vec<bool>,
    integer_array_value: Vec<i64>,
    double_array_value: Vec<f64>,
    string_array_value: Vec<String>,
}

/// rcl_interfaces/FloatingPointRange.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct FloatingPointRange {
    from_value: f64,
    to_value: f64,
    step: f64,
}

/// rcl_interfaces/IntegerRange.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct IntegerRange {
    from_value: i64,
    to_value: i64,
    step: u64,
}

/// rcl_interfaces/ParameterDescriptor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct ParameterDescriptor {
    name: String,
    #[serde(rename = "type")]
    kind: u8,
    description: String,
    additional_constraints: String,
    read_only: bool,
    dynamic_typing: bool,
    floating_point_range: Vec<FloatingPointRange>,
    integer_range: Vec<IntegerRange>,
}

/// rcl_interfaces/Parameter.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Parameter {
    name: String,
    value: ParameterValue,
}

/// rcl_interfaces/SetParametersResult.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct SetParametersResult {
    successful: bool,
    reason: String,
}

/// rcl_interfaces/ListParametersResult.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct ListParametersResult {
    names: Vec<String>,
    prefixes: Vec<String>,
}

macro_rules! service_messages {
    ($($name:ident { $($field:ident: $ty:ty),* })*) => {
        $(
            #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
            struct $name { $($field: $ty),* }
            impl ros2_client::Message for $name {}
        )*
    };
}

service_messages! {
    ListParametersRequest { prefixes: Vec<String>, depth: u64 }
    ListParametersResponse { result: ListParametersResult }
    GetParametersRequest { names: Vec<String> }
    GetParametersResponse { values: Vec<ParameterValue> }
    GetParameterTypesRequest { names: Vec<String> }
    GetParameterTypesResponse { types: Vec<u8> }
    DescribeParametersRequest { names: Vec<String> }
    DescribeParametersResponse { descriptors: Vec<ParameterDescriptor> }
    SetParametersRequest { parameters: Vec<Parameter> }
    SetParametersResponse { results: Vec<SetParametersResult> }
}

/// The configuration's leaves as parameters, sorted by name. Lists of mappings (arms, cameras)
/// are numbered (`arms.0.name`); empty values (`null`) are left out.
fn config_parameters(cfg: &Config) -> Vec<(String, ParameterValue)> {
    let mut out = Vec::new();
    if let Ok(tree) = serde_yaml::to_value(cfg) {
        flatten("", &tree, &mut out);
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// The mappings' leaves under their dotted key paths, as `-p` names them
/// ([`crate::ros::cli::flatten`]); lists of mappings and tagged values are opened further.
fn flatten(prefix: &str, v: &serde_yaml::Value, out: &mut Vec<(String, ParameterValue)>) {
    use serde_yaml::Value as Y;
    let mut leaves = Vec::new();
    crate::ros::cli::flatten(prefix, v, &mut leaves);
    for (key, leaf) in leaves {
        match &leaf {
            Y::Sequence(items) if items.iter().any(|i| i.is_mapping() || i.is_sequence()) => {
                for (i, item) in items.iter().enumerate() {
                    flatten(&format!("{key}.{i}"), item, out);
                }
            }
            Y::Tagged(t) => flatten(&key, &t.value, out),
            other => out.extend(leaf_value(other).map(|value| (key, value))),
        }
    }
}

/// A scalar or a flat list as a ParameterValue; `None` for null.
fn leaf_value(v: &serde_yaml::Value) -> Option<ParameterValue> {
    use serde_yaml::Value as Y;
    let mut p = ParameterValue::default();
    match v {
        Y::Null => return None,
        Y::Bool(b) => (p.kind, p.bool_value) = (kind::BOOL, *b),
        Y::Number(n) if n.is_i64() || n.is_u64() => {
            (p.kind, p.integer_value) = (kind::INTEGER, n.as_i64().unwrap_or(i64::MAX))
        }
        Y::Number(n) => (p.kind, p.double_value) = (kind::DOUBLE, n.as_f64().unwrap_or(f64::NAN)),
        Y::String(s) => (p.kind, p.string_value) = (kind::STRING, s.clone()),
        Y::Sequence(items) if items.iter().all(|i| i.is_i64() || i.is_u64()) && !items.is_empty() => {
            p.kind = kind::INTEGER_ARRAY;
            p.integer_array_value = items.iter().filter_map(|i| i.as_i64()).collect();
        }
        Y::Sequence(items) if items.iter().all(|i| i.is_number()) => {
            p.kind = kind::DOUBLE_ARRAY;
            p.double_array_value = items.iter().filter_map(|i| i.as_f64()).collect();
        }
        Y::Sequence(items) => {
            p.kind = kind::STRING_ARRAY;
            p.string_array_value = items
                .iter()
                .map(|i| i.as_str().map_or_else(|| format!("{i:?}"), String::from))
                .collect();
        }
        _ => return None,
    }
    Some(p)
}

/// The parameters and the answers to rcl_interfaces' parameter services over them.
#[derive(Debug, Clone, Default)]
struct ParameterTable {
    params: Vec<(String, ParameterValue)>,
}

impl ParameterTable {
    /// The leaves of `cfg`, sorted for lookup by name.
    fn new(cfg: &Config) -> ParameterTable {
        ParameterTable {
            params: config_parameters(cfg),
        }
    }

    fn get(&self, name: &str) -> Option<&ParameterValue> {
        self.params
            .binary_search_by(|(n, _)| n.as_str().cmp(name))
            .ok()
            .map(|i| &self.params[i].1)
    }

    /// ListParameters: names under the prefixes (all when none), at most `depth` segments
    /// below each prefix (0: any depth), as rclcpp lists them.
    fn list(&self, req: &ListParametersRequest) -> ListParametersResponse {
        let within = |name: &str| {
            let below = |p: &str| -> Option<usize> {
                if p.is_empty() {
                    Some(name.split('.').count())
                } else {
                    name.strip_prefix(p)?
                        .strip_prefix('.')
                        .map(|rest| rest.split('.').count())
                }
            };
            let prefixes: Vec<&str> = if req.prefixes.is_empty() {
                vec![""]
            } else {
                req.prefixes.iter().map(String::as_str).collect()
            };
            prefixes
                .iter()
                .filter_map(|p| below(p))
                .any(|depth| req.depth == 0 || depth as u64 <= req.depth)
        };
        let names: Vec<String> = self
            .params
            .iter()
            .map(|(n, _)| n.clone())
            .filter(|n| within(n))
            .collect();
        let mut prefixes: Vec<String> = names
            .iter()
            .filter_map(|n| n.rsplit_once('.').map(|(p, _)| p.to_string()))
            .collect();
        prefixes.dedup();
        ListParametersResponse {
            result: ListParametersResult { names, prefixes },
        }
    }

    /// GetParameters: each name's value, NOT_SET for names the node does not have.
    fn values(&self, req: &GetParametersRequest) -> GetParametersResponse {
        GetParametersResponse {
            values: req
                .names
                .iter()
                .map(|n| self.get(n).cloned().unwrap_or_default())
                .collect(),
        }
    }

    /// GetParameterTypes: each name's ParameterType, NOT_SET for names the node does not have.
    fn types(&self, req: &GetParameterTypesRequest) -> GetParameterTypesResponse {
        GetParameterTypesResponse {
            types: req
                .names
                .iter()
                .map(|n| self.get(n).map_or(kind::NOT_SET, |v| v.kind))
                .collect(),
        }
    }

    /// DescribeParameters: each name's type, read-only, pointing at the configuration's docs.
    fn describe(&self, req: &DescribeParametersRequest) -> DescribeParametersResponse {
        DescribeParametersResponse {
            descriptors: req
                .names
                .iter()
                .map(|n| ParameterDescriptor {
                    name: n.clone(),
                    kind: self.get(n).map_or(kind::NOT_SET, |v| v.kind),
                    description: "dagdiff configuration key (config/dagdiff.yaml documents it)".into(),
                    read_only: true,
                    ..ParameterDescriptor::default()
                })
                .collect(),
        }
    }

    /// SetParameters: refused, each with why.
    fn refuse(&self, req: &SetParametersRequest) -> SetParametersResponse {
        SetParametersResponse {
            results: req
                .parameters
                .iter()
                .map(|p| SetParametersResult {
                    successful: false,
                    reason: format!(
                        "{}: read-only; set it at start-up (-p {}:=VALUE, --params-file, the YAML file)",
                        p.name, p.name
                    ),
                })
                .collect(),
        }
    }
}

/// Serves one parameter service `service` (rcl_interfaces/srv/`srv_type`) of the node
/// `node_name` (`/ns/name`) on a task, answering each request with `answer`.
fn serve<Req, Resp>(
    node: &mut ros2_client::Node,
    node_name: &str,
    (service, srv_type): (&str, &str),
    answer: impl Fn(&Req) -> Resp + Send + 'static,
) -> Result<tokio::task::JoinHandle<()>, crate::ros::dds::DdsError>
where
    Req: ros2_client::Message + Clone + Send + Sync + 'static,
    Resp: ros2_client::Message + Send + Sync + 'static,
{
    let name = crate::ros::dds::topic_name(&format!("{}/{service}", node_name.trim_end_matches('/')))?;
    let qos = crate::ros::dds::reliable_qos(10);
    let server = node
        .create_server::<Req, Resp>(
            ros2_client::ServiceMapping::Cyclone,
            &name,
            &ros2_client::ServiceTypeName::new("rcl_interfaces", srv_type),
            qos.clone(),
            qos,
        )
        .map_err(|e| crate::ros::dds::DdsError::Create(format!("service {service}: {e:?}")))?;
    Ok(tokio::spawn(async move {
        loop {
            if let Ok((id, request)) = server.async_receive_request().await {
                let _ = server.async_send_response(id, answer(&request)).await;
            }
        }
    }))
}

/// Serves the configuration `cfg` as the node `node_name`'s read-only parameters: list, get,
/// get types, describe, and set (refused). The tasks run until aborted.
pub fn serve_parameters(
    node: &mut ros2_client::Node,
    node_name: &str,
    cfg: &Config,
) -> Result<Vec<tokio::task::JoinHandle<()>>, crate::ros::dds::DdsError> {
    let table = std::sync::Arc::new(ParameterTable::new(cfg));
    let t = || table.clone();
    let (a, b, c, d, e) = (t(), t(), t(), t(), t());
    Ok(vec![
        serve(node, node_name, ("list_parameters", "ListParameters"), move |r| {
            a.list(r)
        })?,
        serve(node, node_name, ("get_parameters", "GetParameters"), move |r| {
            b.values(r)
        })?,
        serve(
            node,
            node_name,
            ("get_parameter_types", "GetParameterTypes"),
            move |r| c.types(r),
        )?,
        serve(
            node,
            node_name,
            ("describe_parameters", "DescribeParameters"),
            move |r| d.describe(r),
        )?,
        serve(node, node_name, ("set_parameters", "SetParameters"), move |r| {
            e.refuse(r)
        })?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn shipped() -> ParameterTable {
        let cfg = Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/config/dagdiff.yaml"
        )))
        .unwrap();
        ParameterTable::new(&cfg)
    }

    #[test]
    fn every_config_leaf_is_a_typed_parameter_by_its_key_path() {
        let t = shipped();
        let v = t.values(&GetParametersRequest {
            names: vec![
                "verification.object_mass".into(),
                "planner.top_k".into(),
                "arms.1.name".into(),
                "arms.0.home".into(),
                "node.publish_arm_bases".into(),
                "no.such.key".into(),
            ],
        });
        let v = &v.values;
        assert_eq!((v[0].kind, v[0].double_value), (kind::DOUBLE, 0.5));
        assert_eq!(v[1].kind, kind::INTEGER);
        assert_eq!((v[2].kind, v[2].string_value.as_str()), (kind::STRING, "lite6"));
        assert_eq!(v[3].kind, kind::DOUBLE_ARRAY);
        assert_eq!(v[3].double_array_value.len(), 7);
        assert_eq!((v[4].kind, v[4].bool_value), (kind::BOOL, true));
        assert_eq!(v[5].kind, kind::NOT_SET);
    }

    #[test]
    fn lists_follow_prefix_and_depth_and_sets_are_refused() {
        let t = shipped();
        let all = t.list(&ListParametersRequest::default()).result.names;
        assert!(all.len() > 50, "{}", all.len());
        let verification = t.list(&ListParametersRequest {
            prefixes: vec!["verification".into()],
            depth: 1,
        });
        assert!(verification
            .result
            .names
            .iter()
            .all(|n| n.starts_with("verification.")));
        assert!(verification
            .result
            .names
            .contains(&"verification.object_mass".to_string()));
        let refused = t.refuse(&SetParametersRequest {
            parameters: vec![Parameter {
                name: "planner.top_k".into(),
                value: ParameterValue::default(),
            }],
        });
        assert!(!refused.results[0].successful && refused.results[0].reason.contains("read-only"));
        let d = t.describe(&DescribeParametersRequest {
            names: vec!["planner.top_k".into()],
        });
        assert!(d.descriptors[0].read_only);
    }
}
