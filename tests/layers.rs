//! The crate's layering, enforced: the library's top-level modules go bottom to top along the
//! path data takes, and no module imports one above it or, on its own layer, one that imports it
//! back. docs/design.md ("Layers") gives the table below in words.
//!
//! Test modules (`#[cfg(test)]` and below) may use anything: a unit test builds its fixtures
//! from the object library whatever layer the code under test is on.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every top-level module of `src/lib.rs`, by layer, bottom first.
const LAYERS: &[&[&str]] = &[
    // Numbers, poses, threads, the YAML reader.
    &["geometry", "parallel", "yaml"],
    // What the cell is and what it sees: camera placement, clouds, meshes, grippers, the model.
    &["cell", "cloud", "mesh", "gripper", "model"],
    // Physical quality of a grasp: wrench test, margins, collision; the arms' reach.
    &["quality", "reach"],
    // The scene model and the checks every published grasp passes.
    &["scene", "verify"],
    // Candidate grasps and pairs.
    &["sampling"],
    // Planning: sample, verify, assign arms, rank.
    &["plan"],
    // The edges: the object library and capture simulator, ROS, calibration, evaluation,
    // training data, configuration files, start-up checks.
    &[
        "objects", "sim", "ros", "calib", "eval", "datagen", "config", "check",
    ],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// Each `.rs` file under `dir`, recursively.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable src") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The crate modules a source file's non-test code names: `crate::x` and `use crate::{x, ..}`.
fn imports(text: &str) -> BTreeSet<String> {
    // The test module starts at `#[cfg(test)]` before a `mod`; a test-only `use` does not.
    let code = match text.find("#[cfg(test)]\nmod ") {
        Some(at) => &text[..at],
        None => text,
    };
    let mut found = BTreeSet::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        rest = &rest[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                found.insert(name);
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            found.insert(name);
        }
    }
    found.retain(|n| !n.is_empty());
    found
}

/// The import graph of the library's top-level modules.
fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in files {
        let rel = file.strip_prefix(&src).expect("under src");
        let top = rel
            .components()
            .next()
            .expect("a component")
            .as_os_str()
            .to_string_lossy();
        let top = top.trim_end_matches(".rs").to_string();
        // The binary's own modules sit above the library; a `tests.rs` is a unit-test module.
        if top == "lib" || top == "main" || top == "cli" || file.ends_with("tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&file).expect("readable source");
        let deps = graph.entry(top.clone()).or_default();
        deps.extend(imports(&text).into_iter().filter(|m| *m != top));
    }
    graph
}

#[test]
fn every_library_module_has_a_layer() {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    let missing: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|m| m.trim_end_matches(';'))
        .filter(|m| layer_of(m).is_none())
        .collect();
    assert!(
        missing.is_empty(),
        "modules without a layer in tests/layers.rs: {missing:?}"
    );
}

#[test]
fn no_module_imports_a_layer_above_its_own() {
    let mut upward = Vec::new();
    for (module, deps) in module_graph() {
        let Some(own) = layer_of(&module) else { continue };
        for dep in deps {
            if let Some(theirs) = layer_of(&dep) {
                if theirs > own {
                    upward.push(format!("{module} (layer {own}) -> {dep} (layer {theirs})"));
                }
            }
        }
    }
    assert!(upward.is_empty(), "upward imports:\n{}", upward.join("\n"));
}

#[test]
fn the_modules_import_each_other_without_a_cycle() {
    let graph = module_graph();
    // Depth-first search with colours: 1 on the stack, 2 done.
    fn visit(
        u: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        colour: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
        cycles: &mut Vec<String>,
    ) {
        colour.insert(u.to_string(), 1);
        stack.push(u.to_string());
        for v in graph.get(u).into_iter().flatten() {
            match colour.get(v.as_str()) {
                Some(1) => {
                    let from = stack.iter().position(|s| s == v).expect("on the stack");
                    cycles.push(format!("{} -> {v}", stack[from..].join(" -> ")));
                }
                None => visit(v, graph, colour, stack, cycles),
                _ => {}
            }
        }
        stack.pop();
        colour.insert(u.to_string(), 2);
    }
    let (mut colour, mut stack, mut cycles) = (BTreeMap::new(), Vec::new(), Vec::new());
    for u in graph.keys() {
        if !colour.contains_key(u.as_str()) {
            visit(u, &graph, &mut colour, &mut stack, &mut cycles);
        }
    }
    assert!(cycles.is_empty(), "import cycles:\n{}", cycles.join("\n"));
}

#[test]
fn the_import_scan_sees_grouped_and_inline_paths() {
    // The test above can only fail if the scan finds imports: check it on a known text.
    let text = "use crate::{cloud, geometry::Pose};\n#[cfg(test)]\nuse crate::mesh;\nfn f() { crate::plan::x(); }\n#[cfg(test)]\nmod tests {\n    use crate::ros;\n}";
    let found = imports(text);
    assert_eq!(
        found,
        ["cloud", "geometry", "mesh", "plan"]
            .map(String::from)
            .into_iter()
            .collect()
    );
}
