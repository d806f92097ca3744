//! The paper's baselines as samplers of candidate pairs from the observed cloud.
//!
//! - Random antipodal: single-arm antipodal grasps at uniformly random cloud points (random
//!   axis tilt inside the friction cone, random approach), paired at random. No wrench test.
//! - Farthest region (CGDF's heuristic): the two farthest-apart points of the cloud, the
//!   [`REGION_POINTS`] nearest neighbours of each as the two regions, antipodal single-arm grasps
//!   in each, every grasp of one region paired with every grasp of the other (both arm orders).
//!
//! Both return [`AnalyticCandidates`], the analytic sampler's output type, so the same
//! verification ([`crate::plan::Planner::publish`]) publishes all three.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geometry::{tcp_pose, Pose};
use crate::gripper::{close_on_cloud, Gripper};
use crate::sampling::analytic::AnalyticCandidates;
use crate::verify::{grasp_on_cloud, CloudScene, Grasp};

/// Cloud points per farthest region (CGDF).
pub const REGION_POINTS: usize = 100;

/// Grasp attempts per region point in the farthest-region baseline.
const ATTEMPTS_PER_REGION_POINT: usize = 4;

/// What the baselines need from the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineParams<'a> {
    /// Friction coefficient: the antipodal cone's half-angle is atan of it.
    pub friction: f64,
    /// Clearance from the cloud along the approach.
    pub collision_margin: f64,
    /// Approach back-off and steps, grasps kept, pair separation and budget.
    pub analytic: &'a crate::sampling::analytic::AnalyticParams,
}

/// One antipodal grasp attempt for gripper `g` at cloud point `i`: closing axis the point's
/// inward normal tilted at random inside half the friction cone, jaws centred on the two surfaces
/// they meet, random approach about the closing axis (from above the table for world clouds).
fn antipodal_attempt(
    scene: &CloudScene,
    g: &Gripper,
    i: usize,
    s: &BaselineParams,
    rng: &mut ChaCha8Rng,
) -> Option<Grasp> {
    let cloud = scene.cloud;
    let cone = s.friction.atan();
    let n = cloud.normals[i];
    let axis = tilt(&-n, 0.5 * cone, rng);
    // A first guess of the centre somewhere inside the jaws' reach, then centred on the contacts.
    let depth = rng.random_range(0.002..(0.5 * g.max_opening()).max(0.0021));
    let guess_centre = cloud.points[i] + axis * depth;
    let approach = random_perpendicular(&axis, scene.table_z.is_some(), rng)?;
    let guess = tcp_pose(guess_centre, &approach, &axis)?;
    let jaws = close_on_cloud(g, &guess, cloud).ok()?;
    let mid = nalgebra::center(&jaws.contacts[0].point, &jaws.contacts[1].point);
    let along = (mid - guess_centre).dot(&axis);
    let tcp: Pose = tcp_pose(guess_centre + axis * along, &approach, &axis)?;
    grasp_on_cloud(
        scene,
        g,
        &tcp,
        Some(cone),
        s.collision_margin,
        s.analytic.backoff_distance,
    )
    .ok()
}

/// `axis` turned by a random angle of at most `cone` (uniform over the cap's solid angle).
fn tilt(axis: &Vector3<f64>, cone: f64, rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let a = Unit::new_normalize(*axis);
    let Some(perp) = random_perpendicular(&a, false, rng) else {
        return a.into_inner();
    };
    let cos_t = rng.random_range(cone.cos()..=1.0);
    UnitQuaternion::from_axis_angle(&Unit::new_normalize(perp), cos_t.acos()) * a.into_inner()
}

/// A random unit vector perpendicular to `axis`; with `from_above`, one with no upward part
/// (an approach that does not come from under the table).
fn random_perpendicular(axis: &Vector3<f64>, from_above: bool, rng: &mut ChaCha8Rng) -> Option<Vector3<f64>> {
    let a = axis.try_normalize(1e-9)?;
    let helper = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = a.cross(&helper).normalize();
    let w = a.cross(&u);
    let t: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let v = u * t.cos() + w * t.sin();
    Some(if from_above && v.z > 0.0 { -v } else { v })
}

/// Random antipodal pairs: up to `analytic.max_grasps` antipodal grasps per gripper from up to
/// `analytic.contact_budget` random first points, then `analytic.pair_budget` random pairs
/// whose grasp centres are at least `analytic.min_pair_separation` apart.
pub fn random_antipodal(
    scene: &CloudScene,
    grippers: &[Gripper; 2],
    s: &BaselineParams,
    seed: u64,
) -> AnalyticCandidates {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = AnalyticCandidates::default();
    let n = scene.cloud.len();
    if n < 2 {
        return out;
    }
    for (k, g) in grippers.iter().enumerate() {
        for _ in 0..s.analytic.contact_budget {
            if out.grasps[k].len() >= s.analytic.max_grasps {
                break;
            }
            let i = rng.random_range(0..n);
            if let Some(grasp) = antipodal_attempt(scene, g, i, s, &mut rng) {
                out.grasps[k].push(grasp);
            }
        }
    }
    let [a, b] = &out.grasps;
    let min_sep2 = s.analytic.min_pair_separation.powi(2);
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for (i, ga) in a.iter().enumerate() {
        for (j, gb) in b.iter().enumerate() {
            if (ga.tcp.translation.vector - gb.tcp.translation.vector).norm_squared() >= min_sep2 {
                pairs.push((i, j));
            }
        }
    }
    out.pairs_available = pairs.len();
    pairs.shuffle(&mut rng);
    pairs.truncate(s.analytic.pair_budget);
    out.pairs = pairs;
    out
}

/// The two farthest-apart points of the cloud (double sweep: the point farthest from the
/// centroid, then the point farthest from it), as indices.
pub fn farthest_pair(scene: &CloudScene) -> Option<(usize, usize)> {
    let pts = &scene.cloud.points;
    let farthest_from = |p: &nalgebra::Point3<f64>| {
        (0..pts.len()).max_by(|&i, &j| {
            (pts[i] - p)
                .norm_squared()
                .total_cmp(&(pts[j] - p).norm_squared())
        })
    };
    let a = farthest_from(&scene.centre)?;
    let b = farthest_from(&pts[a])?;
    (a != b).then_some((a, b))
}

/// Farthest-region pairs (CGDF): grasps for both grippers in each of the two regions, every
/// grasp of gripper 0 in one region with every grasp of gripper 1 in the other (both ways),
/// within `analytic.pair_budget` (a seeded random subset beyond it).
pub fn farthest_region(
    scene: &CloudScene,
    grippers: &[Gripper; 2],
    s: &BaselineParams,
    seed: u64,
) -> AnalyticCandidates {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = AnalyticCandidates::default();
    let Some((a, b)) = farthest_pair(scene) else {
        return out;
    };
    let regions = [a, b].map(|c| scene.index.knn(&scene.cloud.points[c], REGION_POINTS));
    // grasps_in[region][gripper]: indices into out.grasps[gripper].
    let mut grasps_in = [[Vec::new(), Vec::new()], [Vec::new(), Vec::new()]];
    for (r, region) in regions.iter().enumerate() {
        for (k, g) in grippers.iter().enumerate() {
            for &i in region {
                for _ in 0..ATTEMPTS_PER_REGION_POINT {
                    if let Some(grasp) = antipodal_attempt(scene, g, i, s, &mut rng) {
                        grasps_in[r][k].push(out.grasps[k].len());
                        out.grasps[k].push(grasp);
                        break;
                    }
                }
            }
        }
    }
    let mut pairs = Vec::new();
    for (r0, r1) in [(0, 1), (1, 0)] {
        for &i in &grasps_in[r0][0] {
            for &j in &grasps_in[r1][1] {
                pairs.push((i, j));
            }
        }
    }
    out.pairs_available = pairs.len();
    if pairs.len() > s.analytic.pair_budget {
        pairs.shuffle(&mut rng);
        pairs.truncate(s.analytic.pair_budget);
        pairs.sort_unstable();
    }
    out.pairs = pairs;
    out
}
