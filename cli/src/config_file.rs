//! Configuration files (shared with the nodes, which load the same scenarios and designs).
pub use pendubot_nodes::files::*;
