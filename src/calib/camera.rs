//! Camera intrinsics for the calibration: the pinhole matrix and lens distortion of the image
//! the tag is seen in, from a sensor_msgs/CameraInfo message or a YAML file in the ROS
//! camera_info format (what `camera_calibration` writes and `camera_info_manager` reads).
//!
//! Pixel coordinates follow ROS/OpenCV: the centre of the top-left pixel is (0, 0). Distortion
//! models: `plumb_bob` (k1, k2, p1, p2, k3) and `rational_polynomial` (k1, k2, p1, p2, k3, k4,
//! k5, k6), the two realsense2_camera and camera_calibration publish; anything else is refused
//! rather than ignored, since ignoring distortion would bias the pose silently.

use std::path::Path;

use nalgebra::{Point2, Vector2, Vector3};
use serde::Deserialize;

use crate::ros::msgs::CameraInfo;
use crate::yaml::load_yaml;
use crate::yaml::ConfigError;

/// Why intrinsics could not be made.
#[derive(Debug, thiserror::Error)]
pub enum IntrinsicsError {
    /// The camera_info file did not read or parse (it names the file and the field).
    #[error(transparent)]
    File(#[from] ConfigError),
    /// A value is unusable (`origin` is the file or the bag topic).
    #[error("{origin}: `{field}`: expected {expected}, got {got}")]
    Invalid {
        /// The camera_info file, or the bag topic of the CameraInfo message.
        origin: String,
        /// The camera_info field, as the file names it (e.g. `camera_matrix (K)`).
        field: &'static str,
        /// What the field must hold.
        expected: String,
        /// What it held.
        got: String,
    },
}

/// Lens distortion of the image.
#[derive(Debug, Clone, PartialEq)]
pub enum Distortion {
    /// A rectified or distortion-free image.
    None,
    /// Brown-Conrady: k1, k2, p1, p2, k3.
    PlumbBob([f64; 5]),
    /// OpenCV's rational model: k1, k2, p1, p2, k3, k4, k5, k6.
    RationalPolynomial([f64; 8]),
}

/// A camera's pinhole intrinsics and distortion.
#[derive(Debug, Clone, PartialEq)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels (K[0]).
    pub fx: f64,
    /// Focal length along y, pixels (K[4]).
    pub fy: f64,
    /// Principal point x, pixels (K[2]; the top-left pixel's centre is 0).
    pub cx: f64,
    /// Principal point y, pixels (K[5]; the top-left pixel's centre is 0).
    pub cy: f64,
    /// The lens distortion, applied to normalised coordinates.
    pub distortion: Distortion,
}

impl Intrinsics {
    /// Distortion-free intrinsics.
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Intrinsics {
        Intrinsics {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion: Distortion::None,
        }
    }

    /// Applies the distortion to a normalised image point (x/z, y/z).
    fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (k, radial_den) = match &self.distortion {
            Distortion::None => return p,
            Distortion::PlumbBob(d) => ([d[0], d[1], d[2], d[3], d[4]], [0.0; 3]),
            Distortion::RationalPolynomial(d) => ([d[0], d[1], d[2], d[3], d[4]], [d[5], d[6], d[7]]),
        };
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        let radial = (1.0 + k[0] * r2 + k[1] * r4 + k[4] * r6)
            / (1.0 + radial_den[0] * r2 + radial_den[1] * r4 + radial_den[2] * r6);
        let (p1, p2) = (k[2], k[3]);
        Vector2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Inverts `distort` by fixed-point iteration (OpenCV's method; converges for the mild
    /// distortion of the D455's lenses well inside the image).
    fn undistort(&self, d: Vector2<f64>) -> Vector2<f64> {
        if self.distortion == Distortion::None {
            return d;
        }
        let mut p = d;
        for _ in 0..50 {
            let err = self.distort(p) - d;
            p -= err;
            if err.norm() < 1e-12 {
                break;
            }
        }
        p
    }

    /// The pixel a camera-frame point projects to (`None` behind the camera).
    pub fn project(&self, p: &Vector3<f64>) -> Option<Point2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        let d = self.distort(Vector2::new(p.x / p.z, p.y / p.z));
        Some(Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy))
    }

    /// The normalised, undistorted image point of a pixel.
    pub fn normalise(&self, px: &Point2<f64>) -> Vector2<f64> {
        self.undistort(Vector2::new(
            (px.x - self.cx) / self.fx,
            (px.y - self.cy) / self.fy,
        ))
    }

    /// Intrinsics from a camera_info YAML file.
    pub fn load_yaml(file: &Path) -> Result<(Intrinsics, Option<String>), IntrinsicsError> {
        let raw: CameraInfoFile = load_yaml(file)?;
        let origin = file.display().to_string();
        let check = |field: &'static str, m: &Matrix, rows: usize, cols: usize| {
            if m.rows != rows || m.cols != cols || m.data.len() != rows * cols {
                return Err(IntrinsicsError::Invalid {
                    origin: origin.clone(),
                    field,
                    expected: format!("rows {rows}, cols {cols} and {} values", rows * cols),
                    got: format!("rows {}, cols {}, {} values", m.rows, m.cols, m.data.len()),
                });
            }
            Ok(())
        };
        check("camera_matrix", &raw.camera_matrix, 3, 3)?;
        let d = raw.distortion_coefficients.map(|m| m.data).unwrap_or_default();
        let k: [f64; 9] = raw.camera_matrix.data.try_into().expect("checked above");
        let intrinsics = Self::from_parts(
            &origin,
            raw.image_width,
            raw.image_height,
            &k,
            raw.distortion_model.as_deref().unwrap_or(""),
            &d,
        )?;
        Ok((intrinsics, raw.camera_name))
    }

    /// Intrinsics from a CameraInfo message (`origin` names the bag and topic in errors).
    pub fn from_camera_info(msg: &CameraInfo, origin: &str) -> Result<Intrinsics, IntrinsicsError> {
        Self::from_parts(
            origin,
            msg.width,
            msg.height,
            &msg.k,
            &msg.distortion_model,
            &msg.d,
        )
    }

    fn from_parts(
        origin: &str,
        width: u32,
        height: u32,
        k: &[f64; 9],
        model: &str,
        d: &[f64],
    ) -> Result<Intrinsics, IntrinsicsError> {
        let invalid = |field, expected: &str, got: String| IntrinsicsError::Invalid {
            origin: origin.into(),
            field,
            expected: expected.into(),
            got,
        };
        if width == 0 || height == 0 {
            return Err(invalid(
                "image_width/image_height",
                "a non-empty image size",
                format!("{width} x {height}"),
            ));
        }
        let good = k.iter().all(|v| v.is_finite()) && k[0] > 0.0 && k[4] > 0.0 && k[8] == 1.0;
        if !good || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 {
            return Err(invalid(
                "camera_matrix (K)",
                "[fx, s, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0 (an all-zero K means the camera is uncalibrated)",
                format!("{k:?}"),
            ));
        }
        if k[1].abs() > 1e-9 * k[0] {
            return Err(invalid("camera_matrix (K)", "zero skew", format!("{}", k[1])));
        }
        let all_zero = d.iter().all(|&v| v == 0.0);
        let distortion = match model {
            _ if all_zero => Distortion::None,
            "plumb_bob" if d.len() == 5 => Distortion::PlumbBob(d.try_into().expect("5 values")),
            "rational_polynomial" if d.len() == 8 => Distortion::RationalPolynomial(d.try_into().expect("8")),
            "plumb_bob" | "rational_polynomial" => {
                return Err(invalid(
                    "distortion_coefficients (D)",
                    "5 values for plumb_bob, 8 for rational_polynomial",
                    format!("{} values", d.len()),
                ))
            }
            other => {
                return Err(invalid(
                    "distortion_model",
                    "plumb_bob or rational_polynomial (or all-zero coefficients)",
                    format!("{other:?}"),
                ))
            }
        };
        if d.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                "distortion_coefficients (D)",
                "finite values",
                format!("{d:?}"),
            ));
        }
        Ok(Intrinsics {
            width,
            height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            distortion,
        })
    }

    /// The camera_info YAML text of these intrinsics (what `load_yaml` reads).
    pub fn to_yaml(&self, camera_name: &str) -> String {
        let (model, d): (&str, Vec<f64>) = match &self.distortion {
            Distortion::None => ("plumb_bob", vec![0.0; 5]),
            Distortion::PlumbBob(d) => ("plumb_bob", d.to_vec()),
            Distortion::RationalPolynomial(d) => ("rational_polynomial", d.to_vec()),
        };
        let list = |v: &[f64]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", ");
        let k = [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0];
        let p = [
            self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ];
        format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {camera_name}\n\
             camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
             distortion_model: {model}\n\
             distortion_coefficients:\n  rows: 1\n  cols: {}\n  data: [{}]\n\
             rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
             projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            self.width,
            self.height,
            list(&k),
            d.len(),
            list(&d),
            list(&p)
        )
    }

    /// The CameraInfo message of these intrinsics (the tests' round trip).
    #[cfg(test)]
    fn to_camera_info(&self) -> CameraInfo {
        let (model, d) = match &self.distortion {
            Distortion::None => ("plumb_bob", vec![0.0; 5]),
            Distortion::PlumbBob(d) => ("plumb_bob", d.to_vec()),
            Distortion::RationalPolynomial(d) => ("rational_polynomial", d.to_vec()),
        };
        CameraInfo {
            width: self.width,
            height: self.height,
            distortion_model: model.into(),
            d,
            k: [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            ..CameraInfo::default()
        }
    }
}

/// The camera_info YAML layout (camera_calibration_parsers).
#[derive(Debug, Deserialize)]
struct CameraInfoFile {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    camera_name: Option<String>,
    camera_matrix: Matrix,
    #[serde(default)]
    distortion_model: Option<String>,
    #[serde(default)]
    distortion_coefficients: Option<Matrix>,
    #[serde(default)]
    #[allow(dead_code)]
    rectification_matrix: Option<Matrix>,
    #[serde(default)]
    #[allow(dead_code)]
    projection_matrix: Option<Matrix>,
}

#[derive(Debug, Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_inverts_and_yaml_round_trips() {
        let k = Intrinsics {
            distortion: Distortion::PlumbBob([-0.055, 0.065, 0.0003, -0.0006, -0.02]),
            ..Intrinsics::pinhole(1280, 720, 640.0, 641.0, 639.5, 359.5)
        };
        for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-0.6, 0.35)] {
            let p = Vector2::new(x, y);
            assert!((k.undistort(k.distort(p)) - p).norm() < 1e-10);
        }
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("cam.yaml");
        std::fs::write(&file, k.to_yaml("camera1")).unwrap();
        let (back, name) = Intrinsics::load_yaml(&file).unwrap();
        assert_eq!(back, k);
        assert_eq!(name.as_deref(), Some("camera1"));
    }

    #[test]
    fn missing_and_bad_fields_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("cam.yaml");
        std::fs::write(&file, "image_width: 640\nimage_height: 480\n").unwrap();
        let err = Intrinsics::load_yaml(&file).unwrap_err().to_string();
        assert!(err.contains("cam.yaml") && err.contains("camera_matrix"), "{err}");
        let k = Intrinsics::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
        let text = k
            .to_yaml("c")
            .replace("distortion_model: plumb_bob", "distortion_model: equidistant");
        let text = text.replace("data: [0, 0, 0, 0, 0]", "data: [0.1, 0, 0, 0, 0]");
        std::fs::write(&file, text).unwrap();
        let err = Intrinsics::load_yaml(&file).unwrap_err().to_string();
        assert!(
            err.contains("distortion_model") && err.contains("equidistant"),
            "{err}"
        );
        let mut info = k.to_camera_info();
        info.k = [0.0; 9];
        let err = Intrinsics::from_camera_info(&info, "bag.mcap /cam/info")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("bag.mcap /cam/info") && err.contains("uncalibrated"),
            "{err}"
        );
    }
}
