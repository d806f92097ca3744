//! Open containers taken at their rims, lips, handles and slot bars: tray, bucket, saucepan,
//! frying pan, tote box, basin, crate.

use nalgebra::Vector3;

use crate::objects::parametric::{bucket_with_segments, circle_footprint, rod, sweep_solid, tray};
use crate::objects::Mesh;

use super::{
    block, p, round_rim_spread, Draw, Shape, DOWN, FLARED_TOP_INSET, ROD_SEGMENTS, ROUND_PART_BACKOFF,
    ROUND_SEGMENTS, STRAIGHT_SPREAD, TOP_INSET, X, Y, Z,
};

pub(super) fn build_tray(d: &mut Draw) -> Shape {
    let x = d.uniform("length", 0.30, 0.60);
    let y = x * d.uniform("width_ratio", 0.55, 0.85);
    d.record("width", y);
    let h = d.uniform("height", 0.035, 0.08);
    let wall = d.uniform("wall", 0.004, 0.012);
    let floor = d.uniform("floor", 0.004, 0.008);
    let mut s = Shape::default();
    s.part(tray(x, y, h, wall, floor));
    let z = h - TOP_INSET;
    s.feature(
        "long_rim",
        [0.0, 0.5 * (y - wall), z],
        DOWN,
        Y,
        wall,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "short_rim",
        [0.5 * (x - wall), 0.0, z],
        DOWN,
        X,
        wall,
        STRAIGHT_SPREAD,
    );
    s
}

pub(super) fn build_bucket(d: &mut Draw) -> Shape {
    let r = d.uniform("radius", 0.10, 0.16);
    let h = d.uniform("height", 0.20, 0.32);
    let wall = d.uniform("wall", 0.003, 0.005);
    let floor = d.uniform("floor", 0.004, 0.008);
    let bead = d.uniform("rim_bead_radius", 0.005, 0.008);
    let hr = d.uniform("handle_radius", 0.003, 0.005);
    let mut s = Shape::default();
    s.part(bucket_with_segments(r, h, wall, floor, bead, ROUND_SEGMENTS));
    // The bail hangs from two ears below the rim at +-y and arcs over the top in the yz-plane,
    // clear of the bead (which reaches 2 bead - wall beyond the wall).
    let pivot_z = h - 0.035;
    let arc = r + 2.0 * bead - wall + 0.006 + hr;
    d.record("handle_arc_radius", arc);
    for side in [1.0, -1.0] {
        // Ear: from inside the wall's material (r - wall / 2) out past the rod.
        let (y0, y1) = (r - 0.5 * wall, arc + hr + 0.003);
        let (lo, hi) = if side > 0.0 { (y0, y1) } else { (-y1, -y0) };
        s.part(block([-0.01, lo, pivot_z - 0.012], [0.01, hi, pivot_z + 0.012]));
    }
    // The arc as short straight rods, each lengthened by the bend's half angle so the joints
    // close on the outside of the bend.
    let steps = 24;
    let (a0, a1) = (-0.15, std::f64::consts::PI + 0.15);
    let da = (a1 - a0) / steps as f64;
    let stretch = hr * (0.5 * da).tan();
    for k in 0..steps {
        let at = |a: f64| p(0.0, arc * a.cos(), pivot_z + arc * a.sin());
        let (a, b) = (at(a0 + da * k as f64), at(a0 + da * (k + 1) as f64));
        let dir = (b - a).normalize();
        s.part(rod(a - dir * stretch, b + dir * stretch, hr, ROD_SEGMENTS));
    }
    s.feature(
        "handle",
        [0.0, 0.0, pivot_z + arc],
        DOWN,
        X,
        2.0 * hr,
        STRAIGHT_SPREAD,
    );
    // The rolled rim at +x, across the bead (flush with the inner wall, bulging out).
    // The pads reach half their length either side of the bead's centre, where the walls are
    // vertical.
    let spread = round_rim_spread(r - wall, 0.0, 0.0);
    s.feature(
        "rim",
        [r + bead - wall, 0.0, h - bead],
        DOWN,
        X,
        2.0 * bead,
        spread,
    );
    s
}

/// A round open vessel: outer wall from radius `r` at the floor flaring by `flare` at the top
/// `h`, `wall` thick (horizontally), floor `floor` thick.
pub(super) fn vessel(r: f64, flare: f64, h: f64, wall: f64, floor: f64) -> Mesh {
    let profile = [(0.0, 0.0), (flare, h), (flare - wall, h), (-wall, floor)];
    sweep_solid(&circle_footprint(r, ROUND_SEGMENTS), &profile)
}

pub(super) fn build_saucepan(d: &mut Draw) -> Shape {
    let r = d.uniform("radius", 0.08, 0.12);
    let h = d.uniform("height", 0.08, 0.15);
    let wall = d.uniform("wall", 0.003, 0.005);
    let floor = d.uniform("floor", 0.004, 0.007);
    let len = d.uniform("handle_length", 0.16, 0.22);
    let hw = d.uniform("handle_width", 0.020, 0.032);
    let ht = d.uniform("handle_thickness", 0.008, 0.014);
    let mut s = Shape::default();
    s.part(vessel(r, 0.0, h, wall, floor));
    // A flat handle along +x just under the rim, its root flush with the inner wall so it sits
    // in the wall's material rather than poking into the pot.
    let (z0, z1) = (h - 0.005 - ht, h - 0.005);
    s.part(block([r - wall, -0.5 * hw, z0], [r + len, 0.5 * hw, z1]));
    let zc = 0.5 * (z0 + z1);
    s.feature("handle", [r + 0.6 * len, 0.0, zc], DOWN, Y, hw, STRAIGHT_SPREAD);
    let spread = round_rim_spread(r - wall, 0.0, TOP_INSET);
    s.feature(
        "rim",
        [-(r - 0.5 * wall), 0.0, h - TOP_INSET],
        DOWN,
        X,
        wall,
        spread,
    );
    s
}

pub(super) fn build_frying_pan(d: &mut Draw) -> Shape {
    let rb = d.uniform("bottom_radius", 0.08, 0.12);
    let h = d.uniform("height", 0.035, 0.06);
    // Walls leaning out 22 to 40 degrees from vertical.
    let flare = h * d.uniform("flare_slope", 0.4, 0.84);
    d.record("flare", flare);
    let wall = d.uniform("wall", 0.003, 0.005);
    let floor = d.uniform("floor", 0.004, 0.006);
    let hr = d.uniform("handle_radius", 0.010, 0.014);
    let len = d.uniform("handle_length", 0.17, 0.24);
    let rise = d.uniform("handle_rise", 0.15, 0.35);
    let mut s = Shape::default();
    s.part(vessel(rb, flare, h, wall, floor));
    // The handle's root disc stands in the rim's wall (the flared wall leans outward, so the
    // disc lies outside the pan's inside below the rim) and the rod rises outward along +x.
    let top = rb + flare;
    let root = p(top - 0.5 * wall, 0.0, h - 0.3 * hr);
    let axis = Vector3::new(rise.cos(), 0.0, rise.sin());
    s.part(rod(root, root + axis * len, hr, ROD_SEGMENTS));
    let approach = Vector3::new(rise.sin(), 0.0, -rise.cos());
    let grip = root + axis * (0.65 * len) - approach * ROUND_PART_BACKOFF;
    s.feature(
        "handle",
        grip.coords.into(),
        approach,
        Y,
        2.0 * hr,
        STRAIGHT_SPREAD,
    );
    // The rim on the far side (-x), pinched square to the leaning wall: approaching down the
    // wall, closing across it, so the pads lie flat on both faces. Across the wall it is
    // `wall * cos(lean)` thick.
    let slant = flare.hypot(h);
    let approach = Vector3::new(flare / slant, 0.0, -h / slant);
    let closing = Vector3::new(-h / slant, 0.0, -flare / slant);
    let z = h - TOP_INSET * h / slant;
    let outer = rb + flare * z / h;
    let inner = rb - wall + flare * (z - floor) / (h - floor);
    let across = wall * h / slant;
    let spread = round_rim_spread(top - wall, 0.0, 0.0);
    s.feature(
        "rim",
        [-0.5 * (outer + inner), 0.0, z],
        approach,
        closing,
        across,
        spread,
    );
    s
}

pub(super) fn build_tote_box(d: &mut Draw) -> Shape {
    let x = d.uniform("length", 0.40, 0.60);
    let y = x * d.uniform("width_ratio", 0.60, 0.75);
    d.record("width", y);
    let h = d.uniform("height", 0.18, 0.32);
    let wall = d.uniform("wall", 0.004, 0.008);
    let floor = d.uniform("floor", 0.005, 0.008);
    let sw = d.uniform("slot_width", 0.08, 0.12);
    let sh = d.uniform("slot_height", 0.047, 0.055);
    let bar = d.uniform("slot_bar_height", 0.02, 0.03);
    let (hx, hy) = (0.5 * x, 0.5 * y);
    let mut s = Shape::default();
    s.part(block([-hx, -hy, 0.0], [hx, hy, floor]));
    for side in [1.0, -1.0] {
        let (a, b) = (side * hy, side * (hy - wall));
        s.part(block([-hx, a.min(b), 0.0], [hx, a.max(b), h]));
    }
    // End walls at +-x, each with a hand slot: the wall below it, a post either side, the bar
    // above it.
    let (slot_lo, slot_hi) = (h - bar - sh, h - bar);
    for side in [1.0, -1.0] {
        let (a, b) = (side * hx, side * (hx - wall));
        let (x0, x1) = (a.min(b), a.max(b));
        s.part(block([x0, -hy, 0.0], [x1, hy, slot_lo]));
        s.part(block([x0, -hy, slot_lo], [x1, -0.5 * sw, slot_hi]));
        s.part(block([x0, 0.5 * sw, slot_lo], [x1, hy, slot_hi]));
        s.part(block([x0, -hy, slot_hi], [x1, hy, h]));
    }
    let xc = hx - 0.5 * wall;
    s.feature(
        "slot_rim",
        [xc, 0.0, h - TOP_INSET],
        DOWN,
        X,
        wall,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "long_rim",
        [0.0, hy - 0.5 * wall, h - TOP_INSET],
        DOWN,
        Y,
        wall,
        STRAIGHT_SPREAD,
    );
    // Through the hand slot: fingers above and below the bar, approaching the wall from outside.
    s.feature("slot_bar", [xc, 0.0, h - 0.5 * bar], -X, Z, bar, STRAIGHT_SPREAD);
    s
}

pub(super) fn build_basin(d: &mut Draw) -> Shape {
    let rb = d.uniform("bottom_radius", 0.11, 0.16);
    let flare = d.uniform("flare", 0.04, 0.08);
    let h = d.uniform("height", 0.10, 0.17);
    let wall = d.uniform("wall", 0.003, 0.005);
    let floor = d.uniform("floor", 0.004, 0.007);
    let lip = d.uniform("lip_width", 0.012, 0.022);
    let lt = d.uniform("lip_thickness", 0.004, 0.007);
    let mut s = Shape::default();
    // Up the flared outer wall to the lip's underside, out along it, up its edge, in over the
    // top to the inner wall, down to the floor.
    let under = flare * (h - lt) / h;
    let profile = [
        (0.0, 0.0),
        (under, h - lt),
        (flare + lip, h - lt),
        (flare + lip, h),
        (flare - wall, h),
        (-wall, floor),
    ];
    s.part(sweep_solid(&circle_footprint(rb, ROUND_SEGMENTS), &profile));
    let (inner, outer) = (rb + flare - wall, rb + flare + lip);
    s.feature(
        "lip",
        [0.5 * (inner + outer), 0.0, h - FLARED_TOP_INSET],
        DOWN,
        X,
        lip + wall,
        round_rim_spread(inner, flare / (h - floor), FLARED_TOP_INSET),
    );
    s
}

pub(super) fn build_crate(d: &mut Draw) -> Shape {
    let x = d.uniform("length", 0.36, 0.55);
    let y = x * d.uniform("width_ratio", 0.62, 0.78);
    d.record("width", y);
    let h = d.uniform("height", 0.20, 0.30);
    let post = d.uniform("post_section", 0.022, 0.032);
    let slat = d.uniform("slat_thickness", 0.008, 0.014);
    let slats = d.count("slats_per_side", 2, 3);
    let ft = d.uniform("floor_thickness", 0.008, 0.012);
    let pitch = (h - ft) / slats as f64;
    let sh = pitch * d.uniform("slat_fill", 0.55, 0.75);
    d.record("slat_height", sh);
    let (hx, hy) = (0.5 * x, 0.5 * y);
    let mut s = Shape::default();
    s.part(block([-hx + slat, -hy + slat, 0.0], [hx - slat, hy - slat, ft]));
    // Corner posts just inside the slats, overlapping them by a millimetre.
    let (px, py) = (hx - slat + 0.001, hy - slat + 0.001);
    for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
        let (ax, bx) = (sx * px, sx * (px - post));
        let (ay, by) = (sy * py, sy * (py - post));
        s.part(block([ax.min(bx), ay.min(by), 0.0], [ax.max(bx), ay.max(by), h]));
    }
    for i in 0..slats {
        let top = h - i as f64 * pitch;
        let z0 = top - sh;
        for side in [1.0, -1.0] {
            let (a, b) = (side * hy, side * (hy - slat));
            s.part(block([-hx, a.min(b), z0], [hx, a.max(b), top]));
            let (a, b) = (side * hx, side * (hx - slat));
            s.part(block([a.min(b), -hy, z0], [a.max(b), hy, top]));
        }
    }
    let z = h - TOP_INSET;
    s.feature(
        "side_slat",
        [0.0, hy - 0.5 * slat, z],
        DOWN,
        Y,
        slat,
        STRAIGHT_SPREAD,
    );
    s.feature(
        "end_slat",
        [hx - 0.5 * slat, 0.0, z],
        DOWN,
        X,
        slat,
        STRAIGHT_SPREAD,
    );
    s
}
