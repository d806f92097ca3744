//! Fuzz target: see `dagdiff_fuzz`.
fn main() {
    loop {
        honggfuzz::fuzz!(|data: &[u8]| {
            dagdiff_fuzz::cloud_file("input.pcd", data);
        });
    }
}
