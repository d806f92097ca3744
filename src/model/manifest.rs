//! A model folder's `manifest.yaml`: what the sampler needs to drive the model (scale, point
//! count, noise schedule, query points) and the ONNX graphs' declared inputs and outputs.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_yaml::Value;

use super::ModelError;

/// One declared tensor: name, element type ("float32"), shape (a number or a symbol like "B").
#[derive(Debug, Clone, PartialEq)]
pub struct TensorSpec {
    /// The tensor's name in the ONNX graph.
    pub name: String,
    /// Element type as the manifest spells it, e.g. `float32`.
    pub dtype: String,
    /// Dimensions, outermost first.
    pub shape: Vec<Dim>,
}

/// One dimension of a declared shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// A size fixed in the graph.
    Fixed(usize),
    /// A size named by a symbol (e.g. `B`, the batch), set at run time.
    Symbol(String),
}

/// One ONNX file's declared inputs (in order) and outputs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraphSpec {
    /// Declared inputs, in the order the graph takes them.
    pub inputs: Vec<TensorSpec>,
    /// Declared outputs.
    pub outputs: Vec<TensorSpec>,
}

/// The noise schedule: sigma(t) = sqrt((s^(2t) - 1) / (2 ln s)), t in [min_t, 1].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SigmaSchedule {
    /// The schedule's base s, in (0, 1).
    pub s: f64,
    /// The smallest diffusion time the sampler anneals to, in (0, 1).
    pub min_t: f64,
}

impl SigmaSchedule {
    /// The noise level at diffusion time `t`.
    pub fn sigma(&self, t: f64) -> f64 {
        ((self.s.powf(2.0 * t) - 1.0) / (2.0 * self.s.ln())).sqrt()
    }

    /// The diffusion time of noise level `sigma` (the inverse of [`SigmaSchedule::sigma`]).
    pub fn time(&self, sigma: f64) -> f64 {
        let ln_s = self.s.ln();
        (1.0 + 2.0 * ln_s * sigma * sigma).ln() / (2.0 * ln_s)
    }
}

/// A gripper the model was trained for: its arm and query points (TCP frame, metres).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelGripper {
    /// The arm's name in the configuration the model was trained with.
    pub arm: String,
    /// The gripper's query points, TCP frame, metres (`gripper::query_points`).
    pub query_points: Vec<[f64; 3]>,
}

/// The parts of the manifest the sampler uses; the rest (training, metrics) is for people.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelManifest {
    /// The `manifest.yaml` it was read from.
    pub path: PathBuf,
    /// The model's name; `unnamed` when the manifest gives none.
    pub name: String,
    /// Model units per metre.
    pub scale: f64,
    /// Cloud points the encoder takes.
    pub points: usize,
    /// The noise schedule the model was trained on.
    pub sigma: SigmaSchedule,
    /// The two grippers, in arm order.
    pub grippers: Vec<ModelGripper>,
    /// `encoder.onnx`'s declared input (points) and outputs (planes).
    pub encoder: GraphSpec,
    /// `step.onnx`'s declared inputs (planes, pairs, sigma) and outputs.
    pub step: GraphSpec,
}

#[derive(Deserialize)]
struct Core {
    #[serde(default)]
    name: Option<String>,
    scale: f64,
    points: usize,
    sigma: SigmaSchedule,
    grippers: Vec<ModelGripper>,
}

impl ModelManifest {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<ModelManifest, ModelError> {
        let err = |message: String| ModelError::Manifest {
            path: path.to_owned(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let value: Value = serde_yaml::from_str(&text).map_err(|e| err(e.to_string()))?;
        let core: Core = serde_path_to_error::deserialize(value.clone()).map_err(|e| {
            let at = e.path().to_string();
            err(format!("{at}: {}", e.into_inner()))
        })?;
        if !(core.scale > 0.0 && core.scale.is_finite()) {
            return Err(err(format!("scale: {} is not a positive number", core.scale)));
        }
        let open_unit = |v: f64| v > 0.0 && v < 1.0;
        if !(open_unit(core.sigma.s) && open_unit(core.sigma.min_t)) {
            return Err(err(format!(
                "sigma: s and min_t must lie in (0, 1), got {:?}",
                core.sigma
            )));
        }
        if core.grippers.len() != 2 {
            return Err(err(format!(
                "grippers: {} entries, expected 2",
                core.grippers.len()
            )));
        }
        let graph = |key: &str| -> Result<GraphSpec, ModelError> {
            let section = find_graph(&value, key)
                .ok_or_else(|| err(format!("no `{key}` section with inputs and outputs")))?;
            Ok(GraphSpec {
                inputs: tensors(section.get("inputs"), &format!("{key}.inputs")).map_err(err)?,
                outputs: tensors(section.get("outputs"), &format!("{key}.outputs")).map_err(err)?,
            })
        };
        let encoder = graph("encoder")?;
        let step = graph("step")?;
        if encoder.inputs.len() != 1 || encoder.outputs.is_empty() {
            return Err(err(
                "encoder: expected one input (points) and an output (planes)".into()
            ));
        }
        if step.inputs.len() != 3 {
            return Err(err("step: expected three inputs (planes, pairs, sigma)".into()));
        }
        for name in [
            "energy",
            "fc_logit",
            "collision_logit",
            "grad_energy",
            "grad_log_fc",
            "grad_log_free",
        ] {
            if !step.outputs.iter().any(|t| t.name == name) {
                return Err(err(format!("step.outputs: no `{name}` (docs/model-contract.md)")));
            }
        }
        Ok(ModelManifest {
            path: path.to_owned(),
            name: core.name.unwrap_or_else(|| "unnamed".into()),
            scale: core.scale,
            points: core.points,
            sigma: core.sigma,
            grippers: core.grippers,
            encoder,
            step,
        })
    }
}

/// The section describing an ONNX graph: `key`, `key.onnx`, or either under `files`/`onnx`.
fn find_graph<'a>(root: &'a Value, key: &str) -> Option<&'a Value> {
    let file = format!("{key}.onnx");
    let direct = |v: &'a Value| {
        v.get(key)
            .or_else(|| v.get(file.as_str()))
            .filter(|s| s.get("inputs").is_some())
    };
    direct(root).or_else(|| {
        ["files", "onnx", "graphs", "models"]
            .iter()
            .find_map(|k| root.get(*k).and_then(direct))
    })
}

/// A list of `{name, dtype, shape}` or a map `name: {dtype, shape}`.
fn tensors(v: Option<&Value>, at: &str) -> Result<Vec<TensorSpec>, String> {
    let one = |name: String, spec: &Value| -> Result<TensorSpec, String> {
        let dtype = spec
            .get("dtype")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("{at}.{name}: no dtype"))?
            .to_owned();
        let shape = spec
            .get("shape")
            .and_then(Value::as_sequence)
            .ok_or_else(|| format!("{at}.{name}: no shape list"))?
            .iter()
            .map(|d| match d {
                Value::Number(n) => n
                    .as_u64()
                    .map(|n| Dim::Fixed(n as usize))
                    .ok_or_else(|| format!("{at}.{name}: bad dimension {n}")),
                Value::String(s) => Ok(Dim::Symbol(s.clone())),
                other => Err(format!("{at}.{name}: bad dimension {other:?}")),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(TensorSpec { name, dtype, shape })
    };
    match v {
        Some(Value::Sequence(items)) => items
            .iter()
            .map(|item| {
                let name = item
                    .get("name")
                    .and_then(Value::as_str)
                    .ok_or_else(|| format!("{at}: an entry without a name"))?;
                one(name.to_owned(), item)
            })
            .collect(),
        Some(Value::Mapping(map)) => map
            .iter()
            .map(|(k, spec)| one(k.as_str().unwrap_or_default().to_owned(), spec))
            .collect(),
        _ => Err(format!("{at}: missing (a list of name/dtype/shape)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma_schedule_matches_the_reference_values() {
        let s = SigmaSchedule { s: 0.5, min_t: 1e-3 };
        // sqrt((0.25 - 1) / (2 ln 0.5)) at t = 1.
        assert!((s.sigma(1.0) - 0.7355).abs() < 1e-3);
        assert!(s.sigma(1e-3) < 0.033 && s.sigma(1e-3) > 0.031);
        for t in [1e-3, 0.02, 0.5, 1.0] {
            assert!((s.time(s.sigma(t)) - t).abs() < 1e-12, "t = {t}");
        }
    }

    #[test]
    fn manifest_errors_name_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("manifest.yaml");
        std::fs::write(&p, "scale: 2.0\npoints: 1024\nsigma: {s: 0.5}\ngrippers: []\n").unwrap();
        let e = ModelManifest::load(&p).unwrap_err().to_string();
        assert!(e.contains("sigma") && e.contains("min_t"), "{e}");
    }
}
