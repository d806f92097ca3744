//! Objects of rails, rungs, rods, panels and legs: a ladder, a shelf unit, a shoe rack, a
//! sawhorse, a picture or window frame.

use std::f64::consts::PI;

use nalgebra::{Point3, Vector3};

use crate::objects::parametric::rod;

use super::parts::hexahedron;
use super::{block, p, Draw, Shape, DOWN, ROD_SEGMENTS, ROUND_PART_BACKOFF, STRAIGHT_SPREAD};
use super::{TOP_INSET, X, Y, Z};

/// A short ladder lying flat on the table: two rails standing on their narrow edges, joined by
/// round rungs through their middles, put down a little askew. Two people carry it by the
/// rails or by the rungs, taken from above. Held out of training: rails are seen on the crate
/// (slats) and the sawhorse (its beam), rungs on the stool and the shoe rack (rods), never
/// together.
pub(super) fn build_ladder(d: &mut Draw) -> Shape {
    let len = d.uniform("length", 0.60, 0.85);
    let w = d.uniform("width", 0.30, 0.45);
    let rt = d.uniform("rail_thickness", 0.018, 0.030);
    let rd = d.uniform("rail_depth", 0.055, 0.085);
    let rungs = d.count("rungs", 3, 4);
    let rr = d.uniform("rung_radius", 0.011, 0.016);
    let yaw = d.uniform("yaw", -0.3, 0.3);
    let (hl, hw) = (0.5 * len, 0.5 * w);
    let mut s = Shape::default();
    for side in [1.0, -1.0] {
        let (a, b) = (side * hw, side * (hw - rt));
        s.part(block([-hl, a.min(b), 0.0], [hl, a.max(b), rd]));
    }
    // Rungs evenly along, each from the middle of one rail to the middle of the other.
    let pitch = len / rungs as f64;
    let rung_x = |k: u32| -hl + (k as f64 + 0.5) * pitch;
    let (zc, ry) = (0.5 * rd, hw - 0.5 * rt);
    for k in 0..rungs {
        let x = rung_x(k);
        s.part(rod(p(x, -ry, zc), p(x, ry, zc), rr, ROD_SEGMENTS));
    }
    s.feature(
        "rung",
        [rung_x(rungs / 2), 0.0, zc + ROUND_PART_BACKOFF],
        DOWN,
        X,
        2.0 * rr,
        STRAIGHT_SPREAD,
    );
    // The rail between the first two rungs, the open fingers clear of both.
    let between = 0.5 * (rung_x(0) + rung_x(1));
    s.feature(
        "rail",
        [between, ry, rd - TOP_INSET],
        DOWN,
        Y,
        rt,
        STRAIGHT_SPREAD,
    );
    s.yaw(yaw);
    s
}

/// A small open shelf unit: two end panels rising above two or three shelves, and a thin back.
/// It is lifted by the end panels' top edges (from above, one finger inside over the top shelf)
/// or by the top shelf's front edge (from the front, one finger under it).
pub(super) fn build_shelf_unit(d: &mut Draw) -> Shape {
    let w = d.uniform("width", 0.40, 0.80);
    let depth = d.uniform("depth", 0.20, 0.32);
    let h = d.uniform("height", 0.38, 0.75);
    let pt = d.uniform("panel_thickness", 0.014, 0.022);
    let st = d.uniform("shelf_thickness", 0.014, 0.024);
    let shelves = d.count("shelves", 2, 3);
    // Above the top shelf by more than the xArm's fingertip reaches below the TCP.
    let rise = d.uniform("panel_rise", 0.03, 0.06);
    let kick = d.uniform("bottom_shelf_height", 0.03, 0.06);
    let bt = d.uniform("back_thickness", 0.005, 0.009);
    let yaw = d.uniform("yaw", 0.0, PI);
    let (hx, hy) = (0.5 * w, 0.5 * depth);
    let mut s = Shape::default();
    for side in [1.0, -1.0] {
        let (a, b) = (side * hx, side * (hx - pt));
        s.part(block([a.min(b), -hy, 0.0], [a.max(b), hy, h]));
    }
    let (ix0, ix1) = (-hx + pt - 0.001, hx - pt + 0.001);
    // Top faces of the shelves, evenly from the bottom one to the top one.
    let (bottom, top) = (kick + st, h - rise);
    let pitch = (top - bottom) / (shelves - 1) as f64;
    for k in 0..shelves {
        let z1 = bottom + k as f64 * pitch;
        s.part(block([ix0, -hy, z1 - st], [ix1, hy - bt + 0.001, z1]));
    }
    s.part(block([ix0, hy - bt, kick], [ix1, hy, top]));
    s.feature(
        "end_panel",
        [hx - 0.5 * pt, 0.0, h - TOP_INSET],
        DOWN,
        X,
        pt,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "shelf_front",
        [0.0, -hy + TOP_INSET, top - 0.5 * st],
        Y,
        Z,
        st,
        STRAIGHT_SPREAD,
    );
    s.yaw(yaw);
    s
}

/// A shoe rack: two end panels joined by two tiers of round rods, each tier a front rod set
/// lower than a back rod. It is carried by the top tier's back rod or by the end panels' top
/// edges, taken from above.
pub(super) fn build_shoe_rack(d: &mut Draw) -> Shape {
    let w = d.uniform("width", 0.45, 0.85);
    let h = d.uniform("height", 0.25, 0.45);
    let pt = d.uniform("panel_thickness", 0.012, 0.020);
    let rr = d.uniform("rod_radius", 0.008, 0.014);
    // Rods of a tier this far apart: the open jaws round one clear the other.
    let spacing = d.uniform("rod_spacing", 0.09, 0.14);
    let slope = d.uniform("front_rod_drop", 0.02, 0.05);
    let yaw = d.uniform("yaw", 0.0, PI);
    let depth = d.record("depth", spacing + 0.08);
    let (hx, hy) = (0.5 * w, 0.5 * depth);
    let mut s = Shape::default();
    for side in [1.0, -1.0] {
        let (a, b) = (side * hx, side * (hx - pt));
        s.part(block([a.min(b), -hy, 0.0], [a.max(b), hy, h]));
    }
    // The top tier's back rod 30 mm under the panels' top: the panel grasp's fingertips pass
    // over it.
    let top_back = h - 0.03 - rr;
    let rx = hx - 0.5 * pt;
    let (back, front) = (0.5 * spacing, -0.5 * spacing);
    for z in [top_back, 0.4 * h] {
        s.part(rod(p(-rx, back, z), p(rx, back, z), rr, ROD_SEGMENTS));
        let zf = z - slope;
        s.part(rod(p(-rx, front, zf), p(rx, front, zf), rr, ROD_SEGMENTS));
    }
    s.feature(
        "back_rod",
        [0.0, back, top_back + ROUND_PART_BACKOFF],
        DOWN,
        Y,
        2.0 * rr,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "end_panel",
        [rx, 0.0, h - TOP_INSET],
        DOWN,
        X,
        pt,
        STRAIGHT_SPREAD,
    );
    s.yaw(yaw);
    s
}

/// A sawhorse: a top beam on two pairs of legs splayed outward, each pair braced by a rail. It
/// is lifted by the beam (from above, across its width) or by a leg (from the end, the jaws
/// closing square across it).
pub(super) fn build_sawhorse(d: &mut Draw) -> Shape {
    let len = d.uniform("length", 0.55, 0.95);
    let bw = d.uniform("beam_width", 0.030, 0.060);
    let bh = d.uniform("beam_height", 0.040, 0.070);
    let h = d.uniform("height", 0.40, 0.70);
    let lw = d.uniform("leg_width", 0.028, 0.040);
    let lt = d.uniform("leg_thickness", 0.020, 0.032);
    let splay = d.uniform("leg_splay", 0.18, 0.30);
    let inset = d.uniform("leg_inset", 0.06, 0.12);
    let brace = d.uniform("brace_height", 0.03, 0.05);
    let hl = 0.5 * len;
    let mut s = Shape::default();
    s.part(block([-hl, -0.5 * bw, h - bh], [hl, 0.5 * bw, h]));
    // Each leg runs from the beam's side at its top out to the floor; cut level at both ends.
    let xl = hl - inset;
    let across = lt / splay.cos();
    let top = h - 0.002;
    let out = |z: f64| 0.5 * bw + (top - z) * splay.tan();
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            let corner = |i: usize| -> Point3<f64> {
                let side = |bit: usize| if i & bit != 0 { 0.5 } else { -0.5 };
                let z = if i & 4 != 0 { top } else { 0.0 };
                p(sx * xl + side(1) * lw, sy * out(z) + side(2) * across, z)
            };
            s.part(hexahedron(std::array::from_fn(corner)));
        }
        let zb = 0.2 * h;
        let yb = out(zb + 0.5 * brace);
        s.part(block(
            [sx * xl - 0.4 * lw, -yb, zb],
            [sx * xl + 0.4 * lw, yb, zb + brace],
        ));
    }
    s.feature("beam", [0.0, 0.0, h - TOP_INSET], DOWN, Y, bw, STRAIGHT_SPREAD);
    // The +x, +y leg a little over halfway up, approached from the +x end.
    let zf = 0.55 * h;
    let closing = Vector3::new(0.0, splay.cos(), splay.sin());
    s.feature(
        "leg",
        [xl + 0.5 * lw - TOP_INSET, out(zf), zf],
        -X,
        closing,
        lt,
        STRAIGHT_SPREAD,
    );
    s
}

/// A picture or window frame lying flat: four bars, and on a window a mullion across the
/// middle, put down at any angle. It is taken from above across a bar, one finger in the
/// opening.
pub(super) fn build_picture_frame(d: &mut Draw) -> Shape {
    let fx = d.uniform("length", 0.30, 0.70);
    let fy = fx * d.uniform("width_ratio", 0.60, 0.85);
    d.record("width", fy);
    let bw = d.uniform("bar_width", 0.022, 0.040);
    let ft = d.uniform("thickness", 0.024, 0.040);
    let mullion = d.count("mullion", 0, 1) == 1;
    let yaw = d.uniform("yaw", 0.0, PI);
    let (hx, hy) = (0.5 * fx, 0.5 * fy);
    let mut s = Shape::default();
    s.part(block([-hx, -hy, 0.0], [hx, -hy + bw, ft]));
    s.part(block([-hx, hy - bw, 0.0], [hx, hy, ft]));
    let (y0, y1) = (-hy + bw - 0.001, hy - bw + 0.001);
    s.part(block([-hx, y0, 0.0], [-hx + bw, y1, ft]));
    s.part(block([hx - bw, y0, 0.0], [hx, y1, ft]));
    if mullion {
        s.part(block([-0.5 * bw, y0, 0.0], [0.5 * bw, y1, ft]));
    }
    let z = ft - TOP_INSET;
    // A quarter along the long bar: clear of the mullion and of the end bars.
    s.feature(
        "long_bar",
        [0.25 * fx, hy - 0.5 * bw, z],
        DOWN,
        Y,
        bw,
        STRAIGHT_SPREAD,
    );
    s.feature("short_bar", [hx - 0.5 * bw, 0.0, z], DOWN, X, bw, STRAIGHT_SPREAD);
    s.yaw(yaw);
    s
}
