//! Furniture and panels taken at edges, rails and legs: monitor, stool, chair, table, ironing
//! board.

use nalgebra::{Vector2, Vector3};

use crate::objects::parametric::{rod, sweep_solid};

use super::{
    block, disc, p, Draw, Shape, DOWN, ROD_SEGMENTS, ROUND_PART_BACKOFF, STRAIGHT_SPREAD, TOP_INSET, X, Y, Z,
};

pub(super) fn build_monitor(d: &mut Draw) -> Shape {
    let pw = d.uniform("panel_width", 0.42, 0.70);
    let ph = pw * d.uniform("panel_aspect", 0.56, 0.62);
    d.record("panel_height", ph);
    let pt = d.uniform("panel_thickness", 0.015, 0.035);
    let lift = d.uniform("panel_lift", 0.06, 0.14);
    let nw = d.uniform("neck_width", 0.04, 0.07);
    let nd = d.uniform("neck_depth", 0.02, 0.03);
    let bx = d.uniform("base_width", 0.18, 0.26);
    let by = d.uniform("base_depth", 0.14, 0.22);
    let bt = d.uniform("base_thickness", 0.008, 0.014);
    let mut s = Shape::default();
    // Panel facing -y, centred on y = 0; the neck behind it, reaching up to its middle; the base
    // plate centred under the neck.
    let top = lift + ph;
    s.part(block([-0.5 * pw, -0.5 * pt, lift], [0.5 * pw, 0.5 * pt, top]));
    let neck_y = 0.5 * pt + 0.5 * nd - 0.002;
    s.part(block(
        [-0.5 * nw, neck_y - 0.5 * nd, 0.5 * bt],
        [0.5 * nw, neck_y + 0.5 * nd, lift + 0.5 * ph],
    ));
    s.part(block(
        [-0.5 * bx, neck_y - 0.5 * by, 0.0],
        [0.5 * bx, neck_y + 0.5 * by, bt],
    ));
    s.feature(
        "top_edge",
        [0.0, 0.0, top - TOP_INSET],
        DOWN,
        Y,
        pt,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "side_edge",
        [0.5 * pw - TOP_INSET, 0.0, lift + 0.5 * ph],
        -X,
        Y,
        pt,
        STRAIGHT_SPREAD,
    );
    s
}

pub(super) fn build_stool(d: &mut Draw) -> Shape {
    let sr = d.uniform("seat_radius", 0.14, 0.19);
    let st = d.uniform("seat_thickness", 0.02, 0.035);
    let height = d.uniform("height", 0.40, 0.65);
    let legs = d.count("legs", 3, 4);
    let lr = d.uniform("leg_radius", 0.011, 0.016);
    let splay = d.uniform("leg_splay", 0.0, 0.06);
    let rr = d.uniform("rung_radius", 0.007, 0.010);
    let mut s = Shape::default();
    s.part(disc(0.0, 0.0, sr, height - st, height));
    // Legs evenly round, none towards +x (where the seat edge feature is).
    let top_r = 0.72 * sr;
    let foot_r = top_r + splay;
    let first = if legs == 3 {
        90f64.to_radians()
    } else {
        45f64.to_radians()
    };
    let leg_axis = |k: u32, z: f64| {
        let a = first + std::f64::consts::TAU * k as f64 / legs as f64;
        let radius = foot_r + (top_r - foot_r) * z / (height - 0.5 * st);
        p(radius * a.cos(), radius * a.sin(), z)
    };
    let rung_z = 0.3 * height;
    for k in 0..legs {
        s.part(rod(
            leg_axis(k, 0.0),
            leg_axis(k, height - 0.5 * st),
            lr,
            ROD_SEGMENTS,
        ));
        s.part(rod(
            leg_axis(k, rung_z),
            leg_axis((k + 1) % legs, rung_z),
            rr,
            ROD_SEGMENTS,
        ));
    }
    s.feature(
        "seat_edge",
        [sr - TOP_INSET, 0.0, height - 0.5 * st],
        -X,
        Z,
        st,
        STRAIGHT_SPREAD,
    );
    // The first leg, taken from outside across its diameter, well above the rungs.
    let axis_at = leg_axis(0, 0.6 * height);
    let inward = -Vector3::new(axis_at.x, axis_at.y, 0.0).normalize();
    let at = axis_at - inward * ROUND_PART_BACKOFF;
    s.feature(
        "leg",
        at.coords.into(),
        inward,
        inward.cross(&Z),
        2.0 * lr,
        STRAIGHT_SPREAD,
    );
    s
}

pub(super) fn build_chair(d: &mut Draw) -> Shape {
    let sx = d.uniform("seat_width", 0.38, 0.46);
    let sy = d.uniform("seat_depth", 0.36, 0.44);
    let st = d.uniform("seat_thickness", 0.018, 0.032);
    let seat = d.uniform("seat_height", 0.42, 0.48);
    let ls = d.uniform("leg_section", 0.025, 0.035);
    let back = d.uniform("back_height", 0.78, 0.95);
    let rh = d.uniform("top_rail_height", 0.05, 0.08);
    let rd = d.uniform("top_rail_depth", 0.018, 0.025);
    let mut s = Shape::default();
    // Facing -y; the back legs rise into the back posts at +y.
    s.part(block(
        [-0.5 * sx, -0.5 * sy, seat - st],
        [0.5 * sx, 0.5 * sy, seat],
    ));
    let lx = 0.5 * sx - 0.01 - 0.5 * ls;
    let ly = 0.5 * sy - 0.01 - 0.5 * ls;
    for (x, y) in [(-lx, -ly), (lx, -ly), (-lx, ly), (lx, ly)] {
        let top = if y > 0.0 { back } else { seat - 0.5 * st };
        s.part(block(
            [x - 0.5 * ls, y - 0.5 * ls, 0.0],
            [x + 0.5 * ls, y + 0.5 * ls, top],
        ));
    }
    s.part(block([-lx, ly - 0.5 * rd, back - rh], [lx, ly + 0.5 * rd, back]));
    // A lower back rail, clear of the top rail's grasp.
    let low = seat + 0.4 * (back - rh - seat);
    s.part(block([-lx, ly - 0.5 * rd, low], [lx, ly + 0.5 * rd, low + 0.04]));
    s.feature(
        "top_rail",
        [0.0, ly, back - TOP_INSET],
        DOWN,
        Y,
        rd,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "seat_front",
        [0.0, -0.5 * sy + TOP_INSET, seat - 0.5 * st],
        Y,
        Z,
        st,
        STRAIGHT_SPREAD,
    );
    s
}

pub(super) fn build_table(d: &mut Draw) -> Shape {
    let tx = d.uniform("length", 0.45, 0.80);
    let ty = tx * d.uniform("width_ratio", 0.60, 0.85);
    d.record("width", ty);
    let tt = d.uniform("top_thickness", 0.018, 0.032);
    let height = d.uniform("height", 0.35, 0.60);
    let ls = d.uniform("leg_section", 0.03, 0.05);
    let inset = d.uniform("leg_inset", 0.03, 0.06);
    let mut s = Shape::default();
    s.part(block(
        [-0.5 * tx, -0.5 * ty, height - tt],
        [0.5 * tx, 0.5 * ty, height],
    ));
    let lx = 0.5 * tx - inset - 0.5 * ls;
    let ly = 0.5 * ty - inset - 0.5 * ls;
    for (x, y) in [(-lx, -ly), (lx, -ly), (-lx, ly), (lx, ly)] {
        s.part(block(
            [x - 0.5 * ls, y - 0.5 * ls, 0.0],
            [x + 0.5 * ls, y + 0.5 * ls, height - 0.5 * tt],
        ));
    }
    let zc = height - 0.5 * tt;
    s.feature(
        "long_edge",
        [0.0, -0.5 * ty + TOP_INSET, zc],
        Y,
        Z,
        tt,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "short_edge",
        [0.5 * tx - TOP_INSET, 0.0, zc],
        -X,
        Z,
        tt,
        STRAIGHT_SPREAD,
    );
    s
}

pub(super) fn build_ironing_board(d: &mut Draw) -> Shape {
    let len = d.uniform("length", 0.72, 0.98);
    let w = d.uniform("width", 0.26, 0.36);
    let bt = d.uniform("board_thickness", 0.015, 0.028);
    let height = d.uniform("height", 0.14, 0.24);
    let nose = w * d.uniform("nose_ratio", 0.8, 1.2);
    d.record("nose_length", nose);
    let lr = d.uniform("leg_radius", 0.008, 0.012);
    // Footprint: square tail at -x, a half-ellipse nose at +x; convex and counter-clockwise.
    let (hl, hw) = (0.5 * len, 0.5 * w);
    let mut footprint = vec![Vector2::new(-hl, -hw)];
    let steps = 12;
    for k in 0..=steps {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / steps as f64;
        footprint.push(Vector2::new(hl - nose + nose * a.cos(), hw * a.sin()));
    }
    footprint.push(Vector2::new(-hl, hw));
    let mut s = Shape::default();
    s.part(sweep_solid(&footprint, &[(0.0, height - bt), (0.0, height)]));
    // Two leg frames across the board: a foot bar on the table, two posts up into the board.
    for x in [-0.3 * len, 0.2 * len] {
        let y = 0.35 * w;
        s.part(rod(p(x, -1.1 * y, lr), p(x, 1.1 * y, lr), lr, ROD_SEGMENTS));
        for yy in [y, -y] {
            s.part(rod(p(x, yy, lr), p(x, yy, height - 0.5 * bt), lr, ROD_SEGMENTS));
        }
    }
    let zc = height - 0.5 * bt;
    s.feature("long_edge", [0.0, hw - TOP_INSET, zc], -Y, Z, bt, STRAIGHT_SPREAD);
    s.feature("nose", [hl - TOP_INSET, 0.0, zc], -X, Z, bt, STRAIGHT_SPREAD);
    s
}
