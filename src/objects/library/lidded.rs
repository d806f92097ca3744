//! Objects carried by handles, lids and knobs: a lidded stock pot, a cooler box, a jerry can.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

use crate::objects::parametric::rod;

use super::containers::vessel;
use super::parts::{mirrored, tube, CLEARANCE, OPEN_REACH};
use super::{block, disc, p, Draw, Shape, DOWN, ROD_SEGMENTS, STRAIGHT_SPREAD, TOP_INSET, X, Y, Z};

/// A lidded stock pot: a straight-walled pot with a flat flange round its top, a lid whose
/// skirt hangs over the flange's edge, a round knob on the lid and a flat loop handle on each
/// side. People carry it by the loop handles (from the side, fingers above and below the bar)
/// or by the lid's skirt with the pot (from the side, one finger under the skirt), and lift the
/// lid by its knob (from above). Held out of training: its parts are seen on the cooler box
/// (a lid's edge and end handles taken from the side) and the drone frame's motors (a round
/// can taken from above), never on a pot.
pub(super) fn build_stock_pot(d: &mut Draw) -> Shape {
    let r = d.uniform("radius", 0.105, 0.15);
    let h = d.uniform("height", 0.18, 0.26);
    let wall = d.uniform("wall", 0.003, 0.005);
    let floor = d.uniform("floor", 0.004, 0.007);
    // The skirt reaches this far beyond the pot's wall: a finger under it stays clear of the
    // wall (the xArm's fingertip reaches 12.5 mm past the TCP).
    let overhang = d.uniform("skirt_overhang", 0.020, 0.028);
    let skirt = d.uniform("skirt_thickness", 0.003, 0.005);
    let drop = d.uniform("skirt_drop", 0.012, 0.020);
    let flange = d.uniform("flange_thickness", 0.004, 0.006);
    let lt = d.uniform("lid_thickness", 0.003, 0.005);
    let kr = d.uniform("knob_radius", 0.012, 0.019);
    let kh = d.uniform("knob_height", 0.024, 0.034);
    let standoff = d.uniform("handle_standoff", 0.014, 0.020);
    let hd = d.uniform("handle_depth", 0.010, 0.014);
    let ht = d.uniform("handle_height", 0.010, 0.016);
    let hl = d.uniform("handle_length", 0.07, 0.10);
    let yaw = d.uniform("yaw", 0.0, PI);
    let mut s = Shape::default();
    s.part(vessel(r, 0.0, h, wall, floor));
    let edge = r + overhang;
    s.part(tube(edge - skirt + 0.0005, r - 0.5 * wall, h - flange, h));
    s.part(disc(0.0, 0.0, edge, h - 0.0005, h + lt));
    s.part(tube(edge, edge - skirt, h - drop, h + lt - 0.0005));
    let top = h + lt;
    s.part(disc(0.0, 0.0, kr, top - 0.0005, top + kh));
    // The loop handles at +-y, low enough that the open upper finger stays under the skirt.
    let zh = h - drop - OPEN_REACH - CLEARANCE - 0.003;
    let (z0, z1) = (zh - 0.5 * ht, zh + 0.5 * ht);
    let (y0, y1) = (r + standoff, r + standoff + hd);
    // The stubs start inside the wall's material at the handle's ends.
    let stub_in = ((r - wall).powi(2) - (0.5 * hl).powi(2)).sqrt();
    let stub = 0.012;
    let mut handle = block([-0.5 * hl, y0, z0], [0.5 * hl, y1, z1]);
    for x0 in [-0.5 * hl, 0.5 * hl - stub] {
        handle.append(&block([x0, stub_in, z0], [x0 + stub, y0 + 0.0005, z1]));
    }
    s.part(mirrored(handle.clone(), 1));
    s.part(handle);
    s.feature(
        "knob",
        [0.0, 0.0, top + kh - TOP_INSET],
        DOWN,
        X,
        2.0 * kr,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "lid_skirt",
        [edge - 0.5 * skirt, 0.0, 0.5 * (h - drop + top)],
        -X,
        Z,
        drop + lt,
        STRAIGHT_SPREAD,
    );
    s.feature("handle", [0.0, y1 - TOP_INSET, zh], -Y, Z, ht, STRAIGHT_SPREAD);
    s.yaw(yaw);
    s
}

/// A cooler box: a closed body, a lid overhanging it all round, and a bar handle standing off
/// each end wall. Two people carry it by the end handles (from the side, fingers above and
/// below the bar) or lift it by the lid's lip (from the side, one finger under the overhang).
pub(super) fn build_cooler_box(d: &mut Draw) -> Shape {
    let x = d.uniform("length", 0.36, 0.60);
    let y = x * d.uniform("width_ratio", 0.55, 0.75);
    d.record("width", y);
    let hb = d.uniform("body_height", 0.22, 0.36);
    let lt = d.uniform("lid_thickness", 0.020, 0.032);
    // Wider than the xArm's fingertip reaches under it (6 + 12.5 mm).
    let ov = d.uniform("lid_overhang", 0.022, 0.030);
    let standoff = d.uniform("handle_standoff", 0.012, 0.020);
    let hd = d.uniform("handle_depth", 0.012, 0.018);
    let ht = d.uniform("handle_height", 0.014, 0.022);
    let hl = d.uniform("handle_length", 0.10, 0.16);
    let yaw = d.uniform("yaw", 0.0, PI);
    let (hx, hy) = (0.5 * x, 0.5 * y);
    let mut s = Shape::default();
    s.part(block([-hx, -hy, 0.0], [hx, hy, hb + 0.001]));
    s.part(block([-hx - ov, -hy - ov, hb], [hx + ov, hy + ov, hb + lt]));
    // The handles low enough that the open upper finger stays under the lid.
    let zh = hb - OPEN_REACH - CLEARANCE - 0.006;
    let (z0, z1) = (zh - 0.5 * ht, zh + 0.5 * ht);
    let (x0, x1) = (hx + standoff, hx + standoff + hd);
    let stub = 0.015;
    let mut handle = block([x0, -0.5 * hl, z0], [x1, 0.5 * hl, z1]);
    for y0 in [-0.5 * hl, 0.5 * hl - stub] {
        handle.append(&block([hx - 0.002, y0, z0], [x0 + 0.0005, y0 + stub, z1]));
    }
    s.part(mirrored(handle.clone(), 0));
    s.part(handle);
    s.feature(
        "lid_lip",
        [0.0, hy + ov - TOP_INSET, hb + 0.5 * lt],
        -Y,
        Z,
        lt,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "end_handle",
        [x1 - TOP_INSET, 0.0, zh],
        -X,
        Z,
        ht,
        STRAIGHT_SPREAD,
    );
    s.yaw(yaw);
    s
}

/// A jerry can: a tall closed body, a bar handle on two posts along its top, and a capped spout
/// leaning out over one end. It is carried by the top handle, taken from above across the bar.
pub(super) fn build_jerry_can(d: &mut Draw) -> Shape {
    let bx = d.uniform("length", 0.26, 0.40);
    let by = d.uniform("width", 0.12, 0.18);
    let bh = d.uniform("body_height", 0.30, 0.45);
    let hl = bx * d.uniform("handle_span", 0.55, 0.75);
    d.record("handle_length", hl);
    let hw = d.uniform("handle_width", 0.018, 0.030);
    let hh = d.uniform("handle_height", 0.020, 0.030);
    let gap = d.uniform("handle_gap", 0.035, 0.050);
    let sr = d.uniform("spout_radius", 0.012, 0.018);
    let yaw = d.uniform("yaw", 0.0, PI);
    let (hx, hy) = (0.5 * bx, 0.5 * by);
    let mut s = Shape::default();
    s.part(block([-hx, -hy, 0.0], [hx, hy, bh]));
    let (z0, z1) = (bh + gap, bh + gap + hh);
    s.part(block([-0.5 * hl, -0.5 * hw, z0], [0.5 * hl, 0.5 * hw, z1]));
    let post = 0.02;
    for x0 in [-0.5 * hl, 0.5 * hl - post] {
        s.part(block(
            [x0, -0.5 * hw, bh - 0.001],
            [x0 + post, 0.5 * hw, z1 - 0.001],
        ));
    }
    // The spout in the -x, -y corner, leaning 45 degrees out over the -x end, and its cap.
    let base = p(-hx + sr + 0.01, -(hy - sr - 0.008), bh - 0.005);
    let out = nalgebra::Vector3::new(-FRAC_1_SQRT_2, 0.0, FRAC_1_SQRT_2);
    let tip = base + out * 0.07;
    s.part(rod(base, tip, sr, ROD_SEGMENTS));
    s.part(rod(
        tip - out * 0.015,
        tip + out * 0.004,
        sr + 0.004,
        ROD_SEGMENTS,
    ));
    let zt = z1 - TOP_INSET;
    s.feature("handle", [0.0, 0.0, zt], DOWN, Y, hw, STRAIGHT_SPREAD);
    // Nearer the +x post, the pads clear of it.
    let xe = 0.5 * hl - post - 0.025;
    s.feature("handle_end", [xe, 0.0, zt], DOWN, Y, hw, STRAIGHT_SPREAD);
    s.yaw(yaw);
    s
}
