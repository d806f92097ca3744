//! The Ferrari-Canny force-closure margin: robustness of a grasp to any disturbance wrench.
//!
//! Each contact's friction cone is linearised by `cone_edges` unit forces on its boundary
//! (`f = cos(a) n + sin(a) (cos(phi) t1 + sin(phi) t2)`, `a = atan(mu)`), each giving a wrench
//! `(f, (p - centre) x f / torque_scale)`. The margin is the radius of the largest ball centred on
//! the origin inside the convex hull of these wrenches (the L1 / "sum of force magnitudes <= 1"
//! Ferrari-Canny epsilon), 0 when the origin is not strictly inside (no force closure).
//!
//! Method (exact up to rounding): the 6-D convex hull of the wrenches by beneath-beyond insertion,
//! then the smallest distance from the origin to a facet hyperplane. Grasp wrench sets are highly
//! degenerate (the edges of one contact span a 3-D subspace, symmetric grasps have many coplanar
//! points; the edges of one contact even lie on one conic), so the points are first joggled
//! deterministically, as qhull's `QJ` does, by `1e-6` of their largest coordinate: every facet is
//! then a simplex in general position. The hull checks itself (closed surface, every point
//! inside, no facet collapsing onto the interior) and is rebuilt with a ten times larger joggle
//! when rounding broke it (up to `1e-4`). The margin is exact for the joggled points, so it is
//! within a few joggles of the true one (1e-6 to 1e-4 relative; the unit tests compare with a
//! brute-force facet enumeration). Margins below ten joggles are reported as 0, and so are wrench
//! sets flatter than that (no 6-D hull: no closure).

use nalgebra::Point3;

use crate::gripper::Contact;
use crate::quality::wrench::contact_frame;

/// A wrench `(force, torque / torque_scale)`.
pub type ScaledWrench = [f64; 6];

/// Joggles tried, relative to the largest wrench coordinate, smallest first. Plane normals
/// through near-degenerate vertex sets carry an error of about `eps / joggle`, so a joggle well
/// above `sqrt(eps)` makes every visibility decision reliable.
const JOGGLES: [f64; 3] = [1e-6, 1e-5, 1e-4];
/// Thickness (of the point set) and margin below which nothing is certified, per joggle.
const NEGLIGIBLE_PER_JOGGLE: f64 = 10.0;
/// Distance beyond a facet, relative to the wrench scale, that makes it visible from a point:
/// rounding level, so that joggled points are never taken as coplanar.
const VISIBLE: f64 = 1e-13;
/// Distance beyond a facet, relative to the wrench scale, that the final check tolerates.
const CONTAINED: f64 = 1e-10;

/// Ferrari-Canny epsilon of `contacts` (normals pointing into the object) about `centre`.
///
/// `friction` is the Coulomb coefficient (negative acts as 0), `cone_edges` the number of edges
/// linearising each cone (at least 3 make sense; 0 gives 0), `torque_scale` a characteristic
/// length such as the object's radius, in metres (torques are divided by it so that forces and
/// torques compare). Returns 0 for non-positive or non-finite `torque_scale` or `friction`, which
/// certify nothing.
pub fn ferrari_canny(
    contacts: &[Contact],
    centre: &Point3<f64>,
    friction: f64,
    cone_edges: usize,
    torque_scale: f64,
) -> f64 {
    let usable = torque_scale.is_finite() && torque_scale > 0.0 && friction.is_finite();
    if !usable || cone_edges == 0 {
        return 0.0;
    }
    let wrenches = cone_edge_wrenches(contacts, centre, friction, cone_edges, torque_scale);
    if wrenches.iter().flatten().any(|v| !v.is_finite()) {
        return 0.0;
    }
    origin_ball_radius(&wrenches)
}

/// The wrenches of the unit friction-cone edges of every contact (`cone_edges` per contact, in
/// contact order), torques about `centre` divided by `torque_scale`.
pub fn cone_edge_wrenches(
    contacts: &[Contact],
    centre: &Point3<f64>,
    friction: f64,
    cone_edges: usize,
    torque_scale: f64,
) -> Vec<ScaledWrench> {
    let half_angle = friction.max(0.0).atan();
    let (sin_a, cos_a) = half_angle.sin_cos();
    let mut wrenches = Vec::with_capacity(contacts.len() * cone_edges);
    for contact in contacts {
        let [t1, t2, n] = contact_frame(&contact.normal);
        let lever = contact.point - centre;
        for j in 0..cone_edges {
            let phi = std::f64::consts::TAU * j as f64 / cone_edges as f64;
            let force = n * cos_a + (t1 * phi.cos() + t2 * phi.sin()) * sin_a;
            let torque = lever.cross(&force) / torque_scale;
            wrenches.push([force.x, force.y, force.z, torque.x, torque.y, torque.z]);
        }
    }
    wrenches
}

/// Radius of the largest origin-centred ball inside the convex hull of `points`; 0 when the
/// origin is not strictly inside it.
///
/// Tries growing joggles until the hull passes its own consistency checks (qhull's `QJ` does the
/// same); the error of the result is bounded by about `sqrt(6)` times the joggle used.
fn origin_ball_radius(points: &[ScaledWrench]) -> f64 {
    let scale = points.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || points.len() < 7 {
        return 0.0;
    }
    for joggle in JOGGLES {
        let size = joggle * scale;
        let joggled: Vec<ScaledWrench> = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut q = *p;
                for (k, v) in q.iter_mut().enumerate() {
                    *v += size * unit_noise((i * 6 + k) as u64);
                }
                q
            })
            .collect();
        let negligible = NEGLIGIBLE_PER_JOGGLE * size;
        match Hull::build(&joggled, negligible, VISIBLE * scale, CONTAINED * scale) {
            HullResult::Flat => return 0.0,
            HullResult::Inconsistent => continue,
            HullResult::Hull(hull) => {
                let radius = hull.facets.iter().map(|f| f.offset).fold(f64::INFINITY, f64::min);
                return if radius > negligible { radius } else { 0.0 };
            }
        }
    }
    tracing::warn!("Ferrari-Canny hull inconsistent at every joggle; margin reported as 0");
    0.0
}

/// Deterministic value in [-1, 1) from an index (splitmix64).
fn unit_noise(index: u64) -> f64 {
    let mut z = index.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A facet of the hull: six vertex indices (sorted) and its hyperplane `normal . x = offset`,
/// `normal` unit and pointing out of the hull.
#[derive(Debug, Clone)]
struct Facet {
    vertices: [u32; 6],
    normal: [f64; 6],
    offset: f64,
}

/// A simplicial 6-D convex hull.
struct Hull {
    facets: Vec<Facet>,
}

/// What [`Hull::build`] found.
enum HullResult {
    /// The points are flatter than the negligible thickness in some direction.
    Flat,
    /// Rounding broke the hull (a facet too close to the interior, an open surface, a point
    /// left outside): retry with a larger joggle.
    Inconsistent,
    /// A closed hull containing every point.
    Hull(Hull),
}

impl Hull {
    /// Hull of `points` (in general position, e.g. joggled). A point is outside a facet when
    /// beyond it by more than `visible_tol`; the result must contain all points to within
    /// `contained_tol`. Thickness below `negligible` is flat.
    fn build(points: &[ScaledWrench], negligible: f64, visible_tol: f64, contained_tol: f64) -> HullResult {
        let Some(simplex) = initial_simplex(points, negligible) else {
            return HullResult::Flat;
        };
        let Some(mut growth) = Growth::from_simplex(points, &simplex) else {
            return HullResult::Inconsistent;
        };
        let mut in_simplex = vec![false; points.len()];
        for &i in &simplex {
            in_simplex[i] = true;
        }
        for (index, &seed) in in_simplex.iter().enumerate() {
            if !seed && !growth.insert(points, index, visible_tol) {
                return HullResult::Inconsistent;
            }
        }
        let hull = growth.hull;
        if hull.is_consistent(points, contained_tol) {
            HullResult::Hull(hull)
        } else {
            HullResult::Inconsistent
        }
    }

    /// Every ridge is shared by exactly two facets (a closed surface) and no point lies beyond a
    /// facet by more than `contained_tol`.
    fn is_consistent(&self, points: &[ScaledWrench], contained_tol: f64) -> bool {
        let mut ridges: Vec<[u32; 5]> = self
            .facets
            .iter()
            .flat_map(|f| (0..6).map(|drop| ridge(&f.vertices, drop)))
            .collect();
        ridges.sort_unstable();
        ridges.chunk_by(|a, b| a == b).all(|run| run.len() == 2)
            && self.facets.iter().all(|f| {
                points
                    .iter()
                    .all(|p| dot(&f.normal, p) - f.offset <= contained_tol)
            })
    }
}

/// A hull growing by beneath-beyond insertion, and the scratch space its insertions reuse.
struct Growth {
    hull: Hull,
    /// The centroid of the initial simplex: inside the hull however it grows.
    interior: [f64; 6],
    /// The initial simplex's smallest facet distance from `interior`: every facet keeps at least
    /// this clearance from it, so a facet that comes closer is numerically broken.
    clearance: f64,
    ridges: Vec<[u32; 5]>,
    visible: Vec<usize>,
    added: Vec<Facet>,
}

impl Growth {
    /// The hull of the seven points at `simplex`; `None` when one of its facets is degenerate.
    fn from_simplex(points: &[ScaledWrench], simplex: &[usize; 7]) -> Option<Growth> {
        let mut interior = [0.0; 6];
        for &i in simplex {
            for (c, v) in interior.iter_mut().zip(points[i]) {
                *c += v / 7.0;
            }
        }
        let mut facets = Vec::with_capacity(7);
        for drop in 0..7 {
            let mut vertices = [0u32; 6];
            let mut k = 0;
            for (j, &v) in simplex.iter().enumerate() {
                if j != drop {
                    vertices[k] = v as u32;
                    k += 1;
                }
            }
            vertices.sort_unstable();
            facets.push(facet(points, vertices, &interior)?);
        }
        let clearance = facets
            .iter()
            .map(|f| f.offset - dot(&f.normal, &interior))
            .fold(f64::INFINITY, f64::min);
        Some(Growth {
            hull: Hull { facets },
            interior,
            clearance,
            ridges: Vec::new(),
            visible: Vec::new(),
            added: Vec::new(),
        })
    }

    /// Adds the point at `index` to the hull: the facets it sees (it is beyond them by more
    /// than `visible_tol`) give way to new ones joining it to their horizon. False when a new
    /// facet is broken (degenerate, or too close to the interior).
    fn insert(&mut self, points: &[ScaledWrench], index: usize, visible_tol: f64) -> bool {
        let point = &points[index];
        self.visible.clear();
        for (f, facet) in self.hull.facets.iter().enumerate() {
            if dot(&facet.normal, point) - facet.offset > visible_tol {
                self.visible.push(f);
            }
        }
        if self.visible.is_empty() {
            return true;
        }
        // The horizon: ridges of exactly one visible facet (those of two are interior to the
        // visible region and go with it).
        self.ridges.clear();
        for &f in &self.visible {
            let vertices = self.hull.facets[f].vertices;
            self.ridges.extend((0..6).map(|drop| ridge(&vertices, drop)));
        }
        self.ridges.sort_unstable();
        self.added.clear();
        for run in self.ridges.chunk_by(|a, b| a == b) {
            if run.len() != 1 {
                continue;
            }
            let mut vertices = [0u32; 6];
            vertices[..5].copy_from_slice(&run[0]);
            vertices[5] = index as u32;
            vertices.sort_unstable();
            match facet(points, vertices, &self.interior) {
                Some(f) if f.offset - dot(&f.normal, &self.interior) > 0.5 * self.clearance => {
                    self.added.push(f)
                }
                _ => return false,
            }
        }
        // Remove visible facets, highest index first so swap_remove keeps the others valid.
        self.visible.sort_unstable_by(|a, b| b.cmp(a));
        for &f in &self.visible {
            self.hull.facets.swap_remove(f);
        }
        self.hull.facets.append(&mut self.added);
        true
    }
}

/// The ridge of a facet opposite its vertex `drop` (sorted, as the facet's vertices are).
fn ridge(vertices: &[u32; 6], drop: usize) -> [u32; 5] {
    let mut r = [0u32; 5];
    let mut k = 0;
    for (j, &v) in vertices.iter().enumerate() {
        if j != drop {
            r[k] = v;
            k += 1;
        }
    }
    r
}

/// Seven affinely independent points, greedily spread out; `None` if the set is flatter than
/// `negligible` in some direction.
fn initial_simplex(points: &[ScaledWrench], negligible: f64) -> Option<[usize; 7]> {
    let mut mean = [0.0; 6];
    for p in points {
        for (m, v) in mean.iter_mut().zip(p) {
            *m += v / points.len() as f64;
        }
    }
    let first = (0..points.len())
        .max_by(|&a, &b| distance_sq(&points[a], &mean).total_cmp(&distance_sq(&points[b], &mean)))?;
    let mut chosen = [first; 7];
    let mut basis: Vec<[f64; 6]> = Vec::with_capacity(6);
    for slot in chosen.iter_mut().skip(1) {
        let mut best = (0.0, 0, [0.0; 6]);
        for (i, p) in points.iter().enumerate() {
            let mut d = sub(p, &points[first]);
            for b in &basis {
                let c = dot(&d, b);
                for (x, y) in d.iter_mut().zip(b) {
                    *x -= c * y;
                }
            }
            let len = dot(&d, &d).sqrt();
            if len > best.0 {
                best = (len, i, d);
            }
        }
        if best.0 <= negligible {
            return None;
        }
        *slot = best.1;
        basis.push(best.2.map(|v| v / best.0));
    }
    Some(chosen)
}

/// The hyperplane through six points, oriented away from `interior`; `None` if degenerate.
fn facet(points: &[ScaledWrench], vertices: [u32; 6], interior: &[f64; 6]) -> Option<Facet> {
    let origin = points[vertices[0] as usize];
    let mut rows = [[0.0; 6]; 5];
    for (row, &v) in rows.iter_mut().zip(&vertices[1..]) {
        *row = sub(&points[v as usize], &origin);
    }
    let normal = null_vector(rows)?;
    let len = dot(&normal, &normal).sqrt();
    if !(len > 0.0 && len.is_finite()) {
        return None;
    }
    let mut normal = normal.map(|v| v / len);
    let mut offset = dot(&normal, &origin);
    if dot(&normal, interior) > offset {
        normal = normal.map(|v| -v);
        offset = -offset;
    }
    Some(Facet {
        vertices,
        normal,
        offset,
    })
}

/// A vector orthogonal to five edge vectors (the facet's normal, unnormalised), by Gaussian
/// elimination with complete pivoting and back-substitution: one elimination where the
/// cofactor expansion takes six 5x5 determinants. None when the edges are dependent.
fn null_vector(mut rows: [[f64; 6]; 5]) -> Option<[f64; 6]> {
    // cols[k] is the column eliminated at step k; cols[5] is left free.
    let mut cols = [0usize, 1, 2, 3, 4, 5];
    for k in 0..5 {
        let (mut pivot_row, mut pivot_col, mut largest) = (k, k, 0.0);
        for (i, row) in rows.iter().enumerate().skip(k) {
            for (j, &c) in cols.iter().enumerate().skip(k) {
                if row[c].abs() > largest {
                    (pivot_row, pivot_col, largest) = (i, j, row[c].abs());
                }
            }
        }
        if !(largest > 0.0 && largest.is_finite()) {
            return None;
        }
        rows.swap(k, pivot_row);
        cols.swap(k, pivot_col);
        let (pivot, c) = (rows[k], cols[k]);
        for row in rows.iter_mut().skip(k + 1) {
            let factor = row[c] / pivot[c];
            for &j in &cols[k..] {
                row[j] -= factor * pivot[j];
            }
        }
    }
    let mut x = [0.0; 6];
    x[cols[5]] = 1.0;
    for k in (0..5).rev() {
        let c = cols[k];
        let rest: f64 = cols[k + 1..].iter().map(|&j| rows[k][j] * x[j]).sum();
        x[c] = -rest / rows[k][c];
    }
    Some(x)
}

fn dot(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn sub(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    std::array::from_fn(|k| a[k] - b[k])
}

fn distance_sq(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    let d = sub(a, b);
    dot(&d, &d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Exact reference: every hyperplane through 6 affinely independent points that leaves all
    /// points on one side is a facet hyperplane; the margin is the least origin distance.
    fn brute_force_radius(points: &[ScaledWrench]) -> f64 {
        let n = points.len();
        let scale = points.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut best = f64::INFINITY;
        let mut idx = [0usize, 1, 2, 3, 4, 5];
        loop {
            let vertices = idx.map(|i| i as u32);
            // Orient with the origin "inside"; fix the sign by the points afterwards.
            if let Some(f) = facet(points, vertices, &[0.0; 6]) {
                let tol = 1e-9 * scale;
                let gap = |p: &ScaledWrench| dot(&f.normal, p) - f.offset;
                if points.iter().all(|p| gap(p) <= tol) {
                    best = best.min(f.offset);
                } else if points.iter().all(|p| gap(p) >= -tol) {
                    best = best.min(-f.offset);
                }
            }
            // Next 6-combination.
            let mut k = 5;
            loop {
                if idx[k] < n - 6 + k {
                    idx[k] += 1;
                    for j in k + 1..6 {
                        idx[j] = idx[j - 1] + 1;
                    }
                    break;
                }
                if k == 0 {
                    return best.max(0.0);
                }
                k -= 1;
            }
        }
    }

    fn contact(p: [f64; 3], n: [f64; 3]) -> Contact {
        Contact {
            point: Point3::new(p[0], p[1], p[2]),
            normal: Vector3::new(n[0], n[1], n[2]).normalize(),
        }
    }

    #[test]
    fn hull_margin_matches_brute_force_facet_enumeration() {
        let centre = Point3::origin();
        let pinch = vec![
            contact([0.03, 0.03, 0.0], [0.0, -1.0, 0.0]),
            contact([0.03, -0.03, 0.0], [0.0, 1.0, 0.0]),
            contact([-0.03, 0.03, 0.0], [0.0, -1.0, 0.0]),
            contact([-0.03, -0.03, 0.0], [0.0, 1.0, 0.0]),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut grasps = vec![pinch];
        for _ in 0..4 {
            grasps.push(
                (0..4)
                    .map(|_| {
                        let p: [f64; 3] = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
                        // Roughly inward normals: towards the centre, perturbed.
                        let n: [f64; 3] = std::array::from_fn(|k| -p[k] + rng.random_range(-0.03..0.03));
                        contact(p, n)
                    })
                    .collect(),
            );
        }
        let mut positive = 0;
        for (grasp, edges) in grasps.iter().flat_map(|g| [(g, 4), (g, 5)]) {
            let wrenches = cone_edge_wrenches(grasp, &centre, 0.6, edges, 0.05);
            let reference = brute_force_radius(&wrenches);
            let hull = origin_ball_radius(&wrenches);
            assert!(
                (hull - reference).abs() < 1e-4,
                "hull {hull} vs brute force {reference}"
            );
            if reference > 0.0 {
                positive += 1;
            }
        }
        assert!(positive >= 4, "only {positive} grasps in closure: test too weak");
    }

    #[test]
    fn a_regular_simplex_around_the_origin_has_its_inradius() {
        // The 7 vertices of a regular 6-simplex at unit distance from its centre (the origin):
        // its inradius is 1/6.
        let mut vertices: Vec<[f64; 7]> = (0..7)
            .map(|i| std::array::from_fn(|k| if k == i { 1.0 } else { 0.0 }))
            .collect();
        // Centre in R^7, then express in an orthonormal basis of the hyperplane sum x = 1.
        for v in &mut vertices {
            for x in v.iter_mut() {
                *x -= 1.0 / 7.0;
            }
        }
        let mut basis: Vec<[f64; 7]> = Vec::new();
        for v in &vertices[..6] {
            let mut d = *v;
            for b in &basis {
                let c: f64 = d.iter().zip(b).map(|(x, y)| x * y).sum();
                for (x, y) in d.iter_mut().zip(b) {
                    *x -= c * y;
                }
            }
            let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            basis.push(d.map(|x| x / len));
        }
        let circumradius = (6.0f64 / 7.0).sqrt();
        let points: Vec<ScaledWrench> = vertices
            .iter()
            .map(|v| {
                std::array::from_fn(|k| {
                    v.iter().zip(&basis[k]).map(|(x, y)| x * y).sum::<f64>() / circumradius
                })
            })
            .collect();
        let radius = origin_ball_radius(&points);
        assert!((radius - 1.0 / 6.0).abs() < 1e-5, "{radius}");
    }

    #[test]
    fn facet_normals_are_orthogonal_to_their_edges_and_null_edges_have_none() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let rows: [[f64; 6]; 5] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
            let n = null_vector(rows).expect("random edges are independent");
            let len = dot(&n, &n).sqrt();
            for row in &rows {
                assert!(dot(row, &n).abs() < 1e-9 * len * dot(row, row).sqrt(), "{n:?}");
            }
        }
        // An edge of zero length spans nothing: no normal rather than an arbitrary one.
        let mut rows: [[f64; 6]; 5] = std::array::from_fn(|k| std::array::from_fn(|j| (k * 6 + j) as f64));
        rows[2] = [0.0; 6];
        rows[4] = [0.0; 6];
        assert!(null_vector(rows).is_none());
    }

    #[test]
    fn invalid_parameters_certify_nothing() {
        let c = [contact([0.0, 0.03, 0.0], [0.0, -1.0, 0.0])];
        let centre = Point3::origin();
        assert_eq!(ferrari_canny(&c, &centre, 0.5, 8, 0.0), 0.0);
        assert_eq!(ferrari_canny(&c, &centre, f64::NAN, 8, 0.1), 0.0);
        assert_eq!(ferrari_canny(&c, &centre, 0.5, 0, 0.1), 0.0);
        assert_eq!(ferrari_canny(&[], &centre, 0.5, 8, 0.1), 0.0);
    }
}
