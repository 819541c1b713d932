//! Which vlamotor this is: the version, and the build (the commit it was built from).
//! Records carry both, so a folder that mixes builds is noticed.

/// This vlamotor's version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The build: the commit it was built from (`-dirty` when the tree differed from it), or
/// `unknown` outside a git checkout (stamped by `build.rs`).
pub const BUILD_ID: &str = env!("VLAMOTOR_BUILD_ID");
