//! When the daemon writes a trailer's profile: the write-rate policy.
//!
//! A learned estimate ([`super::Profile::learned_by`]) is a *candidate*.
//! It is written only once the rig has gone on without a sensor fault for
//! [`WritePolicy::confirm_lengths`] trailer lengths of learning travel
//! (at least [`WritePolicy::min_confirm_m`]) after it: the monitor flags a
//! stuck sensor within 2·L_T of travel, a bias step within 3·L_T, and what
//! the estimator took in before the flag is then thrown away. A candidate
//! still unconfirmed when a fault comes, or when the tracker starts over
//! (a new connection), is never written.
//!
//! A confirmed candidate is written
//! - at once when the trailer has not been written in this run (the learn
//!   state has just reached learned),
//! - afterwards only when it differs materially from what was written
//!   (the length by [`WritePolicy::length_share`], the hitch offset by
//!   [`WritePolicy::hitch_offset_m`], the sensor offset by
//!   [`WritePolicy::sensor_offset_deg`], or the learn state), and at most
//!   once per [`WritePolicy::min_interval_ns`]: one write a minute is
//!   about 1 400 a day of driving, a few hundred kilobytes, nothing to a
//!   flash's wear levelling;
//! - at the end, a clean shutdown or a change of trailer
//!   ([`Writes::finish`]), when it differs at all from what was written.
//!
//! Pure: the caller passes its clock and the tracker's state in, and
//! writes what [`Writes::observe`] and [`Writes::finish`] return.

use super::Profile;

/// The thresholds (see the module docs); [`WritePolicy::default`] is what
/// the daemon uses.
#[derive(Debug, Clone, PartialEq)]
pub struct WritePolicy {
    /// Least time between two writes of one trailer while driving.
    pub min_interval_ns: i64,
    /// Learning travel without a fault after a candidate before it is
    /// written, in its own trailer lengths, and at least `min_confirm_m`.
    pub confirm_lengths: f64,
    pub min_confirm_m: f64,
    /// A material change from what was written.
    pub length_share: f64,
    pub hitch_offset_m: f64,
    pub sensor_offset_deg: f64,
}

impl Default for WritePolicy {
    fn default() -> Self {
        Self {
            min_interval_ns: 60_000_000_000,
            confirm_lengths: 3.0,
            min_confirm_m: 5.0,
            length_share: 0.005,
            hitch_offset_m: 0.02,
            sensor_offset_deg: 0.05,
        }
    }
}

/// Why a profile is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteReason {
    /// The first confirmed learned estimate of this run.
    Learned,
    /// A material change, at the bounded rate.
    Changed,
    /// The run ends or changes trailer.
    Finish,
}

impl WriteReason {
    pub fn name(self) -> &'static str {
        match self {
            Self::Learned => "learned",
            Self::Changed => "changed",
            Self::Finish => "final",
        }
    }
}

/// One trailer's writes through a run.
#[derive(Debug, Clone)]
pub struct Writes {
    policy: WritePolicy,
    /// The newest candidate waiting for its confirmation travel.
    pending: Option<Profile>,
    /// The newest confirmed candidate.
    confirmed: Option<Profile>,
    /// What was last written, and when.
    written: Option<(i64, Profile)>,
    /// The tracker's learning travel at the last observation (it starts
    /// over at 0 when the tracker does).
    last_distance_m: f64,
}

/// Equal but for the time stamp.
fn same_values(a: &Profile, b: &Profile) -> bool {
    Profile {
        updated_unix_s: 0,
        ..a.clone()
    } == Profile {
        updated_unix_s: 0,
        ..b.clone()
    }
}

impl Writes {
    pub fn new(policy: WritePolicy) -> Self {
        Self {
            policy,
            pending: None,
            confirmed: None,
            written: None,
            last_distance_m: 0.0,
        }
    }

    pub fn policy(&self) -> &WritePolicy {
        &self.policy
    }

    /// What was last written (by [`Writes::written`]).
    pub fn last_written(&self) -> Option<&Profile> {
        self.written.as_ref().map(|(_, p)| p)
    }

    fn confirm_m(&self, candidate: &Profile) -> f64 {
        (self.policy.confirm_lengths * candidate.trailer_length_m).max(self.policy.min_confirm_m)
    }

    fn material(&self, a: &Profile, b: &Profile) -> bool {
        let p = &self.policy;
        (a.trailer_length_m - b.trailer_length_m).abs() > p.length_share * b.trailer_length_m
            || (a.hitch_offset_m - b.hitch_offset_m).abs() > p.hitch_offset_m
            || (a.sensor_offset_deg - b.sensor_offset_deg).abs() > p.sensor_offset_deg
            || a.state != b.state
    }

    /// One cycle at `now_ns`: the tracker's candidate (`None` when it has
    /// none), its learning travel so far (`distance_m` of its estimate)
    /// and whether the hitch sensor has a fault. The profile to write now,
    /// and why; the caller reports a write done with [`Writes::written`].
    pub fn observe(
        &mut self,
        now_ns: i64,
        candidate: Option<Profile>,
        distance_m: f64,
        fault: bool,
    ) -> Option<(Profile, WriteReason)> {
        // A fault, or the tracker started over: what is waiting may hold
        // the fault's onset, or belongs to a connection that is gone.
        if fault || distance_m < self.last_distance_m {
            self.pending = None;
        }
        self.last_distance_m = distance_m;
        if fault {
            return None;
        }
        if let Some(pending) = &self.pending
            && distance_m >= pending.distance_m + self.confirm_m(pending)
        {
            self.confirmed = self.pending.take();
        }
        if self.pending.is_none() {
            self.pending = candidate;
        }
        let confirmed = self.confirmed.as_ref()?;
        match &self.written {
            None => Some((confirmed.clone(), WriteReason::Learned)),
            Some((at, last))
                if now_ns.saturating_sub(*at) >= self.policy.min_interval_ns
                    && self.material(confirmed, last) =>
            {
                Some((confirmed.clone(), WriteReason::Changed))
            }
            Some(_) => None,
        }
    }

    /// The end of the run or of this trailer: the confirmed candidate if
    /// it differs at all from what was written.
    pub fn finish(&self) -> Option<(Profile, WriteReason)> {
        let confirmed = self.confirmed.as_ref()?;
        match &self.written {
            Some((_, last)) if same_values(confirmed, last) => None,
            _ => Some((confirmed.clone(), WriteReason::Finish)),
        }
    }

    /// `profile` was written at `now_ns`.
    pub fn written(&mut self, now_ns: i64, profile: Profile) {
        self.written = Some((now_ns, profile));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::learn::LearnState;
    use crate::profile::TrailerName;

    const S: i64 = 1_000_000_000;

    /// A learned candidate of a 4 m trailer at `distance_m` of travel.
    fn candidate(length_m: f64, distance_m: f64) -> Profile {
        Profile {
            name: TrailerName::new("boat").unwrap_or_else(|e| panic!("{e}")),
            trailer_length_m: length_m,
            trailer_length_sigma_m: 0.05,
            hitch_offset_m: 1.0,
            hitch_offset_sigma_m: 0.02,
            sensor_offset_deg: 0.5,
            sensor_offset_sigma_deg: 0.05,
            state: LearnState::Learned,
            distance_m,
            rows: (distance_m * 2.0) as u64,
            updated_unix_s: 0,
        }
    }

    /// Drives `writes` from `from_m` to `to_m` at 1 m/s, the candidate's
    /// length `length_m` throughout, writing what it asks for; the writes
    /// (time in s, length, reason).
    fn drive(
        writes: &mut Writes,
        from_m: f64,
        to_m: f64,
        length_m: f64,
    ) -> Vec<(f64, f64, WriteReason)> {
        let mut out = Vec::new();
        let mut d = from_m;
        while d <= to_m {
            let now = (d * S as f64) as i64;
            if let Some((p, why)) = writes.observe(now, Some(candidate(length_m, d)), d, false) {
                out.push((d, p.trailer_length_m, why));
                writes.written(now, p);
            }
            d += 0.5;
        }
        out
    }

    /// The first candidate is written once 3 L_T (12 m for 4 m) of travel
    /// followed it, not before; then nothing while it does not change.
    #[test]
    fn the_first_learned_estimate_is_written_after_its_confirmation_travel() {
        let mut writes = Writes::new(WritePolicy::default());
        let log = drive(&mut writes, 10.0, 100.0, 4.0);
        assert_eq!(log.len(), 1, "{log:?}");
        assert_eq!(log[0].0, 22.0, "10 m + 3 x 4 m");
        assert_eq!(log[0].2, WriteReason::Learned);
        // Each candidate waits its 12 m: the newest confirmed at 94 m is
        // the one taken at 82 m, written at the end.
        assert_eq!(writes.finish().map(|(p, _)| p.distance_m), Some(82.0));
    }

    /// Short trailers: the confirmation is at least 5 m.
    #[test]
    fn the_confirmation_travel_has_a_floor() {
        let mut writes = Writes::new(WritePolicy::default());
        let log = drive(&mut writes, 0.0, 20.0, 1.2);
        assert_eq!(log[0].0, 5.0, "{log:?}");
    }

    /// A material change (0.6 % > 0.5 %) is written, but at most once a
    /// minute; a change of 0.4 % never is, except at the end.
    #[test]
    fn changes_are_written_at_most_once_a_minute_and_only_material_ones() {
        let mut writes = Writes::new(WritePolicy::default());
        let first = drive(&mut writes, 0.0, 20.0, 4.0);
        assert_eq!(first.len(), 1);
        let written_at = first[0].0;
        // 0.4 %: never during the drive.
        let small = drive(&mut writes, 20.5, 200.0, 4.016);
        assert!(small.is_empty(), "{small:?}");
        let (end, why) = writes
            .finish()
            .unwrap_or_else(|| panic!("nothing at the end"));
        assert_eq!((end.trailer_length_m, why), (4.016, WriteReason::Finish));
        // 0.6 % off the first write: once its candidate is confirmed and
        // 60 s after the first write.
        let mut writes = Writes::new(WritePolicy::default());
        drive(&mut writes, 0.0, 20.0, 4.0);
        let big = drive(&mut writes, 20.5, 300.0, 4.024);
        assert!(!big.is_empty());
        assert_eq!(big[0].2, WriteReason::Changed);
        assert!(big[0].0 >= written_at + 60.0, "{big:?}");
        // Alternating between two materially different values: one write
        // a minute at most.
        let mut writes = Writes::new(WritePolicy::default());
        let mut log = Vec::new();
        for k in 0..60 {
            let from = f64::from(k) * 20.0;
            let length = if k % 2 == 0 { 4.0 } else { 4.1 };
            log.extend(drive(&mut writes, from, from + 19.5, length));
        }
        for pair in log.windows(2) {
            assert!(pair[1].0 - pair[0].0 >= 60.0, "{log:?}");
        }
        assert!(log.len() >= 10, "{log:?}");
    }

    /// A fault before the confirmation travel is done: that candidate is
    /// never written, even at the end; one confirmed before it still is.
    #[test]
    fn a_fault_discards_the_unconfirmed_candidate() {
        let mut writes = Writes::new(WritePolicy::default());
        for d in [10.0, 15.0, 21.0] {
            assert!(
                writes
                    .observe((d * 1e9) as i64, Some(candidate(4.0, d)), d, false)
                    .is_none()
            );
        }
        // The fault at 21 m: the tracker starts over from the profile.
        assert!(writes.observe(21 * S, None, 21.0, true).is_none());
        assert!(writes.finish().is_none(), "an unconfirmed candidate");
        for d in 0..40 {
            assert!(writes.observe(30 * S, None, 0.0, true).is_none(), "{d}");
        }
        assert!(writes.finish().is_none());

        // Written at 22 m; a candidate of 4.3 m waiting when a fault
        // comes at 33 m (before its 12 m): never written.
        let mut writes = Writes::new(WritePolicy::default());
        let log = drive(&mut writes, 10.0, 21.0, 4.0);
        assert!(log.is_empty());
        let log = drive(&mut writes, 21.5, 33.0, 4.3);
        assert_eq!(log.len(), 1);
        assert_eq!(log[0].1, 4.0, "{log:?}");
        assert!(writes.observe(33 * S, None, 33.0, true).is_none());
        assert!(
            writes.finish().is_none(),
            "the 4.3 m candidate was not confirmed"
        );
        assert_eq!(writes.last_written().map(|p| p.trailer_length_m), Some(4.0));
    }

    /// The tracker starting over (its travel falls back to 0, a new
    /// connection) drops the waiting candidate.
    #[test]
    fn a_restarted_tracker_drops_the_waiting_candidate() {
        let mut writes = Writes::new(WritePolicy::default());
        assert!(
            writes
                .observe(S, Some(candidate(4.0, 10.0)), 10.0, false)
                .is_none()
        );
        assert!(writes.observe(2 * S, None, 0.0, false).is_none());
        for d in 1..=30 {
            let d = f64::from(d);
            assert!(
                writes.observe((d * 1e9) as i64, None, d, false).is_none(),
                "{d}"
            );
        }
        assert!(writes.finish().is_none());
    }

    /// Nothing learned: nothing written, ever.
    #[test]
    fn no_candidate_no_write() {
        let mut writes = Writes::new(WritePolicy::default());
        for d in 0..200 {
            let d = f64::from(d);
            assert!(writes.observe((d * 1e9) as i64, None, d, false).is_none());
        }
        assert!(writes.finish().is_none());
    }
}
