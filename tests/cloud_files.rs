//! Reading clouds written by other people's code, and decoding PointCloud2 layouts that real
//! drivers publish.
//!
//! The file fixtures come from tests/fixtures/cloud_fixtures.py, run with the project venv's
//! Python (plyfile, pypcd4, numpy: independent writers, so a shared misreading of a format
//! cannot hide). Create the venv with `make venv`.

use std::path::{Path, PathBuf};
use std::process::Command;

use dagdiff::cloud::io::{read_cloud, write_ply};
use dagdiff::cloud::CloudError;
use dagdiff::ros::pointcloud2::{decode_points, encode_points, Header, PointCloud2, PointField, Time};
use nalgebra::{Point3, Vector3};
use serde_json::Value;

fn venv_python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make venv` to create the Python environment that writes the cloud fixtures",
        python.display()
    );
    python
}

fn fixture_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cloud_fixtures.py")
}

fn run_script(args: &[&str]) -> String {
    let output = Command::new(venv_python())
        .arg(fixture_script())
        .args(args)
        .output()
        .expect("start the fixture script");
    assert!(
        output.status.success(),
        "cloud_fixtures.py {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).expect("script output is text")
}

fn write_fixtures(dir: &Path) -> Value {
    run_script(&["write", dir.to_str().expect("temp dir path is text")]);
    let text = std::fs::read_to_string(dir.join("expected.json")).expect("expected.json written");
    serde_json::from_str(&text).expect("expected.json parses")
}

fn triples(value: &Value) -> Vec<[f64; 3]> {
    value
        .as_array()
        .expect("a list of triples")
        .iter()
        .map(|t| {
            let t = t.as_array().expect("a triple");
            [0, 1, 2].map(|i| t[i].as_f64().expect("a number"))
        })
        .collect()
}

fn assert_close(file: &str, what: &str, got: &[[f64; 3]], expected: &[[f64; 3]], tolerance: f64) {
    assert_eq!(got.len(), expected.len(), "{file}: number of {what}");
    for (i, (g, e)) in got.iter().zip(expected).enumerate() {
        for axis in 0..3 {
            assert!(
                (g[axis] - e[axis]).abs() <= tolerance,
                "{file}: {what} {i} is {g:?}, expected {e:?} (tolerance {tolerance})"
            );
        }
    }
}

#[test]
fn files_from_plyfile_pypcd4_and_numpy_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let expected = write_fixtures(dir.path());
    let cases = expected["cases"].as_array().expect("cases");
    assert!(
        cases.len() >= 12,
        "the fixture script wrote only {} cases",
        cases.len()
    );
    for case in cases {
        let file = case["file"].as_str().unwrap();
        let tolerance = case["tolerance"].as_f64().unwrap();
        let cloud = read_cloud(&dir.path().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let points: Vec<[f64; 3]> = cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
        assert_close(file, "points", &points, &triples(&case["points"]), tolerance);
        match (&cloud.normals, case["normals"].is_null()) {
            (None, true) => {}
            (Some(normals), false) => {
                let normals: Vec<[f64; 3]> = normals.iter().map(|n| [n.x, n.y, n.z]).collect();
                assert_close(file, "normals", &normals, &triples(&case["normals"]), tolerance);
            }
            (got, _) => panic!(
                "{file}: normals {:?}, expected {}",
                got.is_some(),
                case["normals"]
            ),
        }
    }
}

#[test]
fn unsupported_files_give_errors_that_say_why() {
    let dir = tempfile::tempdir().unwrap();
    let expected = write_fixtures(dir.path());
    let errors = expected["errors"].as_array().expect("errors");
    assert!(!errors.is_empty());
    for error in errors {
        let file = error["file"].as_str().unwrap();
        let path = dir.path().join(file);
        let message = match read_cloud(&path) {
            Ok(cloud) => panic!("{file}: read {} points, expected an error", cloud.points.len()),
            Err(e) => e.to_string(),
        };
        assert!(
            message.contains(file),
            "{file}: error does not name the file: {message}"
        );
        for needle in error["contains"].as_array().unwrap() {
            let needle = needle.as_str().unwrap();
            assert!(
                message.contains(needle),
                "{file}: error {message:?} does not mention {needle:?}"
            );
        }
    }
}

#[test]
fn our_ply_files_read_in_plyfile() {
    let dir = tempfile::tempdir().unwrap();
    let points: Vec<Point3<f64>> = (0..20)
        .map(|i| Point3::new(i as f64 * 0.013, -0.5 + i as f64 * 1e-7, (i as f64).sin()))
        .collect();
    let normals: Vec<Vector3<f64>> = (0..20)
        .map(|i| Vector3::new((i as f64).cos(), (i as f64).sin(), 0.0))
        .collect();
    for binary in [false, true] {
        let path = dir.path().join(format!("ours_{binary}.ply"));
        write_ply(&path, &points, Some(&normals), binary).unwrap();
        let read: Value = serde_json::from_str(&run_script(&["read-ply", path.to_str().unwrap()])).unwrap();
        let name = path.file_name().unwrap().to_str().unwrap();
        let expect_points: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let expect_normals: Vec<[f64; 3]> = normals.iter().map(|n| [n.x, n.y, n.z]).collect();
        assert_close(name, "points", &triples(&read["points"]), &expect_points, 0.0);
        assert_close(name, "normals", &triples(&read["normals"]), &expect_normals, 0.0);
    }
}

// ---------------------------------------------------------------------------------------------
// PointCloud2

/// Writes `value` as `datatype` at `offset` of `buffer`.
fn put(buffer: &mut [u8], offset: usize, datatype: u8, value: f64, big_endian: bool) {
    macro_rules! bytes {
        ($v:expr) => {
            if big_endian {
                $v.to_be_bytes().to_vec()
            } else {
                $v.to_le_bytes().to_vec()
            }
        };
    }
    let raw = match datatype {
        PointField::INT8 => bytes!(value as i8),
        PointField::UINT8 => bytes!(value as u8),
        PointField::INT16 => bytes!(value as i16),
        PointField::UINT16 => bytes!(value as u16),
        PointField::INT32 => bytes!(value as i32),
        PointField::UINT32 => bytes!(value as u32),
        PointField::FLOAT32 => bytes!(value as f32),
        PointField::FLOAT64 => bytes!(value),
        other => panic!("datatype {other}"),
    };
    buffer[offset..offset + raw.len()].copy_from_slice(&raw);
}

/// A cloud of `rows` (each a row of points, one value per field) in the given layout.
fn cloud(
    fields: &[PointField],
    point_step: u32,
    row_step: u32,
    big_endian: bool,
    rows: &[Vec<Vec<f64>>],
) -> PointCloud2 {
    let width = rows[0].len() as u32;
    let mut data = vec![0xAAu8; rows.len() * row_step as usize];
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row.len() as u32, width);
        for (c, values) in row.iter().enumerate() {
            let base = r * row_step as usize + c * point_step as usize;
            // Padding inside a point is whatever the driver left; zero it like realsense does.
            data[base..base + point_step as usize].fill(0);
            for (field, value) in fields.iter().zip(values) {
                put(
                    &mut data,
                    base + field.offset as usize,
                    field.datatype,
                    *value,
                    big_endian,
                );
            }
        }
    }
    PointCloud2 {
        header: Header {
            stamp: Time {
                sec: 1_700_000_000,
                nanosec: 5,
            },
            frame_id: "camera1_depth_optical_frame".into(),
        },
        height: rows.len() as u32,
        width,
        fields: fields.to_vec(),
        is_bigendian: big_endian,
        point_step,
        row_step,
        data,
        is_dense: false,
    }
}

fn xyz_f32() -> Vec<PointField> {
    vec![
        PointField::new("x", 0, PointField::FLOAT32),
        PointField::new("y", 4, PointField::FLOAT32),
        PointField::new("z", 8, PointField::FLOAT32),
    ]
}

fn as_points(values: &[[f64; 3]]) -> Vec<Point3<f64>> {
    values.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect()
}

#[test]
fn realsense_layout_with_rgb() {
    let mut fields = xyz_f32();
    fields.push(PointField::new("rgb", 16, PointField::FLOAT32));
    let xyz = [[0.25, -0.5, 1.5], [0.125, 0.375, 0.75], [-1.0, 2.0, 4.5]];
    // rgb bytes B, G, R, 0 reinterpreted as a float, as the driver packs it.
    let rgb = f32::from_le_bytes([10, 200, 30, 0]) as f64;
    let row: Vec<Vec<f64>> = xyz.iter().map(|p| vec![p[0], p[1], p[2], rgb]).collect();
    let mut msg = cloud(&fields, 20, 60, false, &[row]);
    msg.is_dense = true;
    assert_eq!(decode_points(&msg).unwrap(), as_points(&xyz));
}

#[test]
fn organised_cloud_drops_nan_and_zero_points_and_skips_row_padding() {
    // 4 x 3, realsense's colourless point_step 16, each row padded by 8 bytes.
    let nan = f64::NAN;
    let rows: Vec<Vec<Vec<f64>>> = vec![
        vec![
            vec![0.1, 0.2, 1.0],
            vec![0.0, 0.0, 0.0],
            vec![0.3, 0.2, 1.1],
            vec![nan, nan, nan],
        ],
        vec![
            vec![0.0, 0.0, 0.0],
            vec![-0.1, 0.25, 0.9],
            vec![0.0, 0.0, 2.0],
            vec![0.5, nan, 1.0],
        ],
        vec![
            vec![f64::INFINITY, 0.0, 1.0],
            vec![0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0],
            vec![0.7, -0.3, 1.3],
        ],
    ];
    let msg = cloud(&xyz_f32(), 16, 4 * 16 + 8, false, &rows);
    assert_eq!((msg.width, msg.height), (4, 3));
    let expected = [
        [0.1, 0.2, 1.0],
        [0.3, 0.2, 1.1],
        [-0.1, 0.25, 0.9],
        [0.0, 0.0, 2.0],
        [0.7, -0.3, 1.3],
    ];
    let got = decode_points(&msg).unwrap();
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(as_points(&expected)) {
        // Stored as float32.
        assert!((g - e).norm() < 1e-7, "{g} vs {e}");
    }
}

#[test]
fn big_endian_with_fields_out_of_order() {
    let fields = vec![
        PointField::new("intensity", 0, PointField::UINT16),
        PointField::new("z", 2, PointField::FLOAT32),
        PointField::new("x", 6, PointField::FLOAT32),
        PointField::new("y", 10, PointField::FLOAT32),
    ];
    let rows = vec![vec![vec![1000.0, 3.0, 1.0, 2.0], vec![7.0, -0.5, 0.25, 0.125]]];
    let msg = cloud(&fields, 14, 28, true, &rows);
    assert_eq!(
        decode_points(&msg).unwrap(),
        as_points(&[[1.0, 2.0, 3.0], [0.25, 0.125, -0.5]])
    );
    // Read as little endian the same bytes give other numbers: the flag is honoured.
    let mut wrong = msg.clone();
    wrong.is_bigendian = false;
    assert_ne!(decode_points(&wrong).unwrap(), decode_points(&msg).unwrap());
}

#[test]
fn float64_and_integer_coordinates() {
    let fields = vec![
        PointField::new("x", 0, PointField::FLOAT64),
        PointField::new("y", 8, PointField::FLOAT64),
        PointField::new("z", 16, PointField::FLOAT64),
        PointField::new("ring", 24, PointField::UINT16),
    ];
    let precise = [0.123456789012345, -9.87654321e-3, 1.0 + 1e-12];
    let rows = vec![vec![vec![precise[0], precise[1], precise[2], 3.0]]];
    let msg = cloud(&fields, 32, 32, false, &rows);
    assert_eq!(decode_points(&msg).unwrap(), as_points(&[precise]));

    // Depth images turned into clouds in millimetres come as integers.
    let fields = vec![
        PointField::new("x", 0, PointField::INT16),
        PointField::new("y", 2, PointField::INT8),
        PointField::new("z", 4, PointField::UINT32),
    ];
    let rows = vec![vec![vec![-1200.0, -7.0, 3000.0], vec![5.0, 100.0, 1.0]]];
    let msg = cloud(&fields, 8, 16, true, &rows);
    assert_eq!(
        decode_points(&msg).unwrap(),
        as_points(&[[-1200.0, -7.0, 3000.0], [5.0, 100.0, 1.0]])
    );
}

#[test]
fn encoded_cloud_is_realsense_colourless_layout() {
    let points = as_points(&[[0.5, 0.25, 1.0], [-0.75, 0.0, 2.0]]);
    let header = Header {
        stamp: Time { sec: 2, nanosec: 3 },
        frame_id: "world".into(),
    };
    let msg = encode_points(&points, header.clone());
    assert_eq!(msg.fields, xyz_f32());
    assert_eq!(
        (msg.height, msg.width, msg.point_step, msg.row_step),
        (1, 2, 16, 32)
    );
    assert!(msg.is_dense && !msg.is_bigendian);
    assert_eq!(msg.header, header);
    assert_eq!(&msg.data[16..20], &(-0.75f32).to_le_bytes());
    assert_eq!(decode_points(&msg).unwrap(), points);
}

#[test]
fn malformed_messages_are_rejected_with_the_reason() {
    let good = cloud(
        &xyz_f32(),
        16,
        32,
        false,
        &[vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]],
    );
    assert!(decode_points(&good).is_ok());

    let mut short = good.clone();
    short.data.truncate(31);
    let e = decode_points(&short).unwrap_err();
    assert!(
        matches!(
            e,
            CloudError::DataSize {
                actual: 31,
                expected: 32,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("camera1_depth_optical_frame"), "{e}");

    let mut no_z = good.clone();
    no_z.fields.retain(|f| f.name != "z");
    let e = decode_points(&no_z).unwrap_err();
    assert!(
        matches!(e, CloudError::MissingPointField { field: "z", .. }),
        "{e}"
    );

    let mut past = good.clone();
    past.fields
        .push(PointField::new("intensity", 14, PointField::FLOAT32));
    let e = decode_points(&past).unwrap_err();
    assert!(
        matches!(&e, CloudError::FieldPastPointStep { field, offset: 14, size: 4, point_step: 16, .. } if field == "intensity"),
        "{e}"
    );

    let mut counted = good.clone();
    counted.fields[2].count = 3;
    let e = decode_points(&counted).unwrap_err();
    assert!(
        matches!(&e, CloudError::FieldPastPointStep { field, size: 12, .. } if field == "z"),
        "{e}"
    );

    let mut narrow_rows = good.clone();
    narrow_rows.row_step = 16;
    narrow_rows.height = 2;
    let e = decode_points(&narrow_rows).unwrap_err();
    assert!(
        matches!(
            e,
            CloudError::RowStepTooSmall {
                row_step: 16,
                width: 2,
                point_step: 16,
                ..
            }
        ),
        "{e}"
    );
}
