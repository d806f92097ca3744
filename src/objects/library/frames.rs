//! Frames and bars taken at tubes and rods: drone frame, bar.

use nalgebra::Vector3;

use crate::objects::parametric::rod;

use super::{block, disc, p, Draw, Shape, DOWN, ROD_SEGMENTS, STRAIGHT_SPREAD, TOP_INSET, Y};

pub(super) fn build_drone_frame(d: &mut Draw) -> Shape {
    let ps = d.uniform("plate_size", 0.08, 0.13);
    let pt = d.uniform("plate_thickness", 0.004, 0.008);
    let ar = d.uniform("arm_radius", 0.007, 0.011);
    let reach = d.uniform("motor_distance", 0.17, 0.32);
    let mr = d.uniform("motor_radius", 0.014, 0.022);
    let mh = d.uniform("motor_height", 0.018, 0.03);
    let gear = d.uniform("gear_height", 0.05, 0.10);
    let skid = d.uniform("skid_length", 0.14, 0.22);
    let mut s = Shape::default();
    let zc = gear + 0.5 * pt;
    s.part(block(
        [-0.5 * ps, -0.5 * ps, gear],
        [0.5 * ps, 0.5 * ps, gear + pt],
    ));
    // Landing gear: two skids along x, each on two struts up into the plate.
    let (skid_r, strut_r) = (0.005, 0.004);
    for y in [0.45 * ps, -0.45 * ps] {
        s.part(rod(
            p(-0.5 * skid, y, skid_r),
            p(0.5 * skid, y, skid_r),
            skid_r,
            ROD_SEGMENTS,
        ));
        for x in [0.35 * ps, -0.35 * ps] {
            s.part(rod(p(x, y, skid_r), p(x, y, zc), strut_r, ROD_SEGMENTS));
        }
    }
    let c = std::f64::consts::FRAC_1_SQRT_2;
    for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let motor = p(sx * c * reach, sy * c * reach, zc);
        s.part(rod(p(0.0, 0.0, zc), motor, ar, ROD_SEGMENTS));
        s.part(disc(motor.x, motor.y, mr, zc - 0.5 * ar, zc + ar + mh));
    }
    // The +x+y arm, past the plate's corner, closing across the tube.
    let along = Vector3::new(c, c, 0.0);
    let across = Vector3::new(-c, c, 0.0);
    let at = along * (0.65 * reach) + Vector3::new(0.0, 0.0, zc);
    s.feature("arm", at.into(), DOWN, across, 2.0 * ar, STRAIGHT_SPREAD);
    let motor_top = zc + ar + mh;
    let m = along * reach + Vector3::new(0.0, 0.0, motor_top - TOP_INSET);
    s.feature("motor", m.into(), DOWN, across, 2.0 * mr, STRAIGHT_SPREAD);
    s
}

pub(super) fn build_bar(d: &mut Draw) -> Shape {
    let len = d.uniform("length", 0.40, 0.95);
    let square = d.count("square_section", 0, 1) == 1;
    let mut s = Shape::default();
    let (width, centre_z) = if square {
        let side = d.uniform("side", 0.018, 0.036);
        s.part(block(
            [-0.5 * len, -0.5 * side, 0.0],
            [0.5 * len, 0.5 * side, side],
        ));
        (side, 0.5 * side)
    } else {
        let r = d.uniform("radius", 0.010, 0.019);
        s.part(rod(p(-0.5 * len, 0.0, r), p(0.5 * len, 0.0, r), r, 32));
        (2.0 * r, r)
    };
    // A little above the axis, so the xArm's longer pads stay off the table.
    let z = centre_z + 0.004;
    s.feature("middle", [0.0, 0.0, z], DOWN, Y, width, STRAIGHT_SPREAD);
    s.feature("end", [0.5 * len - 0.05, 0.0, z], DOWN, Y, width, STRAIGHT_SPREAD);
    s
}
