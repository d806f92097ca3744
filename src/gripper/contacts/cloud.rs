//! Closing the jaws on a cloud: one pass moves the points near the pads into the TCP frame, the
//! pads stop at the outermost points between them, and each contact sits over its patch.

use nalgebra::{Point3, Vector3};

use super::{
    blocked_error, patch_normal, JawContacts, NoContact, Pad, PadStops, TcpFrame, FACING_COS, PATCH_DEPTH,
};
use crate::cloud::index::PointIndex;
use crate::cloud::ObjectCloud;
use crate::geometry::Pose;
use crate::gripper::{Contact, Gripper};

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
    let region = CloudRegion::scan(g, &frame, cloud, indices);
    if region.between.is_empty() {
        return Err(NoContact::NothingBetweenPads);
    }
    blocked_error(
        g,
        region.plus_blocked,
        region.minus_blocked,
        region.reach_hi - region.reach_lo,
    )?;
    let stops = region.pad_stops();
    region.finger_first(&stops)?;
    let width = stops.opening(g)?;
    let ey = frame.axes[1];
    let plus = region.patch(cloud, Pad::PlusY, &stops, &ey)?;
    let minus = region.patch(cloud, Pad::MinusY, &stops, &ey)?;
    let centres = region.contact_centres(g, &frame, &plus, &minus);
    let contacts = [
        plus.contact(&frame, centres[0]),
        minus.contact(&frame, centres[1]),
    ];
    Ok(stops.jaw_contacts(contacts, width))
}

/// The cloud points a gripper's jaws close on, in its TCP frame, and what lies beside them.
struct CloudRegion {
    /// (index, local x, y, z) of the points between the pads.
    between: Vec<(usize, f64, f64, f64)>,
    /// Whether points fill the +y pad's starting slab.
    plus_blocked: bool,
    /// Whether points fill the -y pad's starting slab.
    minus_blocked: bool,
    /// The lowest local y of the points within the jaws' reach beside the pads.
    reach_lo: f64,
    /// The highest such y.
    reach_hi: f64,
    /// Where the +y finger's bare part (palm face to the pad) would stop, closing from max
    /// opening: the highest local y between the fingers beside it.
    finger_hi: f64,
    /// Where the -y finger's bare part would stop: the lowest such y.
    finger_lo: f64,
}

impl CloudRegion {
    /// One pass over the points at `indices`, cheapest test first.
    fn scan(
        g: &Gripper,
        frame: &TcpFrame,
        cloud: &ObjectCloud,
        indices: impl Iterator<Item = usize>,
    ) -> CloudRegion {
        let [ex, ey, ez] = frame.axes;
        let half_w = 0.5 * g.pad_width();
        let half_l = 0.5 * g.pad_length();
        let half_max = 0.5 * g.max_opening();
        let reach = half_max + g.finger_thickness();
        let palm_z = g.palm_face_z();
        let mut region = CloudRegion {
            between: Vec::new(),
            plus_blocked: false,
            minus_blocked: false,
            reach_lo: f64::INFINITY,
            reach_hi: f64::NEG_INFINITY,
            finger_hi: f64::NEG_INFINITY,
            finger_lo: f64::INFINITY,
        };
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
                    region.finger_hi = region.finger_hi.max(y);
                    region.finger_lo = region.finger_lo.min(y);
                }
                continue;
            }
            region.reach_lo = region.reach_lo.min(y);
            region.reach_hi = region.reach_hi.max(y);
            if y > half_max {
                region.plus_blocked = true;
            } else if y < -half_max {
                region.minus_blocked = true;
            } else {
                region.between.push((i, x, y, z));
            }
        }
        region
    }

    /// Each pad stops at the first point it meets: the largest y between the pads, the smallest.
    fn pad_stops(&self) -> PadStops {
        PadStops {
            plus: self.between.iter().map(|b| b.2).fold(f64::NEG_INFINITY, f64::max),
            minus: self.between.iter().map(|b| b.2).fold(f64::INFINITY, f64::min),
        }
    }

    /// A finger that meets the object above its pad, past the patch depth, stops the jaws there.
    fn finger_first(&self, stops: &PadStops) -> Result<(), NoContact> {
        if self.finger_hi > stops.plus + PATCH_DEPTH {
            return Err(NoContact::FingerFirst {
                pad: Pad::PlusY,
                gap: self.finger_hi - stops.plus,
            });
        }
        if self.finger_lo < stops.minus - PATCH_DEPTH {
            return Err(NoContact::FingerFirst {
                pad: Pad::MinusY,
                gap: stops.minus - self.finger_lo,
            });
        }
        Ok(())
    }

    /// `pad`'s contact patch: its plane, its into-object normal, and which of `between` make it.
    fn patch(
        &self,
        cloud: &ObjectCloud,
        pad: Pad,
        stops: &PadStops,
        ey: &Vector3<f64>,
    ) -> Result<CloudPatch, NoContact> {
        let (plane, push) = (stops.plane(pad), pad.push(ey));
        let between = &self.between;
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
            .filter(|&k| cloud.normals[between[k].0].dot(ey).abs() >= FACING_COS)
            .collect();
        if facing.is_empty() {
            return Err(NoContact::EdgeOnly { pad });
        }
        // Points sample the surface by area; the pad presses on the patch's projection onto
        // its plane. Weighting each normal by its projected share |n . y| makes the average the
        // same quantity the mesh version takes from a grid of rays over the pad face.
        let sn = facing.iter().fold(Vector3::zeros(), |sn, &k| {
            let normal = cloud.normals[between[k].0];
            sn + normal * normal.dot(ey).abs()
        });
        Ok(CloudPatch {
            plane,
            normal: patch_normal(sn, &push),
            facing,
        })
    }

    /// The mean local (x, z) of the points of `between` at `used`.
    fn centre(&self, used: &[usize]) -> (f64, f64) {
        let (sx, sz) = used.iter().fold((0.0, 0.0), |(sx, sz), &k| {
            (sx + self.between[k].1, sz + self.between[k].3)
        });
        (sx / used.len() as f64, sz / used.len() as f64)
    }

    /// Where on each pad's plane its contact sits: local (x, z) of the +y pad's, the -y pad's.
    ///
    /// A face that stays within the patch depth of the pad's plane over the whole pad face
    /// touches the pad wherever it lies under it; when both faces do (a wall square to the
    /// closing axis), the two patches are one footprint seen from both sides, and both contacts
    /// sit over its centre, on one line along the closing axis. A cloud samples each face with a
    /// handful of points, so the two patches' own centres scatter by millimetres across the pad
    /// face; two pad forces that far apart make a couple the wrench test would count on, which
    /// squeezing one wall does not give (the mesh version finds both centres at one place
    /// there). A face tilted further touches only where it comes within the patch depth, a
    /// different part of each pad: each contact keeps its own patch's centre. The test asks for
    /// half the patch depth across the pad, so that a face tilted a little past it does not
    /// pass on a normal a few degrees off (a fused cloud's are), and a wall seen from one side,
    /// whose far patch is its own deepest points, keeps the offset a tilted wall has.
    fn contact_centres(
        &self,
        g: &Gripper,
        frame: &TcpFrame,
        plus: &CloudPatch,
        minus: &CloudPatch,
    ) -> [(f64, f64); 2] {
        let [ex, ey, ez] = frame.axes;
        let flat = |normal: &Vector3<f64>| {
            let across = ex.dot(normal).abs() * g.pad_width() + ez.dot(normal).abs() * g.pad_length();
            across <= 0.5 * PATCH_DEPTH * ey.dot(normal).abs()
        };
        if flat(&plus.normal) && flat(&minus.normal) {
            // A point in both patches (a part thinner than twice the patch depth) counts once.
            let mut both: Vec<usize> = plus.facing.iter().chain(&minus.facing).copied().collect();
            both.sort_unstable();
            both.dedup();
            let c = self.centre(&both);
            [c, c]
        } else {
            [self.centre(&plus.facing), self.centre(&minus.facing)]
        }
    }
}

/// A pad's contact patch on a cloud.
struct CloudPatch {
    /// The pad's plane, local y.
    plane: f64,
    /// The into-object normal.
    normal: Vector3<f64>,
    /// Which of the region's points between the pads make the patch (those facing the pad);
    /// never empty: a patch without one is [`NoContact::EdgeOnly`].
    facing: Vec<usize>,
}

impl CloudPatch {
    /// The contact at local (x, z) `centre` on the patch's plane.
    fn contact(&self, frame: &TcpFrame, (cx, cz): (f64, f64)) -> Contact {
        Contact {
            point: frame.to_world(cx, self.plane, cz),
            normal: self.normal,
        }
    }
}
