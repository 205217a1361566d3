//! `pendubot bag record | info | play` (rosbag2 MCAP) — and plots of recorded bags.

use anyhow::{bail, Result};
use std::path::Path;

/// Figures of a bag (its plant/true_state, supervisor/status topics).
pub fn plot_bag(dir: &Path, _out: Option<&Path>) -> Result<bool> {
    bail!(
        "{}: plotting bags needs the bag reader (pendubot-bag), not in this build yet",
        dir.display()
    )
}
