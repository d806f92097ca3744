//! `dagdiff objects`: one library object, or the bundled test objects, as mesh and cloud files.

use std::path::Path;

use anyhow::{Context, Result};

use crate::ObjectsArgs;

/// Writes the `--family` object when one is named, else the bundled test objects.
pub(crate) fn run(args: ObjectsArgs) -> Result<()> {
    match &args.family {
        Some(family) => write_family(family, &args),
        None => write_test_objects(&args.out, args.points, args.seed),
    }
}

/// One object of the library family: its mesh, cloud and parameters.
fn write_family(family: &str, args: &ObjectsArgs) -> Result<()> {
    let seed = args.seed;
    let w = dagdiff::objects::write_object(family, seed, args.points, &args.out)?;
    println!(
        "{family} seed {seed} ({:?}): {}, {}, {}",
        w.split,
        w.mesh.display(),
        w.cloud.display(),
        w.parameters.display()
    );
    Ok(())
}

/// The bundled test objects, each as `NAME.obj` and a sampled `NAME.ply`.
fn write_test_objects(out: &Path, points: usize, seed: u64) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    for (name, mesh) in dagdiff::objects::test_objects() {
        let obj = out.join(format!("{name}.obj"));
        dagdiff::objects::write_obj(&mesh, &obj)?;
        let cloud = dagdiff::objects::sample_surface(&mesh, points, seed);
        let ply = out.join(format!("{name}.ply"));
        dagdiff::cloud::io::write_ply(&ply, &cloud.points, Some(&cloud.normals), true)?;
        println!(
            "{name}: {} and {} ({} points)",
            obj.display(),
            ply.display(),
            cloud.len()
        );
    }
    Ok(())
}
