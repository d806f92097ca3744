//! Exact answers that skip the solver: bounds that prove a pair holds too little, and
//! certificates that prove, from forces found on nearby contacts, that it holds its weight.

use nalgebra::{DMatrix, Point3, Vector3};

use super::formulation::{contact_frame, Prepared};
use crate::gripper::Contact;

/// Whether the two arms together cannot carry `min_load` times the weight: the contacts' net
/// force balances it, and each arm's share is at most its carry bound.
pub(super) fn carry_bound_below(ready: &Prepared, min_load: f64) -> bool {
    match ready.carry {
        Some([Some(a), Some(b)]) => {
            let weight = ready.scaled_weight.fixed_rows::<3>(0).norm();
            a + b < (min_load - LOAD_BOUND_MARGIN) * weight
        }
        _ => false,
    }
}

/// How far below `min_load` a dual bound must fall to decide without the SOCP: well above the
/// solver's 1e-8 accuracy, so a pair rejected by the bound is one the SOCP would reject too.
const LOAD_BOUND_MARGIN: f64 = 1e-7;

/// Whether a dual bound proves the load factor of `contacts` below `min_load`.
///
/// Why it holds: for any `y = (y_f, tau)` with `y_f . up = 1` (`up` against the scaled weight
/// `w`), every admissible `(u, s)` has `s |w| = y . G u = sum_i u_i . (y_f + tau x p_i)`, and each
/// term is at most the support of contact i's set (friction cone cut by the unit ball) in that
/// direction, which has a closed form. So `sum_i h_i(y_f + tau x p_i) / |w|` bounds the load
/// factor from above for every `y`; by duality the least such bound is the load factor itself.
/// A short compass search over the five free coordinates of `y` (the horizontal part of
/// `y_f`, and `tau`) stops as soon as the bound is below `min_load`; a pair it cannot reject
/// goes to the SOCP. Most candidate pairs of the analytic sampler fail, so most skip it.
pub(super) fn load_bound_below(
    contacts: &[Contact],
    centre: &Point3<f64>,
    ready: &Prepared,
    min_load: f64,
) -> bool {
    let (mu, w) = (ready.mu, &ready.scaled_weight);
    let weight = Vector3::new(w[0], w[1], w[2]);
    let Some(up) = (-weight).try_normalize(1e-12) else {
        return false;
    };
    let [e1, e2, _] = contact_frame(&up);
    let (cos_a, sin_a) = (1.0 / (1.0 + mu * mu).sqrt(), mu / (1.0 + mu * mu).sqrt());
    let levers: Vec<Vector3<f64>> = contacts.iter().map(|c| c.point - centre).collect();
    let target = (min_load - LOAD_BOUND_MARGIN) * weight.norm();
    // The support of {u : |u_t| <= mu u_n, |u| <= 1} in direction v, for normal n (a contact
    // whose ball has radius r supports r times that).
    let support = |v: &Vector3<f64>, n: &Vector3<f64>| {
        let a = v.dot(n);
        let b = (v - n * a).norm();
        if b <= mu * a {
            v.norm()
        } else {
            (a * cos_a + b * sin_a).max(0.0)
        }
    };
    let bound = |x: &[f64; 5]| {
        let y_f = up + e1 * x[0] + e2 * x[1];
        let tau = Vector3::new(x[2], x[3], x[4]);
        contacts
            .iter()
            .zip(&levers)
            .zip(&ready.radii)
            .map(|((c, p), r)| r * support(&(y_f + tau.cross(p)), &c.normal))
            .sum::<f64>()
    };
    // Torques act through levers of centimetres to decimetres: their coordinates move in
    // larger steps than the force's.
    let scale = levers.iter().map(|p| p.norm()).fold(0.0, f64::max).max(1e-3);
    let steps = [1.0, 1.0, 1.0 / scale, 1.0 / scale, 1.0 / scale];
    let mut x = [0.0; 5];
    let mut best = bound(&x);
    let mut step = 0.5;
    for _ in 0..LOAD_BOUND_ROUNDS {
        if best < target {
            return true;
        }
        let mut moved = false;
        for k in 0..5 {
            for sign in [1.0, -1.0] {
                let mut trial = x;
                trial[k] += sign * step * steps[k];
                let value = bound(&trial);
                if value < best {
                    (x, best, moved) = (trial, value, true);
                    break;
                }
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    best < target
}

/// Rounds of the dual bound's compass search (each tries the 10 coordinate moves once).
const LOAD_BOUND_ROUNDS: usize = 24;

/// How much more than the weight a certificate must hold: well above the SOCP's 1e-8 accuracy,
/// so a certified pair is one the solver would also find holding.
const CERTIFICATE_LOAD_MARGIN: f64 = 1e-6;

/// Slack a certificate's forces keep inside their cones and bounds (scaled units, O(1)).
const CERTIFICATE_SLACK: f64 = 1e-9;

/// Extra push along each contact's normal tried on a witness (scaled by the force bound): none
/// first, then harder squeezes, which move forces off the friction cones' surfaces, where a
/// load-factor optimum leaves them.
const CERTIFICATE_SQUEEZES: [f64; 3] = [0.0, 0.1, 0.3];

/// Whether some squeeze of `witness` (N, world frame), corrected to balance the weight times a
/// hair more than one on the contacts of `grasp`, is admissible: a proof that the load factor is
/// at least 1.
pub(super) fn certify(
    grasp: &DMatrix<f64>,
    contacts: &[Contact],
    ready: &Prepared,
    witness: &[Vector3<f64>],
) -> bool {
    let Some(normal_matrix) = (grasp * grasp.transpose()).cholesky() else {
        return false;
    };
    let frames: Vec<[Vector3<f64>; 3]> = contacts.iter().map(|c| contact_frame(&c.normal)).collect();
    let target = nalgebra::DVector::from_column_slice(
        (-ready.scaled_weight * (1.0 + CERTIFICATE_LOAD_MARGIN)).as_slice(),
    );
    let mut u = nalgebra::DVector::zeros(3 * contacts.len());
    CERTIFICATE_SQUEEZES.iter().any(|&squeeze| {
        for (i, (frame, force)) in frames.iter().zip(witness).enumerate() {
            let f = force * ((1.0 + CERTIFICATE_LOAD_MARGIN) / ready.scale);
            for k in 0..3 {
                u[3 * i + k] = frame[k].dot(&f);
            }
            u[3 * i + 2] += squeeze;
        }
        // The least change of force (in norm) that balances the target, twice: the second pass
        // takes the first's rounding out.
        for _ in 0..2 {
            let residual = &target - grasp * &u;
            u += grasp.transpose() * normal_matrix.solve(&residual);
        }
        // An exact balance lies within |error| / sigma_min of these forces; a cone's constraint
        // changes by at most (1 + mu) times that between them, a bound's by at most that.
        let off = (&target - grasp * &u).norm() / ready.least_singular_value;
        let slack = CERTIFICATE_SLACK + (1.0 + ready.mu) * off;
        let within_cones = u.as_slice().chunks_exact(3).zip(&ready.radii).all(|(f, r)| {
            let tangential = f[0].hypot(f[1]);
            tangential <= ready.mu * f[2] - slack && tangential.hypot(f[2]) <= r - slack
        });
        // A hand's net force changes by at most twice what one contact's does.
        let world =
            |i: usize| frames[i][0] * u[3 * i] + frames[i][1] * u[3 * i + 1] + frames[i][2] * u[3 * i + 2];
        let carried = ready.carry.is_none_or(|carry| {
            carry
                .iter()
                .enumerate()
                .all(|(h, c)| c.is_none_or(|c| (world(2 * h) + world(2 * h + 1)).norm() <= c - 2.0 * slack))
        });
        off.is_finite() && within_cones && carried
    })
}
