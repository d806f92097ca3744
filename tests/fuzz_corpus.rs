//! The fuzz corpora replayed: every input kept in `fuzz/corpus/<target>/` (the seeds written by
//! independent tools, and what the fuzzer found that reached new code) goes through the same
//! decoder call its fuzz target makes (`fuzz/src/lib.rs`), and none may panic. The fuzzer
//! itself (honggfuzz, `fuzz/README.md`) is not run here.

use std::path::PathBuf;

#[path = "../fuzz/src/lib.rs"]
mod fuzz_inputs;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: empty corpus", dir.display());
    files
}

/// Feeds every input of `target`'s corpus; none may panic, and some must decode (the seeds are
/// valid files: a corpus nothing reads would replay nothing).
fn replay(target: &str, feed: impl Fn(&[u8]) -> Option<usize>) {
    let mut decoded = 0;
    for file in corpus(target) {
        let data = std::fs::read(&file).unwrap();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| feed(&data)));
        match outcome {
            Ok(read) => decoded += usize::from(read.is_some_and(|n| n > 0)),
            Err(_) => panic!("{target}: {} panics", file.display()),
        }
    }
    assert!(decoded > 0, "{target}: no input of the corpus decodes");
}

#[test]
fn pointcloud2_corpus() {
    replay("pointcloud2", fuzz_inputs::pointcloud2);
}

#[test]
fn ply_pcd_npy_corpora() {
    for ext in ["ply", "pcd", "npy"] {
        replay(ext, |data| fuzz_inputs::cloud_file(&format!("input.{ext}"), data));
    }
}

#[test]
fn mcap_corpus() {
    replay("mcap", fuzz_inputs::mcap);
}
