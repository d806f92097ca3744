//! The wrench test's formulation: the grasp matrix `G` of the contacts, their frames, and the
//! program data scaled by the largest force bound, with the cases whose answer needs no solver.

use nalgebra::{DMatrix, Point3, Vector3, Vector6};

use super::{HandLimits, WrenchOutcome, WrenchTest, WrenchWorkspace};
use crate::gripper::Contact;

/// What [`WrenchTest::prepare`] leaves for the solvers.
pub(super) struct Prepared {
    /// Friction coefficient, at least 0.
    pub(super) mu: f64,
    /// Numerical rank of the grasp matrix.
    pub(super) rank: usize,
    /// Its smallest singular value: how far a small balance error can be from an exact balance.
    pub(super) least_singular_value: f64,
    /// The external wrench divided by `scale`.
    pub(super) scaled_weight: Vector6<f64>,
    /// Newtons per unit of the scaled forces: the largest contact force bound.
    pub(super) scale: f64,
    /// Each contact's force bound, over `scale`.
    pub(super) radii: Vec<f64>,
    /// Each hand's carry bound over `scale`, where it is finite (None: no hands).
    pub(super) carry: Option<[Option<f64>; 2]>,
}

impl Prepared {
    /// Which hands' carry bounds the programs hold.
    pub(super) fn carried(&self) -> [bool; 2] {
        self.carry.map_or([false; 2], |c| c.map(|x| x.is_some()))
    }
}

impl WrenchTest {
    /// The hands that apply to `n` contacts.
    fn hands_for(&self, n: usize) -> Option<[HandLimits; 2]> {
        self.hands.filter(|_| n == 4)
    }

    /// The grasp matrix in `workspace` and the scaled program data, or the outcome when the
    /// answer is known without a solver.
    pub(super) fn prepare(
        &self,
        workspace: &mut WrenchWorkspace,
        contacts: &[Contact],
        centre: &Point3<f64>,
    ) -> Result<Prepared, WrenchOutcome> {
        let weight = self.external_force;
        let weight_norm = weight.norm();
        let mu = self.friction.max(0.0);
        if !self.inputs_finite(contacts, centre, mu) {
            // Nothing can be certified; report the bounds f = 0 and s = 0 give.
            return Err(WrenchOutcome {
                passed: false,
                residual: if weight_norm.is_finite() {
                    weight_norm
                } else {
                    f64::INFINITY
                },
                load_factor: 0.0,
                rank: 0,
            });
        }

        fill_grasp_matrix(&mut workspace.grasp, contacts, centre);
        let (rank, least_singular_value) = rank_and_least_singular_value(&workspace.grasp);
        self.known_without_solver(contacts, mu, rank)?;

        let scale = self.contact_bounds(contacts.len()).fold(0.0, f64::max);
        let scaled_weight = Vector6::new(
            weight.x / scale,
            weight.y / scale,
            weight.z / scale,
            0.0,
            0.0,
            0.0,
        );
        let carry = self
            .hands_for(contacts.len())
            .map(|hands| hands.map(|h| (h.carry_force.is_finite()).then(|| h.carry_force.max(0.0) / scale)));
        Ok(Prepared {
            mu,
            rank,
            least_singular_value,
            scaled_weight,
            scale,
            radii: self.contact_bounds(contacts.len()).map(|b| b / scale).collect(),
            carry,
        })
    }

    /// Whether every contact, the centre, the weight, the friction `mu` and the force bounds
    /// are finite.
    fn inputs_finite(&self, contacts: &[Contact], centre: &Point3<f64>, mu: f64) -> bool {
        contacts.iter().all(|c| {
            c.point
                .coords
                .iter()
                .chain(c.normal.iter())
                .all(|v| v.is_finite())
        }) && centre.coords.iter().all(|v| v.is_finite())
            && self.external_force.iter().all(|v| v.is_finite())
            && mu.is_finite()
            && self.contact_bounds(contacts.len()).all(|b| b.is_finite())
    }

    /// The outcome, when it is known exactly without a solver, for `contacts` with friction `mu`
    /// whose grasp matrix has `rank`: nothing to balance, no admissible force but zero, or no
    /// friction cone reaching against the weight.
    fn known_without_solver(&self, contacts: &[Contact], mu: f64, rank: usize) -> Result<(), WrenchOutcome> {
        let weight = self.external_force;
        let weight_norm = weight.norm();
        let full_rank = rank == 6;
        if weight_norm == 0.0 {
            // Nothing to balance: f = 0 does it and any multiple of zero is balanced too.
            return Err(WrenchOutcome {
                passed: full_rank,
                residual: 0.0,
                load_factor: if full_rank { f64::INFINITY } else { 0.0 },
                rank,
            });
        }
        if contacts.is_empty() || self.contact_bounds(contacts.len()).any(|b| b <= 0.0) {
            // Only f = 0 is admissible.
            return Err(WrenchOutcome {
                passed: false,
                residual: weight_norm,
                load_factor: 0.0,
                rank,
            });
        }

        // Exact pre-check: with `up` the direction opposing the weight, a friction cone of half
        // angle atan(mu) around n contains a force with a positive `up` component iff the angle
        // between n and up is below 90 deg + atan(mu), i.e. n.up > -sin(atan mu). If no contact
        // qualifies, every admissible total force has (F + w).up <= -|w|, so the residual is
        // exactly |w| (reached by f = 0; w has no torque about the centre) and no s > 0 works.
        let up = -weight / weight_norm;
        let sin_half_angle = mu / (1.0 + mu * mu).sqrt();
        if contacts.iter().all(|c| c.normal.dot(&up) <= -sin_half_angle) {
            return Err(WrenchOutcome {
                passed: false,
                residual: weight_norm,
                load_factor: 0.0,
                rank,
            });
        }
        Ok(())
    }

    /// Each of `n` contacts' force bound, N: its gripper's grip force, or `force_bound`.
    pub(super) fn contact_bounds(&self, n: usize) -> impl Iterator<Item = f64> + '_ {
        let hands = self.hands_for(n);
        (0..n).map(move |i| hands.map_or(self.force_bound, |h| h[i / 2].grip_force))
    }
}

/// Write `G` (6 x 3n, physical units) for `contacts` into `grasp`, resizing it if needed.
pub(super) fn fill_grasp_matrix(grasp: &mut DMatrix<f64>, contacts: &[Contact], centre: &Point3<f64>) {
    let n = contacts.len();
    if grasp.ncols() != 3 * n {
        *grasp = DMatrix::zeros(6, 3 * n);
    }
    for (i, contact) in contacts.iter().enumerate() {
        let frame = contact_frame(&contact.normal);
        let lever = contact.point - centre;
        for (k, axis) in frame.iter().enumerate() {
            let torque = lever.cross(axis);
            let col = 3 * i + k;
            for r in 0..3 {
                grasp[(r, col)] = axis[r];
                grasp[(r + 3, col)] = torque[r];
            }
        }
    }
}

/// Contact frame columns `[t1, t2, n]`: `n` the unit normal, `t1, t2` any orthonormal tangents.
pub(crate) fn contact_frame(normal: &Vector3<f64>) -> [Vector3<f64>; 3] {
    let n = normal.normalize();
    // Cross with the world axis least aligned with n: well conditioned for every n.
    let helper = if n.x.abs() <= n.y.abs() && n.x.abs() <= n.z.abs() {
        Vector3::x()
    } else if n.y.abs() <= n.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let t1 = n.cross(&helper).normalize();
    let t2 = n.cross(&t1);
    [t1, t2, n]
}

/// Rank with numpy's default tolerance, `sigma_max * max(rows, cols) * eps`, as DG16M computes it.
#[cfg(test)]
pub(super) fn numerical_rank(grasp: &DMatrix<f64>) -> usize {
    rank_and_least_singular_value(grasp).0
}

/// The rank with numpy's default tolerance, `sigma_max * max(rows, cols) * eps`, as DG16M
/// computes it, and the smallest singular value (0 for an empty matrix).
fn rank_and_least_singular_value(grasp: &DMatrix<f64>) -> (usize, f64) {
    if grasp.ncols() == 0 {
        return (0, 0.0);
    }
    let sigma = grasp.clone().singular_values();
    let sigma_max = sigma.max();
    let tol = sigma_max * grasp.nrows().max(grasp.ncols()) as f64 * f64::EPSILON;
    (sigma.iter().filter(|&&v| v > tol).count(), sigma.min())
}

/// `||G (scale * u) + w||` with `u` the scaled contact forces.
pub(super) fn balance_error(grasp: &DMatrix<f64>, u: &[f64], scale: f64, w: &Vector6<f64>) -> f64 {
    let mut r = *w;
    for (col, &value) in u.iter().enumerate() {
        let v = scale * value;
        for row in 0..6 {
            r[row] += grasp[(row, col)] * v;
        }
    }
    r.norm()
}
