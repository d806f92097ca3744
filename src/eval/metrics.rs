//! Judging a grasp pair on the object's mesh: the paper's FCE, GCR and GSR, plus contact, and
//! the diversity of a set of pairs.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use super::physics::{run_trial, PhysicsError, PhysicsObject, TrialParams};
use crate::geometry::Pose;
use crate::gripper::{close_on_mesh, Gripper};
use crate::objects::Mesh;
use crate::quality::collision::{gripper_hits_mesh, grippers_collide, MeshShape, MeshShapeError};
use crate::quality::wrench::WrenchTest;

/// What went wrong preparing a mesh for judging.
#[derive(Debug, thiserror::Error)]
pub enum JudgeError {
    /// The mesh could not be made a collision shape.
    #[error(transparent)]
    Shape(#[from] MeshShapeError),
    /// The mesh could not be made a physics body, or the trial settings are wrong.
    #[error(transparent)]
    Physics(#[from] PhysicsError),
}

/// The verdict on one pair, judged on the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairJudgement {
    /// Both grippers close on the mesh with both pads.
    pub contact: bool,
    /// Contact, and the four mesh contacts pass the dual-arm wrench test at the report's load
    /// (FCE; DG16M's by default).
    pub force_closure: bool,
    /// Contact, and they pass it at the planned mass with the cell's limits (each gripper's
    /// grip force, each arm's payload, the lift).
    pub cell_force_closure: bool,
    /// A gripper at max opening intersects the mesh, or the two grippers intersect (GCR).
    pub collision: bool,
    /// The physics lift held the object (GSR); false without running it when there is no
    /// contact or a collision.
    pub success: bool,
    /// Times its weight the mesh contacts hold (0 without contact).
    pub load_factor: f64,
    /// In the physics trial, all four fingers were on the object once the jaws had closed
    /// (false without a trial).
    pub fingers_on_object: bool,
    /// Each open gripper, moved in a straight line from its pre-grasp to the grasp, stays out
    /// of the mesh the whole way (checked every [`APPROACH_STEP`]).
    pub approach_clear: bool,
    /// Largest difference between a grasp's stated jaw width and the distance at which its pads
    /// stop on the mesh, m; None without widths or without contact.
    pub width_error: Option<f64>,
}

/// Spacing of the poses at which an approach is checked against the mesh, m.
pub const APPROACH_STEP: f64 = 0.005;

/// An object mesh ready for judging pairs: collision shape, centre of gravity, physics body.
pub struct MeshJudge {
    shape: MeshShape,
    centre: Point3<f64>,
    physics: PhysicsObject,
    trial: TrialParams,
    /// How far back along its approach each grasp's pre-grasp is, m.
    approach_distance: f64,
}

/// The area-weighted centroid of the mesh surface: the centre of gravity of a uniform surface
/// sample, which is what the pipeline's wrench test uses on a complete cloud.
pub fn surface_centroid(mesh: &Mesh) -> Point3<f64> {
    let (mut sum, mut area_sum) = (Vector3::zeros(), 0.0);
    for (i, t) in mesh.triangles.iter().enumerate() {
        let (_, area) = mesh.triangle_normal_area(i);
        let c = t
            .iter()
            .map(|&k| mesh.vertices[k as usize].coords)
            .sum::<Vector3<f64>>()
            / 3.0;
        sum += c * area;
        area_sum += area;
    }
    if area_sum > 0.0 {
        Point3::from(sum / area_sum)
    } else {
        Point3::origin()
    }
}

impl MeshJudge {
    /// Prepares `mesh` (world coordinates) with the trial settings.
    pub fn new(mesh: &Mesh, trial: TrialParams) -> Result<MeshJudge, JudgeError> {
        Ok(MeshJudge {
            shape: MeshShape::new(mesh)?,
            centre: surface_centroid(mesh),
            physics: PhysicsObject::from_mesh(mesh)?,
            trial,
            approach_distance: 0.0,
        })
    }

    /// The judge with pre-grasps `distance` back along each grasp's approach (the planner's
    /// `planner.approach_distance`): the approach from there is checked against the mesh.
    pub fn with_approach(self, distance: f64) -> MeshJudge {
        MeshJudge {
            approach_distance: distance.max(0.0),
            ..self
        }
    }

    /// Whether gripper `g`, open, clears the mesh at every pose from the pre-grasp to `tcp`.
    fn approach_clear(&self, g: &Gripper, tcp: &Pose) -> bool {
        let steps = (self.approach_distance / APPROACH_STEP).ceil() as usize;
        (0..=steps).all(|k| {
            let back = self.approach_distance * k as f64 / steps.max(1) as f64;
            let pose = tcp * nalgebra::Translation3::new(0.0, 0.0, -back);
            !gripper_hits_mesh(g, &pose, g.max_opening(), &self.shape, 0.0)
        })
    }

    /// Judges gripper `k` at `tcps[k]`: FCE with `wrench` (the report's load) and with `cell`
    /// (the planned mass with the cell's limits); with `widths` (the jaw widths the planner
    /// stated), how far they are from where the pads stop on the mesh.
    pub fn judge(
        &self,
        grippers: [&Gripper; 2],
        tcps: [Pose; 2],
        widths: Option<[f64; 2]>,
        wrench: &WrenchTest,
        cell: &WrenchTest,
    ) -> Result<PairJudgement, JudgeError> {
        let [ga, gb] = grippers;
        let collision = gripper_hits_mesh(ga, &tcps[0], ga.max_opening(), &self.shape, 0.0)
            || gripper_hits_mesh(gb, &tcps[1], gb.max_opening(), &self.shape, 0.0)
            || grippers_collide(
                ga,
                &tcps[0],
                ga.max_opening(),
                gb,
                &tcps[1],
                gb.max_opening(),
                0.0,
            );
        let jaws = [
            close_on_mesh(ga, &tcps[0], &self.shape),
            close_on_mesh(gb, &tcps[1], &self.shape),
        ];
        let (contact, load_factor, force_closure, cell_force_closure) = match &jaws {
            [Ok(a), Ok(b)] => {
                let contacts = crate::gripper::pair_contacts(&a.contacts, &b.contacts);
                let outcome = wrench.evaluate(&contacts, &self.centre);
                let in_cell = if cell == wrench {
                    outcome.passed
                } else {
                    cell.evaluate(&contacts, &self.centre).passed
                };
                (true, outcome.load_factor, outcome.passed, in_cell)
            }
            _ => (false, 0.0, false, false),
        };
        let (success, fingers_on_object) = if contact && !collision {
            let outcome = run_trial(&self.physics, grippers, tcps, &self.trial)?;
            (outcome.held, outcome.all_fingers_touching())
        } else {
            (false, false)
        };
        let width_error = match (&jaws, widths) {
            ([Ok(a), Ok(b)], Some(w)) => Some((a.width - w[0]).abs().max((b.width - w[1]).abs())),
            _ => None,
        };
        Ok(PairJudgement {
            contact,
            force_closure,
            cell_force_closure,
            collision,
            success,
            load_factor,
            fingers_on_object,
            approach_clear: self.approach_clear(ga, &tcps[0]) && self.approach_clear(gb, &tcps[1]),
            width_error,
        })
    }
}

/// Mean distance between two pairs over all pairs of pairs, m: the distance between two pairs is
/// the mean distance of their grasp centres, in the closer of the two orders. None for fewer
/// than two pairs.
pub fn diversity(pairs: &[[Pose; 2]]) -> Option<f64> {
    if pairs.len() < 2 {
        return None;
    }
    let c = |p: &Pose| Point3::from(p.translation.vector);
    let (mut sum, mut count) = (0.0, 0usize);
    for (i, a) in pairs.iter().enumerate() {
        for b in &pairs[i + 1..] {
            let same = 0.5 * ((c(&a[0]) - c(&b[0])).norm() + (c(&a[1]) - c(&b[1])).norm());
            let swapped = 0.5 * ((c(&a[0]) - c(&b[1])).norm() + (c(&a[1]) - c(&b[0])).norm());
            sum += same.min(swapped);
            count += 1;
        }
    }
    Some(sum / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn diversity_is_the_mean_pair_distance_in_the_closer_order() {
        let at = |x: f64| Pose::from_parts(Translation3::new(x, 0.0, 0.0), Default::default());
        assert_eq!(diversity(&[[at(0.0), at(1.0)]]), None);
        // The second pair is the first swapped and moved by 0.1 m: distance 0.1, not ~1.
        let d = diversity(&[[at(0.0), at(1.0)], [at(1.1), at(0.1)]]).unwrap();
        assert!((d - 0.1).abs() < 1e-12, "{d}");
    }

    #[test]
    fn surface_centroid_of_a_box_is_its_centre() {
        let m = Mesh::cuboid(Point3::new(0.1, -0.2, 0.3), Vector3::new(0.3, 0.1, 0.05));
        assert!((surface_centroid(&m) - Point3::new(0.1, -0.2, 0.3)).norm() < 1e-12);
    }
}
