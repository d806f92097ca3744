//! Synthetic camera images of an AprilTag lying on a textured plane, for testing the
//! calibration against a known camera pose.
//!
//! The tag's cells come from the library's own family table (`Family::bitmap`), never from a
//! copied table, so a rendered tag is exactly what the detector decodes. Each pixel is the
//! average of `supersample` x `supersample` rays through the pinhole (and lens distortion)
//! model, intersected with the tag plane: that gives the partial-coverage grey levels a real
//! sensor integrates at edges, which the detector's sub-pixel edge refinement relies on. Then
//! occluders are painted, the image is blurred (optics and demosaicing) and Gaussian noise is
//! added (sensor), all from one seeded ChaCha8 stream.

use nalgebra::{Point2, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::apriltag::TagBitmap;
use super::camera::Intrinsics;
use super::image::GrayImage;
use crate::geometry::Pose;

/// Something in front of the tag: a filled convex polygon in image pixels (ROS/OpenCV
/// coordinates, vertices in order).
#[derive(Debug, Clone, PartialEq)]
pub struct Occluder {
    /// The polygon's vertices, pixels, in order around it.
    pub polygon: Vec<Point2<f64>>,
    /// Its grey level, 0-255.
    pub value: f64,
}

/// How the image is made.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderParams {
    /// Grey level of the tag's black cells. Default 30.
    pub black: f64,
    /// Grey level of the tag's white cells. Default 220.
    pub white: f64,
    /// Mean grey level of the plane around the tag (a wood-like texture varies it by +-20).
    /// Default 140.
    pub plane: f64,
    /// Grey level where a ray misses the plane. Default 60.
    pub sky: f64,
    /// Rays per pixel along each axis. Default 4.
    pub supersample: u32,
    /// Gaussian blur sigma, pixels (0: none). Default 0.7.
    pub blur_sigma: f64,
    /// Gaussian noise sigma, grey levels. Default 2.
    pub noise_sigma: f64,
    /// Noise seed.
    pub seed: u64,
    /// Painted over the rendered scene before blur and noise.
    pub occluders: Vec<Occluder>,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            black: 30.0,
            white: 220.0,
            plane: 140.0,
            sky: 60.0,
            supersample: 4,
            blur_sigma: 0.7,
            noise_sigma: 2.0,
            seed: 0,
            occluders: Vec::new(),
        }
    }
}

/// A tag on the plane z = 0 of its own frame (origin at the tag centre, x to its right, y to
/// its top, z out of its face), `size` the black square's edge in metres.
pub struct TagScene<'a> {
    /// The tag's cells, from the family's code table.
    pub bitmap: &'a TagBitmap,
    /// Edge of the black square, m.
    pub size: f64,
}

impl TagScene<'_> {
    /// Grey level at a point (x, y) of the tag plane.
    fn shade(&self, x: f64, y: f64, settings: &RenderParams) -> f64 {
        let cell = self.size / self.bitmap.width_at_border as f64;
        let n = self.bitmap.total_width as i64;
        let half = 0.5 * cell * n as f64;
        let col = ((x + half) / cell).floor() as i64;
        let row = ((half - y) / cell).floor() as i64;
        if (0..n).contains(&col) && (0..n).contains(&row) {
            if self.bitmap.white[(row * n + col) as usize] {
                settings.white
            } else {
                settings.black
            }
        } else {
            // A smooth texture so that the plane is not a uniform field.
            settings.plane + 12.0 * (x * 23.0).sin() * (y * 17.0).cos() + 8.0 * (x * 61.0 + y * 43.0).sin()
        }
    }

    /// The rendered image of the scene seen by a camera with `intrinsics` at `camera_from_tag`
    /// (the tag's pose in the camera's optical frame).
    pub fn render(
        &self,
        intrinsics: &Intrinsics,
        camera_from_tag: &Pose,
        settings: &RenderParams,
    ) -> GrayImage {
        let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
        let tag_from_camera = camera_from_tag.inverse();
        let origin = tag_from_camera.translation.vector;
        let rot = tag_from_camera.rotation;
        // Supersample only where the tag is: its projected bounding box (plus a margin).
        let half = 0.5 * self.size * self.bitmap.total_width as f64 / self.bitmap.width_at_border as f64;
        let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for (x, y) in [(-half, -half), (half, -half), (half, half), (-half, half)] {
            if let Some(p) = intrinsics.project(&(camera_from_tag * nalgebra::Point3::new(x, y, 0.0)).coords)
            {
                bbox = [
                    bbox[0].min(p.x),
                    bbox[1].min(p.y),
                    bbox[2].max(p.x),
                    bbox[3].max(p.y),
                ];
            }
        }
        let sample = |u: f64, v: f64| -> f64 {
            let n = intrinsics.normalise(&Point2::new(u, v));
            let ray = rot * Vector3::new(n.x, n.y, 1.0);
            if ray.z.abs() < 1e-12 {
                return settings.sky;
            }
            let s = -origin.z / ray.z;
            if s <= 0.0 {
                return settings.sky;
            }
            let p = origin + ray * s;
            self.shade(p.x, p.y, settings)
        };
        let ss = settings.supersample.max(1);
        let mut img = vec![0f64; w * h];
        for v in 0..h {
            for u in 0..w {
                let (uf, vf) = (u as f64, v as f64);
                let inside =
                    uf >= bbox[0] - 2.0 && uf <= bbox[2] + 2.0 && vf >= bbox[1] - 2.0 && vf <= bbox[3] + 2.0;
                img[v * w + u] = if inside && ss > 1 {
                    let mut sum = 0.0;
                    for j in 0..ss {
                        for i in 0..ss {
                            let du = (i as f64 + 0.5) / ss as f64 - 0.5;
                            let dv = (j as f64 + 0.5) / ss as f64 - 0.5;
                            sum += sample(uf + du, vf + dv);
                        }
                    }
                    sum / (ss * ss) as f64
                } else {
                    sample(uf, vf)
                };
            }
        }
        for occ in &settings.occluders {
            paint_polygon(&mut img, w, h, occ);
        }
        if settings.blur_sigma > 0.0 {
            img = gaussian_blur(&img, w, h, settings.blur_sigma);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
        let pixels = img
            .iter()
            .map(|&g| {
                let n: f64 = StandardNormal.sample(&mut rng);
                (g + settings.noise_sigma * n).round().clamp(0.0, 255.0) as u8
            })
            .collect();
        GrayImage::new(w as u32, h as u32, pixels)
    }

    /// Where the black square's corners `TAG_CORNERS` project (for placing occluders and
    /// checking detections).
    #[cfg(test)]
    fn corner_pixels(&self, intrinsics: &Intrinsics, camera_from_tag: &Pose) -> Vec<Option<Point2<f64>>> {
        super::apriltag::TAG_CORNERS
            .iter()
            .map(|c| {
                let p = camera_from_tag
                    * nalgebra::Point3::new(0.5 * self.size * c[0], 0.5 * self.size * c[1], 0.0);
                intrinsics.project(&p.coords)
            })
            .collect()
    }
}

/// Fills a convex polygon (pixel centres inside it).
fn paint_polygon(img: &mut [f64], w: usize, h: usize, occ: &Occluder) {
    let poly = &occ.polygon;
    if poly.len() < 3 {
        return;
    }
    let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
    for p in poly {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    // Orientation of the polygon, so that "inside" is the same side of every edge.
    let area: f64 = (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            a.x * b.y - b.x * a.y
        })
        .sum();
    let sign = area.signum();
    let v0 = lo.y.floor().max(0.0) as usize;
    let v1 = (hi.y.ceil().max(0.0) as usize).min(h.saturating_sub(1));
    let u0 = lo.x.floor().max(0.0) as usize;
    let u1 = (hi.x.ceil().max(0.0) as usize).min(w.saturating_sub(1));
    for v in v0..=v1 {
        for u in u0..=u1 {
            let p = Point2::new(u as f64, v as f64);
            let inside = (0..poly.len()).all(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                let e = b - a;
                let q = p - a;
                sign * (e.x * q.y - e.y * q.x) >= 0.0
            });
            if inside {
                img[v * w + u] = occ.value;
            }
        }
    }
}

/// Separable Gaussian blur (kernel to 3 sigma, edges clamped).
fn gaussian_blur(img: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / total).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (k, weight) in kernel.iter().enumerate() {
                    let d = k as i64 - r;
                    let (xx, yy) = if horizontal {
                        ((x as i64 + d).clamp(0, w as i64 - 1) as usize, y)
                    } else {
                        (x, (y as i64 + d).clamp(0, h as i64 - 1) as usize)
                    };
                    acc += weight * src[yy * w + xx];
                }
                out[y * w + x] = acc;
            }
        }
        out
    };
    pass(&pass(img, true), false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::apriltag::{Family, FamilyKind};

    #[test]
    fn a_frontal_tag_fills_the_expected_pixels() {
        let bm = Family::new(FamilyKind::Tag36h11).bitmap(0).unwrap();
        let scene = TagScene {
            bitmap: &bm,
            size: 0.16,
        };
        let k = Intrinsics::pinhole(200, 200, 500.0, 500.0, 99.5, 99.5);
        // Camera 1 m in front of the tag, looking at its face: camera x = tag x, camera y =
        // -tag y (image down is the tag's bottom), camera z = -tag z.
        let pose = Pose::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, 1.0),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let settings = RenderParams {
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            ..RenderParams::default()
        };
        let img = scene.render(&k, &pose, &settings);
        // The black square spans 80 px (0.16 m at 500 px/m); its ring of black cells is 10 px.
        let at = |u: usize, v: usize| img.pixels[v * 200 + u];
        assert_eq!(at(99 - 35, 99), 30, "left black border");
        assert_eq!(at(99 - 45, 99), 220, "outer white ring");
        let corners = scene.corner_pixels(&k, &pose);
        let c0 = corners[0].unwrap();
        assert!(
            (c0.x - 59.5).abs() < 1e-9 && (c0.y - 139.5).abs() < 1e-9,
            "{c0:?}"
        );
    }
}
