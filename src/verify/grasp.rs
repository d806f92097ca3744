//! The single-grasp checks: the jaws close centred on the cloud, the open gripper and its
//! approach clear the cloud and the table, and on camera clouds lie in space a camera saw empty.

use super::*;

/// `tcp` backed off by `distance` along its approach (-z of the TCP frame).
pub fn backed_off(tcp: &Pose, distance: f64) -> Pose {
    tcp * Translation3::new(0.0, 0.0, -distance)
}

/// Why a single grasp was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraspReject {
    /// The jaws do not close on the cloud with both pads (or the width is out of range).
    NoContact,
    /// A contact normal lies outside the friction cone of the closing axis.
    OutsideFrictionCone,
    /// The open gripper hits the cloud at the grasp or along its approach.
    Collision,
    /// The open gripper would go below the table top.
    BelowTable,
    /// Part of the open gripper, at the grasp or along its approach, or part of the space a pad
    /// crosses as the jaws close onto their contacts, is where no camera saw empty space
    /// (hidden behind what they saw, or outside their views), or a pad presses a face no camera
    /// saw from the pad's side ([`FreeSpace::sees_face`]).
    Unobserved,
    /// On a fused partial view, a contact's normal is not the same at the two scales of the
    /// contact-normal check ([`ContactNormalCheck`]): the surface there is not known well
    /// enough to trust a friction cone on it.
    UnsteadyNormal,
    /// The TCP is more than [`MAX_TCP_OFFSET`] off the middle between the pads' contacts along
    /// the closing axis. Both jaws close symmetrically about the TCP: one pad would touch first
    /// and push the object that far, and a pad whose contact lies past the TCP never touches.
    OffCentre,
}

impl GraspReject {
    /// How many reasons there are (the length of per-reason counters).
    pub const COUNT: usize = 7;

    /// The reason in a few words, for logs and summaries.
    pub fn describe(self) -> &'static str {
        match self {
            GraspReject::NoContact => "no two-pad contact within the opening",
            GraspReject::OutsideFrictionCone => "outside the friction cone",
            GraspReject::Collision => "collides on the approach",
            GraspReject::BelowTable => "below the table",
            GraspReject::Unobserved => "in unobserved space",
            GraspReject::UnsteadyNormal => "unsteady contact normal",
            GraspReject::OffCentre => "TCP off the jaws' middle",
        }
    }

    /// Every reason, in counter order.
    pub const ALL: [GraspReject; GraspReject::COUNT] = [
        GraspReject::NoContact,
        GraspReject::OutsideFrictionCone,
        GraspReject::Collision,
        GraspReject::BelowTable,
        GraspReject::Unobserved,
        GraspReject::UnsteadyNormal,
        GraspReject::OffCentre,
    ];
}

const _: () = assert!(GraspReject::OffCentre as usize + 1 == GraspReject::COUNT);

/// Farthest the TCP may lie from the middle between the two pads' contact planes, m: about
/// what a gripper's compliance and the arm's repeatability take up.
pub const MAX_TCP_OFFSET: f64 = 0.0015;

/// On a fused partial view, normals come from depth noise over one radius, and on parts
/// narrower than that radius (a 1.65 cm drone-frame arm under a 2 cm radius) they come out
/// tilted by as much as the faces are: the friction cones, and the wrench test, are then on
/// a surface that is not there. A pad contact counts only where the cloud's normal and the
/// PCA normals of the points within each of `radii` agree within `max_angle`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactNormalCheck {
    /// The two radii, m.
    pub radii: [f64; 2],
    /// Largest angle between any two of the three normals, rad (sign ignored).
    pub max_angle: f64,
}

impl ContactNormalCheck {
    /// Whether the normal at `contact` is the same at both scales and as the cloud's.
    pub fn steady(&self, scene: &CloudScene, contact: &Contact) -> bool {
        let at = |radius: f64| {
            let near = scene.index.within_any_order(&contact.point, radius);
            pca_normal(near.iter().map(|&i| scene.cloud.points[i]))
        };
        let cos = self.max_angle.cos();
        match (at(self.radii[0]), at(self.radii[1])) {
            (Some(a), Some(b)) => [a.dot(&b), a.dot(&contact.normal), b.dot(&contact.normal)]
                .iter()
                .all(|c| c.abs() >= cos),
            _ => false,
        }
    }
}

/// Spacing of the points checked for free space over the open gripper's boxes, m.
pub const FREE_SPACE_SAMPLE_SPACING: f64 = 0.005;

/// Points over the surfaces of the open gripper's three boxes swept along the approach by
/// `backoff` (each box grown by that much along -z: the union of its poses on the way in), at
/// most `spacing` apart, in the TCP frame; the fingers' first (they go closest to the object).
pub fn swept_gripper_samples(g: &Gripper, backoff: f64, spacing: f64) -> Vec<Point3<f64>> {
    let parts = g.parts(&Pose::identity(), g.max_opening());
    let mut out = Vec::new();
    for part in [&parts[1], &parts[2], &parts[0]] {
        let c = part.pose.translation.vector;
        let h = part.half_extents;
        let lo = [c.x - h.x, c.y - h.y, c.z - h.z - backoff.max(0.0)];
        let hi = [c.x + h.x, c.y + h.y, c.z + h.z];
        let steps: Vec<usize> = (0..3)
            .map(|i| (((hi[i] - lo[i]) / spacing).ceil() as usize).max(1))
            .collect();
        let at = |i: usize, k: usize| lo[i] + (hi[i] - lo[i]) * k as f64 / steps[i] as f64;
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [lo[axis], hi[axis]] {
                for i in 0..=steps[a] {
                    for j in 0..=steps[b] {
                        let mut p = [0.0; 3];
                        p[axis] = side;
                        p[a] = at(a, i);
                        p[b] = at(b, j);
                        out.push(Point3::from(p));
                    }
                }
            }
        }
    }
    out
}

/// Points of the space the two pads sweep as the jaws close from max opening onto their
/// contact planes (`planes`: the +y and the -y pad's plane, TCP-frame y), at most `spacing`
/// apart over each pad face, in layers from its open position down to `stop` short of its
/// contact; TCP frame.
///
/// A pad that stops on a surface some camera saw from the pad's own side has crossed seen-empty
/// space. One that stops on the back of a surface seen from the other side (the cloud's points
/// are all the cameras returned, so a pad on an unseen side meets the seen face from behind)
/// crossed hidden space: the real surface on its side may be anywhere in it (a 2 cm bar seen
/// from above and one side gave cloud contacts 1 cm apart and a pair that held 1.2-1.5 times
/// its weight on the cloud and none on the mesh). The last layer must come close to the contact:
/// on a rod thinner than twice the free-space margin plus `stop`, a pad stopping on the seen
/// flank of its upper half has risen through the hidden lower half within that distance of its
/// plane (a drone frame's 18 mm arms).
pub fn pad_travel_samples(g: &Gripper, planes: [f64; 2], spacing: f64, stop: f64) -> Vec<Point3<f64>> {
    let (half_w, half_l, open) = (0.5 * g.pad_width(), 0.5 * g.pad_length(), 0.5 * g.max_opening());
    let grid = |half: f64| {
        let n = ((2.0 * half / spacing).ceil() as usize).max(1);
        (0..=n).map(move |k| -half + 2.0 * half * k as f64 / n as f64)
    };
    let mut out = Vec::new();
    for (plane, side) in [(planes[0], 1.0), (planes[1], -1.0)] {
        // Distance the pad travels from its open position to `stop` before its plane.
        let travel = open - side * plane - stop;
        if travel <= 0.0 {
            continue;
        }
        let layers = (travel / spacing).ceil() as usize;
        for k in 0..=layers {
            let y = side * (open - travel * k as f64 / layers as f64);
            for x in grid(half_w) {
                for z in grid(half_l) {
                    out.push(Point3::new(x, y, z));
                }
            }
        }
    }
    out
}

/// Closes gripper `g` at `tcp` on the cloud and checks the grasp: both pads touch, the width is
/// within the gripper's range, the open gripper stays above the table and clear of the cloud at
/// the grasp and along its approach, and, when the scene has a free-space model, in space some
/// camera saw empty at the grasp and along its approach, with the pads' travel onto their
/// contacts seen empty too ([`pad_travel_samples`]) and the faces they press seen from the pads'
/// side ([`FreeSpace::sees_face`]). With `antipodal_cone` (half-angle, rad) both contact normals
/// must also lie within it of the closing axis; without it the pair's wrench test alone judges the
/// contacts, which is all a dual-arm grasp needs (one gripper need not hold the object alone).
/// `backoff` is the length of the approach checked, m (the analytic sampler's
/// `backoff_distance`).
pub fn grasp_on_cloud(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    antipodal_cone: Option<f64>,
    margin: f64,
    backoff: f64,
) -> Result<Grasp, GraspReject> {
    let reach = PadReach::around(g, &Point3::from(tcp.translation.vector), scene.index);
    grasp_within_reach(scene, g, tcp, &reach, antipodal_cone, margin, backoff)
}

/// [`grasp_on_cloud`] with the cloud points within the pads' reach of the TCP already gathered
/// ([`PadReach`]): grasps that only turn about one TCP position share them.
///
/// Panics if `tcp` is not within `reach`'s slack of its centre ([`PadReach::covers`]).
pub fn grasp_within_reach(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    reach: &PadReach,
    antipodal_cone: Option<f64>,
    margin: f64,
    backoff: f64,
) -> Result<Grasp, GraspReject> {
    let backoff = backoff.max(0.0);
    // The table first: a few products, where closing the jaws walks the points between them.
    if !approach_clear_of_table(scene, g, tcp, backoff, margin) {
        return Err(GraspReject::BelowTable);
    }
    let jaws = centred_jaws(scene, g, tcp, reach, antipodal_cone)?;
    clear_of_cloud(scene, g, tcp, backoff, margin)?;
    if let Some(check) = &scene.contact_normals {
        if !jaws.contacts.iter().all(|c| check.steady(scene, c)) {
            return Err(GraspReject::UnsteadyNormal);
        }
    }
    if let Some(free) = scene.free_space {
        seen_free(free, g, tcp, &jaws, backoff)?;
    }
    Ok(Grasp {
        tcp: *tcp,
        width: jaws.width,
        contacts: jaws.contacts,
    })
}

/// The jaws closed at `tcp` on the points within `reach`: both pads touch, about the TCP's
/// middle, and with `antipodal_cone` both contact normals within it of the closing axis.
pub(super) fn centred_jaws(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    reach: &PadReach,
    antipodal_cone: Option<f64>,
) -> Result<JawContacts, GraspReject> {
    let jaws = close_within_reach(g, tcp, scene.cloud, reach).map_err(|_| GraspReject::NoContact)?;
    if jaws.offset.abs() > MAX_TCP_OFFSET {
        return Err(GraspReject::OffCentre);
    }
    let closing = tcp.rotation * Vector3::y();
    if let Some(cos_cone) = antipodal_cone.map(f64::cos) {
        if jaws
            .contacts
            .iter()
            .any(|c| c.normal.dot(&closing).abs() < cos_cone)
        {
            return Err(GraspReject::OutsideFrictionCone);
        }
    }
    Ok(jaws)
}

/// That the open gripper clears the cloud by `margin` at `tcp` and along its approach from
/// `backoff` back: a collision otherwise.
pub(super) fn clear_of_cloud(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    backoff: f64,
    margin: f64,
) -> Result<(), GraspReject> {
    // Samples only bound the surface to within about half their spacing: a gripper part can
    // cut a surface between them. Growing the margin by that much keeps "clear of the cloud"
    // meaning clear of the surface it samples.
    let cloud_margin = margin + 0.5 * scene.spacing;
    // Most grasps that fail, fail at the grasp itself: test it first against the points near
    // each part (a ball about the part holding every point within the margin of it), which
    // are far fewer than those near the whole swept gripper.
    let at_grasp: Vec<Point3<f64>> = g
        .parts(tcp, g.max_opening())
        .iter()
        .flat_map(|part| {
            let centre = Point3::from(part.pose.translation.vector);
            scene
                .index
                .within_any_order(&centre, part.half_extents.norm() + cloud_margin)
        })
        .map(|i| scene.cloud.points[i])
        .collect();
    if gripper_hits_cloud(g, tcp, g.max_opening(), &at_grasp, cloud_margin) {
        return Err(GraspReject::Collision);
    }
    // Every pose along the approach is within half of it from the middle one: one ball there
    // holds whatever the swept gripper could touch.
    if backoff > 0.0 {
        let middle = backed_off(tcp, 0.5 * backoff);
        let reach = gripper_reach_radius(g) + 0.5 * backoff + margin + scene.spacing;
        let near: Vec<Point3<f64>> = scene
            .index
            .within_any_order(&middle.translation.vector.into(), reach)
            .into_iter()
            .map(|i| scene.cloud.points[i])
            .collect();
        if swept_gripper_hits_cloud(g, tcp, g.max_opening(), backoff, &near, cloud_margin) {
            return Err(GraspReject::Collision);
        }
    }
    Ok(())
}

/// That the cameras saw what the grasp needs seen: the faces the pads press, from the pads'
/// side, and empty space where the open gripper goes along its approach and where the pads
/// travel onto their contacts. Unobserved otherwise.
pub(super) fn seen_free(
    free: &FreeSpace,
    g: &Gripper,
    tcp: &Pose,
    jaws: &JawContacts,
    backoff: f64,
) -> Result<(), GraspReject> {
    // A pad's free travel ends at the surface it meets; that surface must itself be one a
    // camera looked at from the pad's side. Seen from the other side only, it is the back of
    // what was seen (an arm's underside under its seen top and flanks), and where the real
    // face is, within the margin, is a guess. Two lookups: before the thousands of samples
    // of the gripper and its pads' travel.
    let closing = tcp.rotation * Vector3::y();
    let outward = [closing, -closing];
    if !jaws
        .contacts
        .iter()
        .zip(&outward)
        .all(|(c, out)| free.sees_face(&c.point, out))
    {
        return Err(GraspReject::Unobserved);
    }
    let unseen = |samples: Vec<Point3<f64>>| samples.iter().any(|q| !free.is_known_free(&(tcp * q)));
    let to_tcp = tcp.inverse();
    let planes = jaws.contacts.map(|c| (to_tcp * c.point).y);
    // The open gripper first: the pads' travel is only sampled when it was seen free.
    if unseen(swept_gripper_samples(g, backoff, FREE_SPACE_SAMPLE_SPACING))
        || unseen(pad_travel_samples(
            g,
            planes,
            FREE_SPACE_SAMPLE_SPACING,
            free.travel_stop,
        ))
    {
        return Err(GraspReject::Unobserved);
    }
    Ok(())
}

/// Whether the open gripper stays `margin` above the table (when the scene has one) on its
/// straight approach from `backoff` back to `tcp`: its lowest point on the way is at one end.
pub fn approach_clear_of_table(
    scene: &CloudScene,
    g: &Gripper,
    tcp: &Pose,
    backoff: f64,
    margin: f64,
) -> bool {
    scene.table_z.is_none_or(|z| {
        [0.0, backoff]
            .iter()
            .all(|&d| lowest_point(g, &backed_off(tcp, d)) >= z + margin)
    })
}

/// The lowest world z of the open gripper at `tcp`.
pub fn lowest_point(g: &Gripper, tcp: &Pose) -> f64 {
    g.parts(tcp, g.max_opening())
        .iter()
        .map(|part| {
            // A box's lowest corner: its centre minus the half extents projected on z.
            let r = part.pose.rotation.to_rotation_matrix();
            let h = part.half_extents;
            let reach = (0..3).map(|i| (r[(2, i)] * h[i]).abs()).sum::<f64>();
            part.pose.translation.vector.z - reach
        })
        .fold(f64::INFINITY, f64::min)
}

/// Small TCP displacements a pair must tolerate: 2 mm along the TCP's x and z (the closing axis
/// y is free: the jaws centre themselves) and 8 degrees about x and z.
pub(super) const PERTURBATIONS: [([f64; 3], [f64; 3]); 8] = [
    ([0.002, 0.0, 0.0], [0.0; 3]),
    ([-0.002, 0.0, 0.0], [0.0; 3]),
    ([0.0, 0.0, 0.002], [0.0; 3]),
    ([0.0, 0.0, -0.002], [0.0; 3]),
    ([0.0; 3], [0.14, 0.0, 0.0]),
    ([0.0; 3], [-0.14, 0.0, 0.0]),
    ([0.0; 3], [0.0, 0.0, 0.14]),
    ([0.0; 3], [0.0, 0.0, -0.14]),
];
