//! Real time: the supervisor's process watches the plant's `/diagnostics` for a command loss the
//! loop itself cannot see (issue 10). When only the torque commands are lost (the estimates
//! still arrive, so rule 12 never fires), the driver applies the last command's horizon, then
//! the safe torque, and its status goes ERROR with `commands stale since tick K`; this thread
//! (off the loop: decoding a status allocates) reports it in the supervisor's log, once per
//! stretch, and when commands reach the plant again.

use crate::dds;
use pendubot_msgs::diagnostic_msgs::DiagnosticArray;
use ros2_client::Subscription;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tracing::{info, warn};

/// Stretches of stale commands the plant reported while this process ran (the supervisor's exit
/// line says it).
pub static REPORTED: AtomicU64 = AtomicU64::new(0);

const STALE: &str = "commands stale since tick ";

/// The tick a plant status says its commands are stale since (None: they are not).
pub fn stale_since(message: &str) -> Option<u64> {
    let rest = message.strip_prefix(STALE)?;
    rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
}

/// Starts the watcher thread on `sub` (the plant's statuses among every /diagnostics).
pub fn spawn(sub: Subscription<DiagnosticArray>, plant_status: String) {
    let run = move || {
        let mut open: Option<u64> = None;
        loop {
            std::thread::sleep(Duration::from_millis(100));
            while let Some(a) = dds::take(&sub, "/diagnostics") {
                for s in a.status.iter().filter(|s| s.name == plant_status) {
                    match (stale_since(&s.message), open) {
                        (Some(k), o) if o != Some(k) => {
                            open = Some(k);
                            REPORTED.fetch_add(1, Ordering::Relaxed);
                            let why = s.message.split(';').next().unwrap_or_default();
                            warn!(
                                "supervisor: the plant reports {why}, while this node still receives estimates: torque commands are lost between the controllers and the plant (the driver applies its fallback: horizon, then the safe torque)"
                            );
                        }
                        (None, Some(k)) => {
                            open = None;
                            info!("supervisor: the plant receives torque commands again (stale since tick {k} before)");
                        }
                        _ => {}
                    }
                }
            }
        }
    };
    if let Err(e) = std::thread::Builder::new()
        .name("command-watch".into())
        .spawn(run)
    {
        warn!("supervisor: cannot watch the plant's /diagnostics: {e}");
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_plant_message_of_stale_commands_gives_its_tick() {
        assert_eq!(
            super::stale_since("commands stale since tick 9135: no torque command for 400 ms (safe torque held); loop latency ..."),
            Some(9135)
        );
        assert_eq!(super::stale_since("loop latency (joint_states -> torque_command) ..."), None);
        assert_eq!(super::stale_since(""), None);
    }
}
