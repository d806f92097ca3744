//! Objects: parametric test objects, the dual-arm object library, external
//! meshes, surface sampling.

pub mod external;
pub mod library;
pub mod obj;
pub mod parametric;
pub mod sampling;

pub use crate::mesh::Mesh;
pub use external::{load_mesh, ExternalMeshError};
pub use library::{families, split_of, write_object, Split};
pub use obj::{read_obj, write_obj, ObjError};
pub use parametric::test_objects;
pub use sampling::sample_surface;
