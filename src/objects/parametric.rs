//! Parametric test objects of dual-arm size, built as closed, outward-facing triangle meshes.
//!
//! Every object sits on the table plane z = 0 and is centred on x = y = 0. The thin-walled ones
//! (tray, bucket) are built by sweeping a closed-solid wall profile around a convex footprint
//! loop, so inner and outer surfaces join at the rim and the mesh stays a single closed manifold:
//! the inside test and the signed volume then mean what they say, which a union of overlapping
//! boxes would not give.

use nalgebra::{Point3, Rotation3, Vector2, Vector3};

use super::Mesh;

/// Segments of the bucket's circular footprint.
const BUCKET_SEGMENTS: usize = 48;
/// Segments of the rolled rim's arc in the wall profile.
const RIM_ARC_SEGMENTS: usize = 10;
/// Segments around the cylinder.
const CYLINDER_SEGMENTS: usize = 32;

/// The named test objects: box, tray, bucket, cylinder, plank (metres, on z = 0).
///
/// - `box`: 0.40 x 0.25 x 0.20 closed cuboid (too wide for either jaw across any side).
/// - `tray`: 0.45 x 0.30 x 0.06, 8 mm walls and a 6 mm floor, open top: the rims are the grasp.
/// - `bucket`: outer wall radius 0.13, 0.25 high, 5 mm wall, 6 mm floor, a rolled rim of 14 mm
///   diameter at the top.
/// - `cylinder`: a closed rod of 40 mm diameter and 0.50 m length lying along x (both jaws fit).
/// - `plank`: 0.60 x 0.12 x 0.02 lying flat.
pub fn test_objects() -> Vec<(&'static str, Mesh)> {
    vec![
        ("box", box_object(0.40, 0.25, 0.20)),
        ("tray", tray(0.45, 0.30, 0.06, 0.008, 0.006)),
        ("bucket", bucket(0.13, 0.25, 0.005, 0.006, 0.007)),
        ("cylinder", lying_cylinder(0.02, 0.50)),
        ("plank", box_object(0.60, 0.12, 0.02)),
    ]
}

/// A closed box of size `x` x `y` x `z` standing on z = 0.
pub fn box_object(x: f64, y: f64, z: f64) -> Mesh {
    Mesh::cuboid(
        Point3::new(0.0, 0.0, 0.5 * z),
        Vector3::new(0.5 * x, 0.5 * y, 0.5 * z),
    )
}

/// An open rectangular tray: outer footprint `x` by `y`, height `height`, vertical walls
/// `wall` thick and a floor `floor` thick. Closed solid (the rim joins the wall's two faces).
pub fn tray(x: f64, y: f64, height: f64, wall: f64, floor: f64) -> Mesh {
    let (hx, hy) = (0.5 * x, 0.5 * y);
    let footprint = [
        Vector2::new(-hx, -hy),
        Vector2::new(hx, -hy),
        Vector2::new(hx, hy),
        Vector2::new(-hx, hy),
    ];
    // Profile (outward offset from the footprint edge, z): up the outer face, across the rim,
    // down the inner face to the floor.
    let profile = [(0.0, 0.0), (0.0, height), (-wall, height), (-wall, floor)];
    sweep_capped(&footprint, &profile)
}

/// An open round bucket: outer wall radius `radius`, `height` to the top of the rim, wall
/// `wall` thick, floor `floor` thick, and a rolled rim: a bead of radius `bead` (> wall / 2)
/// flush with the inner wall and bulging outward, its top at `height`.
pub fn bucket(radius: f64, height: f64, wall: f64, floor: f64, bead: f64) -> Mesh {
    bucket_with_segments(radius, height, wall, floor, bead, BUCKET_SEGMENTS)
}

/// [`bucket`] with its circular footprint drawn with `segments` sides (finer circles keep the
/// flat-faced pads' contact on a concave inner wall close to the true circle's).
pub fn bucket_with_segments(
    radius: f64,
    height: f64,
    wall: f64,
    floor: f64,
    bead: f64,
    segments: usize,
) -> Mesh {
    let footprint = circle_footprint(radius, segments);
    // The bead's circle in the (offset, z) plane: its innermost point lies on the inner wall
    // (offset -wall), its top at `height`. The outer wall (offset 0) runs up until it meets it.
    let centre = (bead - wall, height - bead);
    let meet_z = centre.1 - (bead * bead - centre.0 * centre.0).sqrt();
    let start = (meet_z - centre.1).atan2(-centre.0);
    let end = std::f64::consts::PI;
    let mut profile = vec![(0.0, 0.0), (0.0, meet_z)];
    // Counter-clockwise round the bead in the (offset, z) plane: under it, out, over, in.
    for k in 1..=RIM_ARC_SEGMENTS {
        let a = start + (end - start) * k as f64 / RIM_ARC_SEGMENTS as f64;
        profile.push((centre.0 + bead * a.cos(), centre.1 + bead * a.sin()));
    }
    profile.push((-wall, floor));
    sweep_capped(&footprint, &profile)
}

/// A closed cylinder of `radius` and `length` lying along x, resting on z = 0.
pub fn lying_cylinder(radius: f64, length: f64) -> Mesh {
    let footprint: Vec<Vector2<f64>> = (0..CYLINDER_SEGMENTS)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / CYLINDER_SEGMENTS as f64;
            Vector2::new(radius * a.cos(), radius * a.sin())
        })
        .collect();
    let mut mesh = sweep_capped(&footprint, &[(0.0, 0.0), (0.0, length)]);
    // Standing along z from 0 to `length`: turn it onto its side (a rotation keeps the winding
    // outward), then centre it and rest it on the table.
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    for v in &mut mesh.vertices {
        let p = turn * *v;
        *v = Point3::new(p.x - 0.5 * length, p.y, p.z + radius);
    }
    mesh
}

/// `segments` points evenly round a circle of `radius` about the origin, counter-clockwise from
/// +x: a convex footprint for [`sweep_solid`].
pub fn circle_footprint(radius: f64, segments: usize) -> Vec<Vector2<f64>> {
    (0..segments)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / segments as f64;
            Vector2::new(radius * a.cos(), radius * a.sin())
        })
        .collect()
}

/// A closed solid swept round a convex, counter-clockwise footprint (seen from +z).
///
/// `profile` lists (outward offset from the footprint's edge, z) points, at least two, going
/// round the solid's cross-section with the solid on the left (up the outside first). Each
/// profile point becomes a ring of the footprint offset by that amount at that height; the first
/// ring is capped facing down and the last facing up. `[(0, z0), (0, z1)]` is a prism from `z0`
/// to `z1`; an open vessel runs up its outer wall, over the rim and down its inner wall to the
/// floor (see [`tray`]). Offsets must keep every ring convex (larger than minus the footprint's
/// inradius).
pub fn sweep_solid(footprint: &[Vector2<f64>], profile: &[(f64, f64)]) -> Mesh {
    sweep_capped(footprint, profile)
}

/// A closed round rod (cylinder) of `radius` from point `a` to point `b`, its circle drawn with
/// `segments` sides and its ends capped flat. Returns an empty mesh when `a` and `b` coincide.
pub fn rod(a: Point3<f64>, b: Point3<f64>, radius: f64, segments: usize) -> Mesh {
    let axis = b - a;
    let length = axis.norm();
    if length <= 0.0 || !length.is_finite() {
        return Mesh::default();
    }
    let mut mesh = sweep_capped(&circle_footprint(radius, segments), &[(0.0, 0.0), (0.0, length)]);
    // Built along +z from the origin: turn +z onto the axis (a proper rotation keeps the winding
    // outward), then move the base to `a`.
    let turn = Rotation3::rotation_between(&Vector3::z(), &axis)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    for v in &mut mesh.vertices {
        *v = a + turn * v.coords;
    }
    mesh
}

/// Offset directions at the corners of a convex, counter-clockwise footprint: moving corner i by
/// `d * miter[i]` moves both adjacent edges outward by exactly `d`.
fn miters(footprint: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let n = footprint.len();
    let outward = |a: Vector2<f64>, b: Vector2<f64>| {
        let e = (b - a).normalize();
        Vector2::new(e.y, -e.x)
    };
    (0..n)
        .map(|i| {
            let prev = outward(footprint[(i + n - 1) % n], footprint[i]);
            let next = outward(footprint[i], footprint[(i + 1) % n]);
            (prev + next) / (1.0 + prev.dot(&next))
        })
        .collect()
}

/// Sweeps `profile` (offset from the footprint edge, z) round the footprint loop: one ring of
/// vertices per profile point, ring j starting at vertex `j * footprint.len()`.
///
/// Winding: along the loop (counter-clockwise seen from +z) then along the profile gives a
/// normal equal to the profile direction turned clockwise in the (offset, z) plane, so a profile
/// that keeps the solid on its left faces outward.
fn sweep_rings(footprint: &[Vector2<f64>], profile: &[(f64, f64)]) -> Mesh {
    let n = footprint.len() as u32;
    let miter = miters(footprint);
    let mut mesh = Mesh::default();
    for &(d, z) in profile {
        for (p, m) in footprint.iter().zip(&miter) {
            let q = p + m * d;
            mesh.vertices.push(Point3::new(q.x, q.y, z));
        }
    }
    for j in 0..profile.len() as u32 - 1 {
        for i in 0..n {
            let i1 = (i + 1) % n;
            let (a, b) = (j * n + i, j * n + i1);
            let (c, d) = ((j + 1) * n + i1, (j + 1) * n + i);
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
        }
    }
    mesh
}

/// Adds a flat cap over ring `ring` (fan from the ring's centroid), facing +z or -z.
fn cap(mesh: &mut Mesh, n: u32, ring: u32, up: bool) {
    let first = (ring * n) as usize;
    let centre = mesh.vertices[first..first + n as usize]
        .iter()
        .fold(Vector3::zeros(), |s, p| s + p.coords)
        / n as f64;
    let c = mesh.vertices.len() as u32;
    mesh.vertices.push(Point3::from(centre));
    for i in 0..n {
        let a = ring * n + i;
        let b = ring * n + (i + 1) % n;
        mesh.triangles.push(if up { [c, a, b] } else { [c, b, a] });
    }
}

/// Sweeps the profile and caps its two end rings: the first facing down, the last facing up.
/// For a container the profile runs from the outer bottom edge to the inner floor edge; for a
/// prism from the bottom edge to the top edge.
fn sweep_capped(footprint: &[Vector2<f64>], profile: &[(f64, f64)]) -> Mesh {
    let n = footprint.len() as u32;
    let mut mesh = sweep_rings(footprint, profile);
    cap(&mut mesh, n, 0, false);
    cap(&mut mesh, n, profile.len() as u32 - 1, true);
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn miter_offsets_move_square_edges_by_the_offset() {
        let sq = [
            Vector2::new(-1.0, -1.0),
            Vector2::new(1.0, -1.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(-1.0, 1.0),
        ];
        let m = miters(&sq);
        assert!((m[2] - Vector2::new(1.0, 1.0)).norm() < 1e-12);
        assert!((m[0] - Vector2::new(-1.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn rod_runs_between_its_end_points_and_faces_outward() {
        let (a, b) = (Point3::new(0.1, -0.2, 0.3), Point3::new(-0.2, 0.2, 0.1));
        let m = rod(a, b, 0.01, 64);
        let axis = (b - a).normalize();
        for v in &m.vertices {
            let along = (v - a).dot(&axis);
            assert!((-1e-12..=(b - a).norm() + 1e-12).contains(&along));
            let off = ((v - a) - axis * along).norm();
            // Cap centres sit on the axis; ring vertices at the radius.
            assert!(off < 1e-12 || (off - 0.01).abs() < 1e-12, "{off}");
        }
        let expected = std::f64::consts::PI * 0.01f64.powi(2) * (b - a).norm();
        assert!((m.signed_volume() / expected - 1.0).abs() < 0.01);
        // Pointing straight down needs the half-turn fallback.
        let down = rod(Point3::new(0.0, 0.0, 1.0), Point3::origin(), 0.02, 32);
        assert!(down.signed_volume() > 0.0);
        assert!(rod(a, a, 0.01, 16).triangles.is_empty());
    }

    #[test]
    fn flared_sweep_keeps_a_positive_volume() {
        let profile = [(0.0, 0.0), (0.03, 0.1), (0.027, 0.1), (-0.003, 0.004)];
        let m = sweep_solid(&circle_footprint(0.1, 48), &profile);
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn bucket_rim_is_flush_with_the_inner_wall_and_tops_out_at_height() {
        let m = bucket(0.13, 0.25, 0.005, 0.006, 0.007);
        let top = m.vertices.iter().map(|p| p.z).fold(f64::MIN, f64::max);
        // The arc is sampled, so its top vertex may sit just under the bead's top.
        assert!(top <= 0.25 + 1e-12 && 0.25 - top < 1e-4, "top {top}");
        let r_max = m
            .vertices
            .iter()
            .map(|p| p.coords.xy().norm())
            .fold(0.0, f64::max);
        // Outermost bead point: 2 * bead - wall beyond the outer wall, plus the polygon's miter.
        let expected = 0.13 + 0.009 / (std::f64::consts::PI / BUCKET_SEGMENTS as f64).cos();
        assert!((r_max - expected).abs() < 1e-3, "r_max {r_max}");
    }
}
