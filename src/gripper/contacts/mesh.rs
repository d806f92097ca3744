//! Closing the jaws on a triangle mesh: each pad's box is swept by shape casts checked against
//! the exact overlap test, and a grid of rays over the pad face finds its contact patch.

use nalgebra::{Point3, Vector3};
use parry3d::query::{self, Ray, RayCast, ShapeCastOptions};
use parry3d::shape::Cuboid;

use super::{
    blocked_error, patch_normal, JawContacts, NoContact, Pad, PadStops, TcpFrame, FACING_COS, PATCH_DEPTH,
};
use crate::geometry::Pose;
use crate::gripper::{Contact, Gripper};
use crate::mesh::shape::{from_parry_vector, to_parry_point, to_parry_pose, to_parry_vector, MeshShape};

/// Rays per pad side when [`close_on_mesh`] samples the contact patch (a grid over the pad).
const PATCH_RAYS: usize = 5;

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
/// face normals averaged and turned into the object. Same errors as
/// [`close_on_cloud`](super::close_on_cloud).
pub fn close_on_mesh(g: &Gripper, tcp: &Pose, mesh: &MeshShape) -> Result<JawContacts, NoContact> {
    let jaws = MeshJaws::new(g, tcp, mesh);
    let region = Vector3::new(jaws.half_w, jaws.half_max, jaws.half_l);
    if !mesh.box_hits(tcp, &region, 0.0) {
        return Err(NoContact::NothingBetweenPads);
    }
    let plus_blocked = mesh.box_hits(&jaws.start_at(Pad::PlusY, 0.0), &jaws.pad_half, 0.0);
    let minus_blocked = mesh.box_hits(&jaws.start_at(Pad::MinusY, 0.0), &jaws.pad_half, 0.0);
    blocked_error(
        g,
        plus_blocked,
        minus_blocked,
        2.0 * (jaws.half_max + 2.0 * jaws.half_t),
    )?;
    let (Some(plus), Some(minus)) = (jaws.sweep(Pad::PlusY), jaws.sweep(Pad::MinusY)) else {
        // The region touches the solid but neither sweep met its surface within reach: only
        // f32 rounding at the region's very edge does this.
        return Err(NoContact::NothingBetweenPads);
    };
    jaws.finger_first(Pad::PlusY, plus.plane)?;
    jaws.finger_first(Pad::MinusY, minus.plane)?;
    let stops = PadStops {
        plus: plus.plane,
        minus: minus.plane,
    };
    let width = stops.opening(g)?;
    Ok(stops.jaw_contacts([jaws.contact(&plus), jaws.contact(&minus)], width))
}

/// A gripper's pads and bare fingers at a TCP, closing on a mesh.
struct MeshJaws<'a> {
    g: &'a Gripper,
    tcp: &'a Pose,
    mesh: &'a MeshShape,
    frame: TcpFrame,
    half_w: f64,
    half_l: f64,
    half_max: f64,
    half_t: f64,
    /// Half extents of a pad's box.
    pad_half: Vector3<f64>,
    /// Length of the bare finger between the palm face and the pad, when the finger is longer
    /// than the pad.
    bare_len: f64,
    /// Half extents of the bare finger's box.
    bare_half: Vector3<f64>,
    /// Local z of the bare finger's centre.
    bare_z: f64,
}

/// Where a pad stops on a mesh.
struct MeshStop {
    /// The pad's plane, local y.
    plane: f64,
    /// The direction the pad pushes in.
    push: Vector3<f64>,
    /// The shape cast's hit there, for a fallback contact.
    hit: query::ShapeCastHit,
}

impl<'a> MeshJaws<'a> {
    fn new(g: &'a Gripper, tcp: &'a Pose, mesh: &'a MeshShape) -> MeshJaws<'a> {
        let half_w = 0.5 * g.pad_width();
        let half_l = 0.5 * g.pad_length();
        let half_t = 0.5 * g.finger_thickness();
        let bare_len = -half_l - g.palm_face_z();
        MeshJaws {
            g,
            tcp,
            mesh,
            frame: TcpFrame::new(tcp),
            half_w,
            half_l,
            half_max: 0.5 * g.max_opening(),
            half_t,
            pad_half: Vector3::new(half_w, half_t, half_l),
            bare_len,
            bare_half: Vector3::new(half_w, half_t, 0.5 * bare_len),
            bare_z: -half_l - 0.5 * bare_len,
        }
    }

    /// The pose of a box of `pad`'s finger centred at local `z`, at max opening.
    fn start_at(&self, pad: Pad, z: f64) -> Pose {
        let y = self.half_max + self.half_t;
        let y = if pad == Pad::PlusY { y } else { -y };
        self.tcp * nalgebra::Translation3::new(0.0, y, z)
    }

    /// How far a box of `pad`'s finger (half extents `half`, centred at local `z`) travels
    /// before it first touches the mesh, and the shape cast's hit there.
    fn travel(&self, pad: Pad, half: &Vector3<f64>, z: f64) -> Option<(f64, query::ShapeCastHit)> {
        let (g, mesh) = (self.g, self.mesh);
        let cuboid = Cuboid::new(to_parry_vector(half));
        let push = pad.push(&self.frame.axes[1]);
        let at = |t: f64| {
            let mut pose = self.start_at(pad, z);
            pose.translation.vector += push * t;
            pose
        };
        let options = ShapeCastOptions {
            max_time_of_impact: g.max_opening() as f32,
            stop_at_penetration: true,
            ..ShapeCastOptions::default()
        };
        let cast = |t: f64| {
            query::cast_shapes(
                &to_parry_pose(&at(t)),
                to_parry_vector(&push),
                &cuboid,
                &parry3d::math::Pose::identity(),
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
        first_touch(cast, overlaps, g.max_opening())
    }

    /// Where `pad` stops, or `None` if it meets nothing within its reach.
    fn sweep(&self, pad: Pad) -> Option<MeshStop> {
        let (t, hit) = self.travel(pad, &self.pad_half, 0.0)?;
        let plane = if pad == Pad::PlusY {
            self.half_max - t
        } else {
            -self.half_max + t
        };
        Some(MeshStop {
            plane,
            push: pad.push(&self.frame.axes[1]),
            hit,
        })
    }

    /// The bare finger stopping on the object before its pad does stops the jaws there. One
    /// already in the solid at max opening is the open-gripper collision check's to refuse.
    fn finger_first(&self, pad: Pad, pad_plane: f64) -> Result<(), NoContact> {
        if self.bare_len <= 0.0
            || self
                .mesh
                .box_hits(&self.start_at(pad, self.bare_z), &self.bare_half, 0.0)
        {
            return Ok(());
        }
        let pad_travel = if pad == Pad::PlusY {
            self.half_max - pad_plane
        } else {
            self.half_max + pad_plane
        };
        match self.travel(pad, &self.bare_half, self.bare_z) {
            Some((t, _)) if t < pad_travel - PATCH_DEPTH => Err(NoContact::FingerFirst {
                pad,
                gap: pad_travel - t,
            }),
            _ => Ok(()),
        }
    }

    /// The contact of a pad stopped at `stop`: its patch's, or the shape cast's where no ray
    /// finds a patch.
    fn contact(&self, stop: &MeshStop) -> Contact {
        self.patch_contact(stop)
            .unwrap_or_else(|| self.cast_contact(stop))
    }

    /// The contact over the patch that a grid of rays from the pad's starting face, along its
    /// push, finds over the pad face; `None` when no ray meets a face the pad presses.
    fn patch_contact(&self, stop: &MeshStop) -> Option<Contact> {
        let (mesh, ey, push) = (self.mesh, self.frame.axes[1], stop.push);
        let face = if push.dot(&ey) < 0.0 {
            self.half_max
        } else {
            -self.half_max
        };
        let depth = (stop.plane - face).abs() + PATCH_DEPTH;
        let (mut n, mut sx, mut sz, mut sn) = (0usize, 0.0, 0.0, Vector3::zeros());
        for i in 0..PATCH_RAYS {
            for j in 0..PATCH_RAYS {
                let x = self.half_w * (2.0 * (i as f64 + 0.5) / PATCH_RAYS as f64 - 1.0);
                let z = self.half_l * (2.0 * (j as f64 + 0.5) / PATCH_RAYS as f64 - 1.0);
                let ray = Ray::new(
                    to_parry_point(&self.frame.to_world(x, face, z)),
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
        (n > 0).then(|| Contact {
            point: self.frame.to_world(sx / n as f64, stop.plane, sz / n as f64),
            normal: patch_normal(sn, &push),
        })
    }

    /// The pad met an edge or a corner between the rays: the shape cast's witness and the
    /// triangle it hit (the push itself if parry names no triangle of ours).
    fn cast_contact(&self, stop: &MeshStop) -> Contact {
        let triangle = stop.hit.subshape2 as usize;
        let outward = if triangle < self.mesh.mesh().triangles.len() {
            self.mesh.face_normal(triangle)
        } else {
            -stop.push
        };
        Contact {
            point: Point3::from(from_parry_vector(stop.hit.witness2)),
            normal: patch_normal(outward, &stop.push),
        }
    }
}
