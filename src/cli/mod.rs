//! The bodies of the subcommands that the binary runs itself, one module each; the others
//! (node, replay, echo, eval, check-config) are the library's.

pub(crate) mod calibrate;
pub(crate) mod capture;
pub(crate) mod datagen;
pub(crate) mod fuse;
pub(crate) mod objects;
pub(crate) mod plan;
