//! Fuzz target: see `dagdiff_fuzz`.
fn main() {
    loop {
        honggfuzz::fuzz!(|data: &[u8]| {
            dagdiff_fuzz::pointcloud2(data);
        });
    }
}
