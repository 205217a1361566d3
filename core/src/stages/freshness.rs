//! Real time: which input samples are still fresh enough to step (issue 10).
//!
//! A node that was stopped (SIGSTOP, a long scheduling stall) finds a backlog of samples
//! queued when it runs again. Their sample numbers have no gap, so the gap rule alone (rule 12,
//! [`crate::stages::SupervisorStage::step_after_gap`]) does not see that the loop was starved:
//! stepping them would decide on estimates up to a second old. [`Freshness`] takes the age of
//! each sample on arrival as an input (the node adapter measures it: receive time − the
//! writer's source timestamp; the core reads no clock) and skips a sample at least
//! `stale_s` old. Skipped samples count as missing: the next fresh sample's gap includes them,
//! so a backlog longer than the starved threshold is the starved-loop fault like a blackout.

/// What to do with an input sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Admit {
    /// Step it: `missed` samples before it were not stepped, `stale` of them skipped as stale
    /// (the oldest `oldest_stale_s` old on arrival), the rest (`missed − stale`) never arrived.
    Step {
        missed: u64,
        stale: u64,
        oldest_stale_s: f64,
    },
    /// Stale on arrival: not stepped (it counts as missing for the next fresh sample).
    Skip,
}

/// Staleness of the input samples of one node (real time only; lockstep never ages).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Freshness {
    /// A sample at least this old on arrival is stale [s]; 0: off (every sample is stepped).
    stale_s: f64,
    last: Option<u64>,
    stale: u64,
    oldest_stale_s: f64,
    /// Every sample skipped as stale so far.
    pub skipped_total: u64,
}

impl Freshness {
    /// `stale_s` ≤ 0 (or not finite) turns the check off.
    pub fn new(stale_s: f64) -> Self {
        Self {
            stale_s: if stale_s.is_finite() && stale_s > 0.0 {
                stale_s
            } else {
                0.0
            },
            last: None,
            stale: 0,
            oldest_stale_s: 0.0,
            skipped_total: 0,
        }
    }

    /// The threshold [s] (0: off).
    pub fn stale_s(&self) -> f64 {
        self.stale_s
    }

    /// Sample `k` arrived `age_s` after it was written (None: unknown, e.g. an in-process
    /// sample: never stale). Samples come in increasing `k` (older ones are the host's to drop).
    pub fn admit(&mut self, k: u64, age_s: Option<f64>) -> Admit {
        if let Some(a) = age_s.filter(|a| self.stale_s > 0.0 && *a >= self.stale_s) {
            self.stale += 1;
            self.skipped_total += 1;
            self.oldest_stale_s = self.oldest_stale_s.max(a);
            return Admit::Skip;
        }
        let missed = self.last.map_or(0, |l| k.saturating_sub(l + 1));
        let out = Admit::Step {
            missed,
            stale: self.stale.min(missed),
            oldest_stale_s: self.oldest_stale_s,
        };
        self.last = Some(k);
        self.stale = 0;
        self.oldest_stale_s = 0.0;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresh_samples_are_stepped_with_their_gap() {
        let mut f = Freshness::new(0.05);
        assert_eq!(
            f.admit(0, Some(0.001)),
            Admit::Step { missed: 0, stale: 0, oldest_stale_s: 0.0 }
        );
        assert_eq!(
            f.admit(1, None),
            Admit::Step { missed: 0, stale: 0, oldest_stale_s: 0.0 }
        );
        // Three lost, none stale.
        assert_eq!(
            f.admit(5, Some(0.049)),
            Admit::Step { missed: 3, stale: 0, oldest_stale_s: 0.0 }
        );
    }

    #[test]
    fn a_backlog_of_stale_samples_is_skipped_and_counted_as_missing() {
        let mut f = Freshness::new(0.05);
        assert!(matches!(f.admit(10, Some(0.0005)), Admit::Step { missed: 0, .. }));
        // A 1 s stop of the node: the queued samples read at once after SIGCONT, 11 is 1 s old,
        // each later one 1 ms younger: 11..=960 (1 s .. 51 ms) stale, 961..=971 lost.
        for k in 11..=960u64 {
            let age = 1.0 - (k - 11) as f64 * 0.001;
            assert_eq!(f.admit(k, Some(age)), Admit::Skip, "sample {k}, age {age}");
        }
        assert_eq!(f.skipped_total, 950);
        assert_eq!(
            f.admit(972, Some(0.03)),
            Admit::Step { missed: 961, stale: 950, oldest_stale_s: 1.0 }
        );
        // The counts start over after a stepped sample.
        assert_eq!(
            f.admit(973, Some(0.0004)),
            Admit::Step { missed: 0, stale: 0, oldest_stale_s: 0.0 }
        );
        assert_eq!(f.skipped_total, 950);
    }

    #[test]
    fn zero_turns_the_check_off_and_unknown_ages_are_never_stale() {
        let mut f = Freshness::new(0.0);
        assert_eq!(f.stale_s(), 0.0);
        assert!(matches!(f.admit(0, Some(5.0)), Admit::Step { missed: 0, .. }));
        let mut f = Freshness::new(0.05);
        assert!(matches!(f.admit(0, None), Admit::Step { .. }));
        assert!(matches!(f.admit(1, Some(0.05)), Admit::Skip));
        assert_eq!(Freshness::new(f64::NAN).stale_s(), 0.0);
    }
}
