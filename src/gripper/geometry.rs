//! A gripper's shape as three oriented boxes in its TCP frame.
//!
//! TCP frame (docs/design.md): origin midway between the pads, z = approach (palm towards
//! fingertips), y = closing axis, x = y cross z. The pads are centred on the TCP along z and end
//! at the fingertips, so the fingertips are at z = +pad_length / 2, the fingers run back
//! `finger_length` to the palm face, and the palm box sits behind that face.

use nalgebra::{Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::Pose;

/// A parallel-jaw gripper, in its TCP frame (docs/design.md: origin midway between the pads,
/// z = approach, y = closing axis). All lengths in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperParams {
    /// Human name, e.g. "xArm Gripper".
    pub model: String,
    /// Flange to TCP along the flange z axis.
    pub tcp_offset: f64,
    /// Smallest jaw opening the gripper can hold an object at.
    pub min_opening: f64,
    /// Largest jaw opening.
    pub max_opening: f64,
    /// Finger length along z, from the palm face to the fingertip.
    pub finger_length: f64,
    /// Finger size along x (across the closing direction).
    pub finger_width: f64,
    /// Finger thickness along y (the closing direction).
    pub finger_thickness: f64,
    /// Pad length along z; the pad is centred on the TCP and ends at the fingertip.
    pub pad_length: f64,
    /// Palm (gripper body) box behind the fingers: [x, y, z] extents.
    pub palm: [f64; 3],
    /// The gripper's own mass, kg: part of what its arm carries.
    pub mass: f64,
    /// Largest force each jaw presses with, N: the bound on each of its contact forces.
    pub grip_force: f64,
}

/// One rigid part of a gripper as an oriented box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperPart {
    /// Box centre and orientation, in the frame the TCP pose is given in.
    pub pose: Pose,
    /// Half sizes along the box's own x, y, z (the TCP axes).
    pub half_extents: Vector3<f64>,
}

/// A parallel-jaw gripper's geometry, from its configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Gripper {
    spec: GripperParams,
}

/// Index of the palm in [`Gripper::parts`].
pub const PALM: usize = 0;
/// Index of the finger on the +y side in [`Gripper::parts`].
pub const FINGER_PLUS_Y: usize = 1;
/// Index of the finger on the -y side in [`Gripper::parts`].
pub const FINGER_MINUS_Y: usize = 2;

impl Gripper {
    /// The gripper a configuration describes (validated by `Config::load`).
    pub fn new(spec: &GripperParams) -> Gripper {
        Gripper { spec: spec.clone() }
    }

    /// The configuration this gripper was built from.
    pub fn spec(&self) -> &GripperParams {
        &self.spec
    }

    /// Human name of the model, e.g. "xArm Gripper".
    pub fn model(&self) -> &str {
        &self.spec.model
    }

    /// Widest jaw opening, m.
    pub fn max_opening(&self) -> f64 {
        self.spec.max_opening
    }

    /// Narrowest jaw opening that still holds, m.
    pub fn min_opening(&self) -> f64 {
        self.spec.min_opening
    }

    /// Pad width along x, m (the finger's width).
    pub fn pad_width(&self) -> f64 {
        self.spec.finger_width
    }

    /// Pad length along z, m (centred on the TCP, ending at the fingertip).
    pub fn pad_length(&self) -> f64 {
        self.spec.pad_length
    }

    /// Finger thickness along the closing axis y, m.
    pub fn finger_thickness(&self) -> f64 {
        self.spec.finger_thickness
    }

    /// z of the fingertips in the TCP frame.
    pub fn fingertip_z(&self) -> f64 {
        0.5 * self.spec.pad_length
    }

    /// z of the palm face (where the fingers start) in the TCP frame.
    pub fn palm_face_z(&self) -> f64 {
        self.fingertip_z() - self.spec.finger_length
    }

    /// The palm and the two fingers at `tcp` with the jaws `opening` apart (clamped to
    /// [0, max_opening]): `[palm, +y finger, -y finger]` (see [`PALM`], [`FINGER_PLUS_Y`],
    /// [`FINGER_MINUS_Y`]). The fingers' inner faces are at y = +-opening / 2.
    pub fn parts(&self, tcp: &Pose, opening: f64) -> [GripperPart; 3] {
        let s = &self.spec;
        let half_open = 0.5 * opening.clamp(0.0, s.max_opening);
        let finger_half = Vector3::new(
            0.5 * s.finger_width,
            0.5 * s.finger_thickness,
            0.5 * s.finger_length,
        );
        let finger_z = self.fingertip_z() - 0.5 * s.finger_length;
        let finger_y = half_open + 0.5 * s.finger_thickness;
        let palm_half = Vector3::new(0.5 * s.palm[0], 0.5 * s.palm[1], 0.5 * s.palm[2]);
        let palm_z = self.palm_face_z() - palm_half.z;
        let at = |x: f64, y: f64, z: f64| tcp * Translation3::new(x, y, z);
        [
            GripperPart {
                pose: at(0.0, 0.0, palm_z),
                half_extents: palm_half,
            },
            GripperPart {
                pose: at(0.0, finger_y, finger_z),
                half_extents: finger_half,
            },
            GripperPart {
                pose: at(0.0, -finger_y, finger_z),
                half_extents: finger_half,
            },
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::pose_from_xyz_rpy;
    use nalgebra::Point3;

    pub(crate) fn xarm_spec() -> GripperParams {
        GripperParams {
            model: "xArm Gripper".into(),
            tcp_offset: 0.172,
            min_opening: 0.0,
            max_opening: 0.085,
            finger_length: 0.055,
            finger_width: 0.032,
            finger_thickness: 0.012,
            pad_length: 0.025,
            palm: [0.075, 0.120, 0.090],
            mass: 0.802,
            grip_force: 30.0,
        }
    }

    /// The box's face coordinates, in the TCP frame: (min, max) per axis.
    fn span(part: &GripperPart) -> [(f64, f64); 3] {
        let c = part.pose.translation.vector;
        [0, 1, 2].map(|k| (c[k] - part.half_extents[k], c[k] + part.half_extents[k]))
    }

    #[test]
    fn parts_follow_the_tcp_convention() {
        let g = Gripper::new(&xarm_spec());
        let parts = g.parts(&Pose::identity(), 0.04);
        let plus = span(&parts[FINGER_PLUS_Y]);
        let minus = span(&parts[FINGER_MINUS_Y]);
        let palm = span(&parts[PALM]);
        // Inner faces at +-opening/2, fingers finger_thickness thick.
        assert!((plus[1].0 - 0.02).abs() < 1e-12 && (plus[1].1 - 0.032).abs() < 1e-12);
        assert!((minus[1].1 + 0.02).abs() < 1e-12 && (minus[1].0 + 0.032).abs() < 1e-12);
        // Fingertips at +pad/2 so the pad (last pad_length of the finger) is centred on z = 0.
        assert!((plus[2].1 - 0.0125).abs() < 1e-12);
        assert!((plus[2].0 - (0.0125 - 0.055)).abs() < 1e-12);
        assert!((plus[0].1 - 0.016).abs() < 1e-12 && (plus[0].0 + 0.016).abs() < 1e-12);
        // The palm sits right behind the fingers' base, centred on the closing axis.
        assert!((palm[2].1 - plus[2].0).abs() < 1e-12);
        assert!((palm[2].1 - palm[2].0 - 0.090).abs() < 1e-12);
        assert!((palm[1].0 + 0.060).abs() < 1e-12 && (palm[0].1 - 0.0375).abs() < 1e-12);
    }

    #[test]
    fn parts_move_with_the_tcp_and_opening_is_clamped() {
        let g = Gripper::new(&xarm_spec());
        let tcp = pose_from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.0]);
        let local = g.parts(&Pose::identity(), 0.2);
        let moved = g.parts(&tcp, 0.2);
        for (l, m) in local.iter().zip(&moved) {
            assert!(((tcp * l.pose).to_homogeneous() - m.pose.to_homogeneous()).norm() < 1e-12);
            assert_eq!(l.half_extents, m.half_extents);
        }
        // Opening above the maximum is clamped to it.
        let inner = local[FINGER_PLUS_Y].pose.translation.y - 0.006;
        assert!((inner - 0.0425).abs() < 1e-12);
        // The +y finger's inner face centre, seen in the parent frame, is at +y of the TCP.
        let face = tcp * Point3::new(0.0, inner, 0.0);
        let expected = tcp.translation.vector + tcp.rotation * Vector3::new(0.0, 0.0425, 0.0);
        assert!((face.coords - expected).norm() < 1e-12);
    }

    #[test]
    fn accessors_report_the_spec() {
        let g = Gripper::new(&xarm_spec());
        assert_eq!(g.max_opening(), 0.085);
        assert_eq!(g.min_opening(), 0.0);
        assert_eq!((g.pad_width(), g.pad_length()), (0.032, 0.025));
        assert_eq!(g.model(), "xArm Gripper");
        assert!((g.palm_face_z() + 0.0425).abs() < 1e-12);
    }
}
