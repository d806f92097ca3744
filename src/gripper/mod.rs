//! Parallel-jaw grippers: geometry per arm, jaw contacts on clouds and meshes.

use nalgebra::{Point3, Vector3};

pub mod contacts;
pub mod geometry;
pub mod query;

pub use contacts::{
    close_on_cloud, close_on_indexed_cloud, close_on_mesh, close_within_reach, JawContacts, NoContact, Pad,
    PadReach,
};
pub use geometry::{Gripper, GripperParams, GripperPart};
pub use query::{query_points, QUERY_POINTS};

/// A point contact of a finger pad on the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Contact point, in the frame of the cloud or mesh.
    pub point: Point3<f64>,
    /// Unit normal pointing INTO the object: the direction the pad pushes.
    pub normal: Vector3<f64>,
}

/// The four pad contacts of a dual-arm pair, first gripper's two then the second's: the order
/// the wrench test and the closure margin take them in.
pub fn pair_contacts(first: &[Contact; 2], second: &[Contact; 2]) -> [Contact; 4] {
    [first[0], first[1], second[0], second[1]]
}
