//! Writing numpy `.npz` archives: a zip of `.npy` arrays, which `numpy.load` reads directly.
//!
//! Only what the training data needs: little-endian float32 and uint8 arrays in C order.

use std::io::{Seek, Write};

use zip::write::SimpleFileOptions;

/// One array to store: its name in the archive, shape and data.
pub enum NpyArray<'a> {
    F32 { shape: Vec<usize>, data: &'a [f32] },
    U8 { shape: Vec<usize>, data: &'a [u8] },
}

impl NpyArray<'_> {
    fn descr(&self) -> &'static str {
        match self {
            NpyArray::F32 { .. } => "<f4",
            NpyArray::U8 { .. } => "|u1",
        }
    }

    fn shape(&self) -> &[usize] {
        match self {
            NpyArray::F32 { shape, .. } | NpyArray::U8 { shape, .. } => shape,
        }
    }

    fn len(&self) -> usize {
        match self {
            NpyArray::F32 { data, .. } => data.len(),
            NpyArray::U8 { data, .. } => data.len(),
        }
    }
}

/// The bytes of a version 1.0 `.npy` file holding `array`.
///
/// Panics if the data length does not match the shape: that is a bug in the caller, not bad
/// input.
pub fn npy_bytes(array: &NpyArray) -> Vec<u8> {
    let shape = array.shape();
    assert_eq!(
        shape.iter().product::<usize>(),
        array.len(),
        "npy shape and data disagree"
    );
    let dims = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {dims}, }}",
        array.descr()
    );
    // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64
    // (numpy aligns the data so it can be memory-mapped), ending in a newline.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + array.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    match array {
        NpyArray::F32 { data, .. } => {
            for v in data.iter() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        NpyArray::U8 { data, .. } => out.extend_from_slice(data),
    }
    out
}

/// Writes `arrays` (name, array) as a deflate-compressed `.npz` archive to `sink`.
pub fn write_npz<W: Write + Seek>(sink: W, arrays: &[(&str, NpyArray)]) -> zip::result::ZipResult<()> {
    let mut zip = zip::ZipWriter::new(sink);
    // A fixed timestamp keeps archives of the same data byte-identical, so content hashes
    // mean something.
    let options = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default());
    for (name, array) in arrays {
        zip.start_file(format!("{name}.npy"), options)?;
        zip.write_all(&npy_bytes(array))?;
    }
    zip.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_describes_the_array() {
        let data = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = npy_bytes(&NpyArray::F32 {
            shape: vec![2, 3],
            data: &data,
        });
        let header_len = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        let header = std::str::from_utf8(&b[10..10 + header_len]).unwrap();
        assert!(
            header.contains("'shape': (2, 3)") && header.contains("'<f4'"),
            "{header}"
        );
        assert_eq!(b.len(), 10 + header_len + 24);
        let one = npy_bytes(&NpyArray::U8 {
            shape: vec![3],
            data: &[1, 2, 3],
        });
        assert!(std::str::from_utf8(&one[10..]).unwrap().contains("(3,)"));
    }
}
