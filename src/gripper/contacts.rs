//! Where the two pads of a gripper touch the object when the jaws close.
//!
//! The closing region is the volume the pads sweep from max opening to shut: in the TCP frame
//! |x| <= pad width / 2, |z| <= pad length / 2, |y| <= max_opening / 2. Each pad starts at max
//! opening, just outside that region (its finger occupies max_opening / 2 < |y| <=
//! max_opening / 2 + finger thickness), and moves towards the centre until it meets the object:
//! the +y pad meets the largest y, the -y pad the smallest. If the object already fills a pad's
//! starting slab, that pad cannot close onto it from outside.
//!
//! Both versions (cloud and mesh) report the same things: the contact point is the centre of
//! the contact patch (the object within [`PATCH_DEPTH`] of the pad's plane when it stops) placed
//! on that plane, and the normal averages the patch's surface normals, pointing into the object.
//! A cloud also refuses a grasp where a pad's patch is only surface running along the closing
//! axis (an edge met end-on): no face there takes the pad's push squarely
//! ([`NoContact::EdgeOnly`]).
//! The mesh version finds where each pad first touches by shape casts checked against the exact
//! overlap test (`first_touch`): the casts alone can stop short of the surface.
//! On a cloud, pads squeezing faces square to the closing axis (each within half the patch depth
//! of its pad's plane over the whole pad face) take the centre of the two patches together: both
//! press one footprint, which a few points per face locate far better than either face's own.

use nalgebra::{Point3, Vector3};
use parry3d::query::{self, Ray, RayCast, ShapeCastOptions};
use parry3d::shape::Cuboid;

use super::{Contact, Gripper};
use crate::cloud::index::PointIndex;
use crate::cloud::ObjectCloud;
use crate::geometry::Pose;
use crate::mesh::shape::{from_parry_vector, to_parry_point, to_parry_pose, to_parry_vector, MeshShape};

/// Depth of the contact patch behind the first contact, m: surface within this of the pad's
/// plane is taken as touching it (a few mm, above the noise of a depth-camera cloud).
pub const PATCH_DEPTH: f64 = 0.003;

/// Rays per pad side when [`close_on_mesh`] samples the contact patch (a grid over the pad).
const PATCH_RAYS: usize = 5;

/// Patch points whose normal is within this of perpendicular to the closing axis are side walls
/// the pad slides along, not faces it presses: cos(60 deg).
const FACING_COS: f64 = 0.5;

/// One of the two pads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pad {
    /// The pad on the +y side of the TCP (it pushes towards -y).
    PlusY,
    /// The pad on the -y side of the TCP (it pushes towards +y).
    MinusY,
}

impl std::fmt::Display for Pad {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Pad::PlusY => "+y",
            Pad::MinusY => "-y",
        })
    }
}

/// The two pad contacts of one gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JawContacts {
    /// `[+y pad, -y pad]` contacts, in the cloud's or mesh's frame.
    pub contacts: [Contact; 2],
    /// Jaw opening at contact, m: the distance between the two pads' planes.
    pub width: f64,
    /// Where the middle between the two pads' planes lies along the closing axis (TCP-frame
    /// y), m. The jaws of both grippers close symmetrically about the TCP: off the middle, one
    /// pad touches first and the object (or the arm) is pushed by this much before the other
    /// does, and a pad whose contact is past the TCP never reaches it.
    pub offset: f64,
}

/// Why closing the jaws at a pose gives no usable pair of contacts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoContact {
    /// The closing region holds no point (no surface, no solid) of the object.
    #[error("nothing of the object lies between the pads at max opening")]
    NothingBetweenPads,
    /// The object already fills one pad's starting place at max opening: that pad cannot close
    /// onto it from outside, only the other pad touches.
    #[error("the object reaches past the {blocked} pad at max opening: only the other pad touches it")]
    OneSided {
        /// The pad whose starting place the object fills.
        blocked: Pad,
    },
    /// The object fills both pads' starting places. `width` is the extent the jaws' reach
    /// shows (a lower bound on the object's width there).
    #[error("the object is at least {width:.4} m across the jaws, wider than the max opening {max:.4} m")]
    TooWide {
        /// Object extent across the jaws within their reach, m (a lower bound).
        width: f64,
        /// The gripper's max opening, m.
        max: f64,
    },
    /// The pads meet the object closer together than the gripper can hold.
    #[error("the object is {width:.4} m across the jaws, narrower than the min opening {min:.4} m")]
    TooNarrow {
        /// Distance between the pads at contact, m.
        width: f64,
        /// The gripper's min opening, m.
        min: f64,
    },
    /// Everything within the patch depth of where a pad stops runs along the closing axis
    /// (surface normals more than 60 deg from it): the pad meets an edge end-on, or a bar
    /// passing under its rim, and presses no face squarely.
    #[error("the {pad} pad meets only surface running along the closing axis (an edge or a side wall): no face to press")]
    EdgeOnly {
        /// The pad.
        pad: Pad,
    },
    /// The finger beyond the pad (between the pad and the palm) meets the object before the
    /// pad does: the jaws stop there, wider than the pads' contacts, and the pad touches
    /// nothing (a pot's flared wall above a rim pinch, a handle's root beside it).
    #[error("the {pad} finger meets the object above its pad, {gap:.4} m before the pad would: the pad does not touch")]
    FingerFirst {
        /// The pad whose finger stops first.
        pad: Pad,
        /// How much earlier along the closing axis the finger stops, m.
        gap: f64,
    },
    /// The cloud's normals do not pair up with its points.
    #[error("the cloud has {points} points but {normals} normals: expected one normal per point")]
    NormalsMismatch {
        /// Number of points.
        points: usize,
        /// Number of normals.
        normals: usize,
    },
}

/// The TCP frame's axes and origin, for moving points in and out of it.
struct TcpFrame {
    origin: Vector3<f64>,
    axes: [Vector3<f64>; 3],
}

impl TcpFrame {
    fn new(tcp: &Pose) -> TcpFrame {
        let r = tcp.rotation.to_rotation_matrix();
        TcpFrame {
            origin: tcp.translation.vector,
            axes: [0, 1, 2].map(|k| r.matrix().column(k).into_owned()),
        }
    }
    fn to_world(&self, x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::from(self.origin + self.axes[0] * x + self.axes[1] * y + self.axes[2] * z)
    }
}

/// The into-object normal of a patch from its surface normals (outward, or of either sign when
/// they come from a cloud), for a pad pushing along `push`.
fn patch_normal(outward_sum: Vector3<f64>, push: &Vector3<f64>) -> Vector3<f64> {
    match (-outward_sum).try_normalize(1e-9) {
        // PCA normals of a thin wall seen from one side can point either way (the sign comes
        // from a viewpoint heuristic, and both faces of the wall are within a few mm): a normal
        // opposing the pad's push is such a flip, so flip it back.
        Some(n) if n.dot(push) < 0.0 => -n,
        Some(n) => n,
        // The patch normals cancel (both faces of a wall thinner than the patch): the pad pushes
        // along its own axis.
        None => *push,
    }
}

/// Closes the jaws at `tcp` on a cloud with outward normals (ObjectCloud's convention).
///
/// Points are moved into the TCP frame once, cheapest test first; a few thousand points cost
/// microseconds. Errors: nothing between the pads; the object filling one pad's starting slab
/// ([`NoContact::OneSided`]) or both ([`NoContact::TooWide`]); width below the min opening;
/// a pad meeting only an edge ([`NoContact::EdgeOnly`]).
pub fn close_on_cloud(g: &Gripper, tcp: &Pose, cloud: &ObjectCloud) -> Result<JawContacts, NoContact> {
    close_on_points(g, tcp, cloud, 0..cloud.points.len())
}

/// [`close_on_cloud`] with `index` (over `cloud.points`) narrowing the points looked at to the
/// sphere around the pads' travel: the same result, without a pass over the whole cloud.
pub fn close_on_indexed_cloud(
    g: &Gripper,
    tcp: &Pose,
    cloud: &ObjectCloud,
    index: &PointIndex,
) -> Result<JawContacts, NoContact> {
    let reach = PadReach::around(g, &Point3::from(tcp.translation.vector), index);
    close_within_reach(g, tcp, cloud, &reach)
}

/// The cloud points the pads of a gripper with its TCP at `centre` can touch, whatever the
/// gripper's orientation: every point within the sphere about the TCP that holds the pads'
/// travel, in cloud order. Grasps that only turn about one TCP position (a snap's rolls about
/// the closing axis) share one, instead of querying the index and sorting for each.
#[derive(Debug, Clone)]
pub struct PadReach {
    centre: Point3<f64>,
    /// How far from `centre` the TCP may be and still have every point the pads can touch.
    slack: f64,
    indices: Vec<usize>,
}

impl PadReach {
    /// The points of `index` within the pads' reach of `centre`.
    pub fn around(g: &Gripper, centre: &Point3<f64>, index: &PointIndex) -> PadReach {
        PadReach::around_within(g, centre, index, 0.0)
    }

    /// The points the pads can touch with the TCP anywhere within `slack` of `centre`: a grasp
    /// moved onto the jaws' middle keeps the points gathered for its first guess.
    pub fn around_within(g: &Gripper, centre: &Point3<f64>, index: &PointIndex, slack: f64) -> PadReach {
        // The whole finger closes, not only its pad: from the fingertip to the palm face.
        let corner = Vector3::new(
            0.5 * g.pad_width(),
            0.5 * g.max_opening() + g.finger_thickness(),
            g.fingertip_z().max(-g.palm_face_z()),
        );
        let slack = slack.max(0.0);
        let mut indices = index.within_any_order(centre, corner.norm() + slack);
        // In cloud order, as the full pass visits them: the contacts' sums come out bit-identical.
        indices.sort_unstable();
        PadReach {
            centre: *centre,
            slack,
            indices,
        }
    }

    /// Whether a TCP at `at` has every point its pads can touch among these.
    pub fn covers(&self, at: &Point3<f64>) -> bool {
        (at - self.centre).norm() <= self.slack + 1e-12
    }
}

/// [`close_on_indexed_cloud`] on points already gathered about the TCP's position.
///
/// Panics if `tcp` is not within `reach`'s slack of its centre: points gathered elsewhere may
/// miss the pads.
pub fn close_within_reach(
    g: &Gripper,
    tcp: &Pose,
    cloud: &ObjectCloud,
    reach: &PadReach,
) -> Result<JawContacts, NoContact> {
    assert!(
        reach.covers(&Point3::from(tcp.translation.vector)),
        "the TCP must be within the slack of the pad reach's centre"
    );
    close_on_points(g, tcp, cloud, reach.indices.iter().copied())
}

/// Closes the jaws on the points of `cloud` at `indices` (ascending), which must include every
/// point in the pads' region.
fn close_on_points(
    g: &Gripper,
    tcp: &Pose,
    cloud: &ObjectCloud,
    indices: impl Iterator<Item = usize>,
) -> Result<JawContacts, NoContact> {
    if cloud.normals.len() != cloud.points.len() {
        return Err(NoContact::NormalsMismatch {
            points: cloud.points.len(),
            normals: cloud.normals.len(),
        });
    }
    let frame = TcpFrame::new(tcp);
    let [ex, ey, ez] = frame.axes;
    let half_w = 0.5 * g.pad_width();
    let half_l = 0.5 * g.pad_length();
    let half_max = 0.5 * g.max_opening();
    let reach = half_max + g.finger_thickness();

    // (index, local x, y, z) of the points between the pads.
    let mut between: Vec<(usize, f64, f64, f64)> = Vec::new();
    let (mut plus_blocked, mut minus_blocked) = (false, false);
    let (mut reach_lo, mut reach_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    // Where the fingers' bare part (palm face to the pad) would stop, closing from max opening.
    let palm_z = g.palm_face_z();
    let (mut finger_hi, mut finger_lo) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in indices {
        let d = cloud.points[i].coords - frame.origin;
        let z = ez.dot(&d);
        if z > half_l || z < palm_z {
            continue;
        }
        let x = ex.dot(&d);
        if x.abs() > half_w {
            continue;
        }
        let y = ey.dot(&d);
        if y.abs() > reach {
            continue;
        }
        if z < -half_l {
            // Beside the bare finger: the open-gripper collision check owns what fills its
            // starting slab; what lies between the fingers stops them as they close.
            if y.abs() <= half_max {
                finger_hi = finger_hi.max(y);
                finger_lo = finger_lo.min(y);
            }
            continue;
        }
        reach_lo = reach_lo.min(y);
        reach_hi = reach_hi.max(y);
        if y > half_max {
            plus_blocked = true;
        } else if y < -half_max {
            minus_blocked = true;
        } else {
            between.push((i, x, y, z));
        }
    }
    if between.is_empty() {
        return Err(NoContact::NothingBetweenPads);
    }
    blocked_error(g, plus_blocked, minus_blocked, reach_hi - reach_lo)?;

    let y_max = between.iter().map(|b| b.2).fold(f64::NEG_INFINITY, f64::max);
    let y_min = between.iter().map(|b| b.2).fold(f64::INFINITY, f64::min);
    // A finger that meets the object above its pad, past the patch depth, stops the jaws there.
    if finger_hi > y_max + PATCH_DEPTH {
        return Err(NoContact::FingerFirst {
            pad: Pad::PlusY,
            gap: finger_hi - y_max,
        });
    }
    if finger_lo < y_min - PATCH_DEPTH {
        return Err(NoContact::FingerFirst {
            pad: Pad::MinusY,
            gap: y_min - finger_lo,
        });
    }
    let width = y_max - y_min;
    if width < g.min_opening() {
        return Err(NoContact::TooNarrow {
            width,
            min: g.min_opening(),
        });
    }
    // Per pad: its plane, its into-object normal, and which of `between` make its patch.
    let patch = |pad: Pad| {
        let (plane, push) = match pad {
            Pad::PlusY => (y_max, -ey),
            Pad::MinusY => (y_min, ey),
        };
        let patch: Vec<usize> = (0..between.len())
            .filter(|&k| (between[k].2 - plane).abs() <= PATCH_DEPTH)
            .collect();
        // Side walls parallel to the closing axis graze the patch near an edge; they do not
        // carry the pad's push, so leave them out. A patch of nothing else is an edge the pad
        // meets end-on or a bar running along the closing axis under its rim: the pad presses
        // nothing squarely there, and which face's normal the contact takes is a guess (the
        // mesh version takes another: a basin's lip held 1.9 times its weight on the cloud and
        // 0.4 on the mesh that way).
        let facing: Vec<usize> = patch
            .into_iter()
            .filter(|&k| cloud.normals[between[k].0].dot(&ey).abs() >= FACING_COS)
            .collect();
        if facing.is_empty() {
            return Err(NoContact::EdgeOnly { pad });
        }
        // Points sample the surface by area; the pad presses on the patch's projection onto
        // its plane. Weighting each normal by its projected share |n . y| makes the average the
        // same quantity the mesh version takes from a grid of rays over the pad face.
        let sn = facing.iter().fold(Vector3::zeros(), |sn, &k| {
            let normal = cloud.normals[between[k].0];
            sn + normal * normal.dot(&ey).abs()
        });
        Ok((plane, patch_normal(sn, &push), facing))
    };
    let (plus, minus) = (patch(Pad::PlusY)?, patch(Pad::MinusY)?);
    let centre = |used: &[usize]| {
        let (sx, sz) = used
            .iter()
            .fold((0.0, 0.0), |(sx, sz), &k| (sx + between[k].1, sz + between[k].3));
        (sx / used.len() as f64, sz / used.len() as f64)
    };
    // A face that stays within the patch depth of the pad's plane over the whole pad face
    // touches the pad wherever it lies under it; when both faces do (a wall square to the
    // closing axis), the two patches are one footprint seen from both sides, and both contacts
    // sit over its centre, on one line along the closing axis. A cloud samples each face with a
    // handful of points, so the two patches' own centres scatter by millimetres across the pad
    // face; two pad forces that far apart make a couple the wrench test would count on, which
    // squeezing one wall does not give (the mesh version finds both centres at one place
    // there). A face tilted further touches only where it comes within the patch depth, a
    // different part of each pad: each contact keeps its own patch's centre. The test asks for
    // half the patch depth across the pad, so that a face tilted a little past it does not
    // pass on a normal a few degrees off (a fused cloud's are), and a wall seen from one side,
    // whose far patch is its own deepest points, keeps the offset a tilted wall has.
    let flat = |normal: &Vector3<f64>| {
        let across = ex.dot(normal).abs() * g.pad_width() + ez.dot(normal).abs() * g.pad_length();
        across <= 0.5 * PATCH_DEPTH * ey.dot(normal).abs()
    };
    let centres = if flat(&plus.1) && flat(&minus.1) {
        // A point in both patches (a part thinner than twice the patch depth) counts once.
        let mut both: Vec<usize> = plus.2.iter().chain(&minus.2).copied().collect();
        both.sort_unstable();
        both.dedup();
        let c = centre(&both);
        [c, c]
    } else {
        [centre(&plus.2), centre(&minus.2)]
    };
    // Both patches hold at least the point that fixed their plane.
    let contact = |(plane, normal, _): &(f64, Vector3<f64>, Vec<usize>), (cx, cz): (f64, f64)| Contact {
        point: frame.to_world(cx, *plane, cz),
        normal: *normal,
    };
    Ok(JawContacts {
        contacts: [contact(&plus, centres[0]), contact(&minus, centres[1])],
        width,
        offset: 0.5 * (y_max + y_min),
    })
}

/// The error for pads whose starting slabs are filled, if any.
fn blocked_error(g: &Gripper, plus: bool, minus: bool, extent: f64) -> Result<(), NoContact> {
    match (plus, minus) {
        (true, true) => Err(NoContact::TooWide {
            width: extent,
            max: g.max_opening(),
        }),
        (true, false) => Err(NoContact::OneSided { blocked: Pad::PlusY }),
        (false, true) => Err(NoContact::OneSided { blocked: Pad::MinusY }),
        (false, false) => Ok(()),
    }
}

/// How far either side of a shape cast's stop the pad is checked against the mesh, m: a stop
/// counts as the first touch when the pad is clear of the mesh this much before it and
/// overlaps it this much after.
const TOUCH_CHECK: f64 = 1e-4;

/// Shape casts resumed from where the previous one stopped short, before [`first_touch`]
/// steps instead.
const RESUMED_CASTS: usize = 8;

/// Step of the stepped sweep that backs up the shape casts, m: under the thinnest part a pad
/// could pass through between steps (the library's walls are 3 mm at least).
const SWEEP_STEP: f64 = 5e-4;

/// Where a pad moving along its push first touches the mesh: its travel from the start (m) and
/// the shape cast's hit there, or `None` if it meets nothing within `reach`.
///
/// parry's cuboid-versus-trimesh cast can stop centimetres short of any surface (its GJK ray
/// cast gives up on a lower bound it cannot refine; seen on a bucket's ear pinch, where the pad
/// stopped 13 mm from the bucket wall beside it, its witness points 13 mm apart). Each stop is
/// checked with the overlap test, which is exact: short stops resume the cast from there,
/// and past a few of them (or a stop inside the solid) the pad steps from its last free place
/// and bisects.
fn first_touch(
    cast: impl Fn(f64) -> Option<query::ShapeCastHit>,
    overlaps: impl Fn(f64) -> bool,
    reach: f64,
) -> Option<(f64, query::ShapeCastHit)> {
    let mut free = 0.0;
    let mut hit = cast(free)?;
    for _ in 0..RESUMED_CASTS {
        let stop = free + hit.time_of_impact as f64;
        if overlaps(stop - TOUCH_CHECK) {
            break;
        }
        if overlaps(stop + TOUCH_CHECK) {
            return Some((stop, hit));
        }
        free = stop;
        hit = cast(free)?;
    }
    // Step from the last place known free to the first overlap, then bisect between them.
    let mut t = free;
    while !overlaps(t) {
        t += SWEEP_STEP;
        if t > reach {
            return None;
        }
    }
    let (mut lo, mut hi) = ((t - SWEEP_STEP).max(free), t);
    while hi - lo > 0.1 * TOUCH_CHECK {
        let mid = 0.5 * (lo + hi);
        if overlaps(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    // The witness and triangle of a cast from just short of the touch; the last cast's if
    // that one finds nothing.
    Some((lo, cast(lo).unwrap_or(hit)))
}

/// Closes the jaws at `tcp` on a triangle mesh (in the same frame as `tcp`).
///
/// Each pad (a box of the pad's face by the finger's thickness) is swept by a parry shape cast
/// from max opening towards and across the centre; its first hit fixes the pad's plane. A grid
/// of rays over the pad face then finds the contact patch; the normal is the patch triangles'
/// face normals averaged and turned into the object. Same errors as [`close_on_cloud`].
pub fn close_on_mesh(g: &Gripper, tcp: &Pose, mesh: &MeshShape) -> Result<JawContacts, NoContact> {
    let frame = TcpFrame::new(tcp);
    let ey = frame.axes[1];
    let half_w = 0.5 * g.pad_width();
    let half_l = 0.5 * g.pad_length();
    let half_max = 0.5 * g.max_opening();
    let half_t = 0.5 * g.finger_thickness();

    let region = Vector3::new(half_w, half_max, half_l);
    if !mesh.box_hits(tcp, &region, 0.0) {
        return Err(NoContact::NothingBetweenPads);
    }
    let pad_half = Vector3::new(half_w, half_t, half_l);
    // The bare finger between the palm face and the pad, when the finger is longer than it.
    let bare_len = -half_l - g.palm_face_z();
    let bare_half = Vector3::new(half_w, half_t, 0.5 * bare_len);
    let bare_z = -half_l - 0.5 * bare_len;
    let start_at = |pad: Pad, z: f64| {
        let y = half_max + half_t;
        let y = if pad == Pad::PlusY { y } else { -y };
        tcp * nalgebra::Translation3::new(0.0, y, z)
    };
    let start = |pad: Pad| start_at(pad, 0.0);
    let plus_blocked = mesh.box_hits(&start(Pad::PlusY), &pad_half, 0.0);
    let minus_blocked = mesh.box_hits(&start(Pad::MinusY), &pad_half, 0.0);
    blocked_error(g, plus_blocked, minus_blocked, 2.0 * (half_max + 2.0 * half_t))?;

    let identity = parry3d::math::Pose::identity();
    let options = ShapeCastOptions {
        max_time_of_impact: g.max_opening() as f32,
        stop_at_penetration: true,
        ..ShapeCastOptions::default()
    };
    // Per box (a pad, or the bare finger above it): how far it travels before it first touches
    // the mesh, and the shape cast's hit there.
    let travel = |pad: Pad, half: &Vector3<f64>, z: f64| {
        let cuboid = Cuboid::new(to_parry_vector(half));
        let push = if pad == Pad::PlusY { -ey } else { ey };
        let at = |t: f64| {
            let mut pose = start_at(pad, z);
            pose.translation.vector += push * t;
            pose
        };
        let cast = |t: f64| {
            query::cast_shapes(
                &to_parry_pose(&at(t)),
                to_parry_vector(&push),
                &cuboid,
                &identity,
                parry3d::math::Vector::ZERO,
                mesh.trimesh(),
                ShapeCastOptions {
                    max_time_of_impact: (g.max_opening() - t).max(0.0) as f32,
                    ..options
                },
            )
            .expect("parry answers cuboid-versus-trimesh shape casts")
        };
        let overlaps = |t: f64| mesh.box_hits(&at(t), half, 0.0);
        first_touch(cast, overlaps, g.max_opening()).map(|(t, hit)| (t, hit, push))
    };
    // Per pad: the plane's local y where it stops, its push, and the cast's hit for a fallback.
    let sweep = |pad: Pad| {
        let (t, hit, push) = travel(pad, &pad_half, 0.0)?;
        let plane = if pad == Pad::PlusY {
            half_max - t
        } else {
            -half_max + t
        };
        Some((plane, push, hit))
    };
    // The bare finger stopping on the object before its pad does stops the jaws there. One
    // already in the solid at max opening is the open-gripper collision check's to refuse.
    let finger_first = |pad: Pad, pad_plane: f64| {
        if bare_len <= 0.0 || mesh.box_hits(&start_at(pad, bare_z), &bare_half, 0.0) {
            return Ok(());
        }
        let pad_travel = if pad == Pad::PlusY {
            half_max - pad_plane
        } else {
            half_max + pad_plane
        };
        match travel(pad, &bare_half, bare_z) {
            Some((t, _, _)) if t < pad_travel - PATCH_DEPTH => Err(NoContact::FingerFirst {
                pad,
                gap: pad_travel - t,
            }),
            _ => Ok(()),
        }
    };
    let (Some(plus), Some(minus)) = (sweep(Pad::PlusY), sweep(Pad::MinusY)) else {
        // The region touches the solid but neither sweep met its surface within reach: only
        // f32 rounding at the region's very edge does this.
        return Err(NoContact::NothingBetweenPads);
    };
    finger_first(Pad::PlusY, plus.0)?;
    finger_first(Pad::MinusY, minus.0)?;
    let width = plus.0 - minus.0;
    if width < g.min_opening() {
        return Err(NoContact::TooNarrow {
            width,
            min: g.min_opening(),
        });
    }
    let offset = 0.5 * (plus.0 + minus.0);
    let contact = |(plane, push, hit): (f64, Vector3<f64>, query::ShapeCastHit)| {
        // Rays from the pad's starting face, along its push, over a grid of the pad face.
        let face = if push.dot(&ey) < 0.0 { half_max } else { -half_max };
        let depth = (plane - face).abs() + PATCH_DEPTH;
        let (mut n, mut sx, mut sz, mut sn) = (0usize, 0.0, 0.0, Vector3::zeros());
        for i in 0..PATCH_RAYS {
            for j in 0..PATCH_RAYS {
                let x = half_w * (2.0 * (i as f64 + 0.5) / PATCH_RAYS as f64 - 1.0);
                let z = half_l * (2.0 * (j as f64 + 0.5) / PATCH_RAYS as f64 - 1.0);
                let ray = Ray::new(
                    to_parry_point(&frame.to_world(x, face, z)),
                    to_parry_vector(&push),
                );
                let identity = parry3d::math::Pose::identity();
                if let Some(h) = mesh
                    .trimesh()
                    .cast_ray_and_get_normal(&identity, &ray, depth as f32, true)
                {
                    let outward = mesh.face_normal(h.subshape as usize);
                    // Rays that graze a side wall hit it nearly edge-on: not the pressed face.
                    if outward.dot(&ey).abs() >= FACING_COS {
                        n += 1;
                        sx += x;
                        sz += z;
                        sn += outward;
                    }
                }
            }
        }
        if n > 0 {
            Contact {
                point: frame.to_world(sx / n as f64, plane, sz / n as f64),
                normal: patch_normal(sn, &push),
            }
        } else {
            // The pad met an edge or a corner between the rays: the shape cast's witness and
            // the triangle it hit (the push itself if parry names no triangle of ours).
            let triangle = hit.subshape2 as usize;
            let outward = if triangle < mesh.mesh().triangles.len() {
                mesh.face_normal(triangle)
            } else {
                -push
            };
            Contact {
                point: Point3::from(from_parry_vector(hit.witness2)),
                normal: patch_normal(outward, &push),
            }
        }
    };
    Ok(JawContacts {
        contacts: [contact(plus), contact(minus)],
        width,
        offset,
    })
}
