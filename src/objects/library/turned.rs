//! Round objects lying on their sides: a pipe section (taken at its end walls) and a cable reel
//! (taken at its flanges).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Rotation3, Vector3};

use super::parts::{tube, turned};
use super::{disc, round_rim_spread, Draw, Shape, DOWN, STRAIGHT_SPREAD, TOP_INSET, X, Y, Z};

/// A section of pipe lying on its side, at any angle on the table. Its only thin part is its
/// wall: each end is taken from the end, one finger in the bore and one over the wall, the jaws
/// closing across the wall at the top (one end) or leaning round the axis (the other).
pub(super) fn build_pipe_section(d: &mut Draw) -> Shape {
    // Bores wide enough for the open xArm's inner finger (42.5 to 54.5 mm off the TCP).
    let ro = d.uniform("outer_radius", 0.055, 0.11);
    let t = d.uniform("wall", 0.005, 0.014);
    let len = d.uniform("length", 0.30, 0.80);
    let tilt = d.uniform("end_grasp_tilt", 0.3, 0.9);
    let yaw = d.uniform("yaw", 0.0, PI);
    let ri = ro - t;
    let mut s = Shape::default();
    // Built along z, turned onto its side along x (a vertex of each circle at the top and the
    // bottom), its lowest line on the table.
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
    let lift = Vector3::new(0.0, 0.0, ro);
    s.part(turned(tube(ro, ri, -0.5 * len, 0.5 * len), &turn, lift));
    // The wall's middle; the pads span a chord of the bore, which curves away from them.
    let mid = ro - 0.5 * t;
    let spread = round_rim_spread(ri, 0.0, 0.0);
    s.feature(
        "end_wall",
        [0.5 * len - TOP_INSET, 0.0, ro + mid],
        -X,
        Z,
        t,
        spread,
    );
    let closing = Vector3::new(0.0, -tilt.sin(), tilt.cos());
    let at = Vector3::new(-0.5 * len + TOP_INSET, 0.0, 0.0) + lift + closing * mid;
    s.feature("end_wall_tilted", at.into(), X, closing, t, spread);
    s.yaw(yaw);
    s
}

/// A cable reel lying on its side, at any angle on the table: two round flanges on a drum wound
/// with cable. It is taken from above across a flange's rim, one finger between the flanges:
/// straight down onto one flange, leaning round the axis onto the other.
pub(super) fn build_cable_reel(d: &mut Draw) -> Shape {
    let fr = d.uniform("flange_radius", 0.13, 0.24);
    let ft = d.uniform("flange_thickness", 0.010, 0.022);
    let dr = fr * d.uniform("drum_ratio", 0.35, 0.60);
    d.record("drum_radius", dr);
    // Long enough that the open inner finger clears the other flange.
    let dl = d.uniform("drum_length", 0.10, 0.26);
    let lean = d.uniform("side_grasp_lean", 0.4, 0.9);
    let yaw = d.uniform("yaw", 0.0, PI);
    let half = 0.5 * dl;
    let mut reel = disc(0.0, 0.0, dr, -half - 0.001, half + 0.001);
    for side in [1.0, -1.0] {
        let (a, b) = (side * half, side * (half + ft));
        reel.append(&disc(0.0, 0.0, fr, a.min(b), a.max(b)));
    }
    // Built along z; turned so the axis runs along y at the flanges' radius (a vertex of each
    // circle at the top and the bottom).
    let turn = Rotation3::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2);
    let mut s = Shape::default();
    s.part(turned(reel, &turn, Vector3::new(0.0, 0.0, fr)));
    let y = half + 0.5 * ft;
    s.feature(
        "flange",
        [0.0, y, 2.0 * fr - TOP_INSET],
        DOWN,
        Y,
        ft,
        STRAIGHT_SPREAD,
    );
    let radial = Vector3::new(lean.sin(), 0.0, lean.cos());
    let at = Vector3::new(0.0, -y, fr) + radial * (fr - TOP_INSET);
    s.feature("flange_leaning", at.into(), -radial, Y, ft, STRAIGHT_SPREAD);
    s.yaw(yaw);
    s
}
