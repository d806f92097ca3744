//! Fixed-size numeric types as the cloud formats store them (PLY, PCD and PointCloud2 share the
//! same eight or ten), read from raw bytes in either byte order.

/// One stored number type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Scalar {
    /// Bytes one value takes.
    pub(crate) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// Reads one value from the start of `bytes`, which must hold at least `self.size()` bytes.
    pub(crate) fn read(self, bytes: &[u8], big_endian: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut raw = [0u8; $n];
                raw.copy_from_slice(&bytes[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(raw)
                } else {
                    <$t>::from_le_bytes(raw)
                }
            }};
        }
        match self {
            Scalar::I8 => get!(i8, 1) as f64,
            Scalar::U8 => get!(u8, 1) as f64,
            Scalar::I16 => get!(i16, 2) as f64,
            Scalar::U16 => get!(u16, 2) as f64,
            Scalar::I32 => get!(i32, 4) as f64,
            Scalar::U32 => get!(u32, 4) as f64,
            Scalar::I64 => get!(i64, 8) as f64,
            Scalar::U64 => get!(u64, 8) as f64,
            Scalar::F32 => get!(f32, 4) as f64,
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Scalar;

    #[test]
    fn reads_both_byte_orders() {
        assert_eq!(Scalar::I16.read(&(-3i16).to_be_bytes(), true), -3.0);
        assert_eq!(Scalar::U32.read(&70000u32.to_le_bytes(), false), 70000.0);
        assert_eq!(Scalar::F32.read(&1.5f32.to_be_bytes(), true), 1.5);
        assert_eq!(Scalar::F64.read(&(-2.25f64).to_le_bytes(), false), -2.25);
        assert_eq!(Scalar::I8.read(&[0xff], false), -1.0);
    }
}
