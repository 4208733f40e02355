//! When the daemon draws: right after a cycle, at most `display.fps`
//! frames a second, so a frame costs no wake-up of its own.

/// When to draw: right after a cycle, at most `fps` frames a second. A
/// frame then costs no wake-up of its own (on a small ECU, and more so in a
/// VM, the wake-up costs about what a cycle does) and shows the advisory
/// that cycle made. With cycles at 50 Hz and 30 fps, three cycles in five
/// are drawn; with cycles slower than `fps`, every cycle is (the picture
/// changes only when an advisory does).
#[derive(Debug, Clone)]
pub struct FramePacer {
    period_ns: i64,
    next_ns: Option<i64>,
}

impl FramePacer {
    pub fn new(fps: f64) -> Self {
        Self {
            period_ns: (1e9 / fps.clamp(0.1, 240.0)).round() as i64,
            next_ns: None,
        }
    }

    /// Whether a frame is due at `now_ns`; if so, books the next one a
    /// period on (from now, after a stall). A quarter period early counts
    /// as due, so cycle timing jitter does not skip frames.
    pub fn due(&mut self, now_ns: i64) -> bool {
        let early = self.period_ns / 4;
        match self.next_ns {
            Some(next) if now_ns.saturating_add(early) < next => false,
            Some(next) if now_ns < next.saturating_add(self.period_ns) => {
                self.next_ns = Some(next.saturating_add(self.period_ns));
                true
            }
            _ => {
                self.next_ns = Some(now_ns.saturating_add(self.period_ns));
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FramePacer;

    /// Cycle times from `hz` for `seconds`, each `late_ns` after its tick
    /// (a timer wakes at or after its deadline).
    fn frames_drawn(
        cycle_hz: i64,
        fps: f64,
        seconds: i64,
        late_ns: impl Fn(i64) -> i64,
    ) -> Vec<i64> {
        let mut pacer = FramePacer::new(fps);
        let period = 1_000_000_000 / cycle_hz;
        (0..seconds * cycle_hz)
            .map(|k| k * period + late_ns(k))
            .filter(|&t| pacer.due(t))
            .collect()
    }

    #[test]
    fn thirty_frames_a_second_from_fifty_cycles() {
        // Late by 0 to 3 ms, pseudo-randomly.
        let drawn = frames_drawn(50, 30.0, 10, |k| (k * 7919 % 31) * 100_000);
        assert!(
            (299..=301).contains(&drawn.len()),
            "{} frames in 10 s",
            drawn.len()
        );
        // Never two frames in one 20 ms cycle, never more than two cycles
        // (40 ms plus the lateness) between frames.
        for w in drawn.windows(2) {
            let gap = w[1] - w[0];
            assert!((15_000_000..=45_000_000).contains(&gap), "gap {gap} ns");
        }
    }

    #[test]
    fn every_cycle_when_cycles_are_slower_than_the_display() {
        assert_eq!(frames_drawn(10, 30.0, 5, |_| 0).len(), 50);
        assert_eq!(frames_drawn(30, 30.0, 5, |_| 0).len(), 150);
    }

    #[test]
    fn a_stall_restarts_the_schedule_instead_of_catching_up() {
        let mut pacer = FramePacer::new(30.0);
        assert!(pacer.due(0));
        // Half a second without cycles, then cycles every 20 ms again: one
        // frame at once, then no burst of the ones missed.
        assert!(pacer.due(500_000_000));
        assert!(!pacer.due(520_000_000));
        assert!(pacer.due(540_000_000));
    }
}
