//! The analytic sampler: antipodal single-arm grasps wherever a jaw fits, every feature of the
//! object covered, each grasp checked for collision along its approach and for its arm's reach,
//! then the pairs that straddle the centre of gravity best handed to the wrench test.
//!
//! Stages, each a function below:
//! 1. [`jaw_fits`]: from every cloud point (an even subset [`AnalyticParams::contact_spacing`]
//!    apart), the antipodal ray along the inward normal finds the far surface within the wider
//!    gripper's opening: the part's thickness there, which says which grippers fit.
//! 2. [`coverage::features`] and [`coverage::cover`]: each gripper's fitting contacts grouped
//!    into features (a handle, a stretch of rim), its contact budget shared over them.
//! 3. [`grasps_at`]: at each chosen contact, the approach turned about the closing axis over the
//!    half circle above the table, the TCP moved onto the jaws' middle, and the grasp verified.
//! 4. Reach first: grasps the caller's reach test refuses for that gripper's arm are dropped.
//! 5. The grasps kept per feature ([`coverage::cover`] again), and the pairs across the two
//!    grippers, those straddling the centre of gravity most squarely first ([`straddle`]).
//!
//! It is the baseline the diffusion sampler must beat and the node's fallback without a model.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::coverage::{self, Candidate, FeatureLink};
use crate::cloud::filters::voxel_downsample_indices;
use crate::cloud::index::PointIndex;
use crate::cloud::ObjectCloud;

use crate::geometry::{tcp_pose, Pose};
use crate::gripper::{close_within_reach, Gripper, PadReach};
use crate::verify::{
    approach_clear_of_table, grasp_on_cloud, grasp_within_reach, CloudScene, Grasp, GraspReject,
    MAX_TCP_OFFSET,
};

/// The analytic sampler (`sampling::analytic`): antipodal grasps wherever a jaw fits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalyticParams {
    /// First contacts: the cloud's points thinned to one per cubic voxel of this edge, m (at
    /// or below the cloud's spacing: every point).
    pub contact_spacing: f64,
    /// Most first contacts whose grasps are verified, per gripper, shared over the features
    /// (handles, rims, edges) the fitting contacts make: a thin part keeps its share.
    pub contact_budget: usize,
    /// Approaches tried per contact, turned about the closing axis.
    pub rolls: usize,
    /// Single-arm grasps kept per gripper after verification and reach, shared over features.
    pub max_grasps: usize,
    /// Approach path tested for collision from the grasp back to here, m (the space the open
    /// gripper sweeps, exactly): at least the pre-grasp's `planner.approach_distance`, which
    /// the arm starts its approach from.
    pub backoff_distance: f64,
    /// Pairs whose grasp centres are closer than this are not tried, m.
    pub min_pair_separation: f64,
    /// Most pairs given the wrench test per plan.
    pub pair_budget: usize,
}

/// The shipped values (`config/dagdiff.yaml`'s `planner.analytic` section).
impl Default for AnalyticParams {
    fn default() -> Self {
        AnalyticParams {
            contact_spacing: 0.004,
            contact_budget: 400,
            rolls: 7,
            max_grasps: 200,
            backoff_distance: 0.10,
            min_pair_separation: 0.10,
            pair_budget: 20000,
        }
    }
}

/// Single-arm grasps per gripper, and the pairs to test.
#[derive(Debug, Clone, Default)]
pub struct AnalyticCandidates {
    /// Grasps found for each gripper (index = arm index in the configuration).
    pub grasps: [Vec<Grasp>; 2],
    /// Pairs `(i, j)`: `grasps[0][i]` with `grasps[1][j]`, within the budget, likeliest first.
    pub pairs: Vec<(usize, usize)>,
    /// First contacts tried (the even subset of the cloud).
    pub contacts: usize,
    /// Of those, the contacts whose far surface was found within the wider opening.
    pub antipodal_found: usize,
    /// Per gripper: contacts across a part its jaws fit, before the budget.
    pub fitting: [usize; 2],
    /// Per gripper: features (handles, rims, edges) those contacts make.
    pub features: [usize; 2],
    /// Pairs that met the separation rule before the budget was applied.
    pub pairs_available: usize,
    /// Single grasps rejected, per gripper, by reason (`GraspReject as usize`).
    pub rejected: [[usize; GraspReject::COUNT]; 2],
    /// Per gripper: verified grasps its arm cannot reach (the caller's reach test).
    pub unreachable: [usize; 2],
}

/// Rejects contact pairs closer than this (m): two points of one patch, not two faces.
const MIN_CONTACT_SEPARATION: f64 = 0.002;

/// How far (m) a grasp may be moved from where the antipodal ray put it: onto the jaws' middle,
/// and back along its approach (the xArm's pad is 25 mm: a third of it, 8.3 mm).
const CENTRING_SLACK: f64 = 0.012;

/// |z| of a closing axis below which it counts as level (not near vertical): cos(15 deg).
const VERTICAL_AXIS_COS: f64 = 0.966;

/// A first contact and the part's thickness across it.
#[derive(Debug, Clone, Copy)]
struct JawFit {
    /// Inward closing axis at the contact (against its outward normal).
    axis: Unit<Vector3<f64>>,
    /// Thickness along the axis to the far surface, m.
    width: f64,
    /// Midway between the contact and the far surface.
    centre: Point3<f64>,
}

/// Whether gripper `k`'s arm may reach a world-frame TCP pose.
pub type ReachTest<'a> = dyn Fn(usize, &Pose) -> bool + Sync + 'a;

/// What the sampler is given beyond the scene and the grippers.
#[derive(Clone, Copy)]
pub struct SampleLimits<'a> {
    /// Friction coefficient of the pads.
    pub friction: f64,
    /// Clearance the open gripper keeps from the cloud and the table, m.
    pub collision_margin: f64,
    /// Whether gripper `k`'s arm may reach a TCP pose (world frame); `None`: every pose.
    pub reachable: Option<&'a ReachTest<'a>>,
}

/// Samples antipodal grasps on `scene.cloud` for both grippers and the pairs to test.
pub fn sample(
    scene: &CloudScene,
    grippers: &[Gripper; 2],
    limits: SampleLimits,
    cfg: &AnalyticParams,
) -> AnalyticCandidates {
    let cloud = scene.cloud;
    let mut out = AnalyticCandidates::default();
    if cloud.len() < 2 {
        return out;
    }
    let cone = limits.friction.atan();
    let started = std::time::Instant::now();
    let contacts = voxel_downsample_indices(&cloud.points, cfg.contact_spacing);
    out.contacts = contacts.len();
    let fits = jaw_fits(scene, &contacts, grippers, cone);
    out.antipodal_found = fits.len();
    let mut ms = [1e3 * started.elapsed().as_secs_f64(), 0.0, 0.0];
    let search = GripperSearch::new(scene, limits, cfg, cone);
    for (k, g) in grippers.iter().enumerate() {
        search.run(k, g, &fits, &mut out, &mut ms);
    }
    let (pairs, available) = straddling_pairs(scene, &out.grasps, cfg);
    out.pairs = pairs;
    out.pairs_available = available;
    tracing::debug!(
        contacts = out.contacts,
        antipodal = out.antipodal_found,
        fitting = ?out.fitting,
        features = ?out.features,
        grasps = ?[out.grasps[0].len(), out.grasps[1].len()],
        rejected = ?out.rejected,
        unreachable = ?out.unreachable,
        pairs = out.pairs.len(),
        ms_fits = ms[0],
        ms_features = ms[1],
        ms_grasps = ms[2],
        ms_total = 1e3 * started.elapsed().as_secs_f64(),
        "analytic sampling"
    );
    out
}

/// Stages 2 to 5a, one gripper at a time, with what every gripper's search shares.
struct GripperSearch<'a> {
    scene: &'a CloudScene<'a>,
    limits: SampleLimits<'a>,
    cfg: &'a AnalyticParams,
    /// Half-angle of the friction cone, rad.
    cone: f64,
    /// Clearance the open jaws keep from the part on either side, m.
    clear: f64,
    /// How near two contacts are to be of one feature.
    link: FeatureLink,
}

impl<'a> GripperSearch<'a> {
    /// The shared settings: the jaws' clearance and the feature link grown to the cloud's spacing.
    fn new(scene: &'a CloudScene<'a>, limits: SampleLimits<'a>, cfg: &'a AnalyticParams, cone: f64) -> Self {
        GripperSearch {
            scene,
            limits,
            cfg,
            cone,
            // The open jaws must clear the part by the collision margin on both sides.
            clear: limits.collision_margin + 0.5 * scene.spacing,
            link: FeatureLink {
                distance: FeatureLink::default().distance.max(2.5 * scene.spacing),
                ..FeatureLink::default()
            },
        }
    }

    /// Gripper `k`'s grasps from the jaw fits `fits`, with what the stages found and refused,
    /// into `out`; the time stages 2 and 3 took added to `ms[1]` and `ms[2]`.
    fn run(&self, k: usize, g: &Gripper, fits: &[JawFit], out: &mut AnalyticCandidates, ms: &mut [f64; 3]) {
        let mine: Vec<JawFit> = fits
            .iter()
            .filter(|f| f.width >= g.min_opening() && f.width + 2.0 * self.clear <= g.max_opening())
            .copied()
            .collect();
        out.fitting[k] = mine.len();
        let candidates: Vec<Candidate> = mine
            .iter()
            .map(|f| Candidate {
                centre: f.centre,
                axis: f.axis.into_inner(),
                width: f.width,
            })
            .collect();
        let t = std::time::Instant::now();
        let (picked, features) = self.picked(&mine, &candidates);
        out.features[k] = features;
        ms[1] += 1e3 * t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let (grasps, rejected) = grasps_at(
            self.scene,
            g,
            &picked,
            self.cone,
            self.limits.collision_margin,
            self.cfg,
        );
        ms[2] += 1e3 * t.elapsed().as_secs_f64();
        out.rejected[k] = rejected;
        let (reached, features): (Vec<Grasp>, Vec<usize>) = grasps
            .into_iter()
            .filter(|(grasp, _)| {
                let ok = self.limits.reachable.is_none_or(|reach| reach(k, &grasp.tcp));
                out.unreachable[k] += usize::from(!ok);
                ok
            })
            .unzip();
        out.grasps[k] = keep_per_feature(reached, &features, self.cfg.max_grasps);
    }

    /// Stage 2: the fitting contacts `mine` (as coverage `candidates`) grouped into features,
    /// the contact budget shared over them; the chosen contacts with their features, and how
    /// many features there are.
    fn picked(&self, mine: &[JawFit], candidates: &[Candidate]) -> (Vec<(JawFit, usize)>, usize) {
        let features = coverage::features(candidates, &self.link);
        let centres: Vec<Point3<f64>> = candidates.iter().map(|c| c.centre).collect();
        let chosen = coverage::cover(&centres, &features, self.cfg.contact_budget);
        let mut feature_id = vec![0usize; mine.len()];
        for (f, members) in features.iter().enumerate() {
            for &m in members {
                feature_id[m] = f;
            }
        }
        let picked = chosen.iter().map(|&i| (mine[i], feature_id[i])).collect();
        (picked, features.len())
    }
}

/// Stage 1: for each contact, the far surface along the inward normal within the wider
/// gripper's opening, on every core. Contacts with none are left out.
fn jaw_fits(scene: &CloudScene, contacts: &[usize], grippers: &[Gripper; 2], cone: f64) -> Vec<JawFit> {
    let cloud = scene.cloud;
    let max_opening = grippers.iter().map(|g| g.max_opening()).fold(0.0, f64::max);
    // A "ray" through a cloud is a thin cylinder: wide enough to meet the far surface between
    // sample points, narrow enough to stay on the grasp line.
    let ray_radius = 1.5 * scene.spacing;
    let found = crate::parallel::map(contacts, crate::parallel::threads(), |&i| {
        let p = cloud.points[i];
        let axis = Unit::new_normalize(-cloud.normals[i]);
        let width = far_contact(cloud, scene.index, &p, &axis, max_opening, ray_radius, cone)?;
        Some(JawFit {
            axis,
            width,
            centre: p + axis.into_inner() * (0.5 * width),
        })
    });
    found.into_iter().flatten().collect()
}

/// Stage 3: the verified grasps at each `(contact, feature)`, every roll of the approach about
/// its closing axis, each TCP moved onto the middle of where its jaws meet the cloud; with the
/// feature each came from, and the rejections by reason. On every core, in input order.
fn grasps_at(
    scene: &CloudScene,
    g: &Gripper,
    picked: &[(JawFit, usize)],
    cone: f64,
    margin: f64,
    cfg: &AnalyticParams,
) -> (Vec<(Grasp, usize)>, [usize; GraspReject::COUNT]) {
    let on_table = scene.table_z.is_some();
    let searched = crate::parallel::map(picked, crate::parallel::threads(), |(fit, feature)| {
        let mut grasps = Vec::new();
        let mut rejected = [0usize; GraspReject::COUNT];
        // Every roll turns the gripper about the closing axis through the centre: the points its
        // pads can reach are the same for all of them, within the centring's slack.
        let reach = PadReach::around_within(g, &fit.centre, scene.index, CENTRING_SLACK);
        // A closing axis near vertical has no "top-down": every approach is horizontal, and the
        // whole circle of them is above the table (a basin's lip, taken from any side).
        let level = on_table && fit.axis.z.abs() < VERTICAL_AXIS_COS;
        let rolls = if on_table && !level {
            2 * cfg.rolls
        } else {
            cfg.rolls
        };
        for r in 0..rolls {
            let Some(tcp) = rolled_grasp(fit.centre, &fit.axis, roll_angle(r, rolls, level)) else {
                continue;
            };
            match centred_grasp(scene, g, &tcp, &reach, cone, margin, cfg) {
                Ok(grasp) => grasps.push((grasp, *feature)),
                Err(why) => rejected[why as usize] += 1,
            }
        }
        (grasps, rejected)
    });
    let mut grasps = Vec::new();
    let mut rejected = [0usize; GraspReject::COUNT];
    for (found, why) in searched {
        grasps.extend(found);
        for (total, n) in rejected.iter_mut().zip(why) {
            *total += n;
        }
    }
    (grasps, rejected)
}

/// The grasp at `tcp` moved onto the jaws' middle ([`centred`]); when the fingers would go
/// below the table, the same grasp a little shallower (backed off along the approach by a third
/// of the pad, which still covers the contact): a bar lying on the table is taken above its
/// middle.
fn centred_grasp(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    reach: &PadReach,
    cone: f64,
    margin: f64,
    cfg: &AnalyticParams,
) -> Result<Grasp, GraspReject> {
    // The table first, before the jaws are closed to centre the grasp: most rolls of a grasp
    // low on an object put the fingers through it, and the test is a few products.
    let clear_of_table =
        |pose: &Pose| approach_clear_of_table(scene, g, pose, cfg.backoff_distance.max(0.0), margin);
    let shallower = tcp * nalgebra::Translation3::new(0.0, 0.0, -g.pad_length() / 3.0);
    let tcp = if clear_of_table(tcp) {
        *tcp
    } else if reach.covers(&Point3::from(shallower.translation.vector)) && clear_of_table(&shallower) {
        shallower
    } else {
        return Err(GraspReject::BelowTable);
    };
    let pose = centred(scene, g, &tcp, reach);
    grasp_within_reach(scene, g, &pose, reach, Some(cone), margin, cfg.backoff_distance)
}

/// `tcp` moved along its closing axis onto the middle between where its pads meet the cloud
/// (within `reach`'s slack); `tcp` itself when the jaws meet nothing there. Both jaws close
/// symmetrically about the TCP, so a grasp off the middle pushes the object, or leaves a pad
/// short of it.
pub(crate) fn centred(scene: &CloudScene, g: &Gripper, tcp: &Pose, reach: &PadReach) -> Pose {
    let Ok(jaws) = close_within_reach(g, tcp, scene.cloud, reach) else {
        return *tcp;
    };
    if jaws.offset.abs() <= 0.1 * MAX_TCP_OFFSET {
        return *tcp;
    }
    let mut moved = *tcp;
    moved.translation.vector += tcp.rotation * Vector3::y() * jaws.offset;
    if reach.covers(&Point3::from(moved.translation.vector)) {
        moved
    } else {
        *tcp
    }
}

/// Stage 5a: at most `n` of `grasps`, spread over the features they came from (`features[i]`
/// is grasp `i`'s), each feature's share by farthest-point sampling over grasp centres pushed
/// a little along the approach, so different rolls at one spot count as different grasps.
fn keep_per_feature(grasps: Vec<Grasp>, features: &[usize], n: usize) -> Vec<Grasp> {
    if grasps.len() <= n {
        return grasps;
    }
    // 3 cm along the approach makes two rolls at one spot about as distinct as two spots 3 cm apart.
    let keys: Vec<Point3<f64>> = grasps
        .iter()
        .map(|g| Point3::from(g.tcp.translation.vector + g.tcp.rotation * Vector3::z() * 0.03))
        .collect();
    let groups = features.iter().max().map_or(0, |&m| m + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); groups];
    for (i, &f) in features.iter().enumerate() {
        members[f].push(i);
    }
    members.retain(|m| !m.is_empty());
    let keep = coverage::cover(&keys, &members, n);
    let mut slots: Vec<Option<Grasp>> = grasps.into_iter().map(Some).collect();
    keep.into_iter().filter_map(|k| slots[k].take()).collect()
}

/// Stage 5b: the pairs of one grasp per gripper at least `min_pair_separation` apart, at most
/// `pair_budget` of them, those straddling the centre of gravity most squarely first; with how
/// many met the separation rule.
fn straddling_pairs(
    scene: &CloudScene,
    grasps: &[Vec<Grasp>; 2],
    cfg: &AnalyticParams,
) -> (Vec<(usize, usize)>, usize) {
    let min_sep2 = cfg.min_pair_separation * cfg.min_pair_separation;
    // Gravity along world -z: the scene's frame is the cell's, z up.
    let down = -Vector3::z();
    let mut scored = Vec::new();
    for (i, ga) in grasps[0].iter().enumerate() {
        let a = ga.tcp.translation.vector;
        for (j, gb) in grasps[1].iter().enumerate() {
            let b = gb.tcp.translation.vector;
            if (a - b).norm_squared() >= min_sep2 {
                scored.push((straddle(&a.into(), &b.into(), &scene.centre, &down), i, j));
            }
        }
    }
    let available = scored.len();
    if scored.len() > cfg.pair_budget {
        scored.select_nth_unstable_by(cfg.pair_budget, |x, y| x.0.total_cmp(&y.0));
        scored.truncate(cfg.pair_budget);
    }
    // Best first (ties by index, so the order is the same on every machine): verification takes
    // them in this order and stops once it has enough.
    scored.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    (scored.into_iter().map(|(_, i, j)| (i, j)).collect(), available)
}

/// How far, across gravity (`down`, unit), `centre` lies from the segment between two grasps'
/// TCPs, m. Two pinches resist little torque about the line through them: the weight must hang
/// close to it.
pub fn straddle(a: &Point3<f64>, b: &Point3<f64>, centre: &Point3<f64>, down: &Vector3<f64>) -> f64 {
    let across = |v: Vector3<f64>| v - down * v.dot(down);
    let ab = across(b - a);
    let ac = across(centre - a);
    let t = (ac.dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
    (ac - ab * t).norm()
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
    cfg: &AnalyticParams,
    search: SnapSearch,
) -> Result<Grasp, GraspReject> {
    let own = match grasp_on_cloud(scene, g, tcp, None, margin, cfg.backoff_distance) {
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
        // pads can reach are the same for all of them, within the centring's slack.
        let reach = PadReach::around_within(g, &middle, scene.index, CENTRING_SLACK);
        for r in 0..search.rolls.max(1) {
            // 0, +45, -45, +90, -90, ... degrees from the proposal's approach.
            let turn =
                std::f64::consts::FRAC_PI_4 * r.div_ceil(2) as f64 * if r % 2 == 1 { 1.0 } else { -1.0 };
            let z = UnitQuaternion::from_axis_angle(&axis, turn) * z0;
            let Some(pose) = tcp_pose(middle, &z, &axis.into_inner()) else {
                continue;
            };
            // Centred on the jaws, and a little shallower when the fingers would meet the table.
            if let Ok(grasp) = centred_grasp(scene, g, &pose, &reach, cone, margin, cfg) {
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
fn rolled_grasp(centre: Point3<f64>, closing: &Unit<Vector3<f64>>, roll: f64) -> Option<Pose> {
    let y = closing.into_inner();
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolled_grasp_zero_is_top_down() {
        let p = rolled_grasp(Point3::origin(), &Vector3::x_axis(), 0.0).unwrap();
        let z = p.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let y = p.rotation * Vector3::y();
        assert!((y - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn rolls_keep_the_closing_axis() {
        for k in 0..8 {
            let c = Vector3::new(0.3, -0.2, 0.9);
            let p = rolled_grasp(Point3::origin(), &Unit::new_normalize(c), k as f64 * 0.7).unwrap();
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
}
