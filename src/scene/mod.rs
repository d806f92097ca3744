//! The volumetric scene: one truncated signed distance volume integrated from every camera's
//! cloud (`tsdf`, projectively through a range image of it by default, `projective`), and the
//! object's surface extracted from it (`surface`).
//!
//! Layer: scene and verification. It builds on `geometry`, `cloud` and the mesh type of
//! `objects`; nothing here knows about sampling, planning or the ROS edges.

pub mod object;
mod projective;
mod raycast;
pub mod surface;
pub mod tsdf;

#[cfg(test)]
mod tests;

pub use object::{scene_surface, surface_cloud, Capture};
pub use surface::{extract_surface, SceneSurface, SurfaceParams};
pub use tsdf::{
    ImagePitch, IntegrationStats, Integrator, SceneBox, TsdfParams, TsdfVolume, Voxel, VoxelState,
};

/// What went wrong building or reading the scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// A parameter is out of its range.
    #[error("scene parameter `{field}`: expected {expected}, got {got}")]
    InvalidParameter {
        /// The `*Params` field.
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// Its value.
        got: String,
    },
    /// No surface is left once the table is removed (nothing observed above it).
    #[error("no surface above the table: {triangles} triangles extracted, none above z = {cut_height:.4} m")]
    NoSurface {
        /// Triangles meshed before the table was removed
        /// ([`SceneSurface::extracted_triangles`]: not the layers wholly below the cut).
        triangles: usize,
        /// Height below which triangles count as table.
        cut_height: f64,
    },
}
