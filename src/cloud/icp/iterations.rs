//! The ICP iterations: correspondences, the weighted point-to-plane Gauss-Newton step with its
//! prior, and the convergence test.

use nalgebra::{Matrix6, Point3, Translation3, Vector3, Vector6};

use super::gates::{constraint_share, matches_at, Matches};
use super::normals::Target;
use super::{IcpParams, RobustKernel};
use super::{IcpRejection, IcpResult, IcpTarget};
use crate::geometry::{so3_exp, Pose};

/// The point-to-plane normal equations of one iteration: `h`, `g`, the summed weight and the
/// number of matches.
#[derive(Clone, Copy)]
struct NormalEquations {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    weight: f64,
    matched: usize,
}

impl NormalEquations {
    fn zero() -> Self {
        NormalEquations {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            weight: 0.0,
            matched: 0,
        }
    }

    fn add(self, other: Self) -> Self {
        NormalEquations {
            h: self.h + other.h,
            g: self.g + other.g,
            weight: self.weight + other.weight,
            matched: self.matched + other.matched,
        }
    }
}

/// Runs `work` over `0..n` in up to two contiguous halves on scoped threads (this is the
/// machine's core count; more threads only add start-up cost at these sizes) and sums.
fn split_sum(n: usize, work: impl Fn(std::ops::Range<usize>) -> NormalEquations + Sync) -> NormalEquations {
    if n < 512 {
        return work(0..n);
    }
    let half = n / 2;
    std::thread::scope(|scope| {
        let work = &work;
        let first = scope.spawn(move || work(0..half));
        let second = work(half..n);
        first.join().expect("ICP matching thread").add(second)
    })
}

pub(super) fn kernel_weight(kernel: RobustKernel, residual: f64, width: f64) -> f64 {
    let r = residual.abs();
    match kernel {
        RobustKernel::Tukey => {
            if r >= width {
                0.0
            } else {
                let u = 1.0 - (r / width).powi(2);
                u * u
            }
        }
        RobustKernel::Huber => {
            if r <= width {
                1.0
            } else {
                width / r
            }
        }
    }
}

/// In the final stage the weakest direction's constraint (the gate's measure) is checked every
/// this many iterations.
const DEGENERATE_CHECK_EVERY: usize = 5;
/// Below this fraction of `min_constraint` the iterations stop and the gates decide. Geometry
/// that constrains a direction this little (edge faces seen only edge-on, a slab's top alone)
/// ends under the gate wherever the fit goes, and its remaining iterations, up to all of
/// `max_iterations`, buy nothing. No correction is ever applied because of the stop: it leaves
/// the fit unconverged, and the gates refuse an unconverged fit.
const DEGENERATE_STOP: f64 = 0.5;

/// The ICP iterations on `source` (already at the initial guess), then the gates on the whole
/// correction (`correction * initial`, evaluated on `original`).
pub(super) fn refine(
    source: &[Point3<f64>],
    source_normals: Option<&[Vector3<f64>]>,
    target: &IcpTarget<'_>,
    cfg: &IcpParams,
    original: (&[Point3<f64>], Option<&[Vector3<f64>]>),
    initial: &Pose,
) -> IcpResult {
    if source.is_empty() || target.points.len() < 3 {
        return IcpResult::rejected(IcpRejection::NoOverlap {
            max_distance: cfg.initial_max_distance,
        });
    }
    let signed = target.viewpoint.is_some();
    let target = Target::new(target, cfg);
    let alignment = Alignment {
        source,
        source_normals: source_normals.filter(|n| n.len() == source.len()),
        signed,
        target: &target,
        cfg,
    };
    let mut fit = Iterations::start(cfg);
    let initial_centre = source.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / source.len() as f64;
    while fit.iterations < cfg.max_iterations {
        fit.iterations += 1;
        match fit.iterate(&alignment, &initial_centre) {
            Next::Continue => {}
            Next::Stop => break,
            Next::NoOverlap => {
                return IcpResult {
                    iterations: fit.iterations,
                    ..IcpResult::rejected(IcpRejection::NoOverlap {
                        max_distance: fit.max_distance,
                    })
                }
            }
        }
    }
    let on_original = Alignment {
        source: original.0,
        source_normals: original.1.filter(|n| n.len() == original.0.len()),
        ..alignment
    };
    on_original.evaluate(fit.correction * initial, &fit)
}

/// A source and the target it is aligned to.
#[derive(Clone, Copy)]
pub(super) struct Alignment<'a> {
    pub(super) source: &'a [Point3<f64>],
    /// One per source point, or none.
    pub(super) source_normals: Option<&'a [Vector3<f64>]>,
    /// Whether normals must agree in sign (the target's face its camera), not only in line.
    pub(super) signed: bool,
    pub(super) target: &'a Target<'a>,
    pub(super) cfg: &'a IcpParams,
}

/// Where the ICP iterations stand.
pub(super) struct Iterations {
    correction: Pose,
    /// The current correspondence distance.
    max_distance: f64,
    /// Whether a step at the final distance was below the convergence thresholds.
    pub(super) converged: bool,
    pub(super) iterations: usize,
    /// Iterations at the final distance that did not converge.
    fine_iterations: usize,
    /// Translation and rotation of the last step.
    pub(super) last_step: (f64, f64),
}

/// What follows an iteration.
enum Next {
    Continue,
    Stop,
    /// No source point matched: nothing to refine.
    NoOverlap,
}

impl Iterations {
    fn start(cfg: &IcpParams) -> Iterations {
        Iterations {
            correction: Pose::identity(),
            max_distance: cfg.initial_max_distance.max(cfg.final_max_distance),
            converged: false,
            iterations: 0,
            fine_iterations: 0,
            last_step: (f64::INFINITY, f64::INFINITY),
        }
    }

    /// One Gauss-Newton step, then the convergence test.
    fn iterate(&mut self, alignment: &Alignment<'_>, initial_centre: &Vector3<f64>) -> Next {
        let (source, cfg) = (alignment.source, alignment.cfg);
        let correction = self.correction;
        // Rotating about the moved source's centroid keeps rotation and translation apart.
        let centre = source
            .iter()
            .fold(Vector3::zeros(), |s, p| s + (correction * p).coords)
            / source.len() as f64;
        // Rotations times this radius are lengths, comparable with translations.
        let radius = (source
            .iter()
            .map(|p| ((correction * p).coords - centre).norm_squared())
            .sum::<f64>()
            / source.len() as f64)
            .sqrt()
            .max(1e-6);
        // The coarse stages only need to bring the clouds within the next, halved distance:
        // a third of the points does that as well, for a third of the queries.
        let stride = if self.max_distance > 2.0 * cfg.final_max_distance {
            3
        } else {
            1
        };
        let equations = alignment.normal_equations(&correction, self.max_distance, stride, &centre, radius);
        if equations.matched == 0 {
            return Next::NoOverlap;
        }
        let Some((dt, dw)) = damped_step(&equations, cfg, &correction, initial_centre, radius) else {
            return Next::Stop;
        };
        self.correction = Translation3::from(centre + dt)
            * Pose::from_parts(Translation3::identity(), so3_exp(&dw))
            * Translation3::from(-centre)
            * correction;
        self.last_step = (dt.norm(), dw.norm());
        self.convergence(alignment)
    }

    /// The convergence test after a step: coarse distances halve once the steps settle roughly;
    /// at the final distance small steps converge, and a fit that stays degenerate stops.
    fn convergence(&mut self, alignment: &Alignment<'_>) -> Next {
        let cfg = alignment.cfg;
        let last_step = self.last_step;
        let small = |scale: f64| {
            last_step.0 < scale * cfg.convergence_translation
                && last_step.1 < scale * cfg.convergence_rotation
        };
        if self.max_distance > cfg.final_max_distance {
            // Coarse stages need only settle roughly (steps under 3 mm with the defaults)
            // before the distance tightens.
            if small(30.0) {
                self.max_distance = (0.5 * self.max_distance).max(cfg.final_max_distance);
            }
        } else if small(1.0) {
            self.converged = true;
            return Next::Stop;
        } else {
            self.fine_iterations += 1;
            if self.fine_iterations.is_multiple_of(DEGENERATE_CHECK_EVERY) {
                let matches = alignment.matches_at(&self.correction);
                if constraint_share(&matches.matches) < DEGENERATE_STOP * cfg.min_constraint {
                    return Next::Stop;
                }
            }
        }
        Next::Continue
    }
}

/// The Gauss-Newton step `(dt, dw)` of `equations` with the prior, `None` when the damped
/// normal equations are not positive definite.
fn damped_step(
    equations: &NormalEquations,
    cfg: &IcpParams,
    correction: &Pose,
    initial_centre: &Vector3<f64>,
    radius: f64,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let NormalEquations {
        h,
        g,
        weight: total_weight,
        ..
    } = *equations;
    // A prior pulls the total correction towards zero (Tikhonov, in the scaled chart): along
    // a direction the matches barely constrain, the wrong matches of the wide early
    // distances, not the geometry, would set the step and the fit would slide (a drum spun
    // about its axis); the prior keeps it at the initial guess there instead.
    let mu = cfg.prior_weight * total_weight;
    let initial_centre = Point3::from(*initial_centre);
    let offset_t = correction * initial_centre - initial_centre;
    let offset_w = crate::geometry::so3_log(&correction.rotation) * radius;
    let prior = Vector6::new(
        offset_t.x, offset_t.y, offset_t.z, offset_w.x, offset_w.y, offset_w.z,
    );
    let mut step = (h + Matrix6::identity() * mu)
        .cholesky()
        .map(|c| c.solve(&(-(g + prior * mu))))?;
    step.fixed_rows_mut::<3>(3).unscale_mut(radius);
    Some((
        Vector3::new(step[0], step[1], step[2]),
        Vector3::new(step[3], step[4], step[5]),
    ))
}

impl Alignment<'_> {
    /// The weighted point-to-plane normal equations of the source moved by `correction`, over
    /// every `stride`-th point with an agreeing target match within `max_distance`; rotations
    /// about `centre`, scaled by `radius`.
    fn normal_equations(
        &self,
        correction: &Pose,
        max_distance: f64,
        stride: usize,
        centre: &Vector3<f64>,
        radius: f64,
    ) -> NormalEquations {
        let Alignment {
            source,
            source_normals,
            signed,
            target,
            cfg,
        } = *self;
        let min_normal_cos = cfg.max_normal_angle.cos();
        split_sum(source.len(), |range| {
            let mut eq = NormalEquations::zero();
            for i in range.filter(|i| i % stride == 0) {
                let q = correction * source[i];
                let (j, distance) = target.index.nearest(&q);
                if distance > max_distance {
                    continue;
                }
                let Some(n) = target.normal(j) else { continue };
                if let Some(normals) = source_normals {
                    let agreement = (correction.rotation * normals[i]).dot(&n);
                    let agreement = if signed { agreement } else { agreement.abs() };
                    if agreement < min_normal_cos {
                        continue;
                    }
                }
                let residual = n.dot(&(q - target.points[j]));
                let w = kernel_weight(cfg.kernel, residual, max_distance);
                if w <= 0.0 {
                    continue;
                }
                // d residual / d (dt, dw) for q <- Exp(dw) (q - centre) + centre + dt.
                let qn = (q.coords - centre).cross(&n) / radius;
                let jac = Vector6::new(n.x, n.y, n.z, qn.x, qn.y, qn.z);
                eq.h += jac * jac.transpose() * w;
                eq.g += jac * (w * residual);
                eq.weight += w;
                eq.matched += 1;
            }
            eq
        })
    }

    /// [`matches_at`] on this source and target.
    pub(super) fn matches_at(&self, correction: &Pose) -> Matches {
        matches_at(
            self.source,
            self.source_normals,
            self.signed,
            self.target,
            self.cfg,
            correction,
        )
    }
}
