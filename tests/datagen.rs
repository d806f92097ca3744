//! `dagdiff datagen` end to end: the binary writes shards, numpy reads them back, and the labels
//! are re-derived on the mesh from the poses numpy read.

use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::config::Config;
use dagdiff::eval::metrics::surface_centroid;
use dagdiff::gripper::{close_on_mesh, pair_contacts, Gripper};
use dagdiff::objects::library;
use dagdiff::quality::collision::{gripper_hits_mesh, MeshShape};
use dagdiff::quality::wrench::WrenchTest;
use nalgebra::{Matrix4, Rotation3};
use serde_json::Value;

fn venv_python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make venv`",
        python.display()
    );
    python
}

fn datagen(out: &Path, seed: u64) -> Value {
    let status = Command::new(env!("CARGO_BIN_EXE_dagdiff"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "datagen",
            "--split",
            "train",
            "--objects",
            "1",
            "--family",
            "tray,bucket",
        ])
        .args([
            "--grasps",
            "40",
            "--sdf-points",
            "512",
            "--threads",
            "2",
            "--seed",
        ])
        .arg(seed.to_string())
        .arg("--out")
        .arg(out)
        .status()
        .expect("run dagdiff datagen");
    assert!(status.success());
    serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap()
}

/// numpy's view of every shard: shapes, counts, and a sample of pairs and collision poses.
const READ_BACK: &str = r#"
import json, sys, numpy as np
out, manifest = sys.argv[1], json.load(open(sys.argv[1] + "/manifest.json"))
report = []
for o in manifest["objects"]:
    d = np.load(out + "/" + o["file"])
    n = manifest["points"]
    assert d["points"].shape == (n, 3) and d["normals"].shape == (n, 3)
    assert np.allclose(np.linalg.norm(d["normals"], axis=1), 1, atol=1e-5)
    p = d["pair_tcp"]
    assert p.shape == (o["pairs"], 2, 4, 4) and d["pair_fc"].shape == (o["pairs"],)
    assert int(d["pair_fc"].sum()) == o["pairs_passing"]
    assert d["coll_tcp"].shape == (o["collision"], 4, 4)
    assert int(d["coll_label"].sum()) == o["collision_positive"]
    assert set(np.unique(d["coll_gripper"])) <= {0, 1}
    assert d["sdf_points"].shape == (o["sdf"], 3) and d["sdf"].shape == (o["sdf"],)
    r = p[..., :3, :3]
    ortho = np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max()
    assert ortho < 1e-5, ortho
    assert np.all(p[..., 3, :] == [0, 0, 0, 1])
    report.append({"family": o["family"], "seed": o["seed"],
                   "pairs": p[:60].tolist(), "fc": d["pair_fc"][:60].tolist(),
                   "coll": d["coll_tcp"][:60].tolist(), "coll_gripper": d["coll_gripper"][:60].tolist(),
                   "coll_label": d["coll_label"][:60].tolist(),
                   "sdf_inside": int((d["sdf"] < 0).sum())})
print(json.dumps(report))
"#;

fn pose(m: &Value) -> dagdiff::geometry::Pose {
    let rows: Vec<Vec<f64>> = serde_json::from_value(m.clone()).unwrap();
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let rot = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    )
}

#[test]
fn datagen_writes_shards_numpy_reads_and_labels_hold_on_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    let ma = datagen(&a, 0);
    let mb = datagen(&b, 0);
    let mc = datagen(&c, 1);
    assert_eq!(ma["content_hash"], mb["content_hash"], "same seed, same data");
    assert_ne!(ma["content_hash"], mc["content_hash"], "another seed, other data");
    assert_eq!(ma["grippers"].as_array().unwrap().len(), 2);
    assert_eq!(ma["grippers"][0]["query_points"].as_array().unwrap().len(), 24);

    let output = Command::new(venv_python())
        .args(["-c", READ_BACK])
        .arg(&a)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: Vec<Value> = serde_json::from_slice(&output.stdout).unwrap();

    let cfg = Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dagdiff.yaml")).unwrap();
    let grippers = [
        Gripper::new(&cfg.arms[0].gripper),
        Gripper::new(&cfg.arms[1].gripper),
    ];
    let test = WrenchTest::DG16M;
    let (mut agree, mut total, mut passing) = (0, 0, 0);
    let (mut coll_agree, mut coll_total) = (0, 0);
    for shard in &report {
        let object =
            library::build(shard["family"].as_str().unwrap(), shard["seed"].as_u64().unwrap()).unwrap();
        let shape = MeshShape::new(&object.mesh).unwrap();
        let centre = surface_centroid(&object.mesh);
        assert!(
            shard["sdf_inside"].as_u64().unwrap() > 0,
            "no SDF sample inside {}",
            shard["family"]
        );
        for (pair, fc) in shard["pairs"]
            .as_array()
            .unwrap()
            .iter()
            .zip(shard["fc"].as_array().unwrap())
        {
            let tcps = [pose(&pair[0]), pose(&pair[1])];
            let label = fc.as_u64().unwrap() == 1;
            let jaws = [
                close_on_mesh(&grippers[0], &tcps[0], &shape),
                close_on_mesh(&grippers[1], &tcps[1], &shape),
            ];
            let holds = match &jaws {
                [Ok(x), Ok(y)] => {
                    test.evaluate(&pair_contacts(&x.contacts, &y.contacts), &centre)
                        .passed
                }
                _ => false,
            };
            agree += (holds == label) as usize;
            passing += label as usize;
            total += 1;
        }
        let labels = shard["coll_label"].as_array().unwrap();
        for ((tcp, k), label) in shard["coll"]
            .as_array()
            .unwrap()
            .iter()
            .zip(shard["coll_gripper"].as_array().unwrap())
            .zip(labels)
        {
            let g = &grippers[k.as_u64().unwrap() as usize];
            let tcp = pose(tcp);
            let hits = gripper_hits_mesh(g, &tcp, g.max_opening(), &shape, 0.0)
                || dagdiff::verify::lowest_point(g, &tcp) < 0.0;
            coll_agree += (hits == (label.as_u64().unwrap() == 1)) as usize;
            coll_total += 1;
        }
    }
    eprintln!("pair labels re-derived: {agree}/{total} agree ({passing} passing); collision {coll_agree}/{coll_total}");
    assert!(passing > 0 && passing < total, "labels must have both classes");
    // Poses went through float32: a pair on the edge of its friction cones may flip.
    assert!(agree as f64 >= 0.95 * total as f64, "{agree}/{total}");
    assert!(
        coll_agree as f64 >= 0.95 * coll_total as f64,
        "{coll_agree}/{coll_total}"
    );
}
