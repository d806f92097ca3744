//! Objects: triangle meshes, parametric test objects, surface sampling.

pub mod capture;
pub mod mesh;

pub use mesh::Mesh;
