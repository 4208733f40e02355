//! Property tests: encode -> decode round trips for random values of every
//! signal of dbc/reference.dbc (within half a quantization step), random
//! bit layouts that leave the other bits alone, and the decoder reading
//! back what the encoder wrote for every input role.

// Helpers outside #[test] functions unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

mod can_support;

use can_support::*;
use proptest::prelude::*;
use trailer_advisor::can::plan::RoleKind;
use trailer_advisor::can::signal::{ByteOrder, SignalLayout};
use trailer_advisor::can::{
    CanFrame, DbcFile, Decoder, E2eKind, IngestOutcome, MessageEncoder, Role, SignalId,
};

fn reference_encoders() -> Vec<MessageEncoder> {
    let dbc = DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
    dbc.dbc
        .messages
        .iter()
        .map(|m| MessageEncoder::new(&dbc, &m.name, E2eKind::None, None, None, 0).unwrap())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// All signals of a message set at once to random physical values in
    /// their raw range; each decodes to its value within factor / 2.
    #[test]
    fn every_reference_signal_round_trips(message in 0usize..4, fractions in prop::collection::vec(0.0f64..=1.0, 10)) {
        let mut enc = reference_encoders().swap_remove(message);
        let mut wanted = Vec::new();
        for (i, s) in enc.signals.clone().iter().enumerate() {
            let (lo, hi) = s.layout.raw_range();
            let (plo, phi) = (lo as f64 * s.layout.factor + s.layout.offset, hi as f64 * s.layout.factor + s.layout.offset);
            let value = plo + (phi - plo) * fractions[i];
            enc.set(SignalId(i), value).unwrap();
            wanted.push(value);
        }
        let frame = enc.seal();
        for (i, s) in enc.signals.iter().enumerate() {
            let got = enc.decode(SignalId(i), &frame.data);
            prop_assert!((got - wanted[i]).abs() <= s.layout.factor / 2.0 + 1e-9,
                "{}.{}: wrote {} read {}", enc.name, s.name, wanted[i], got);
        }
    }

    /// Any layout in a 64-byte payload: insert then extract gives the value
    /// back, and no bit outside the signal changes.
    #[test]
    fn layouts_insert_and_extract(start in 0u64..512, length in 1u64..=64, motorola in any::<bool>(), signed in any::<bool>(), bits in any::<u64>(), background in prop::collection::vec(any::<u8>(), 64)) {
        let order = if motorola { ByteOrder::Motorola } else { ByteOrder::Intel };
        let Ok(layout) = SignalLayout::new(start, length, order, signed, 1.0, 0.0, 64) else {
            return Ok(());
        };
        let mask = if length == 64 { u64::MAX } else { (1 << length) - 1 };
        let mut data = [0u8; 64];
        data.copy_from_slice(&background);
        let before = data;
        layout.insert(&mut data, bits);
        prop_assert_eq!(layout.extract(&data), bits & mask);
        let occupied: Vec<u16> = layout.occupied_bits().collect();
        prop_assert_eq!(occupied.len() as u64, length);
        for bit in 0..512u16 {
            let b = |d: &[u8; 64]| d[usize::from(bit / 8)] >> (bit % 8) & 1;
            if !occupied.contains(&bit) {
                prop_assert_eq!(b(&data), b(&before), "bit {} changed", bit);
            }
        }
        // The occupied bits, read in signal order, are the value's bits.
        let msb_first = matches!(order, ByteOrder::Motorola);
        for (i, &bit) in occupied.iter().enumerate() {
            let value_bit = if msb_first { length as usize - 1 - i } else { i };
            let expected = (bits & mask) >> value_bit & 1;
            prop_assert_eq!(u64::from(data[usize::from(bit / 8)] >> (bit % 8) & 1), expected);
        }
    }

    /// Each role of the reference config, encoded with counter and CRC and
    /// decoded, reads back within quantization.
    #[test]
    fn decoder_reads_what_the_encoder_wrote(values in prop::collection::vec(0.0f64..=1.0, 10), counters in 0u16..15) {
        let plan = plan("default.toml");
        let dbc = DbcFile::load(&manifest("dbc/reference.dbc")).unwrap();
        let mut d = Decoder::new(plan.clone());
        let mut expected = Vec::new();
        for (mi, m) in plan.messages.iter().enumerate() {
            let mut enc = MessageEncoder::new(
                &dbc, &m.name, m.e2e,
                m.counter.as_ref().map(|c| c.signal.as_str()),
                m.crc.as_ref().map(|c| c.signal.as_str()),
                m.crc.as_ref().map_or(0, |c| c.data_id),
            ).unwrap();
            for r in plan.roles.iter().filter(|r| r.message == mi) {
                let id = enc.signal(&r.signal).unwrap();
                let v = values[r.role.index()];
                match &r.kind {
                    RoleKind::Value => {
                        let (lo, hi) = r.dbc_range.unwrap();
                        let phys = lo + (hi - lo) * v;
                        enc.set(id, phys).unwrap();
                        expected.push((r.role, r.transform(phys), r.layout.factor.abs() * r.scale.abs() / 2.0 + 1e-9));
                    }
                    RoleKind::Direction(map) => {
                        let raw = if v < 0.5 { map.reverse[0] } else { map.forward[0] };
                        enc.set_raw(id, raw);
                        expected.push((r.role, raw as f64, 0.0));
                    }
                    RoleKind::Status { ok } => {
                        enc.set_raw(id, ok[0]);
                        expected.push((r.role, ok[0] as f64, 0.0));
                    }
                }
            }
            enc.set_next_counter(counters);
            let frame: CanFrame = enc.finish();
            let outcome = d.ingest(&at(0.0, frame));
            prop_assert!(matches!(outcome, IngestOutcome::Decoded { invalid_roles: 0, .. }), "{:?}", outcome);
        }
        let inputs = d.snapshot(0);
        prop_assert_eq!(inputs.valid_mask(), 0b11_1011_1111);
        for (role, value, tolerance) in expected {
            let got = inputs.valid(role).unwrap();
            prop_assert!((got - value).abs() <= tolerance, "{}: {} vs {}", role, got, value);
        }
        prop_assert!(inputs.gear.is_some());
        prop_assert!(inputs.get(Role::VehicleSpeed).is_none());
    }
}
