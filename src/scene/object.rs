//! The object as the planners take it, from the volume: the extracted surface's vertices with
//! their gradient normals, an [`ObjectCloud`] like a complete surface sample's.

use nalgebra::Point3;

use super::{extract_surface, SceneBox, SceneError, SceneSurface, SurfaceParams, TsdfParams, TsdfVolume};
use crate::cloud::ObjectCloud;
use crate::geometry::Pose;

/// One camera's capture: its points in its optical frame, and the frame's pose in the world
/// (after ICP's correction, for all but the first camera).
pub type Capture<'a> = (&'a [Point3<f64>], Pose);

/// Integrates `captures` into one volume inside `bounds` and extracts the object's surface.
pub fn scene_surface(
    captures: &[Capture],
    bounds: SceneBox,
    tsdf: &TsdfParams,
    surface: &SurfaceParams,
) -> Result<(TsdfVolume, SceneSurface), SceneError> {
    let mut volume = TsdfVolume::new(TsdfParams {
        bounds: Some(bounds),
        ..*tsdf
    })?;
    for (points, pose) in captures {
        volume.integrate_capture(pose, points);
    }
    let extracted = extract_surface(&volume, surface)?;
    Ok((volume, extracted))
}

/// The surface as an object cloud in `frame_id`: one point per vertex, its outward normal.
pub fn surface_cloud(surface: &SceneSurface, frame_id: &str) -> ObjectCloud {
    ObjectCloud {
        frame_id: frame_id.to_owned(),
        points: surface.mesh.vertices.clone(),
        // Already unit: the gradient's, or the faces' where it is unknown.
        normals: surface.normals.clone(),
        // Surface-nets vertices follow the voxel grid, not the surface's area.
        surface_centroid: None,
    }
}
