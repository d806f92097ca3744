//! A small safe wrapper over the AprilTag C library (Debian's libapriltag 3.3.0, through the
//! `apriltag-sys` bindings): tag families, the detector, and the library's own tag bitmaps.
//!
//! Why `apriltag-sys` 0.4 directly rather than the high-level `apriltag` crate (0.4): that crate
//! pins `apriltag-sys` 0.3 (bindings from AprilTag 3.2) and brings thiserror 1, `measurements`
//! and `noisy_float`, while the calibration needs little of it (corners and ids) and one thing
//! it does not wrap, the family's code table for rendering test tags. The 0.4 bindings were
//! generated from AprilTag 3.4.5, where `matd_t.data` is a pointer; in Debian's 3.3.0 it is a
//! flexible array member. So this wrapper touches only structs whose layout is the same in
//! both versions (detector, family, detection without `H`, image_u8, zarray; checked against
//! /usr/include/apriltag), never a `matd_t`, and the pose is ours (`pnp`).

use std::ptr::NonNull;

use apriltag_sys as sys;

use super::image::GrayImage;

/// A tag family the library knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FamilyKind {
    /// `tag36h11`: 36-bit codes, Hamming distance 11 (the default).
    Tag36h11,
    /// `tag25h9`: 25-bit codes, Hamming distance 9.
    Tag25h9,
    /// `tag16h5`: 16-bit codes, Hamming distance 5.
    Tag16h5,
    /// `tagStandard41h12`: 41-bit codes, Hamming distance 12.
    TagStandard41h12,
}

impl FamilyKind {
    /// The family by its library name (`tag36h11`, `tag25h9`, `tag16h5`, `tagStandard41h12`).
    pub fn from_name(name: &str) -> Option<FamilyKind> {
        match name {
            "tag36h11" => Some(FamilyKind::Tag36h11),
            "tag25h9" => Some(FamilyKind::Tag25h9),
            "tag16h5" => Some(FamilyKind::Tag16h5),
            "tagStandard41h12" => Some(FamilyKind::TagStandard41h12),
            _ => None,
        }
    }

    /// The names `from_name` accepts, for error messages.
    pub const NAMES: &'static str = "tag36h11, tag25h9, tag16h5, tagStandard41h12";
}

/// A family table owned by the library (created by `tagXXX_create`, freed on drop).
pub struct Family {
    kind: FamilyKind,
    raw: NonNull<sys::apriltag_family_t>,
}

// The family table is read-only once created.
unsafe impl Send for Family {}

impl Family {
    /// Creates the library's table for `kind`.
    pub fn new(kind: FamilyKind) -> Family {
        // SAFETY: the create functions allocate and fill a table; they only fail on OOM.
        let raw = unsafe {
            match kind {
                FamilyKind::Tag36h11 => sys::tag36h11_create(),
                FamilyKind::Tag25h9 => sys::tag25h9_create(),
                FamilyKind::Tag16h5 => sys::tag16h5_create(),
                FamilyKind::TagStandard41h12 => sys::tagStandard41h12_create(),
            }
        };
        Family {
            kind,
            raw: NonNull::new(raw).expect("AprilTag family allocation failed"),
        }
    }

    /// Number of code words (valid ids are `0..codes()`).
    pub fn codes(&self) -> u32 {
        // SAFETY: `raw` is a live table.
        unsafe { self.raw.as_ref().ncodes }
    }

    /// Cells across the black border square (8 for tag36h11): `size` is this many cells.
    pub fn width_at_border(&self) -> u32 {
        // SAFETY: as above.
        unsafe { self.raw.as_ref().width_at_border as u32 }
    }

    /// The tag's bitmap, built from the library's table (its code word for `id` and the
    /// positions `bit_x`, `bit_y` of each code bit): `total_width` cells across, row 0 at the
    /// top of the printed tag, with the black border ring and, outside it, a white ring (the
    /// layout `apriltag_to_image` draws; that function is not used because freeing its image
    /// needs Debian's separate libapriltag-utils). `None` for an id outside the family.
    pub fn bitmap(&self, id: u32) -> Option<TagBitmap> {
        if id >= self.codes() {
            return None;
        }
        // SAFETY: `raw` is a live table; `codes` has `ncodes` entries and `bit_x`/`bit_y` have
        // `nbits` entries (the library's table layout).
        let (code, nbits, bits, total, border, reversed) = unsafe {
            let f = self.raw.as_ref();
            let bits: Vec<(i64, i64)> = (0..f.nbits as usize)
                .map(|i| (*f.bit_x.add(i) as i32 as i64, *f.bit_y.add(i) as i32 as i64))
                .collect();
            (
                *f.codes.add(id as usize),
                f.nbits,
                bits,
                f.total_width as i64,
                f.width_at_border as i64,
                f.reversed_border,
            )
        };
        let mut white = vec![false; (total * total) as usize];
        // A one-cell white ring just outside the black border (inside it for reversed-border
        // families, whose border is white on black).
        let ring = border + if reversed { 0 } else { 2 };
        let ring_start = (total - ring) / 2;
        for i in 0..ring {
            for (r, c) in [
                (ring_start, ring_start + i),
                (ring_start + ring - 1, ring_start + i),
                (ring_start + i, ring_start),
                (ring_start + i, ring_start + ring - 1),
            ] {
                white[(r * total + c) as usize] = true;
            }
        }
        let border_start = (total - border) / 2;
        for (i, (x, y)) in bits.iter().enumerate() {
            if code & (1u64 << (nbits as usize - i - 1)) != 0 {
                white[((y + border_start) * total + x + border_start) as usize] = true;
            }
        }
        Some(TagBitmap {
            total_width: total as u32,
            width_at_border: border as u32,
            white,
        })
    }
}

impl Drop for Family {
    fn drop(&mut self) {
        // SAFETY: `raw` came from the matching create function and is freed once.
        unsafe {
            match self.kind {
                FamilyKind::Tag36h11 => sys::tag36h11_destroy(self.raw.as_ptr()),
                FamilyKind::Tag25h9 => sys::tag25h9_destroy(self.raw.as_ptr()),
                FamilyKind::Tag16h5 => sys::tag16h5_destroy(self.raw.as_ptr()),
                FamilyKind::TagStandard41h12 => sys::tagStandard41h12_destroy(self.raw.as_ptr()),
            }
        }
    }
}

/// A tag's cells: `white[row * total_width + col]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagBitmap {
    /// Cells across the whole bitmap (10 for tag36h11: the black square plus a white ring).
    pub total_width: u32,
    /// Cells across the black square (8 for tag36h11).
    pub width_at_border: u32,
    /// True where the cell is white.
    pub white: Vec<bool>,
}

/// The library puts the centre of pixel (0, 0) at (0.5, 0.5); ROS and OpenCV intrinsics put
/// it at (0, 0). Detections are shifted by this much so that they match `CameraInfo`'s K: left
/// alone, the half pixel shifts every tag in the image and turns the camera by about
/// `0.5 / fx` radians (0.045 degrees at fx = 640), measured on rendered tags.
const PIXEL_CENTRE_OFFSET: f64 = 0.5;

/// One tag the detector found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagDetection {
    /// The decoded id.
    pub id: u32,
    /// Bits corrected to decode it.
    pub hamming: u32,
    /// The library's decode confidence (mean contrast of the data bits).
    pub decision_margin: f32,
    /// Tag centre, pixels (ROS/OpenCV convention: pixel (0, 0)'s centre is at (0, 0)).
    pub center: [f64; 2],
    /// Corners of the black square, pixels, in the library's order (see `TAG_CORNERS`).
    pub corners: [[f64; 2]; 4],
}

/// The detector: one family, the library's quad detection with edge refinement.
pub struct Detector {
    raw: NonNull<sys::apriltag_detector_t>,
    // Kept alive as long as the detector holds a pointer to it.
    _family: Family,
}

// The detector is used from one thread at a time (`detect` takes `&mut self`).
unsafe impl Send for Detector {}

/// Detector settings that trade speed for accuracy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorParams {
    /// Quad detection on an image decimated by this factor (1 = full resolution: slower, the
    /// corners of small or oblique tags are found more often). Corners are refined on the
    /// full-resolution image either way.
    pub quad_decimate: f32,
    /// Gaussian blur before quad detection, pixels (0 = none).
    pub quad_sigma: f32,
    /// Worker threads inside the library.
    pub threads: u32,
    /// Bit errors the decoder may correct (2 is the library's recommendation for tag36h11).
    pub bits_corrected: u32,
}

impl Default for DetectorParams {
    fn default() -> Self {
        DetectorParams {
            quad_decimate: 1.0,
            quad_sigma: 0.0,
            threads: 1,
            bits_corrected: 2,
        }
    }
}

impl Detector {
    /// A detector for `family`.
    pub fn new(family: Family, settings: &DetectorParams) -> Detector {
        // SAFETY: create returns a fresh detector; the family outlives it (owned alongside).
        unsafe {
            let raw =
                NonNull::new(sys::apriltag_detector_create()).expect("AprilTag detector allocation failed");
            sys::apriltag_detector_add_family_bits(
                raw.as_ptr(),
                family.raw.as_ptr(),
                settings.bits_corrected as i32,
            );
            let td = &mut *raw.as_ptr();
            td.quad_decimate = settings.quad_decimate;
            td.quad_sigma = settings.quad_sigma;
            td.nthreads = settings.threads.max(1) as i32;
            td.refine_edges = true;
            Detector { raw, _family: family }
        }
    }

    /// Every tag of the family in `image`.
    pub fn detect(&mut self, image: &GrayImage) -> Vec<TagDetection> {
        if image.width == 0 || image.height == 0 {
            return Vec::new();
        }
        // SAFETY: the image header points at our pixels (stride = width; the detector only
        // reads them); the detections array is read as `apriltag_detection_t*` elements (its
        // documented content) and destroyed once.
        unsafe {
            let mut im = sys::image_u8_t {
                width: image.width as i32,
                height: image.height as i32,
                stride: image.width as i32,
                buf: image.pixels.as_ptr() as *mut u8,
            };
            let found = sys::apriltag_detector_detect(self.raw.as_ptr(), &mut im);
            let Some(found) = NonNull::new(found) else {
                return Vec::new();
            };
            let list = found.as_ref();
            let mut out = Vec::with_capacity(list.size.max(0) as usize);
            for i in 0..list.size.max(0) as usize {
                let det = *(list.data.add(i * list.el_sz) as *const *const sys::apriltag_detection_t);
                let d = &*det;
                let shift = |p: [f64; 2]| [p[0] - PIXEL_CENTRE_OFFSET, p[1] - PIXEL_CENTRE_OFFSET];
                out.push(TagDetection {
                    id: d.id as u32,
                    hamming: d.hamming as u32,
                    decision_margin: d.decision_margin,
                    center: shift(d.c),
                    corners: d.p.map(shift),
                });
            }
            sys::apriltag_detections_destroy(found.as_ptr());
            out
        }
    }
}

impl Drop for Detector {
    fn drop(&mut self) {
        // SAFETY: created by apriltag_detector_create, destroyed once, before the family.
        unsafe { sys::apriltag_detector_destroy(self.raw.as_ptr()) }
    }
}

/// Where each detection corner lies on the tag, in units of half the black square's edge, in
/// the tag frame (origin at the tag centre, x to the printed tag's right, y to its top, z out of
/// its face): the library reports the corners starting bottom-left and going counter-clockwise
/// as seen on the tag (bottom-right, top-right, top-left). Checked against rendered tags by
/// `tests::corner_order_matches_the_tag_frame`.
pub const TAG_CORNERS: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_library_table_has_the_tag36h11_shape() {
        let fam = Family::new(FamilyKind::Tag36h11);
        assert_eq!(fam.codes(), 587);
        assert_eq!(fam.width_at_border(), 8);
        let bm = fam.bitmap(0).unwrap();
        assert_eq!(bm.total_width, 10);
        // The outer ring is white, the next ring black.
        for i in 0..10 {
            assert!(bm.white[i] && bm.white[90 + i] && bm.white[i * 10] && bm.white[i * 10 + 9]);
        }
        for i in 1..9 {
            assert!(!bm.white[10 + i] && !bm.white[80 + i] && !bm.white[i * 10 + 1] && !bm.white[i * 10 + 8]);
        }
        assert_ne!(fam.bitmap(0), fam.bitmap(1));
        assert!(fam.bitmap(587).is_none());
    }

    #[test]
    fn a_flat_bitmap_upscaled_is_detected_with_its_id() {
        let fam = Family::new(FamilyKind::Tag36h11);
        let bm = fam.bitmap(7).unwrap();
        // 20 pixels per cell, the tag in a 300 x 300 grey image.
        let scale = 20usize;
        let (w, h) = (300usize, 300usize);
        let mut pixels = vec![128u8; w * h];
        for y in 0..200 {
            for x in 0..200 {
                let white = bm.white[(y / scale) * 10 + x / scale];
                pixels[(y + 50) * w + x + 50] = if white { 230 } else { 20 };
            }
        }
        let image = GrayImage::new(w as u32, h as u32, pixels);
        let mut det = Detector::new(Family::new(FamilyKind::Tag36h11), &DetectorParams::default());
        let found = det.detect(&image);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].id, 7);
        // Black square from pixel 70 to 230 (cells 1..9), whose edges lie at 69.5 and 229.5 in
        // ROS pixel coordinates: corner 0 bottom-left in the image (y down), then
        // counter-clockwise as seen on the page.
        let expected = [[69.5, 229.5], [229.5, 229.5], [229.5, 69.5], [69.5, 69.5]];
        for (c, e) in found[0].corners.iter().zip(expected) {
            assert!(
                (c[0] - e[0]).abs() < 0.3 && (c[1] - e[1]).abs() < 0.3,
                "{:?}",
                found[0].corners
            );
        }
    }
}
