//! Command lines of `dagdiff node`, `replay` and `echo`, and the subset of ROS 2's
//! `--ros-args` the node understands: `-r from:=to` (remap a topic, or `__node` / `__ns`),
//! `-p key:=value` (override a configuration key by its dotted path, e.g.
//! `-p planner.top_k:=5`; `object_mass` stands for `verification.object_mass`), and `--params-file FILE` (a ROS parameters YAML file whose
//! `ros__parameters` override configuration keys the same way). Later arguments win.

use std::path::{Path, PathBuf};

/// `dagdiff node`.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// Configuration file.
    #[arg(long, default_value = "config/dagdiff.yaml")]
    pub config: PathBuf,
    /// ROS arguments, to the end of the line: -r FROM:=TO, -p KEY:=VALUE, --params-file FILE,
    /// --log-level [NAME:=]LEVEL.
    #[arg(long = "ros-args", num_args = 0.., allow_hyphen_values = true, value_name = "ARG")]
    pub ros_args: Option<Vec<String>>,
}

impl NodeArgs {
    /// The `--log-level` among the ROS arguments, if they parse: logging starts before the
    /// node does.
    pub fn log_level(&self) -> Option<String> {
        let args = self.ros_args.clone().unwrap_or_default();
        RosArgs::parse(&args, "dagdiff").ok().and_then(|a| a.log_level)
    }
}

/// `dagdiff replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// Bag folder (with metadata.yaml), or one .mcap or .db3 file.
    pub bag: PathBuf,
    /// Playback speed factor (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Play the bag again and again until interrupted.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Seconds to wait before playing (each loop), so subscribers can match first.
    #[arg(long, default_value_t = 0.0)]
    pub delay: f64,
}

/// `dagdiff echo`.
#[derive(Debug, Clone, clap::Args)]
pub struct EchoArgs {
    /// Topic carrying dagdiff_msgs/DualGraspArray.
    #[arg(default_value = "/dual_grasps")]
    pub topic: String,
    /// Exit after the first message.
    #[arg(long)]
    pub once: bool,
    /// Fail if no message arrives within this many seconds.
    #[arg(long)]
    pub timeout: Option<f64>,
}

/// A bad ROS argument or parameters file.
#[derive(Debug, thiserror::Error)]
pub enum RosArgsError {
    /// A word of `--ros-args` that does not parse.
    #[error("--ros-args: {arg:?}: {message}")]
    Arg {
        /// The word, or the flag missing its value.
        arg: String,
        /// What was expected.
        message: String,
    },
    /// A `--params-file` that cannot be read or is not a ROS parameters file.
    #[error("--params-file {file}: {message}")]
    ParamsFile {
        /// The parameters file.
        file: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A parameter that cannot be set on the configuration.
    #[error("parameter {key}: {message}")]
    Param {
        /// The parameter's dotted key path, or the configuration file when that is not YAML.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// The parsed `--ros-args`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// Topic remaps, absolute names, in order.
    pub remaps: Vec<(String, String)>,
    /// Configuration overrides by dotted key path, in the order given.
    pub params: Vec<(String, serde_yaml::Value)>,
    /// `-r __node:=NAME`.
    pub node_name: Option<String>,
    /// `-r __ns:=/NS`.
    pub namespace: Option<String>,
    /// `--log-level LEVEL` (or `NAME:=LEVEL` for this node): debug, info, warn, error, fatal.
    pub log_level: Option<String>,
    /// `-p use_sim_time:=true`: ROS's clock parameter, not a configuration key.
    pub use_sim_time: bool,
}

/// One `-p` or `--params-file`, in command-line order: files are read once the node's final
/// name and namespace are known, wherever `-r __node` / `-r __ns` appear.
enum ParamSource {
    One(String, serde_yaml::Value),
    File(PathBuf),
}

/// The log levels `--log-level` takes, as ROS spells them.
const LOG_LEVELS: [&str; 5] = ["debug", "info", "warn", "error", "fatal"];

fn split_assignment<'a>(arg: &'a str, what: &str) -> Result<(&'a str, &'a str), RosArgsError> {
    arg.split_once(":=")
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| RosArgsError::Arg {
            arg: arg.into(),
            message: format!("expected {what} in the form NAME:=VALUE"),
        })
}

impl RosArgs {
    /// Parses the words after `--ros-args` (a leading `--ros-args` and a trailing `--` are
    /// accepted too); `node_name` selects the section of parameter files.
    pub fn parse(args: &[String], node_name: &str) -> Result<RosArgs, RosArgsError> {
        let mut out = RosArgs::default();
        let mut sources = Vec::new();
        let mut words = args.iter();
        while let Some(word) = words.next() {
            let mut value = |flag: &str| {
                words.next().cloned().ok_or_else(|| RosArgsError::Arg {
                    arg: flag.into(),
                    message: "expected a value after it".into(),
                })
            };
            match word.as_str() {
                "--ros-args" => {}
                "--" => break,
                "-r" | "--remap" => {
                    let arg = value(word)?;
                    let (from, to) = split_assignment(&arg, "a remap")?;
                    match from {
                        "__node" | "__name" => out.node_name = Some(to.into()),
                        "__ns" => out.namespace = Some(to.into()),
                        _ => out.remaps.push((from.into(), to.into())),
                    }
                }
                "-p" | "--param" => {
                    let arg = value(word)?;
                    let (key, text) = split_assignment(&arg, "a parameter")?;
                    // ROS reads parameter values as YAML: 5 is an integer, '5' a string.
                    let v = serde_yaml::from_str(text).map_err(|e| RosArgsError::Arg {
                        arg: arg.clone(),
                        message: format!("value is not YAML: {e}"),
                    })?;
                    sources.push(ParamSource::One(key.into(), v));
                }
                "--params-file" => sources.push(ParamSource::File(PathBuf::from(value(word)?))),
                "--log-level" => {
                    let arg = value(word)?;
                    // `NAME:=LEVEL` sets one logger's level; this node has one logger.
                    let level = arg
                        .split_once(":=")
                        .map_or(arg.as_str(), |(_, l)| l)
                        .to_ascii_lowercase();
                    if !LOG_LEVELS.contains(&level.as_str()) {
                        return Err(RosArgsError::Arg {
                            arg,
                            message: format!("expected a log level: one of {}", LOG_LEVELS.join(", ")),
                        });
                    }
                    out.log_level = Some(level);
                }
                other => {
                    return Err(RosArgsError::Arg {
                        arg: other.into(),
                        message: "not supported here (supported: -r, -p, --params-file, --log-level)".into(),
                    })
                }
            }
        }
        let name = out.node_name.clone().unwrap_or_else(|| node_name.into());
        let full_name = qualified_name(out.namespace.as_deref().unwrap_or("/"), &name);
        for source in sources {
            let params = match source {
                ParamSource::One(key, value) => vec![(key, value)],
                ParamSource::File(file) => read_params_file(&file, &full_name)?,
            };
            for (key, value) in params {
                out.take_param(key, value)?;
            }
        }
        Ok(out)
    }

    /// Keeps a parameter: ROS's own (`use_sim_time`) here, the rest as configuration keys.
    fn take_param(&mut self, key: String, value: serde_yaml::Value) -> Result<(), RosArgsError> {
        if key == "use_sim_time" {
            self.use_sim_time = value.as_bool().ok_or_else(|| RosArgsError::Param {
                key,
                message: format!("expected true or false, got {value:?}"),
            })?;
        } else {
            self.params.push((key, value));
        }
        Ok(())
    }

    /// The name a topic has after remapping (relative names resolve against the namespace).
    pub fn remap(&self, topic: &str) -> String {
        let ns = self.namespace.as_deref().unwrap_or("/");
        let absolute = |t: &str| {
            if t.starts_with('/') {
                t.to_string()
            } else {
                format!("{}/{}", ns.trim_end_matches('/'), t)
            }
        };
        let topic = absolute(topic);
        self.remaps
            .iter()
            .rev()
            .find(|(from, _)| absolute(from) == topic)
            .map_or(topic, |(_, to)| absolute(to))
    }

    /// Applies the parameter overrides to configuration YAML text, creating missing mappings;
    /// `a.b.0.c` indexes into a list. The result is parsed and validated by the caller, so a
    /// misspelt key is reported there as unknown.
    pub fn apply_params(&self, yaml: &str, file: &Path) -> Result<String, RosArgsError> {
        if self.params.is_empty() {
            return Ok(yaml.to_string());
        }
        let mut root: serde_yaml::Value = serde_yaml::from_str(yaml).map_err(|e| RosArgsError::Param {
            key: file.display().to_string(),
            message: format!("configuration is not YAML: {e}"),
        })?;
        for (key, value) in &self.params {
            set_path(&mut root, alias_of(key), value.clone())?;
        }
        serde_yaml::to_string(&root).map_err(|e| RosArgsError::Param {
            key: file.display().to_string(),
            message: e.to_string(),
        })
    }
}

/// Short names of the parameters a ROS user sets most, and the configuration keys they stand for.
const PARAMETER_ALIASES: [(&str, &str); 1] = [
    // `-p object_mass:=0.8`: the mass every pair is verified for.
    ("object_mass", "verification.object_mass"),
];

/// The configuration key a parameter name sets.
fn alias_of(key: &str) -> &str {
    PARAMETER_ALIASES
        .iter()
        .find(|(short, _)| *short == key)
        .map_or(key, |(_, long)| long)
}

fn set_path(root: &mut serde_yaml::Value, key: &str, value: serde_yaml::Value) -> Result<(), RosArgsError> {
    let bad = |message: String| RosArgsError::Param {
        key: key.into(),
        message,
    };
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("expected a dotted path like planner.top_k".into()));
    }
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        if node.is_null() {
            *node = serde_yaml::Value::Mapping(Default::default());
        }
        node = match node {
            serde_yaml::Value::Sequence(items) => {
                let idx: usize = part
                    .parse()
                    .map_err(|_| bad(format!("`{part}` indexes a list: expected a number")))?;
                let len = items.len();
                items
                    .get_mut(idx)
                    .ok_or_else(|| bad(format!("index {idx} past the list's {len} entries")))?
            }
            serde_yaml::Value::Mapping(map) => {
                let k = serde_yaml::Value::String((*part).into());
                if !map.contains_key(&k) {
                    map.insert(k.clone(), serde_yaml::Value::Null);
                }
                map.get_mut(&k).expect("inserted above")
            }
            _ => return Err(bad(format!("`{part}` is inside a value, not a mapping"))),
        };
        if last {
            *node = value;
            return Ok(());
        }
    }
    Ok(())
}

/// Flattens nested mappings into dotted keys (`{a: {b: 1}}` -> `a.b: 1`).
pub(crate) fn flatten(prefix: &str, v: &serde_yaml::Value, out: &mut Vec<(String, serde_yaml::Value)>) {
    match v {
        serde_yaml::Value::Mapping(map) => {
            for (k, v) in map {
                let k = match k {
                    serde_yaml::Value::String(s) => s.clone(),
                    other => serde_yaml::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                };
                let key = if prefix.is_empty() {
                    k
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

/// The node's fully qualified name: `/ns/name`.
pub(crate) fn qualified_name(namespace: &str, name: &str) -> String {
    format!(
        "{}/{}",
        namespace.trim_end_matches('/'),
        name.trim_start_matches('/')
    )
}

/// Whether a parameters file's section name matches the node `/ns/name`, as rcl matches them:
/// a name without a leading slash is taken from the root; `*` stands for one name segment and
/// `**` for any number (`/**`, `/**/name`, `/ns/*`).
fn section_matches(pattern: &str, full_name: &str) -> bool {
    fn matches(pattern: &[&str], name: &[&str]) -> bool {
        match (pattern.first(), name.first()) {
            (None, None) => true,
            (Some(&"**"), _) => {
                matches(&pattern[1..], name) || (!name.is_empty() && matches(pattern, &name[1..]))
            }
            (Some(&p), Some(&n)) => (p == "*" || p == n) && matches(&pattern[1..], &name[1..]),
            _ => false,
        }
    }
    let split = |s: &str| -> Vec<String> {
        s.trim_start_matches('/')
            .split('/')
            .filter(|p| !p.is_empty())
            .map(String::from)
            .collect()
    };
    let (pattern, name) = (split(pattern), split(full_name));
    let pattern: Vec<&str> = pattern.iter().map(String::as_str).collect();
    let name: Vec<&str> = name.iter().map(String::as_str).collect();
    matches(&pattern, &name)
}

/// Reads a ROS parameters file: the sections whose names match the node's fully qualified
/// name `/ns/name` (`/**`, `/name`, `name`, `/ns/name`, `/**/name`, `/ns/*`), each with
/// `ros__parameters`, in file order.
fn read_params_file(file: &Path, full_name: &str) -> Result<Vec<(String, serde_yaml::Value)>, RosArgsError> {
    let bad = |message: String| RosArgsError::ParamsFile {
        file: file.to_owned(),
        message,
    };
    let text = std::fs::read_to_string(file).map_err(|e| bad(e.to_string()))?;
    let root: serde_yaml::Value = serde_yaml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let serde_yaml::Value::Mapping(sections) = root else {
        return Err(bad("expected a mapping of node names to ros__parameters".into()));
    };
    let mut out = Vec::new();
    for (name, section) in &sections {
        let name = name.as_str().unwrap_or_default();
        if !section_matches(name, full_name) {
            continue;
        }
        let params = section
            .get("ros__parameters")
            .ok_or_else(|| bad(format!("section {name:?}: expected a ros__parameters mapping")))?;
        flatten("", params, &mut out);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn remaps_params_and_node_name_parse() {
        let a = RosArgs::parse(
            &words("--ros-args -r /camera1/points:=/cam_a -r __node:=left -p planner.top_k:=3 -p world_frame:=cell --"),
            "dagdiff",
        )
        .unwrap();
        assert_eq!(a.remaps, [("/camera1/points".to_string(), "/cam_a".to_string())]);
        assert_eq!(a.node_name.as_deref(), Some("left"));
        assert_eq!(a.params[0], ("planner.top_k".into(), serde_yaml::Value::from(3)));
        assert_eq!(a.params[1].1, serde_yaml::Value::from("cell"));
        assert_eq!(a.remap("/camera1/points"), "/cam_a");
        assert_eq!(a.remap("dual_grasps"), "/dual_grasps");
    }

    #[test]
    fn bad_ros_args_are_named() {
        let e = RosArgs::parse(&words("-r nothing"), "n").unwrap_err().to_string();
        assert!(e.contains("nothing") && e.contains(":="), "{e}");
        let e = RosArgs::parse(&words("--enclave /x"), "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("--enclave"), "{e}");
        assert!(RosArgs::parse(&words("-p"), "n").is_err());
    }

    #[test]
    fn params_apply_to_nested_keys_and_lists() {
        let a = RosArgs::parse(
            &words("-p planner.top_k:=4 -p cameras.1.topic:=/b -p node.slop:=0.1"),
            "n",
        )
        .unwrap();
        let text = "planner: {top_k: 10, seed: 0}\ncameras: [{topic: /x}, {topic: /y}]\n";
        let out: serde_yaml::Value =
            serde_yaml::from_str(&a.apply_params(text, Path::new("c.yaml")).unwrap()).unwrap();
        assert_eq!(out["planner"]["top_k"], serde_yaml::Value::from(4));
        assert_eq!(out["planner"]["seed"], serde_yaml::Value::from(0));
        assert_eq!(out["cameras"][1]["topic"], serde_yaml::Value::from("/b"));
        assert_eq!(out["node"]["slop"], serde_yaml::Value::from(0.1));
        let mass = RosArgs::parse(&words("-p object_mass:=0.8"), "n").unwrap();
        let out: serde_yaml::Value = serde_yaml::from_str(
            &mass
                .apply_params("verification: {object_mass: 0.5}\n", Path::new("c.yaml"))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(out["verification"]["object_mass"], serde_yaml::Value::from(0.8));
        let a = RosArgs::parse(&words("-p cameras.5.topic:=/b"), "n").unwrap();
        let e = a.apply_params(text, Path::new("c.yaml")).unwrap_err().to_string();
        assert!(e.contains("cameras.5.topic") && e.contains("index 5"), "{e}");
    }

    #[test]
    fn params_file_sections_for_the_node_and_wildcard_apply() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    planner: {seed: 7}\nother:\n  ros__parameters: {x: 1}\n\
             /dagdiff:\n  ros__parameters:\n    planner.top_k: 2\n",
        )
        .unwrap();
        let a = RosArgs::parse(&["--params-file".into(), f.display().to_string()], "dagdiff").unwrap();
        assert_eq!(
            a.params,
            [
                ("planner.seed".to_string(), serde_yaml::Value::from(7)),
                ("planner.top_k".to_string(), serde_yaml::Value::from(2)),
            ]
        );
        std::fs::write(&f, "dagdiff: {top_k: 1}\n").unwrap();
        let e = read_params_file(&f, "/dagdiff").unwrap_err().to_string();
        assert!(e.contains("ros__parameters"), "{e}");
    }

    #[test]
    fn params_file_sections_match_the_nodes_full_name_as_rcl_does() {
        for (pattern, matches) in [
            ("/**", true),
            ("/cell1/dagdiff", true),
            ("/**/dagdiff", true),
            ("/cell1/*", true),
            ("/**/cell1/dagdiff", true),
            ("/dagdiff", false),
            ("dagdiff", false),
            ("/cell2/dagdiff", false),
            ("/*", false),
            ("/cell1/dagdiff/x", false),
        ] {
            assert_eq!(section_matches(pattern, "/cell1/dagdiff"), matches, "{pattern}");
        }
        assert!(section_matches("dagdiff", "/dagdiff") && section_matches("/*", "/dagdiff"));
        // launch_ros writes `/ns/name` when a namespace is set: the namespace may come after the
        // file on the command line, and the file still applies.
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(&f, "/cell1/left:\n  ros__parameters:\n    planner: {top_k: 2}\n").unwrap();
        let args = format!("--params-file {} -r __ns:=/cell1 -r __node:=left", f.display());
        let a = RosArgs::parse(&words(&args), "dagdiff").unwrap();
        assert_eq!(
            a.params,
            [("planner.top_k".to_string(), serde_yaml::Value::from(2))]
        );
        let a = RosArgs::parse(&words(&format!("--params-file {}", f.display())), "dagdiff").unwrap();
        assert!(a.params.is_empty());
    }

    #[test]
    fn use_sim_time_and_the_log_level_are_ross_not_configuration_keys() {
        let a = RosArgs::parse(
            &words("-p use_sim_time:=true --log-level DEBUG -p planner.top_k:=3"),
            "n",
        )
        .unwrap();
        assert!(a.use_sim_time);
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert_eq!(
            a.params,
            [("planner.top_k".to_string(), serde_yaml::Value::from(3))]
        );
        let a = RosArgs::parse(&words("--log-level dagdiff:=warn"), "n").unwrap();
        assert_eq!(a.log_level.as_deref(), Some("warn"));
        let e = RosArgs::parse(&words("--log-level loud"), "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("loud") && e.contains("debug, info"), "{e}");
        let e = RosArgs::parse(&words("-p use_sim_time:=maybe"), "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("use_sim_time"), "{e}");
    }

    #[test]
    fn clap_takes_everything_after_ros_args() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            node: NodeArgs,
        }
        let cli = Cli::try_parse_from(words(
            "dagdiff --config c.yaml --ros-args -r /a:=/b -p planner.top_k:=3",
        ))
        .unwrap();
        assert_eq!(cli.node.config, PathBuf::from("c.yaml"));
        assert_eq!(cli.node.ros_args.unwrap(), words("-r /a:=/b -p planner.top_k:=3"));
    }
}
