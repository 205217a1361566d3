//! Why the driver held the safe torque: stretches of real-time ticks without a fresh torque
//! command (a stopped, paused or dead upstream node), and which nodes sent commands. Pure (the
//! tick index is the time base) so the plant can report it at exit and on `/diagnostics`.

/// A stretch of consecutive ticks at which the watchdog applied the safe torque.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    /// First tick with the safe torque.
    pub from_tick: u64,
    /// Ticks with the safe torque so far (the gap's length).
    pub ticks: u64,
    /// The newest accepted command's sample when the gap began.
    pub newest_before: Option<u64>,
}

impl Gap {
    /// The gap's length in milliseconds at sample period `ts` seconds.
    pub fn ms(&self, ts: f64) -> f64 {
        self.ticks as f64 * ts * 1e3
    }
}

/// A gap at least this long [s] is reported on its own line and counted as a long gap.
pub const LONG_GAP_S: f64 = 0.1;

/// Commands received from one source node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceCount {
    pub source: String,
    pub commands: u64,
    pub last_sample: u64,
}

/// Command gaps and command sources of one run.
#[derive(Debug, Clone, Default)]
pub struct CommandGaps {
    open: Option<Gap>,
    pub longest: Option<Gap>,
    /// Gaps of at least [`LONG_GAP_S`].
    pub long_gaps: u64,
    pub sources: Vec<SourceCount>,
}

impl CommandGaps {
    /// Tick `k`: `stale` when the watchdog applied the safe torque, `newest` the newest accepted
    /// command's sample. Returns the gap that ended at this tick (commands resumed).
    pub fn tick(&mut self, k: u64, stale: bool, newest: Option<u64>) -> Option<Gap> {
        match (stale, self.open.as_mut()) {
            (true, Some(g)) => {
                g.ticks += 1;
                None
            }
            (true, None) => {
                self.open = Some(Gap {
                    from_tick: k,
                    ticks: 1,
                    newest_before: newest,
                });
                None
            }
            (false, Some(_)) => self.open.take(),
            (false, None) => None,
        }
    }

    /// Records a gap that ended (call with what [`Self::tick`] returned) at period `ts`.
    pub fn closed(&mut self, g: Gap, ts: f64) {
        if g.ms(ts) >= LONG_GAP_S * 1e3 {
            self.long_gaps += 1;
        }
        if self.longest.is_none_or(|l| g.ticks > l.ticks) {
            self.longest = Some(g);
        }
    }

    /// The gap in progress.
    pub fn open(&self) -> Option<Gap> {
        self.open
    }

    /// The longest gap of the run, the one still open included.
    pub fn longest_so_far(&self) -> Option<Gap> {
        match (self.longest, self.open) {
            (Some(l), Some(o)) if o.ticks > l.ticks => Some(o),
            (None, o) => o,
            (l, _) => l,
        }
    }

    /// Registers `source` before the loop starts (no allocation when its commands arrive).
    pub fn expect(&mut self, source: &str) {
        if !self.sources.iter().any(|s| s.source == source) {
            self.sources.push(SourceCount {
                source: source.to_string(),
                commands: 0,
                last_sample: 0,
            });
        }
    }

    /// A command from `source` for `sample` was accepted (allocates only for a new source).
    pub fn command_from(&mut self, source: &str, sample: u64) {
        if let Some(s) = self.sources.iter_mut().find(|s| s.source == source) {
            s.commands += 1;
            s.last_sample = s.last_sample.max(sample);
        } else {
            self.sources.push(SourceCount {
                source: source.to_string(),
                commands: 1,
                last_sample: sample,
            });
        }
    }

    /// Why the safe torque is held now, if a long gap is open at period `ts`:
    /// `commands stale since tick K: no torque command for N ms`.
    pub fn open_reason(&self, ts: f64) -> Option<String> {
        self.open.filter(|g| g.ms(ts) >= LONG_GAP_S * 1e3).map(|g| {
            format!(
                "commands stale since tick {}: no torque command for {:.0} ms",
                g.from_tick,
                g.ms(ts)
            )
        })
    }

    /// `longest command gap N ms from tick K (long gaps G); commands by source: a n (last
    /// sample s), ...` for the run summary.
    pub fn summary(&self, ts: f64) -> String {
        let longest = match self.longest_so_far() {
            Some(g) => format!(
                "longest command gap {:.0} ms from tick {}",
                g.ms(ts),
                g.from_tick
            ),
            None => "no command gap".to_string(),
        };
        let sources: Vec<String> = self
            .sources
            .iter()
            .map(|s| {
                format!(
                    "{} {} (last sample {})",
                    s.source, s.commands, s.last_sample
                )
            })
            .collect();
        format!(
            "{longest} (long gaps {}); commands by source: {}",
            self.long_gaps + u64::from(self.open_reason(ts).is_some()),
            if sources.is_empty() {
                "none".to_string()
            } else {
                sources.join(", ")
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gap_opens_at_the_first_stale_tick_and_closes_when_commands_resume() {
        let mut g = CommandGaps::default();
        assert_eq!(g.tick(1, false, Some(0)), None);
        assert_eq!(g.tick(2, true, Some(0)), None);
        assert_eq!(g.open().unwrap().from_tick, 2);
        for k in 3..=300 {
            assert_eq!(g.tick(k, true, Some(0)), None);
        }
        assert_eq!(
            g.open_reason(0.001).as_deref(),
            Some("commands stale since tick 2: no torque command for 299 ms")
        );
        let closed = g.tick(301, false, Some(300)).expect("the gap ends");
        assert_eq!(
            closed,
            Gap {
                from_tick: 2,
                ticks: 299,
                newest_before: Some(0)
            }
        );
        g.closed(closed, 0.001);
        assert_eq!(g.open(), None);
        assert_eq!(g.long_gaps, 1);
        assert_eq!(g.longest, Some(closed));
        assert!(g
            .summary(0.001)
            .starts_with("longest command gap 299 ms from tick 2 (long gaps 1)"));
    }

    #[test]
    fn short_gaps_are_not_long_and_the_longest_is_kept() {
        let mut g = CommandGaps::default();
        let run = |g: &mut CommandGaps, from: u64, n: u64| {
            for k in from..from + n {
                g.tick(k, true, None);
            }
            let c = g.tick(from + n, false, None).unwrap();
            g.closed(c, 0.0005);
        };
        run(&mut g, 10, 3);
        run(&mut g, 100, 500);
        run(&mut g, 1000, 4);
        assert_eq!(g.long_gaps, 1, "3 and 4 samples at 2 kHz are short");
        assert_eq!(g.longest.unwrap().from_tick, 100);
        assert_eq!(g.longest.unwrap().ms(0.0005), 250.0);
        assert_eq!(g.open_reason(0.0005), None);
    }

    #[test]
    fn an_open_gap_counts_in_the_summary() {
        let mut g = CommandGaps::default();
        for k in 5..1005 {
            g.tick(k, true, Some(4));
        }
        assert!(
            g.summary(0.001)
                .starts_with("longest command gap 1000 ms from tick 5 (long gaps 1)"),
            "{}",
            g.summary(0.001)
        );
    }

    #[test]
    fn commands_are_counted_by_source_with_their_newest_sample() {
        let mut g = CommandGaps::default();
        g.command_from("swing_controller", 3);
        g.command_from("swing_controller", 4);
        g.command_from("catch_controller", 9);
        g.command_from("swing_controller", 2);
        assert_eq!(
            g.sources,
            vec![
                SourceCount {
                    source: "swing_controller".into(),
                    commands: 3,
                    last_sample: 4
                },
                SourceCount {
                    source: "catch_controller".into(),
                    commands: 1,
                    last_sample: 9
                },
            ]
        );
        assert!(g.summary(0.001).ends_with(
            "commands by source: swing_controller 3 (last sample 4), catch_controller 1 (last sample 9)"
        ));
    }
}
