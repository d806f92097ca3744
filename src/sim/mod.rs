//! Simulated sensing: two D455 depth captures of a mesh on the table, with the camera's noise,
//! depth edges and dropouts, as the evaluation, the tests and the capture bags use them in place
//! of real cameras.

pub mod capture;
