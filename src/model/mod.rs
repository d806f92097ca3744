//! The learned model through ONNX Runtime: finding the runtime library, loading a model folder
//! (docs/model-contract.md), checking it against its manifest, and running the encoder and the
//! sampler step.
//!
//! ONNX Runtime is loaded at run time (ort's `load-dynamic`): the library comes from the
//! onnxruntime wheel on PyPI, so nothing is downloaded when building.

pub mod manifest;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::TensorRef;

pub use manifest::{ModelManifest, SigmaSchedule, TensorSpec};

/// The ONNX Runtime version the shipped models and ort (API 31) are tested with.
pub const ORT_VERSION: &str = "1.32.0";

/// What went wrong finding the runtime or loading a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// No ONNX Runtime library where it is looked for: `ORT_DYLIB_PATH`, the onnxruntime wheel
    /// in a virtual environment, the `python3` on PATH.
    #[error(
        "ONNX Runtime library not found ({tried}). Install it with `make venv` (the onnxruntime=={ORT_VERSION} wheel \
         into .venv), or `pip install onnxruntime=={ORT_VERSION}`, or set ORT_DYLIB_PATH to libonnxruntime.so"
    )]
    RuntimeNotFound {
        /// The places looked in, comma-separated.
        tried: String,
    },
    /// `ORT_DYLIB_PATH` names a file that does not exist.
    #[error("ORT_DYLIB_PATH={0} does not exist: point it at libonnxruntime.so, or unset it and `make venv` or `pip install onnxruntime=={ORT_VERSION}`")]
    DylibPathMissing(PathBuf),
    /// The runtime library was found but did not load.
    #[error("loading ONNX Runtime from {path}: {message}")]
    RuntimeLoad {
        /// The library.
        path: PathBuf,
        /// ort's error.
        message: String,
    },
    /// `manifest.yaml` does not read, or lacks or misstates what the sampler needs.
    #[error("{path}: {message}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// The key and what is wrong with it.
        message: String,
    },
    /// A graph's inputs or outputs are not the ones the manifest and docs/model-contract.md
    /// declare.
    #[error("{file}: {message}")]
    Contract {
        /// The ONNX file, or `manifest.yaml` when its declarations do not fit the sampler.
        file: PathBuf,
        /// What differs.
        message: String,
    },
    /// ONNX Runtime could not open a graph.
    #[error("{file}: {message}")]
    Session {
        /// The ONNX file.
        file: PathBuf,
        /// ort's error.
        message: String,
    },
    /// A graph failed to run, or returned outputs of the wrong size.
    #[error("running {file}: {message}")]
    Run {
        /// The ONNX file.
        file: PathBuf,
        /// ort's error, or the output and its size.
        message: String,
    },
}

/// Where the runtime library is looked for, in order: `ORT_DYLIB_PATH`; the onnxruntime wheel in
/// `$VIRTUAL_ENV`, `./.venv` and the source tree's `.venv`; the `python3` on PATH.
fn find_runtime() -> Result<PathBuf, ModelError> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.exists() {
            Ok(p)
        } else {
            Err(ModelError::DylibPathMissing(p))
        };
    }
    let mut venvs: Vec<PathBuf> = Vec::new();
    if let Some(v) = std::env::var_os("VIRTUAL_ENV") {
        venvs.push(v.into());
    }
    venvs.push(PathBuf::from(".venv"));
    venvs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv"));
    let mut tried = Vec::new();
    for venv in &venvs {
        let lib = venv.join("lib");
        tried.push(format!(
            "{}/lib/python3*/site-packages/onnxruntime",
            venv.display()
        ));
        let Ok(entries) = std::fs::read_dir(&lib) else {
            continue;
        };
        for e in entries.flatten() {
            let capi = e.path().join("site-packages/onnxruntime/capi");
            if let Some(found) = runtime_in(&capi) {
                return Ok(found);
            }
        }
    }
    tried.push("python3 -c 'import onnxruntime'".into());
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import onnxruntime, os; print(os.path.dirname(onnxruntime.__file__))",
        ])
        .output();
    if let Ok(out) = out {
        if out.status.success() {
            let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("capi");
            if let Some(found) = runtime_in(&dir) {
                return Ok(found);
            }
        }
    }
    Err(ModelError::RuntimeNotFound {
        tried: tried.join(", "),
    })
}

/// `libonnxruntime.so.<version>` in a wheel's capi folder.
fn runtime_in(capi: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(capi)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so"))
        })
        .collect();
    found.sort();
    found.pop()
}

/// Loads ONNX Runtime once per process and returns its environment; later calls return the
/// first outcome (the library cannot be swapped once loaded).
fn runtime() -> Result<&'static ort::environment::Environment, ModelError> {
    static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();
    let outcome = ENV.get_or_init(|| {
        let path = find_runtime().map_err(|e| e.to_string())?;
        let loaded = ort::init_from(&path).map_err(|e| e.to_string());
        match loaded.and_then(|b| b.with_name("dagdiff").build().map_err(|e| e.to_string())) {
            Ok(env) => {
                tracing::debug!(path = %path.display(), "ONNX Runtime loaded");
                Ok(env)
            }
            Err(message) => Err(ModelError::RuntimeLoad { path, message }.to_string()),
        }
    });
    outcome.as_ref().map_err(|message| ModelError::RuntimeLoad {
        path: PathBuf::from("onnxruntime"),
        message: message.clone(),
    })
}

/// The tri-plane features of one cloud: the encoder's output, the step's first input.
#[derive(Debug, Clone)]
pub struct Planes {
    /// The tensor's shape as the encoder returned it, outermost first.
    pub shape: Vec<usize>,
    /// The tensor's values, row-major.
    pub data: Vec<f32>,
}

/// What one sampler step returns for a batch of B pairs.
#[derive(Debug, Clone, Default)]
pub struct StepOutput {
    /// (B,) energies: lower is more like the training pairs.
    pub energy: Vec<f32>,
    /// (B,) force-closure logits.
    pub fc_logit: Vec<f32>,
    /// (B, 2) per-gripper collision logits.
    pub collision_logit: Vec<[f32; 2]>,
    /// (B, 12) gradients in the chart (left perturbation, translations per model unit).
    pub grad_energy: Vec<[f32; 12]>,
    /// (B, 12) gradients of the log force-closure probability, in the same chart.
    pub grad_log_fc: Vec<[f32; 12]>,
    /// (B, 12) gradients of the log probability that neither gripper collides, in the same
    /// chart.
    pub grad_log_free: Vec<[f32; 12]>,
}

/// A loaded model: manifest, encoder and step sessions.
pub struct GraspModel {
    /// The model folder it was loaded from.
    pub dir: PathBuf,
    /// The folder's manifest, checked against both sessions.
    pub manifest: ModelManifest,
    encoder: Session,
    encoder_file: PathBuf,
    /// One step session per sampler thread (a session runs one call at a time).
    steppers: Vec<Stepper>,
}

/// A session of the step graph: one sampler step for a batch of pairs.
pub struct Stepper {
    session: Session,
    file: PathBuf,
    inputs: [String; 3],
}

impl GraspModel {
    /// Loads `dir` (manifest.yaml, encoder.onnx, step.onnx) with `threads` intra-op threads per
    /// session and `steppers` step sessions (at least one), and checks the sessions' inputs and
    /// outputs against the manifest.
    pub fn load(dir: &Path, threads: usize, steppers: usize) -> Result<GraspModel, ModelError> {
        let manifest = ModelManifest::load(&dir.join("manifest.yaml"))?;
        let env = runtime()?;
        let open = |file: &Path| -> Result<Session, ModelError> {
            let err = |e: ort::Error| ModelError::Session {
                file: file.to_owned(),
                message: e.to_string(),
            };
            let mut builder = Session::builder(env).map_err(err)?;
            builder = builder
                .with_intra_threads(threads.max(1))
                .map_err(|e| err(e.into()))?
                .with_inter_threads(1)
                .map_err(|e| err(e.into()))?;
            builder.commit_from_file(file).map_err(err)
        };
        let encoder_file = dir.join("encoder.onnx");
        let step_file = dir.join("step.onnx");
        let encoder = open(&encoder_file)?;
        check_io(&encoder, &encoder_file, &manifest.encoder)?;
        let names = &manifest.step.inputs;
        if names.len() != 3 {
            return Err(ModelError::Contract {
                file: dir.join("manifest.yaml"),
                message: format!("step: {} inputs, expected planes, pairs and sigma", names.len()),
            });
        }
        let steppers = (0..steppers.max(1))
            .map(|_| {
                let session = open(&step_file)?;
                check_io(&session, &step_file, &manifest.step)?;
                Ok(Stepper {
                    session,
                    file: step_file.clone(),
                    inputs: std::array::from_fn(|k| names[k].name.clone()),
                })
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        Ok(GraspModel {
            dir: dir.to_owned(),
            manifest,
            encoder,
            encoder_file,
            steppers,
        })
    }

    /// The step sessions, one per sampler thread.
    pub fn steppers(&mut self) -> &mut [Stepper] {
        &mut self.steppers
    }

    /// Runs the encoder on `points` (model units, exactly `manifest.points` of them).
    pub fn encode(&mut self, points: &[[f32; 3]]) -> Result<Planes, ModelError> {
        let file = self.encoder_file.clone();
        let run_err = |message: String| ModelError::Run {
            file: file.clone(),
            message,
        };
        let flat: Vec<f32> = points.iter().flatten().copied().collect();
        let input = TensorRef::from_array_view(([1usize, points.len(), 3], &flat[..]))
            .map_err(|e| run_err(e.to_string()))?;
        let name = self.manifest.encoder.inputs[0].name.clone();
        let out_name = self.manifest.encoder.outputs[0].name.clone();
        let outputs = self
            .encoder
            .run(ort::inputs![name => input])
            .map_err(|e| run_err(e.to_string()))?;
        let (shape, data) = outputs[out_name.as_str()]
            .try_extract_tensor::<f32>()
            .map_err(|e| run_err(e.to_string()))?;
        Ok(Planes {
            shape: shape.iter().map(|&d| d as usize).collect(),
            data: data.to_vec(),
        })
    }
}

impl Stepper {
    /// One sampler step on `pairs` (chart, model units) at noise levels `sigma`.
    pub fn step(
        &mut self,
        planes: &Planes,
        pairs: &[[f32; 12]],
        sigma: &[f32],
    ) -> Result<StepOutput, ModelError> {
        let file = self.file.clone();
        let run_err = |message: String| ModelError::Run {
            file: file.clone(),
            message,
        };
        let b = pairs.len();
        let mut flat: Vec<f32> = pairs.iter().flatten().copied().collect();
        // The exported Exp divides by the rotation angle: an exactly zero rotation vector turns
        // into NaN inside the graph. A 1e-6 rad turn instead changes nothing measurable.
        for w in flat.chunks_exact_mut(3).skip(1).step_by(2) {
            if w.iter().map(|v| v * v).sum::<f32>() < 1e-12 {
                w.copy_from_slice(&[1e-6, 0.0, 0.0]);
            }
        }
        let planes_in = TensorRef::from_array_view((planes.shape.clone(), &planes.data[..]))
            .map_err(|e| run_err(e.to_string()))?;
        let pairs_in =
            TensorRef::from_array_view(([b, 12usize], &flat[..])).map_err(|e| run_err(e.to_string()))?;
        let sigma_in = TensorRef::from_array_view(([b], sigma)).map_err(|e| run_err(e.to_string()))?;
        let names = &self.inputs;
        let outputs = self
            .session
            .run(ort::inputs![
                names[0].as_str() => planes_in,
                names[1].as_str() => pairs_in,
                names[2].as_str() => sigma_in,
            ])
            .map_err(|e| run_err(e.to_string()))?;
        let get = |name: &str, per: usize| -> Result<Vec<f32>, ModelError> {
            let (_, data) = outputs[name]
                .try_extract_tensor::<f32>()
                .map_err(|e| run_err(format!("{name}: {e}")))?;
            if data.len() != b * per {
                return Err(run_err(format!(
                    "{name}: {} values for batch {b} x {per}",
                    data.len()
                )));
            }
            Ok(data.to_vec())
        };
        let rows12 = |v: Vec<f32>| v.chunks_exact(12).map(|c| c.try_into().expect("12")).collect();
        Ok(StepOutput {
            energy: get("energy", 1)?,
            fc_logit: get("fc_logit", 1)?,
            collision_logit: get("collision_logit", 2)?
                .chunks_exact(2)
                .map(|c| [c[0], c[1]])
                .collect(),
            grad_energy: rows12(get("grad_energy", 12)?),
            grad_log_fc: rows12(get("grad_log_fc", 12)?),
            grad_log_free: rows12(get("grad_log_free", 12)?),
        })
    }
}

/// The session's input and output names must be the manifest's, in the manifest's order for
/// inputs, with matching element types and ranks.
fn check_io(session: &Session, file: &Path, spec: &manifest::GraphSpec) -> Result<(), ModelError> {
    let err = |message: String| ModelError::Contract {
        file: file.to_owned(),
        message,
    };
    let inputs: Vec<&str> = session.inputs().iter().map(|o| o.name()).collect();
    let wanted: Vec<&str> = spec.inputs.iter().map(|t| t.name.as_str()).collect();
    if inputs != wanted {
        return Err(err(format!(
            "inputs are {inputs:?}, the manifest says {wanted:?}"
        )));
    }
    for t in spec.inputs.iter().chain(&spec.outputs) {
        let outlet = session
            .inputs()
            .iter()
            .chain(session.outputs())
            .find(|o| o.name() == t.name)
            .ok_or_else(|| err(format!("no tensor named {:?}", t.name)))?;
        let dtype = outlet.dtype();
        let rank = dtype.tensor_shape().map(|s| s.len());
        if rank != Some(t.shape.len()) {
            return Err(err(format!(
                "{}: rank {:?}, the manifest says {} ({:?})",
                t.name,
                rank,
                t.shape.len(),
                t.shape
            )));
        }
        let ty = dtype.tensor_type().map(|ty| format!("{ty:?}").to_lowercase());
        if ty.as_deref() != Some(t.dtype.as_str())
            && !(t.dtype == "float32" && ty.as_deref() == Some("float32"))
        {
            return Err(err(format!(
                "{}: type {:?}, the manifest says {}",
                t.name, ty, t.dtype
            )));
        }
    }
    Ok(())
}
