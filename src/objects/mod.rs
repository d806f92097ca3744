//! Objects: triangle meshes, parametric test objects, surface sampling.

pub mod mesh;
pub mod obj;
pub mod parametric;
pub mod sampling;

pub use mesh::Mesh;
pub use obj::{read_obj, write_obj, ObjError};
pub use parametric::test_objects;
pub use sampling::sample_surface;
