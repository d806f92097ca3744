//! The analytic sampler, the DG16M way: antipodal single-arm grasps on the observed cloud, each
//! checked for collision along its approach, then every pair (within a budget) handed to the
//! wrench test by the pipeline.
//!
//! It is the baseline the diffusion sampler must beat and the node's fallback without a model.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cloud::filters::farthest_point_sampling;
use crate::cloud::index::PointIndex;
use crate::cloud::ObjectCloud;
use crate::config::AnalyticConfig;
use crate::geometry::{tcp_pose, Pose};
use crate::gripper::{Gripper, PadReach};
use crate::plan::verify::{grasp_on_cloud, grasp_within_reach, CloudScene, Grasp, GraspReject};

/// Single-arm grasps per gripper, and the pairs to test.
#[derive(Debug, Clone, Default)]
pub struct AnalyticCandidates {
    /// Grasps found for each gripper (index = arm index in the configuration).
    pub grasps: [Vec<Grasp>; 2],
    /// Pairs `(i, j)`: `grasps[0][i]` with `grasps[1][j]`, sampled within the budget.
    pub pairs: Vec<(usize, usize)>,
    /// Antipodal contact pairs found on the cloud (before gripper checks).
    pub antipodal_found: usize,
    /// Pairs that met the separation rule before the budget was applied.
    pub pairs_available: usize,
    /// Single grasps rejected, per gripper, by reason (`GraspReject as usize`): no contact,
    /// friction cone, collision, below the table, unobserved, unsteady normal.
    pub rejected: [[usize; GraspReject::COUNT]; 2],
}

/// Rejects contact pairs closer than this (m): two points of one patch, not two faces.
const MIN_CONTACT_SEPARATION: f64 = 0.002;

/// Samples antipodal grasps on `scene.cloud` for both grippers and the pairs to test.
pub fn sample(
    scene: &CloudScene,
    grippers: &[Gripper; 2],
    friction: f64,
    collision_margin: f64,
    cfg: &AnalyticConfig,
    seed: u64,
) -> AnalyticCandidates {
    let cloud = scene.cloud;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = AnalyticCandidates::default();
    if cloud.len() < 2 {
        return out;
    }
    let cone = friction.atan();
    let max_opening = grippers.iter().map(|g| g.max_opening()).fold(0.0, f64::max);
    // A "ray" through a cloud is a thin cylinder: wide enough to meet the far surface between
    // sample points, narrow enough to stay on the grasp line.
    let ray_radius = 1.5 * scene.spacing;

    // First contacts spread over the surface, so small objects and large ones are covered alike.
    let n_first = cfg.contact_samples.min(cloud.len());
    let start = rng.random_range(0..cloud.len());
    let firsts = farthest_point_sampling(&cloud.points, n_first, start);

    // The random draws first, in order (the same stream whatever the thread count); then each
    // first contact's search and checks, which are independent, in parallel.
    let axes: Vec<(usize, Unit<Vector3<f64>>)> = firsts
        .iter()
        .map(|&i| {
            // DG16M flips the axis at random and tilts it inside the friction cone, so grasps off
            // the exact normal are tried too.
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            (
                i,
                tilt_within_cone(&(cloud.normals[i] * -sign), 0.5 * cone, &mut rng),
            )
        })
        .collect();
    let searched = crate::parallel::map(&axes, crate::parallel::threads(), |(i, axis)| {
        let mut grasps: [Vec<Grasp>; 2] = [Vec::new(), Vec::new()];
        let mut rejected = [[0usize; GraspReject::COUNT]; 2];
        let p = cloud.points[*i];
        let along = far_contact(cloud, scene.index, &p, axis, max_opening, ray_radius, cone)?;
        // The grasp closes along the sampled axis, centred between the two surfaces on it. The
        // far point itself may sit up to a ray radius off the axis: on a thin wall, closing
        // through it would tilt the jaws far more than the friction cone allows.
        let centre = p + axis.into_inner() * (0.5 * along);
        let closing = axis.into_inner();
        // Every roll turns the grippers about the closing axis through `centre`: the points
        // each gripper's pads can reach are the same for all of them.
        let reaches: Vec<PadReach> = grippers
            .iter()
            .map(|g| PadReach::around(g, &centre, scene.index))
            .collect();
        for r in 0..cfg.rolls {
            let roll = roll_angle(r, cfg.rolls, scene.table_z.is_some());
            let Some(tcp) = rolled_grasp(centre, &closing, roll) else {
                continue;
            };
            for (k, (g, reach)) in grippers.iter().zip(&reaches).enumerate() {
                match grasp_within_reach(scene, g, &tcp, reach, Some(cone), collision_margin, cfg) {
                    Ok(grasp) => grasps[k].push(grasp),
                    Err(why) => rejected[k][why as usize] += 1,
                }
            }
        }
        Some((grasps, rejected))
    });
    let mut found: [Vec<Grasp>; 2] = [Vec::new(), Vec::new()];
    for (grasps, rejected) in searched.into_iter().flatten() {
        out.antipodal_found += 1;
        for (k, (list, why)) in grasps.into_iter().zip(rejected).enumerate() {
            found[k].extend(list);
            for (total, n) in out.rejected[k].iter_mut().zip(why) {
                *total += n;
            }
        }
    }
    // Keep a spread-out subset: farthest-point sampling over the grasp centres pushed a little
    // along the approach, so different rolls at one spot count as different grasps.
    for (g, grasps) in found.into_iter().enumerate() {
        out.grasps[g] = spread(grasps, cfg.max_grasps);
    }

    let [a, b] = &out.grasps;
    let min_sep2 = cfg.min_pair_separation * cfg.min_pair_separation;
    let mut pairs = Vec::new();
    for (i, ga) in a.iter().enumerate() {
        for (j, gb) in b.iter().enumerate() {
            let d = ga.tcp.translation.vector - gb.tcp.translation.vector;
            if d.norm_squared() >= min_sep2 {
                pairs.push((i, j));
            }
        }
    }
    out.pairs_available = pairs.len();
    if pairs.len() > cfg.pair_budget {
        pairs.shuffle(&mut rng);
        pairs.truncate(cfg.pair_budget);
        pairs.sort_unstable();
    }
    out.pairs = pairs;
    tracing::debug!(
        firsts = firsts.len(),
        antipodal = out.antipodal_found,
        grasps = ?[out.grasps[0].len(), out.grasps[1].len()],
        rejected = ?out.rejected,
        pairs = out.pairs.len(),
        "analytic sampling"
    );
    out
}

/// How far the projection of a learned proposal onto the cloud's grasps looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapSearch {
    /// Farthest a proposal's TCP may be from the cloud and still be snapped, m.
    pub radius: f64,
    /// Cloud points nearest the proposal's TCP tried as the first contact.
    pub points: usize,
    /// Approaches tried per contact: the proposal's own, then turned about the closing axis by
    /// 45 degrees either way, 90, and so on.
    pub rolls: usize,
}

/// The verified single grasp nearest to a proposed `tcp`: from each of the cloud points nearest
/// the TCP, straight into the object, the far contact within the gripper's opening; the TCP
/// moves to the middle, keeps the proposal's approach as far as the new closing axis allows (then
/// turns it by the search's rolls), and the first pose that passes [`grasp_on_cloud`] is it.
///
/// A learned sampler lands near good grasps, rarely on them: a centimetre off, the jaws
/// straddle nothing or the palm touches the rim. This local search turns such a proposal into
/// the grasp it was heading for; the pair structure (which parts, which sides) stays the
/// model's. The error is the proposal's own rejection when nothing nearby verifies.
pub fn snap_to_grasp(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    friction: f64,
    margin: f64,
    cfg: &AnalyticConfig,
    search: SnapSearch,
) -> Result<Grasp, GraspReject> {
    let own = match grasp_on_cloud(scene, g, tcp, None, margin, cfg) {
        Ok(grasp) => return Ok(grasp),
        Err(why) => why,
    };
    let cloud = scene.cloud;
    if cloud.is_empty() {
        return Err(own);
    }
    let centre = Point3::from(tcp.translation.vector);
    // A proposal far from every surface is not heading for a grasp.
    if scene.index.nearest(&centre).1 > search.radius {
        return Err(own);
    }
    let cone = friction.atan();
    let mut approach = tcp.rotation * Vector3::z();
    // Over a table, an approach from below puts the palm through it: take the mirror approach.
    if scene.table_z.is_some() && approach.z > 0.0 {
        approach = -approach;
    }
    for i in snap_contacts(scene, &centre, search.points.max(1)) {
        let p = cloud.points[i];
        // Close from p straight into the object (against its outward normal): the proposal's
        // own closing axis is rarely inside the friction cone of the surface it lands on.
        let axis = Unit::new_normalize(-cloud.normals[i]);
        let Some(along) = far_contact(
            cloud,
            scene.index,
            &p,
            &axis,
            g.max_opening(),
            1.5 * scene.spacing,
            cone,
        ) else {
            continue;
        };
        let middle = p + axis.into_inner() * (0.5 * along);
        let z0 = approach - axis.into_inner() * approach.dot(&axis);
        let Some(z0) = z0.try_normalize(1e-6) else {
            continue;
        };
        // Every roll turns the gripper about the closing axis through `middle`: the points its
        // pads can reach are the same for all of them.
        let reach = PadReach::around(g, &middle, scene.index);
        for r in 0..search.rolls.max(1) {
            // 0, +45, -45, +90, -90, ... degrees from the proposal's approach.
            let turn =
                std::f64::consts::FRAC_PI_4 * r.div_ceil(2) as f64 * if r % 2 == 1 { 1.0 } else { -1.0 };
            let z = UnitQuaternion::from_axis_angle(&axis, turn) * z0;
            let Some(pose) = tcp_pose(middle, &z, &axis.into_inner()) else {
                continue;
            };
            if let Ok(grasp) = grasp_within_reach(scene, g, &pose, &reach, Some(cone), margin, cfg) {
                return Ok(grasp);
            }
        }
    }
    Err(own)
}

/// Up to `n` first contacts for a snap near `centre`: nearest first, one per surface direction
/// (normals 30 degrees apart), then more of the nearest points three spacings apart. Past a rim
/// the nearest points all lie on its edge face, whose far side is out of the jaws' reach; the
/// faces they close on are a little farther and face another way.
fn snap_contacts(scene: &CloudScene, centre: &Point3<f64>, n: usize) -> Vec<usize> {
    let cloud = scene.cloud;
    let near = scene.index.knn(centre, SNAP_NEIGHBOURHOOD * n);
    let cos_alike = 30f64.to_radians().cos();
    let far_enough = (3.0 * scene.spacing).powi(2);
    let mut picked: Vec<usize> = Vec::with_capacity(n);
    let rules: [&dyn Fn(usize, usize) -> bool; 2] = [
        &|i, j| cloud.normals[i].dot(&cloud.normals[j]) > cos_alike,
        &|i, j| (cloud.points[i] - cloud.points[j]).norm_squared() < far_enough,
    ];
    for alike in rules {
        for &i in &near {
            if picked.len() == n {
                return picked;
            }
            if !picked.iter().any(|&j| j == i || alike(i, j)) {
                picked.push(i);
            }
        }
    }
    picked
}

/// Nearest points looked through per snap contact wanted.
const SNAP_NEIGHBOURHOOD: usize = 16;

/// `axis` turned by a random angle of at most `cone` about a random perpendicular.
fn tilt_within_cone(axis: &Vector3<f64>, cone: f64, rng: &mut ChaCha8Rng) -> Unit<Vector3<f64>> {
    let axis = Unit::new_normalize(*axis);
    let any = if axis.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = Unit::new_normalize(axis.cross(&any));
    let spin = UnitQuaternion::from_axis_angle(&axis, rng.random_range(0.0..std::f64::consts::TAU));
    let perp = Unit::new_normalize(spin * u.into_inner());
    // Uniform over the cone's solid angle: cos(theta) uniform in [cos(cone), 1].
    let cos_t = rng.random_range(cone.cos()..=1.0);
    let tilt = UnitQuaternion::from_axis_angle(&perp, cos_t.acos());
    Unit::new_normalize(tilt * axis.into_inner())
}

/// The distance `s` to the nearest cloud point along the ray `p + s * axis` (0 < s <= max_len)
/// whose normal lies within the friction cone of the axis (either sign: normals of thin parts may
/// be flipped).
pub(crate) fn far_contact(
    cloud: &ObjectCloud,
    index: &PointIndex,
    p: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    max_len: f64,
    ray_radius: f64,
    cone: f64,
) -> Option<f64> {
    let cos_cone = cone.cos();
    if cloud.normals[index.nearest(p).0].dot(axis).abs() < cos_cone {
        return None;
    }
    let mid = p + axis.into_inner() * (0.5 * max_len);
    let mut best: Option<f64> = None;
    for j in index.within_any_order(&mid, 0.5 * max_len + ray_radius) {
        let q = cloud.points[j];
        let d = q - p;
        let along = d.dot(axis);
        if along <= MIN_CONTACT_SEPARATION || along > max_len {
            continue;
        }
        if (d - axis.into_inner() * along).norm() > ray_radius {
            continue;
        }
        if cloud.normals[j].dot(axis).abs() < cos_cone {
            continue;
        }
        if best.is_none_or(|s| along < s) {
            best = Some(along);
        }
    }
    best
}

/// The TCP pose at `centre` closing along `closing`, its approach rolled by `roll` about the
/// closing axis from the direction nearest to straight down (world -z): roll 0 is top-down.
fn rolled_grasp(centre: Point3<f64>, closing: &Vector3<f64>, roll: f64) -> Option<Pose> {
    let y = closing.try_normalize(1e-9)?;
    let down = -Vector3::z();
    let mut z0 = down - y * y.dot(&down);
    if z0.norm() < 1e-6 {
        // Vertical closing axis: no direction is "down"; start from world x.
        z0 = Vector3::x() - y * y.x;
    }
    let z = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(y), roll) * z0.normalize();
    tcp_pose(centre, &z, &y)
}

/// The `r`-th of `rolls` approach directions about the closing axis, 0 = top-down. Over a table
/// only the upper half is useful (an approach from below puts the fingers through the table), so
/// the rolls spread over [-90, 90] degrees; in free space over the whole circle.
fn roll_angle(r: usize, rolls: usize, on_table: bool) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    if on_table {
        if rolls == 1 {
            0.0
        } else {
            -FRAC_PI_2 + PI * r as f64 / (rolls - 1) as f64
        }
    } else {
        TAU * r as f64 / rolls as f64
    }
}

/// At most `n` grasps, spread by farthest-point sampling (deterministic for a given input).
fn spread(grasps: Vec<Grasp>, n: usize) -> Vec<Grasp> {
    if grasps.len() <= n {
        return grasps;
    }
    // 3 cm along the approach makes two rolls at one spot about as distinct as two spots 3 cm apart.
    let keys: Vec<Point3<f64>> = grasps
        .iter()
        .map(|g| Point3::from(g.tcp.translation.vector + g.tcp.rotation * Vector3::z() * 0.03))
        .collect();
    let keep = farthest_point_sampling(&keys, n, 0);
    let mut slots: Vec<Option<Grasp>> = grasps.into_iter().map(Some).collect();
    keep.into_iter().filter_map(|k| slots[k].take()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolled_grasp_zero_is_top_down() {
        let p = rolled_grasp(Point3::origin(), &Vector3::new(1.0, 0.0, 0.0), 0.0).unwrap();
        let z = p.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let y = p.rotation * Vector3::y();
        assert!((y - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn rolls_keep_the_closing_axis() {
        for k in 0..8 {
            let c = Vector3::new(0.3, -0.2, 0.9);
            let p = rolled_grasp(Point3::origin(), &c, k as f64 * 0.7).unwrap();
            assert!((p.rotation * Vector3::y() - c.normalize()).norm() < 1e-12);
        }
    }

    #[test]
    fn rolls_over_a_table_stay_in_the_upper_half_and_include_top_down() {
        let r: Vec<f64> = (0..5).map(|k| roll_angle(k, 5, true)).collect();
        assert!(r.iter().all(|a| a.abs() <= std::f64::consts::FRAC_PI_2 + 1e-12));
        assert!(r.iter().any(|a| a.abs() < 1e-12));
        let free: Vec<f64> = (0..4).map(|k| roll_angle(k, 4, false)).collect();
        assert_eq!(free[2], std::f64::consts::PI);
    }

    #[test]
    fn tilt_stays_inside_the_cone() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let a = Vector3::new(0.0, 1.0, 1.0);
        for _ in 0..200 {
            let t = tilt_within_cone(&a, 0.38, &mut rng);
            assert!(t.angle(&a) <= 0.38 + 1e-9);
        }
    }
}
