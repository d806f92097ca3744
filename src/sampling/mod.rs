//! Candidate grasp pairs: the analytic (DG16M-style) sampler; the diffusion sampler joins it here.

pub mod analytic;
pub mod coverage;
pub mod diffusion;
