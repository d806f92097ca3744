// Replaced by the benchmark of this stage.
fn main() {}
