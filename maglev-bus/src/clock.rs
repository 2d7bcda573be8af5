//! CLOCK_MONOTONIC time and absolute-deadline sleeping, so fixed-rate loops
//! never drift: each deadline is computed from the epoch, not from the last
//! wake-up.

use crate::error::BusError;

const NS_PER_S: u64 = 1_000_000_000;

/// Nanoseconds on CLOCK_MONOTONIC, the clock of every `*_ns` timestamp.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec. CLOCK_MONOTONIC always
    // exists on Linux, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * NS_PER_S + ts.tv_nsec as u64
}

/// Nanoseconds since the Unix epoch on this host's wall clock
/// (CLOCK_REALTIME): stamps another machine can compare with its own, as
/// far as the two clocks agree. 0 before 1970.
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// How [`sleep_until_ns`] ended.
#[must_use]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slept {
    /// The deadline was reached (or had passed already).
    Deadline,
    /// A signal arrived and shutdown was requested: stop the loop.
    Shutdown,
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (TIMER_ABSTIME, so
/// being preempted before the call costs no extra time). A signal restarts
/// the sleep unless it requested shutdown.
pub fn sleep_until_ns(deadline_ns: u64) -> Slept {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be
        // null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        match rc {
            libc::EINTR => {
                if crate::signals::poll_shutdown() {
                    return Slept::Shutdown;
                }
            }
            // 0, or EINVAL which a valid timespec cannot produce.
            _ => return Slept::Deadline,
        }
    }
}

/// One wake-up of a [`FixedRate`] loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Index of the deadline this tick serves.
    pub k: u64,
    /// Its deadline: `epoch + phase + k * period`.
    pub scheduled_ns: u64,
    /// When the loop actually woke (`woke_ns - scheduled_ns` is the latency).
    pub woke_ns: u64,
    /// Deadlines skipped just before this tick because the loop was late.
    pub missed: u64,
    /// The sleep ended for shutdown, before `scheduled_ns`: stop the loop.
    pub shutdown: bool,
}

/// A loop that wakes at `epoch + phase + k * period`. Processes sharing an
/// epoch and period run in a fixed phase relation and never drift apart.
#[derive(Debug, Clone)]
pub struct FixedRate {
    epoch_ns: u64,
    period_ns: u64,
    phase_ns: u64,
    next_k: u64,
    overruns: u64,
}

impl FixedRate {
    /// First deadline is `epoch + phase` (k = 0). `period_ns` must be > 0.
    pub fn new(epoch_ns: u64, period_ns: u64, phase_ns: u64) -> Result<Self, BusError> {
        if period_ns == 0 {
            return Err(BusError::InvalidArgument(
                "FixedRate period must be > 0 ns".to_string(),
            ));
        }
        Ok(Self {
            epoch_ns,
            period_ns,
            phase_ns,
            next_k: 0,
            overruns: 0,
        })
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Deadline `k`.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.base_ns()
            .saturating_add(k.saturating_mul(self.period_ns))
    }

    /// Index of the next deadline `wait_next` will aim for.
    pub fn next_k(&self) -> u64 {
        self.next_k
    }

    /// Total deadlines skipped so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Jumps to the first deadline not yet passed without counting the
    /// skipped ones: for a process that joins a stack's shared epoch late.
    pub fn skip_to_now(&mut self) {
        let now = monotonic_ns();
        let base = self.base_ns();
        if now > base {
            self.next_k = self.next_k.max((now - base).div_ceil(self.period_ns));
        }
    }

    /// Sleeps until the next deadline and returns it. When the loop is so
    /// late that later deadlines have passed too, it serves the newest
    /// passed deadline at once and counts the ones in between as missed.
    /// Does not allocate.
    pub fn wait_next(&mut self) -> Tick {
        let now = monotonic_ns();
        let base = self.base_ns();
        let mut missed = 0;
        if now >= self.deadline_ns(self.next_k.saturating_add(1)) {
            let newest = (now - base) / self.period_ns;
            missed = newest - self.next_k;
            self.next_k = newest;
            self.overruns += missed;
        }
        let k = self.next_k;
        let scheduled_ns = self.deadline_ns(k);
        let shutdown = scheduled_ns > now && sleep_until_ns(scheduled_ns) == Slept::Shutdown;
        let woke_ns = monotonic_ns();
        if !shutdown {
            self.next_k = k + 1;
        }
        Tick {
            k,
            scheduled_ns,
            woke_ns,
            missed,
            shutdown,
        }
    }

    fn base_ns(&self) -> u64 {
        self.epoch_ns.saturating_add(self.phase_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_is_monotonic() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0);
        assert!(b >= a);
    }

    #[test]
    fn sleep_until_past_deadline_returns() {
        assert_eq!(sleep_until_ns(0), Slept::Deadline);
        let deadline = monotonic_ns() + 1_000_000;
        assert_eq!(sleep_until_ns(deadline), Slept::Deadline);
        assert!(monotonic_ns() >= deadline, "woke before the deadline");
    }

    #[test]
    fn zero_period_is_rejected() {
        assert!(FixedRate::new(0, 0, 0).is_err());
    }

    #[test]
    fn deadlines_are_absolute() {
        let period = 1_000_000; // 1 ms
        let phase = 300_000;
        let epoch = monotonic_ns();
        let mut r = FixedRate::new(epoch, period, phase).unwrap();
        for k in 0..5 {
            let t = r.wait_next();
            assert!(!t.shutdown);
            // On a loaded machine a tick may be skipped; scheduled_ns must
            // still be exactly on the grid.
            assert_eq!(t.scheduled_ns, epoch + phase + t.k * period);
            assert!(t.k >= k);
            assert!(t.woke_ns >= t.scheduled_ns);
        }
        assert_eq!(r.deadline_ns(7), epoch + phase + 7 * period);
    }

    #[test]
    fn late_call_skips_and_counts() {
        let period = 1_000_000;
        let epoch = monotonic_ns();
        let mut r = FixedRate::new(epoch, period, 0).unwrap();
        let first = r.wait_next();
        assert_eq!(first.scheduled_ns, epoch + first.k * period);
        let before = r.overruns();
        // Oversleep by several periods.
        std::thread::sleep(std::time::Duration::from_millis(5));
        let late = r.wait_next();
        assert!(late.missed >= 1, "{late:?}");
        assert_eq!(late.k, first.k + 1 + late.missed);
        assert_eq!(late.scheduled_ns, epoch + late.k * period);
        assert_eq!(r.overruns(), before + late.missed);
        // The served deadline has passed but the next one has not (at the
        // time of the call), so the late tick runs at once.
        assert!(late.woke_ns >= late.scheduled_ns);
        assert_eq!(r.next_k(), late.k + 1);
    }

    #[test]
    fn skip_to_now_does_not_count() {
        let period = 1_000_000;
        let epoch = monotonic_ns().saturating_sub(50 * period);
        let mut r = FixedRate::new(epoch, period, 0).unwrap();
        r.skip_to_now();
        assert!(r.next_k() >= 50);
        let t = r.wait_next();
        assert_eq!(r.overruns(), t.missed);
        assert_eq!(t.scheduled_ns, epoch + t.k * period);
    }
}
