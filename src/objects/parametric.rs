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
    let footprint: Vec<Vector2<f64>> = (0..BUCKET_SEGMENTS)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / BUCKET_SEGMENTS as f64;
            Vector2::new(radius * a.cos(), radius * a.sin())
        })
        .collect();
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
