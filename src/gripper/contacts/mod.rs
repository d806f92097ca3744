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

use super::{Contact, Gripper};
use crate::geometry::Pose;

mod cloud;
mod mesh;

pub use cloud::{close_on_cloud, close_on_indexed_cloud, close_within_reach, PadReach};
pub use mesh::close_on_mesh;

/// Depth of the contact patch behind the first contact, m: surface within this of the pad's
/// plane is taken as touching it (a few mm, above the noise of a depth-camera cloud).
pub const PATCH_DEPTH: f64 = 0.003;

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

impl Pad {
    /// The direction this pad pushes in, for the TCP's closing axis `ey`.
    fn push(self, ey: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Pad::PlusY => -ey,
            Pad::MinusY => *ey,
        }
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

/// Where the two pads' planes stop, closing onto the object: TCP-frame y, m.
#[derive(Debug, Clone, Copy)]
struct PadStops {
    plus: f64,
    minus: f64,
}

impl PadStops {
    /// The plane where `pad` stops.
    fn plane(&self, pad: Pad) -> f64 {
        match pad {
            Pad::PlusY => self.plus,
            Pad::MinusY => self.minus,
        }
    }

    /// The jaw opening between the stops, or why the gripper cannot hold so narrow an object.
    fn opening(&self, g: &Gripper) -> Result<f64, NoContact> {
        let width = self.plus - self.minus;
        if width < g.min_opening() {
            return Err(NoContact::TooNarrow {
                width,
                min: g.min_opening(),
            });
        }
        Ok(width)
    }

    /// The jaws' contacts at these stops, `width` apart.
    fn jaw_contacts(&self, contacts: [Contact; 2], width: f64) -> JawContacts {
        JawContacts {
            contacts,
            width,
            offset: 0.5 * (self.plus + self.minus),
        }
    }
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
