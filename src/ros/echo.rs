//! `dagdiff echo TOPIC`: print DualGraspArray messages as `ros2 topic echo` does, for machines
//! without ROS 2.
//!
//! `ros2 topic echo` dumps each message with PyYAML in block style: nested mappings indented by
//! two spaces, list items `- ` at their key's indent, floats in Python's `repr` (`0.5`, `1.0`,
//! `1e-05`, `.nan`), and `---` after each message.

use std::fmt::Write as _;
use std::time::Duration;

use anyhow::bail;
use futures::StreamExt;
use serde::Serialize;

use crate::ros::cli::EchoArgs;
use crate::ros::dds::{reliable_qos, topic_name, DdsParams};
use crate::ros::msgs::{DualGraspArray, RosMessage};

/// A float as Python's `repr` writes it (shortest round-trip digits; exponent form below 1e-4
/// and from 1e16), with PyYAML's spellings of the non-finite values.
fn python_float(v: f64) -> String {
    if v.is_nan() {
        return ".nan".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { ".inf".into() } else { "-.inf".into() };
    }
    if v == 0.0 {
        return if v.is_sign_negative() {
            "-0.0".into()
        } else {
            "0.0".into()
        };
    }
    // Rust's `{:e}` gives the shortest round-trip digits, e.g. "1.2345e-5".
    let sci = format!("{v:e}");
    let (mantissa, exp) = sci.split_once('e').expect("LowerExp has an exponent");
    let exp: i32 = exp.parse().expect("integer exponent");
    if (-4..16).contains(&exp) {
        let plain = format!("{v}");
        if plain.contains('.') {
            plain
        } else {
            format!("{plain}.0")
        }
    } else {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{mantissa}e{sign}{:02}", exp.abs())
    }
}

/// A string as PyYAML writes it: plain when that reads back as the same string, else quoted.
fn yaml_string(s: &str) -> String {
    let reserved = [
        "", "~", "null", "Null", "NULL", "true", "True", "TRUE", "false", "False", "FALSE", "yes", "Yes",
        "YES", "no", "No", "NO", "on", "On", "ON", "off", "Off", "OFF",
    ];
    let plain_chars = s.chars().all(|c| c.is_ascii_alphanumeric() || "_/.-".contains(c));
    let starts_ok = s
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == '/');
    let numeric = s.parse::<f64>().is_ok();
    if plain_chars && starts_ok && !numeric && !reserved.contains(&s) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "''"))
    }
}

fn scalar(v: &serde_yaml::Value) -> Option<String> {
    Some(match v {
        serde_yaml::Value::Null => "null".into(),
        serde_yaml::Value::Bool(b) => b.to_string(),
        serde_yaml::Value::Number(n) if n.is_f64() => python_float(n.as_f64().unwrap_or(f64::NAN)),
        serde_yaml::Value::Number(n) => n.to_string(),
        serde_yaml::Value::String(s) => yaml_string(s),
        serde_yaml::Value::Sequence(s) if s.is_empty() => "[]".into(),
        serde_yaml::Value::Mapping(m) if m.is_empty() => "{}".into(),
        _ => return None,
    })
}

fn emit_mapping(out: &mut String, map: &serde_yaml::Mapping, indent: usize, first_inline: bool) {
    for (i, (k, v)) in map.iter().enumerate() {
        let key = k
            .as_str()
            .map_or_else(|| scalar(k).unwrap_or_default(), str::to_string);
        if !(first_inline && i == 0) {
            out.push_str(&" ".repeat(indent));
        }
        match scalar(v) {
            Some(s) => {
                let _ = writeln!(out, "{key}: {s}");
            }
            None => {
                let _ = writeln!(out, "{key}:");
                match v {
                    // PyYAML puts a mapping's list items at the key's own indent.
                    serde_yaml::Value::Sequence(items) => emit_sequence(out, items, indent),
                    serde_yaml::Value::Mapping(m) => emit_mapping(out, m, indent + 2, false),
                    _ => unreachable!("scalars handled above"),
                }
            }
        }
    }
}

fn emit_sequence(out: &mut String, items: &[serde_yaml::Value], indent: usize) {
    for item in items {
        out.push_str(&" ".repeat(indent));
        out.push_str("- ");
        match (scalar(item), item) {
            (Some(s), _) => {
                out.push_str(&s);
                out.push('\n');
            }
            (None, serde_yaml::Value::Mapping(m)) => emit_mapping(out, m, indent + 2, true),
            (None, serde_yaml::Value::Sequence(inner)) => {
                out.push('\n');
                emit_sequence(out, inner, indent + 2);
            }
            _ => unreachable!("scalars handled above"),
        }
    }
}

/// A message as the YAML block `ros2 topic echo` prints, `---` line included.
pub fn to_echo_yaml<T: Serialize>(msg: &T) -> Result<String, serde_yaml::Error> {
    let value = serde_yaml::to_value(msg)?;
    let mut out = String::new();
    match &value {
        serde_yaml::Value::Mapping(m) => emit_mapping(&mut out, m, 0, false),
        other => out.push_str(&scalar(other).unwrap_or_default()),
    }
    out.push_str("---\n");
    Ok(out)
}

/// Runs `dagdiff echo`: subscribes (reliable, keep-last 10) and prints each message.
pub fn run(args: EchoArgs) -> anyhow::Result<()> {
    let settings = DdsParams::from_env()?;
    let runtime = crate::ros::dds::runtime()?;
    runtime.block_on(async move {
        let context = settings.context()?;
        let mut node = context
            .new_node(
                ros2_client::NodeName::new("/", &format!("dagdiff_echo_{}", std::process::id()))
                    .map_err(|e| anyhow::anyhow!("node name: {e}"))?,
                ros2_client::NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| anyhow::anyhow!("cannot create the echo node: {e:?}"))?;
        let topic = node
            .create_topic(
                &topic_name(&args.topic)?,
                DualGraspArray::message_type_name(),
                &reliable_qos(10),
            )
            .map_err(|e| anyhow::anyhow!("topic {}: {e:?}", args.topic))?;
        let subscription = node
            .create_subscription::<DualGraspArray>(&topic, None)
            .map_err(|e| anyhow::anyhow!("subscribe {}: {e:?}", args.topic))?;
        let spinner = node.spinner().map_err(|e| anyhow::anyhow!("spinner: {e:?}"))?;
        tokio::spawn(spinner.spin());
        let mut stream = Box::pin(subscription.async_stream());
        let deadline = args.timeout.map(Duration::from_secs_f64);
        let mut received = 0usize;
        loop {
            let next = stream.next();
            let item = match deadline {
                Some(d) if received == 0 => match tokio::time::timeout(d, next).await {
                    Ok(item) => item,
                    Err(_) => bail!("no message on {} within {:.1} s", args.topic, d.as_secs_f64()),
                },
                _ => tokio::select! {
                    item = next => item,
                    _ = tokio::signal::ctrl_c() => return Ok(()),
                },
            };
            match item {
                Some(Ok((msg, _info))) => {
                    print!("{}", to_echo_yaml(&msg)?);
                    use std::io::Write as _;
                    std::io::stdout().flush()?;
                    received += 1;
                    if args.once {
                        return Ok(());
                    }
                }
                Some(Err(e)) => eprintln!("echo: cannot read a message on {}: {e:?}", args.topic),
                None => return Ok(()),
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{ArmGrasp, DualGrasp, Pose};
    use crate::ros::pointcloud2::{Header, Time};

    #[test]
    fn floats_follow_python_repr() {
        for (v, s) in [
            (0.5, "0.5"),
            (1.0, "1.0"),
            (-3.0, "-3.0"),
            (1e-5, "1e-05"),
            (0.0001, "0.0001"),
            (1.5e16, "1.5e+16"),
            (123456.789, "123456.789"),
            (f64::NAN, ".nan"),
            (f64::NEG_INFINITY, "-.inf"),
            (f32::from_bits(0x3d4c_cccd) as f64, "0.05000000074505806"),
        ] {
            assert_eq!(python_float(v), s, "{v}");
        }
    }

    #[test]
    fn dual_grasp_array_prints_like_ros2_topic_echo() {
        let msg = DualGraspArray {
            header: Header {
                stamp: Time { sec: 12, nanosec: 5 },
                frame_id: "world".into(),
            },
            grasps: vec![DualGrasp {
                arms: vec![ArmGrasp {
                    arm: "xarm7".into(),
                    tcp_pose: Pose::default(),
                    pregrasp_pose: Pose::default(),
                    width: 0.5,
                    joint_positions: vec![0.25, -1.0],
                    joint_names: vec!["joint1".into(), "joint2".into()],
                }],
                score: 2.0,
                energy: f32::NAN,
                fc_probability: f32::NAN,
                collision_probability: f32::NAN,
                fc_margin: 0.125,
                force_closure: true,
            }],
            planner: "analytic".into(),
            planning_time: 0.25,
            candidates: 40,
            object_mass: 0.5,
            status: 0,
            message: String::new(),
        };
        let text = to_echo_yaml(&msg).unwrap();
        let expected = "\
header:
  stamp:
    sec: 12
    nanosec: 5
  frame_id: world
grasps:
- arms:
  - arm: xarm7
    tcp_pose:
      position:
        x: 0.0
        y: 0.0
        z: 0.0
      orientation:
        x: 0.0
        y: 0.0
        z: 0.0
        w: 1.0
    pregrasp_pose:
      position:
        x: 0.0
        y: 0.0
        z: 0.0
      orientation:
        x: 0.0
        y: 0.0
        z: 0.0
        w: 1.0
    width: 0.5
    joint_positions:
    - 0.25
    - -1.0
    joint_names:
    - joint1
    - joint2
  score: 2.0
  energy: .nan
  fc_probability: .nan
  collision_probability: .nan
  fc_margin: 0.125
  force_closure: true
planner: analytic
planning_time: 0.25
candidates: 40
object_mass: 0.5
status: 0
message: ''
---
";
        assert_eq!(text, expected);
        let empty = DualGraspArray::default();
        assert!(to_echo_yaml(&empty)
            .unwrap()
            .contains("grasps: []\nplanner: ''\n"));
    }
}
