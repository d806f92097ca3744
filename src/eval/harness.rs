//! One evaluation run: per object, the mesh's judge and the object's cloud made once, then each
//! method sampled and verified on the cloud as the node plans, and a seeded share of its raw
//! pairs and every published pair judged on the mesh.

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::baselines::{self, BaselineParams};
use super::metrics::{diversity, JudgeError, MeshJudge};
use super::physics::TrialParams;
use super::report::{self, ObjectResult};
use super::{object_cloud, CaptureObject, EvalError, EvalParams, EvalReport, Load, Method};
use crate::cell::Extrinsics;
use crate::cloud::index::PointIndex;
use crate::cloud::views::FreeSpace;
use crate::cloud::ObjectCloud;
use crate::config::Config;
use crate::geometry::Pose;
use crate::objects::Mesh;
use crate::plan::{ModelScore, Planner, Published};
use crate::quality::wrench::WrenchTest;
use crate::sampling::analytic::AnalyticCandidates;
use crate::verify::CloudScene;

/// What every object's evaluation shares: the options, the configuration seeded with the run's
/// seed, the planner, the simulated cameras and the load pairs are judged at.
pub(super) struct Harness<'o> {
    opts: &'o EvalParams,
    cfg: Config,
    cameras: Option<Extrinsics>,
    planner: Planner,
    trial: TrialParams,
    report_wrench: WrenchTest,
}

/// One method's planning on one cloud: what it sampled, what verification published, and
/// when each was done.
struct Planned {
    sampled: Sampled,
    published: Published,
    sample_time: f64,
    plan_time: f64,
    why_empty: Option<String>,
}

/// The pairs one run is judged on: a share of the raw pairs (and of diffusion's snapped
/// pairs), and every published pair with its widths.
struct JudgedPairs {
    raw: Vec<[Pose; 2]>,
    snapped: Option<Vec<[Pose; 2]>>,
    published: Vec<[Pose; 2]>,
    widths: Vec<[f64; 2]>,
}

impl<'o> Harness<'o> {
    /// Loads the cameras (for captures) and builds the planner (with the model when a
    /// diffusion method is asked for).
    pub(super) fn new(cfg: &Config, opts: &'o EvalParams) -> Result<Self, EvalError> {
        let mut cfg = cfg.clone();
        cfg.planner.seed = opts.seed;
        let cameras = if opts.capture {
            Some(Extrinsics::load(&cfg.resolve(&cfg.extrinsics))?)
        } else {
            None
        };
        let planner = if opts.methods.iter().any(|m| m.guidance().is_some()) {
            Planner::from_config(cfg.clone(), true)?
        } else {
            Planner::new(cfg.clone(), true)?
        };
        let mass = cfg.verification.object_mass;
        let (trial, report_wrench) = match opts.load {
            Load::Dg16m => (TrialParams::dg16m(), WrenchTest::DG16M),
            Load::Cell => (TrialParams::for_cell(&cfg, mass), planner.wrench),
        };
        Ok(Harness {
            opts,
            cfg,
            cameras,
            planner,
            trial,
            report_wrench,
        })
    }

    /// Every method on one object: the mesh's judge and the object's cloud made once, then
    /// each method planned on the cloud and judged on the mesh.
    pub(super) fn evaluate_object(
        &self,
        family: &str,
        object_seed: u64,
        mesh: &Mesh,
        bar: &indicatif::ProgressBar,
    ) -> Result<Vec<ObjectResult>, EvalError> {
        let judge = MeshJudge::new(mesh, self.trial)
            .map_err(|source| judge_error(family, object_seed, source))?
            .with_approach(self.cfg.planner.approach_distance);
        let (cloud, free_space) = object_cloud(
            mesh,
            &self.cfg,
            self.cameras.as_ref(),
            mix(self.opts.seed, object_seed, 1),
            self.opts.object,
        )?;
        let mut results = Vec::new();
        for &method in &self.opts.methods {
            bar.set_message(format!("{family} #{object_seed} {}", method.name()));
            let planned = self.plan(method, &cloud, free_space.as_ref())?;
            results.push(self.judge_run(family, object_seed, &judge, method, cloud.len(), planned)?);
            bar.inc(1);
        }
        Ok(results)
    }

    /// Samples with `method` and verifies what it sampled, as the node plans.
    fn plan(
        &self,
        method: Method,
        cloud: &ObjectCloud,
        free_space: Option<&FreeSpace>,
    ) -> Result<Planned, EvalError> {
        let planner = &self.planner;
        let started = Instant::now();
        let index = PointIndex::new(&cloud.points);
        // Captures are partial views, planned as the node plans them.
        let scene = planner.scene(cloud, &index, self.opts.capture, free_space);
        let sampled = if cloud.len() < 10 {
            Sampled {
                cands: AnalyticCandidates::default(),
                scores: None,
                raw: Vec::new(),
            }
        } else {
            sample(method, planner, &scene, self.opts.seed)?
        };
        let sample_time = started.elapsed().as_secs_f64();
        let published = planner.publish_scored(&scene, &sampled.cands, sampled.scores.as_deref());
        let plan_time = started.elapsed().as_secs_f64();
        let mut report = crate::plan::PlanReport::empty(planner, cloud);
        report.record(&sampled.cands, published.clone());
        Ok(Planned {
            sampled,
            published,
            sample_time,
            plan_time,
            why_empty: report.why_empty(),
        })
    }

    /// The pairs of one run to judge. At most `--pairs` raw (and snapped) pairs, a seeded random
    /// choice (`purpose` keeps the streams apart).
    fn judged_pairs(&self, object_seed: u64, sampled: Sampled, published: &Published) -> JudgedPairs {
        let Sampled { cands, scores, raw } = sampled;
        let judged_share = |mut poses: Vec<[Pose; 2]>, purpose: u64| {
            let seed = mix(self.opts.seed, object_seed, purpose);
            poses.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
            poses.truncate(self.opts.raw_pairs);
            poses
        };
        let raw = judged_share(raw, 2);
        // Diffusion's snapped pairs: the sampled pairs as its pair tests see them, as the
        // others' raw pairs are (the scored prefix of the candidates; cross pairs follow).
        let snapped = scores.as_ref().map(|s| {
            let mut poses = candidate_poses(&cands);
            poses.truncate(s.len());
            judged_share(poses, 3)
        });
        JudgedPairs {
            raw,
            snapped,
            published: published
                .pairs
                .iter()
                .map(|p| [p.arms[0].tcp, p.arms[1].tcp])
                .collect(),
            widths: published
                .pairs
                .iter()
                .map(|p| [p.arms[0].width, p.arms[1].width])
                .collect(),
        }
    }

    /// One method's result on one object: its planning judged on the mesh.
    fn judge_run(
        &self,
        family: &str,
        object_seed: u64,
        judge: &MeshJudge,
        method: Method,
        cloud_points: usize,
        planned: Planned,
    ) -> Result<ObjectResult, EvalError> {
        let judge_err = |source| judge_error(family, object_seed, source);
        let Planned {
            sampled,
            published,
            sample_time,
            plan_time,
            why_empty,
        } = planned;
        // Diffusion's candidates are the sampled pairs, before any check.
        let candidates = if sampled.scores.is_some() {
            sampled.raw.len()
        } else {
            sampled.cands.pairs.len()
        };
        let single_grasps = [sampled.cands.grasps[0].len(), sampled.cands.grasps[1].len()];
        let pairs = self.judged_pairs(object_seed, sampled, &published);
        let grippers = [&self.planner.grippers[0], &self.planner.grippers[1]];
        let judge_all = |poses: &[[Pose; 2]], widths: Option<&[[f64; 2]]>| {
            poses
                .iter()
                .enumerate()
                .map(|(n, t)| {
                    let w = widths.map(|w| w[n]);
                    judge.judge(grippers, *t, w, &self.report_wrench, &self.planner.wrench)
                })
                .collect::<Result<Vec<_>, _>>()
        };
        Ok(ObjectResult {
            family: family.into(),
            seed: object_seed,
            method,
            cloud_points,
            single_grasps,
            candidates,
            sample_time,
            plan_time,
            raw: judge_all(&pairs.raw, None).map_err(judge_err)?,
            snapped: pairs
                .snapped
                .as_ref()
                .map(|p| judge_all(p, None))
                .transpose()
                .map_err(judge_err)?,
            published: judge_all(&pairs.published, Some(&pairs.widths)).map_err(judge_err)?,
            published_cloud_load: published.pairs.iter().map(|p| 1.0 + p.fc_margin).collect(),
            pairs_refused: published.counts.refused,
            refused_by: published.counts.refused_by,
            why_empty,
            raw_diversity: diversity(&pairs.raw),
            published_diversity: diversity(&pairs.published),
        })
    }

    /// The report over every object's results.
    pub(super) fn report(&self, objects: usize, results: Vec<ObjectResult>) -> EvalReport {
        let opts = self.opts;
        let (table, per_family) = report::tables(&results);
        EvalReport {
            split: opts.split.name().into(),
            cloud: match (opts.capture, opts.object) {
                (false, _) => "complete",
                (true, CaptureObject::Points) => "capture",
                (true, CaptureObject::Surface) => "capture surface",
            }
            .into(),
            seed: opts.seed,
            objects,
            object_mass: self.cfg.verification.object_mass,
            load: opts.load,
            table,
            per_family,
            results,
        }
    }
}

/// What one method's sampler produced: the candidates verification sees, the model's scores
/// for them (diffusion), and the raw output to judge (diffusion: every sampled pair, before any
/// check; the others: the candidate pairs).
struct Sampled {
    cands: AnalyticCandidates,
    scores: Option<Vec<ModelScore>>,
    raw: Vec<[Pose; 2]>,
}

/// Runs one method's sampler on the scene.
fn sample(method: Method, planner: &Planner, scene: &CloudScene, seed: u64) -> Result<Sampled, EvalError> {
    let v = &planner.cfg.verification;
    let a = &planner.cfg.planner.analytic;
    let settings = BaselineParams {
        friction: v.friction,
        collision_margin: v.collision_margin,
        analytic: a,
    };
    let cands = match method {
        Method::Analytic => planner.sample_analytic(scene),
        Method::Random => baselines::random_antipodal(scene, &planner.grippers, &settings, seed),
        Method::Farthest => baselines::farthest_region(scene, &planner.grippers, &settings, seed),
        Method::Diffusion | Method::DiffusionNoFc | Method::DiffusionNoCollision => {
            let guidance = method.guidance().expect("a diffusion method");
            let sample = planner.sample_diffusion(scene.cloud, guidance, seed)?;
            let raw = sample.pairs.iter().map(|p| p.tcps).collect();
            let (cands, scores) = planner.diffusion_candidates(scene, &sample);
            return Ok(Sampled { cands, scores, raw });
        }
    };
    let raw = candidate_poses(&cands);
    Ok(Sampled {
        cands,
        scores: None,
        raw,
    })
}

/// The two TCPs of every candidate pair.
fn candidate_poses(cands: &AnalyticCandidates) -> Vec<[Pose; 2]> {
    cands
        .pairs
        .iter()
        .map(|&(i, j)| [cands.grasps[0][i].tcp, cands.grasps[1][j].tcp])
        .collect()
}

/// Mixes the run seed with an object's seed and a purpose, so streams never coincide.
fn mix(seed: u64, object: u64, purpose: u64) -> u64 {
    let mut z = seed ^ object.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ purpose.rotate_left(29);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z ^ (z >> 27)
}

/// A judge error on one object.
fn judge_error(family: &str, seed: u64, source: JudgeError) -> EvalError {
    EvalError::Judge {
        family: family.into(),
        seed,
        source,
    }
}

/// The harness's progress bar over `len` runs (one per object and method), hidden unless
/// `progress`.
pub(super) fn progress_bar(progress: bool, len: u64) -> indicatif::ProgressBar {
    let bar = if progress {
        indicatif::ProgressBar::new(len)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .expect("a valid progress template")
            .progress_chars("=> "),
    );
    bar
}
