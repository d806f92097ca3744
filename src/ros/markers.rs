//! RViz markers of the published pairs: each gripper drawn as lines in its TCP frame (two
//! fingers, the palm bar and a stem back along the approach axis), a line joining the pair's two
//! TCPs and a rank label above it, coloured by the pair's score from red (worst shown) to green
//! (best). Every plan, an empty or failed one too, starts with a DELETEALL.

use crate::gripper::GripperParams;
use crate::ros::msgs::{ColorRGBA, DualGraspArray, Marker, MarkerArray, Point, Pose, Vector3};
use crate::ros::pointcloud2::Header;

/// Namespace of the gripper markers.
const MARKER_NS: &str = "dual_grasps";

/// Line width of the drawn grippers, m.
const LINE_WIDTH: f64 = 0.003;

/// Height of the rank labels' letters, and how far above the pair's middle they float, m.
const LABEL_HEIGHT: f64 = 0.02;
const LABEL_LIFT: f64 = 0.05;

/// Gripper outline in its TCP frame (docs/design.md: y = closing axis, z = approach, origin midway
/// between the pads): line-list point pairs for a jaw opening `width`.
fn gripper_lines(g: &GripperParams, width: f64) -> Vec<Point> {
    let half = 0.5 * width.max(0.0);
    // The pad is centred on the TCP and ends at the fingertip.
    let tip = 0.5 * g.pad_length;
    let palm = tip - g.finger_length;
    let stem = palm - g.palm[2];
    let p = |y: f64, z: f64| Point { x: 0.0, y, z };
    vec![
        p(-half, tip),
        p(-half, palm),
        p(half, tip),
        p(half, palm),
        p(-half, palm),
        p(half, palm),
        p(0.0, palm),
        p(0.0, stem),
    ]
}

fn line_scale() -> Vector3 {
    Vector3 {
        x: LINE_WIDTH,
        y: 0.0,
        z: 0.0,
    }
}

/// A thin line from one TCP of a pair to the other, in the world frame: which two grippers
/// belong together when several pairs overlap.
fn pair_link(header: &Header, id: i32, a: Point, b: Point, color: ColorRGBA) -> Marker {
    Marker {
        header: header.clone(),
        ns: MARKER_NS.into(),
        id,
        marker_type: Marker::LINE_LIST,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3 {
            x: 0.5 * LINE_WIDTH,
            ..line_scale()
        },
        color,
        points: vec![a, b],
        ..Marker::default()
    }
}

/// "#rank score" above the middle of the pair's link, facing the viewer.
fn rank_label(
    header: &Header,
    id: i32,
    rank: usize,
    score: f32,
    a: Point,
    b: Point,
    color: ColorRGBA,
) -> Marker {
    let pose = Pose {
        position: Point {
            x: 0.5 * (a.x + b.x),
            y: 0.5 * (a.y + b.y),
            z: 0.5 * (a.z + b.z) + LABEL_LIFT,
        },
        ..Pose::default()
    };
    Marker {
        header: header.clone(),
        ns: MARKER_NS.into(),
        id,
        marker_type: Marker::TEXT_VIEW_FACING,
        action: Marker::ADD,
        pose,
        // Text markers take only z: the height of a capital letter.
        scale: Vector3 {
            x: 0.0,
            y: 0.0,
            z: LABEL_HEIGHT,
        },
        color,
        text: format!("#{} {score:.2}", rank + 1),
        ..Marker::default()
    }
}

/// Red (t = 0) to green (t = 1).
fn score_colour(t: f32) -> ColorRGBA {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    ColorRGBA {
        r: 1.0 - t,
        g: t,
        b: 0.1,
        a: 0.9,
    }
}

/// Markers for the first `pairs` pairs of `array`: a DELETEALL first (so markers of an earlier,
/// longer plan vanish), then one LINE_LIST per gripper. `gripper_for` gives each arm's gripper by
/// arm name; arms it does not know are skipped.
pub fn grasp_markers<'a>(
    array: &DualGraspArray,
    pairs: usize,
    gripper_for: impl Fn(&str) -> Option<&'a GripperParams>,
) -> MarkerArray {
    let header = Header {
        stamp: array.header.stamp,
        frame_id: array.header.frame_id.clone(),
    };
    let mut markers = vec![Marker {
        header: header.clone(),
        ns: MARKER_NS.into(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    let shown = &array.grasps[..pairs.min(array.grasps.len())];
    let (lo, hi) = shown
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), g| {
            (lo.min(g.score), hi.max(g.score))
        });
    let mut id = 0;
    let mut next_id = || {
        id += 1;
        id - 1
    };
    for (rank, pair) in shown.iter().enumerate() {
        let t = if hi > lo {
            (pair.score - lo) / (hi - lo)
        } else {
            1.0
        };
        let colour = score_colour(t);
        for arm in &pair.arms {
            let Some(g) = gripper_for(&arm.arm) else {
                continue;
            };
            markers.push(Marker {
                header: header.clone(),
                ns: MARKER_NS.into(),
                id: next_id(),
                marker_type: Marker::LINE_LIST,
                action: Marker::ADD,
                pose: arm.tcp_pose,
                scale: line_scale(),
                color: colour,
                points: gripper_lines(g, f64::from(arm.width)),
                ..Marker::default()
            });
        }
        let [a, b] = match pair.arms.as_slice() {
            [a, b] => [a.tcp_pose.position, b.tcp_pose.position],
            _ => continue,
        };
        markers.push(pair_link(&header, next_id(), a, b, colour));
        markers.push(rank_label(&header, next_id(), rank, pair.score, a, b, colour));
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{ArmGrasp, DualGrasp};

    fn gripper() -> GripperParams {
        GripperParams {
            model: "test".into(),
            tcp_offset: 0.17,
            min_opening: 0.0,
            max_opening: 0.085,
            finger_length: 0.055,
            finger_width: 0.032,
            finger_thickness: 0.012,
            pad_length: 0.025,
            palm: [0.075, 0.12, 0.09],
            mass: 0.802,
            grip_force: 30.0,
        }
    }

    fn pair(score: f32) -> DualGrasp {
        let arm = |name: &str, x: f64| ArmGrasp {
            arm: name.into(),
            width: 0.04,
            tcp_pose: Pose {
                position: Point { x, y: 0.0, z: 0.1 },
                ..Pose::default()
            },
            ..ArmGrasp::default()
        };
        DualGrasp {
            arms: vec![arm("xarm7", 0.3), arm("lite6", -0.3)],
            score,
            ..DualGrasp::default()
        }
    }

    #[test]
    fn top_pairs_become_coloured_gripper_outlines() {
        let g = gripper();
        let array = DualGraspArray {
            grasps: vec![pair(3.0), pair(2.0), pair(1.0)],
            ..DualGraspArray::default()
        };
        let m = grasp_markers(&array, 2, |name| (name != "unknown").then_some(&g));
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        // Per pair: two grippers, the link between them, the rank label.
        assert_eq!(m.markers.len(), 1 + 2 * 4);
        let best = &m.markers[1];
        assert_eq!(best.marker_type, Marker::LINE_LIST);
        assert_eq!(best.points.len() % 2, 0);
        assert!((best.points[0].y + 0.02).abs() < 1e-9, "fingers at -width/2");
        let link = &m.markers[3];
        assert_eq!(link.marker_type, Marker::LINE_LIST);
        assert_eq!(
            link.points,
            [
                Point {
                    x: 0.3,
                    y: 0.0,
                    z: 0.1
                },
                Point {
                    x: -0.3,
                    y: 0.0,
                    z: 0.1
                }
            ]
        );
        let label = &m.markers[4];
        assert_eq!(label.marker_type, Marker::TEXT_VIEW_FACING);
        assert_eq!(label.text, "#1 3.00");
        assert!(label.pose.position.x.abs() < 1e-9 && label.pose.position.z > 0.1);
        assert_eq!(m.markers[8].text, "#2 2.00");
        assert!(
            best.color.g > 0.99 && m.markers[5].color.r > 0.99,
            "best green, worst red"
        );
        let ids: Vec<i32> = m.markers[1..].iter().map(|m| m.id).collect();
        assert_eq!(ids, (0..8).collect::<Vec<_>>());
        // An empty plan clears what an earlier plan drew, and draws nothing.
        let none = grasp_markers(&DualGraspArray::default(), 2, |_| Some(&g));
        assert_eq!(none.markers.len(), 1);
        assert_eq!(none.markers[0].action, Marker::DELETEALL);
    }
}
