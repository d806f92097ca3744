//! The guided diffusion sampler (the paper's Eq. 3 and 5): B grasp pairs from random poses,
//! annealed Langevin dynamics on the learned energy, pulled toward force closure by the
//! classifier's gradient and, in the last steps, pushed out of collision.
//!
//! Everything runs in model units (docs/model-contract.md): the cloud centred on its centroid
//! and scaled by the manifest's factor; the pairs come back in the cloud's frame, metres.
//! Updates are left perturbations in the (t, log R) chart, as the model's gradients are.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::seq::index::sample as sample_indices;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::cloud::ObjectCloud;

use crate::geometry::{so3_exp, so3_log, Pose};
use crate::model::{GraspModel, ModelError, ModelManifest, Planes, SigmaSchedule, StepOutput, Stepper};

/// The guided diffusion sampler (`sampling::diffusion`). The defaults were chosen from the T
/// sweeps in docs/design.md; the paper's values are in the comments of config/dagdiff.yaml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffusionParams {
    /// Model folder (manifest.yaml, encoder.onnx, step.onnx), relative to the configuration's
    /// folder; `null` (the default) plans with the analytic sampler. A named folder that does not
    /// exist stops start-up.
    pub model: Option<PathBuf>,
    /// ONNX Runtime intra-op threads per session.
    pub threads: usize,
    /// Threads the batch is split across, each stepping its share through its own step
    /// session; 0: one per core. The samples do not depend on it, but for float rounding.
    pub sampler_threads: usize,
    /// Pairs sampled per plan (B).
    pub batch: usize,
    /// Annealed Langevin steps from the largest noise level to the smallest (T).
    pub steps: usize,
    /// The last this many steps add the collision head's guidance (t_c).
    pub collision_steps: usize,
    /// How the annealed steps space the noise levels.
    pub schedule: NoiseSchedule,
    /// Noise-free steps at the smallest noise level after annealing.
    pub fit_steps: usize,
    /// Langevin step as a fraction of sigma^2 (the step moves by step_size/2 * sigma^2 * score).
    pub step_size: f64,
    /// Scale of the injected noise (1 = exact Langevin; less concentrates on the modes).
    pub noise_scale: f64,
    /// Weight of the force-closure head's gradient (times phase^2: strong early, none late).
    pub fc_scale: f64,
    /// Weight of the collision head's gradient in the last collision_steps.
    pub collision_scale: f64,
    /// Initial grasp positions: normal around the cloud's centroid with this deviation, m.
    pub init_translation_std: f64,
    /// When no sampled pair passes verification, plan again with the analytic sampler (the
    /// evaluation's diffusion rows never fall back).
    pub fallback_analytic: bool,
    /// A sampled grasp that fails the single-grasp checks moves to the nearest antipodal grasp
    /// that passes them (`sampling::analytic::snap_to_grasp`), keeping its approach as far as it
    /// can; the pair tests then run as for any other pair.
    pub snap: bool,
    /// Farthest a sampled TCP may be from the cloud and still be snapped, m.
    pub snap_radius: f64,
    /// Cloud points nearest a sampled TCP tried as the snapped grasp's first contact.
    pub snap_points: usize,
    /// Approaches tried per snapped contact: the sample's own, then turned 45 degrees either
    /// way about the closing axis, 90, ...
    pub snap_rolls: usize,
    /// Besides the sampled pairs, test this many pairs made across samples (one sample's grasp
    /// for the first arm with another's for the second), those whose two grasps straddle the
    /// centre of gravity most squarely first. 0: the sampled pairs only.
    pub cross_pairs: usize,
}

impl Default for DiffusionParams {
    fn default() -> Self {
        DiffusionParams {
            model: None,
            threads: 1,
            sampler_threads: 0,
            batch: 64,
            steps: 15,
            collision_steps: 10,
            schedule: NoiseSchedule::Geometric,
            fit_steps: 0,
            step_size: 0.5,
            noise_scale: 0.5,
            fc_scale: 1.0,
            collision_scale: 1.0,
            init_translation_std: 0.25,
            fallback_analytic: true,
            snap: true,
            snap_radius: 0.06,
            snap_points: 8,
            snap_rolls: 8,
            cross_pairs: 128,
        }
    }
}

/// How the sampler's annealed steps walk down the noise levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSchedule {
    /// Diffusion time evenly from 1 down to 1/T (the paper's code): sigma ~ sqrt(t), so most
    /// steps sit at large noise and the last annealed step is still at sigma(1/T).
    LinearTime,
    /// Noise levels evenly in log sigma from sigma(1) down to the model's smallest (annealed
    /// Langevin as in NCSN): as many steps per halving of the noise at the end as at the start.
    Geometric,
}

/// Which guidance terms run: both in the method, one off for the paper's Table II ablations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Guidance {
    /// The force-closure head's gradient steers the samples.
    pub force_closure: bool,
    /// The collision head's gradient steers the samples.
    pub collision: bool,
}

impl Guidance {
    /// The method: both heads guide.
    pub const FULL: Guidance = Guidance {
        force_closure: true,
        collision: true,
    };
}

/// Largest translation (model units) and rotation (rad) of one gripper in one step. A Langevin
/// step far beyond the noise level means the gradient left the region the model was trained on;
/// capping it keeps one bad gradient from throwing a grasp across the workspace.
const MAX_STEP_TRANSLATION: f64 = 0.25;
const MAX_STEP_ROTATION: f64 = 0.5;

/// One sampled pair with the model's view of it.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledPair {
    /// First gripper's TCP, second's, in the cloud's frame.
    pub tcps: [Pose; 2],
    /// Energy at the smallest noise level (lower is better).
    pub energy: f64,
    /// Force-closure head, sigmoid of its logit.
    pub fc_probability: f64,
    /// Collision head, the larger of the two grippers' probabilities.
    pub collision_probability: f64,
}

/// The sampler's output and where its time went.
#[derive(Debug, Clone, Default)]
pub struct DiffusionSample {
    /// The pairs after the last step, in batch order.
    pub pairs: Vec<SampledPair>,
    /// Seconds in the encoder; this and the two below, with the batch split across threads,
    /// are the slowest thread's.
    pub encoder_time: f64,
    /// Seconds in the step calls (ONNX).
    pub step_time: f64,
    /// Seconds in the Langevin updates between step calls.
    pub update_time: f64,
    /// Step calls made (by each thread).
    pub steps: usize,
}

/// One gripper's state in model units.
#[derive(Debug, Clone, Copy)]
struct GripperState {
    t: Vector3<f64>,
    r: UnitQuaternion<f64>,
}

impl GripperState {
    fn chart(&self) -> [f32; 6] {
        let w = so3_log(&self.r);
        [self.t.x, self.t.y, self.t.z, w.x, w.y, w.z].map(|v| v as f32)
    }

    /// Left perturbation by `d` = (dt, dw), each capped.
    fn perturb(&mut self, d: &[f64]) {
        let cap = |v: Vector3<f64>, max: f64| {
            let n = v.norm();
            if n > max {
                v * (max / n)
            } else {
                v
            }
        };
        self.t += cap(Vector3::new(d[0], d[1], d[2]), MAX_STEP_TRANSLATION);
        self.r = so3_exp(&cap(Vector3::new(d[3], d[4], d[5]), MAX_STEP_ROTATION)) * self.r;
    }
}

/// The `n` model-input points: a seeded random subset of the cloud (the training clouds are
/// uniform surface samples, so no spatial thinning), repeated when the cloud has fewer, centred
/// and scaled into model units.
pub fn model_points(cloud: &ObjectCloud, n: usize, scale: f64, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    let c = cloud.centroid();
    let picked: Vec<usize> = if cloud.len() >= n {
        sample_indices(rng, cloud.len(), n).into_vec()
    } else {
        (0..n)
            .map(|i| {
                if i < cloud.len() {
                    i
                } else {
                    rng.random_range(0..cloud.len())
                }
            })
            .collect()
    };
    picked
        .into_iter()
        .map(|i| {
            let p = (cloud.points[i] - c) * scale;
            [p.x as f32, p.y as f32, p.z as f32]
        })
        .collect()
}

/// A rotation drawn uniformly over SO(3): a normalised 4-D Gaussian.
fn uniform_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    loop {
        let q = nalgebra::Quaternion::new(
            rng.sample::<f64, _>(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        if q.norm() > 1e-6 {
            return UnitQuaternion::from_quaternion(q);
        }
    }
}

/// One pair on its walk: its two grippers and the random stream its start and noise come from.
struct Walker {
    pair: [GripperState; 2],
    rng: ChaCha8Rng,
}

/// Samples `cfg.batch` pairs on `cloud` (which must have at least one point).
///
/// The batch is split across the model's step sessions, each walked on its own thread. Every
/// pair draws its start and its noise from its own stream of `seed`, so how the batch is split
/// changes the time and, through the model kernels' float rounding, little else (nanometres).
pub fn sample(
    model: &mut GraspModel,
    cloud: &ObjectCloud,
    cfg: &DiffusionParams,
    guidance: Guidance,
    seed: u64,
) -> Result<DiffusionSample, ModelError> {
    let mut out = DiffusionSample::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = model.manifest.clone();
    let scale = m.scale;
    let centre = cloud.centroid();

    let started = Instant::now();
    let points = model_points(cloud, m.points, scale, &mut rng);
    let planes = model.encode(&points)?;
    out.encoder_time = started.elapsed().as_secs_f64();

    let b = cfg.batch;
    let init_std = cfg.init_translation_std * scale;
    let mut walkers: Vec<Walker> = (0..b)
        .map(|k| {
            // Stream 0 picked the model's input points.
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(k as u64 + 1);
            let pair = [0, 1].map(|_| GripperState {
                t: Vector3::from_fn(|_, _| init_std * rng.sample::<f64, _>(StandardNormal)),
                r: uniform_rotation(&mut rng),
            });
            Walker { pair, rng }
        })
        .collect();

    let steppers = model.steppers();
    let share = b.div_ceil(steppers.len()).max(1);
    let walk =
        |stepper: &mut Stepper, walkers: &mut [Walker]| anneal(stepper, &planes, walkers, cfg, &m, guidance);
    let lanes: Vec<Result<Lane, ModelError>> = if steppers.len() == 1 || b <= share {
        vec![walk(&mut steppers[0], &mut walkers)]
    } else {
        std::thread::scope(|scope| {
            let handles: Vec<_> = steppers
                .iter_mut()
                .zip(walkers.chunks_mut(share))
                .map(|(stepper, walkers)| scope.spawn(move || walk(stepper, walkers)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("sampler thread panicked"))
                .collect()
        })
    };
    let mut last = Vec::with_capacity(b);
    for lane in lanes {
        let lane = lane?;
        // The lanes run side by side: the sampler takes as long as the slowest.
        out.step_time = out.step_time.max(lane.step_time);
        out.update_time = out.update_time.max(lane.update_time);
        out.steps = lane.steps;
        last.extend(lane.verdicts);
    }

    let sigmoid = |x: f32| 1.0 / (1.0 + (-x as f64).exp());
    out.pairs = walkers
        .iter()
        .zip(last)
        .map(|(walker, (energy, fc_logit, collision_logit))| {
            let to_world =
                |g: &GripperState| Pose::from_parts(Translation3::from(centre.coords + g.t / scale), g.r);
            SampledPair {
                tcps: walker.pair.each_ref().map(to_world),
                energy: energy as f64,
                fc_probability: sigmoid(fc_logit),
                collision_probability: sigmoid(collision_logit[0]).max(sigmoid(collision_logit[1])),
            }
        })
        .collect();
    Ok(out)
}

/// What one thread's share of the batch did: the model's verdict on each pair where it ended
/// (energy, force-closure logit, collision logits) and where its time went.
struct Lane {
    verdicts: Vec<(f32, f32, [f32; 2])>,
    step_time: f64,
    update_time: f64,
    steps: usize,
}

/// Walks `walkers` down the noise levels (annealed Langevin, then the fit steps) and asks the
/// model about where they ended, at the smallest noise level.
fn anneal(
    stepper: &mut Stepper,
    planes: &Planes,
    walkers: &mut [Walker],
    cfg: &DiffusionParams,
    m: &ModelManifest,
    guidance: Guidance,
) -> Result<Lane, ModelError> {
    let mut lane = Lane {
        verdicts: Vec::new(),
        step_time: 0.0,
        update_time: 0.0,
        steps: 0,
    };
    let sigma_min = m.sigma.sigma(m.sigma.min_t);
    let t_steps = cfg.steps;
    let total = t_steps + cfg.fit_steps;
    for i in 0..total {
        let annealing = i < t_steps;
        // The annealed steps walk down the noise levels by `cfg.schedule`; the fit steps then
        // stay at the smallest level. `phase` is the diffusion time of the step's level.
        let (phase, sigma) = if annealing {
            annealed_level(&m.sigma, cfg.schedule, i, t_steps)
        } else {
            (m.sigma.min_t, sigma_min)
        };
        let collide = guidance.collision && (i + cfg.collision_steps >= t_steps);
        let step = run_step(stepper, planes, walkers, sigma, &mut lane)?;
        let update = Instant::now();
        let alpha = cfg.step_size * sigma * sigma;
        let noise = if annealing {
            cfg.noise_scale * alpha.sqrt()
        } else {
            0.0
        };
        let w_fc = if guidance.force_closure {
            cfg.fc_scale * if annealing { phase * phase } else { 0.0 }
        } else {
            0.0
        };
        let w_free = if collide { cfg.collision_scale } else { 0.0 };
        for (k, walker) in walkers.iter_mut().enumerate() {
            let mut d = [0.0f64; 12];
            for (j, dj) in d.iter_mut().enumerate() {
                // -grad E is the score of the noised pair distribution (the model's convention).
                let score = -(step.grad_energy[k][j] as f64)
                    + w_fc * step.grad_log_fc[k][j] as f64
                    + w_free * step.grad_log_free[k][j] as f64;
                *dj = 0.5 * alpha * score + noise * walker.rng.sample::<f64, _>(StandardNormal);
            }
            walker.pair[0].perturb(&d[..6]);
            walker.pair[1].perturb(&d[6..]);
        }
        lane.update_time += update.elapsed().as_secs_f64();
    }
    let last = run_step(stepper, planes, walkers, sigma_min, &mut lane)?;
    lane.verdicts = (0..walkers.len())
        .map(|k| (last.energy[k], last.fc_logit[k], last.collision_logit[k]))
        .collect();
    Ok(lane)
}

/// Diffusion time and noise level of annealed step `i` of `steps`.
fn annealed_level(levels: &SigmaSchedule, schedule: NoiseSchedule, i: usize, steps: usize) -> (f64, f64) {
    match schedule {
        NoiseSchedule::LinearTime => {
            let t = ((steps - i) as f64 / steps as f64).max(levels.min_t);
            (t, levels.sigma(t))
        }
        NoiseSchedule::Geometric => {
            let (high, low) = (levels.sigma(1.0), levels.sigma(levels.min_t));
            let x = if steps > 1 {
                i as f64 / (steps - 1) as f64
            } else {
                0.0
            };
            let sigma = high * (low / high).powf(x);
            (levels.time(sigma).clamp(levels.min_t, 1.0), sigma)
        }
    }
}

fn run_step(
    stepper: &mut Stepper,
    planes: &Planes,
    walkers: &[Walker],
    sigma: f64,
    lane: &mut Lane,
) -> Result<StepOutput, ModelError> {
    let started = Instant::now();
    let pairs: Vec<[f32; 12]> = walkers
        .iter()
        .map(|Walker { pair: [a, b], .. }| {
            let mut v = [0.0f32; 12];
            v[..6].copy_from_slice(&a.chart());
            v[6..].copy_from_slice(&b.chart());
            v
        })
        .collect();
    let sigmas = vec![sigma as f32; walkers.len()];
    let step = stepper.step(planes, &pairs, &sigmas)?;
    lane.step_time += started.elapsed().as_secs_f64();
    lane.steps += 1;
    Ok(step)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn left_perturbation_is_capped_and_moves_rotation_on_the_left() {
        let mut g = GripperState {
            t: Vector3::zeros(),
            r: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3),
        };
        g.perturb(&[10.0, 0.0, 0.0, 0.0, 0.0, 0.1]);
        assert!((g.t.x - MAX_STEP_TRANSLATION).abs() < 1e-12);
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert!(g.r.angle_to(&expected) < 1e-12);
    }

    #[test]
    fn schedules_run_from_the_largest_noise_level_down() {
        let levels = SigmaSchedule { s: 0.5, min_t: 1e-3 };
        for schedule in [NoiseSchedule::LinearTime, NoiseSchedule::Geometric] {
            let walk: Vec<(f64, f64)> = (0..50)
                .map(|i| annealed_level(&levels, schedule, i, 50))
                .collect();
            assert!((walk[0].1 - levels.sigma(1.0)).abs() < 1e-12);
            assert!(walk.windows(2).all(|w| w[1].1 < w[0].1 && w[1].0 < w[0].0));
            for (t, sigma) in &walk {
                assert!((levels.sigma(*t) - sigma).abs() < 1e-9);
            }
        }
        // Linear time ends at t = 1/T; the geometric walk ends at the model's smallest level
        // and halves the noise in equal numbers of steps.
        let last = |schedule| annealed_level(&levels, schedule, 49, 50).1;
        assert!((last(NoiseSchedule::LinearTime) - levels.sigma(0.02)).abs() < 1e-12);
        assert!((last(NoiseSchedule::Geometric) - levels.sigma(1e-3)).abs() < 1e-12);
        let ratio = |i: usize| {
            annealed_level(&levels, NoiseSchedule::Geometric, i + 1, 50).1
                / annealed_level(&levels, NoiseSchedule::Geometric, i, 50).1
        };
        assert!((ratio(0) - ratio(47)).abs() < 1e-12);
    }

    #[test]
    fn model_points_are_centred_scaled_and_exactly_n() {
        let cloud = ObjectCloud {
            frame_id: "world".into(),
            points: (0..10).map(|i| Point3::new(i as f64, 1.0, 2.0)).collect(),
            normals: vec![Vector3::z(); 10],
            surface_centroid: None,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let p = model_points(&cloud, 25, 2.0, &mut rng);
        assert_eq!(p.len(), 25);
        assert!(p.iter().all(|q| q[1] == 0.0 && q[2] == 0.0 && q[0].abs() <= 9.0));
        let few = model_points(&cloud, 4, 2.0, &mut rng);
        assert_eq!(few.len(), 4);
    }

    #[test]
    fn uniform_rotations_cover_the_sphere() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mean = (0..2000)
            .map(|_| uniform_rotation(&mut rng) * Vector3::z())
            .fold(Vector3::zeros(), |a, v| a + v)
            / 2000.0;
        assert!(mean.norm() < 0.06, "{mean:?}");
    }
}
