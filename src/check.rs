//! `dagdiff check-config`: every file the node reads at start-up, read the way start-up reads it.
//!
//! A configuration can parse and still name a URDF that is not there, an extrinsics file that
//! lacks one of its cameras, or a model folder that does not load; the node would stop on the
//! first of them. [`check_config`] loads each file the configuration names (both arms' URDFs into
//! their kinematic chains, as the planner's [`Cell`] does; the extrinsics file, with the cameras
//! the node looks up in it; the diffusion model's manifest and ONNX sessions, when
//! `planner.diffusion.model` names one) and returns every problem, each naming the key and the
//! file.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::cell::Extrinsics;
use crate::config::Config;
use crate::model::GraspModel;
use crate::reach::{Arm, Cell, ReachError};

/// One problem start-up would stop on.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The configuration file checked.
    pub config: PathBuf,
    /// The key whose file failed, e.g. `arms[1].urdf`; None when the configuration itself did
    /// not load (its message names the key).
    pub key: Option<String>,
    /// What failed, starting with the file it failed on.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.key {
            Some(key) => write!(f, "{}: at {key}: {}", self.config.display(), self.message),
            None => f.write_str(&self.message),
        }
    }
}

/// Loads the configuration `file` and every file it names; returns the problems found (none:
/// start-up has what it reads).
pub fn check_config(file: &Path) -> Vec<Problem> {
    let cfg = match Config::load(file) {
        Ok(cfg) => cfg,
        // Nothing further can be resolved without the file; its error names the key.
        Err(e) => {
            return vec![Problem {
                config: file.to_owned(),
                key: None,
                message: e.to_string(),
            }]
        }
    };
    let found = [
        arm_problems(&cfg),
        extrinsics_problems(&cfg),
        model_problems(&cfg),
    ];
    found
        .into_iter()
        .flatten()
        .map(|(key, message)| Problem {
            config: file.to_owned(),
            key: Some(key),
            message,
        })
        .collect()
}

/// Both arms' URDFs, each on its own so that both are reported; then the cell as the planner
/// builds it, in case it checks more than its arms. Each problem as (key, message).
fn arm_problems(cfg: &Config) -> Vec<(String, String)> {
    let mut problems = Vec::new();
    for (i, arm) in cfg.arms.iter().enumerate() {
        if let Err(e) = Arm::from_config(arm, &cfg.base_dir) {
            problems.push((arm_key(i, &e), e.to_string()));
        }
    }
    if problems.is_empty() {
        if let Err(e) = Cell::from_config(cfg) {
            problems.push(("arms".into(), e.to_string()));
        }
    }
    problems
}

/// The extrinsics, and each camera the node looks up in them with the frame its clouds carry.
fn extrinsics_problems(cfg: &Config) -> Vec<(String, String)> {
    let ext_file = cfg.resolve(&cfg.extrinsics);
    let ext = match Extrinsics::load(&ext_file) {
        Ok(ext) => ext,
        Err(e) => return vec![("extrinsics".into(), e.to_string())],
    };
    let mut problems = Vec::new();
    for (i, cam) in cfg.cameras.iter().enumerate() {
        match ext.cameras.get(&cam.name) {
            None => problems.push((
                format!("cameras[{i}].name"),
                format!(
                    "{}: no camera `{}` (cameras there: {})",
                    ext_file.display(),
                    cam.name,
                    ext.cameras.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )),
            Some(e) if e.frame_id != cam.frame_id => problems.push((
                format!("cameras[{i}].frame_id"),
                format!(
                    "{}: camera `{}` has frame_id {:?}, the configuration {:?}",
                    ext_file.display(),
                    cam.name,
                    e.frame_id,
                    cam.frame_id
                ),
            )),
            Some(_) => {}
        }
    }
    problems
}

/// The model, loaded as the planner loads it (one step session is enough to check it), when
/// the configuration names one.
fn model_problems(cfg: &Config) -> Vec<(String, String)> {
    let Some(model) = &cfg.planner.diffusion.model else {
        return Vec::new();
    };
    let dir = cfg.resolve(model);
    let key = "planner.diffusion.model".to_string();
    if !dir.is_dir() {
        let message = format!(
            "{}: no such folder (set it to null to plan with the analytic sampler)",
            dir.display()
        );
        return vec![(key, message)];
    }
    match GraspModel::load(&dir, cfg.planner.diffusion.threads, 1) {
        Ok(_) => Vec::new(),
        Err(e) => {
            let message = e.to_string();
            // Errors about the runtime library do not name the model folder.
            let shown = dir.display().to_string();
            let message = if message.starts_with(&shown) {
                message
            } else {
                format!("{shown}: {message}")
            };
            vec![(key, message)]
        }
    }
}

/// The key of arm `i` an arm's loading error is about.
fn arm_key(i: usize, e: &ReachError) -> String {
    let field = match e {
        ReachError::MissingLink { .. } => "flange_link",
        ReachError::Home { .. } => "home",
        _ => "urdf",
    };
    format!("arms[{i}].{field}")
}

/// `dagdiff check-config`: prints `ok` when [`check_config`] finds nothing; else prints each
/// problem on its own line to stderr and fails with their count.
pub fn run(file: &Path) -> anyhow::Result<()> {
    let problems = check_config(file);
    if problems.is_empty() {
        println!("ok");
        return Ok(());
    }
    for p in &problems {
        eprintln!("{p}");
    }
    let n = problems.len();
    anyhow::bail!(
        "{}: {n} problem{} start-up would stop on",
        file.display(),
        if n == 1 { "" } else { "s" }
    )
}
