//! Arbitration: which of several requesters is served next.
//!
//! One type serves every place in the chip that picks among requesters: the
//! host among chips, the DRAM and the L2 among their ports, the ray caster
//! between eye and final-gather rays, the photon gatherer among its queues
//! of importance, caustic and indirect gathers. Requesters are numbered `0..n` in the order
//! the wiring lists them.

/// How an [`Arbiter`] chooses: a configuration choice
/// (`gatherer.arbitration`, `memory.arbitration`), so it is declared with
/// the chip's configuration and named here for the arbiter's users.
pub use crate::config::chip::Policy;

#[derive(Clone, Debug)]
pub struct Arbiter {
    policy: Policy,
    requesters: usize,
    /// The requester served last (round-robin starts after it).
    last: usize,
}

impl Arbiter {
    /// An arbiter over `requesters` (at least 1); round-robin first serves 0.
    pub fn new(policy: Policy, requesters: usize) -> Self {
        assert!(requesters >= 1, "an arbiter needs a requester");
        Arbiter {
            policy,
            requesters,
            last: requesters - 1,
        }
    }

    /// The requester to serve among those for which `ready` holds, recorded
    /// as served; `None` if none is ready.
    #[inline]
    pub fn grant(&mut self, ready: impl Fn(usize) -> bool) -> Option<usize> {
        let chosen = self.choose(ready)?;
        self.served(chosen);
        Some(chosen)
    }

    /// The requester [`Arbiter::grant`] would pick, without recording it
    /// (for a grant that may still be refused downstream).
    #[inline]
    pub fn choose(&self, ready: impl Fn(usize) -> bool) -> Option<usize> {
        let n = self.requesters;
        if n == 1 {
            return ready(0).then_some(0);
        }
        match self.policy {
            Policy::RoundRobin => {
                let start = self.last + 1;
                (start..n).chain(0..start).find(|&i| ready(i))
            }
            Policy::Priority => (0..n).find(|&i| ready(i)),
        }
    }

    /// Record that `requester` was served.
    pub fn served(&mut self, requester: usize) {
        self.last = requester;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grants over `cycles` rounds when `ready[i]` says who asks in each.
    fn grants(policy: Policy, ready: &[&[bool]]) -> Vec<Option<usize>> {
        let mut a = Arbiter::new(policy, ready[0].len());
        ready.iter().map(|r| a.grant(|i| r[i])).collect()
    }

    #[test]
    fn round_robin_starts_after_the_last_served() {
        let all = [true, true, true];
        let g = grants(Policy::RoundRobin, &[&all, &all, &all, &all]);
        assert_eq!(g, vec![Some(0), Some(1), Some(2), Some(0)]);
        // 1 served, then only 0 and 2 ask: 2 comes before 0.
        let g = grants(
            Policy::RoundRobin,
            &[
                &[false, true, false],
                &[true, false, true],
                &[true, false, true],
            ],
        );
        assert_eq!(g, vec![Some(1), Some(2), Some(0)]);
    }

    #[test]
    fn priority_serves_the_lowest_ready_index() {
        let g = grants(
            Policy::Priority,
            &[
                &[true, true, true],
                &[true, true, true],
                &[false, true, true],
                &[false, false, true],
                &[false, false, false],
            ],
        );
        assert_eq!(g, vec![Some(0), Some(0), Some(1), Some(2), None]);
    }
}
