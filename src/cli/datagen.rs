//! `dagdiff datagen`: writes the training data and prints its totals.

use anyhow::Result;
use dagdiff::datagen::DatagenArgs;

/// Writes the data set and prints what it holds and its content hash.
pub(crate) fn run(args: &DatagenArgs) -> Result<()> {
    let m = dagdiff::datagen::run(args)?;
    let t = &m.totals;
    println!(
        "{} objects, {} pairs ({} passing), {} collision samples ({} colliding), {} sdf samples -> {}",
        t.objects,
        t.pairs,
        t.pairs_passing,
        t.collision,
        t.collision_positive,
        t.sdf,
        args.out.join("manifest.json").display()
    );
    println!("content hash {}", m.content_hash);
    Ok(())
}
