//! Joins the three streams of one tick (plant state, measurement, command)
//! into one recording row, by sequence number.

use crate::samples::{Command, Measurement, PlantState};
use maglev::record::Row;
use std::collections::BTreeMap;

#[derive(Debug, Default, Clone, Copy)]
struct Parts {
    state: Option<PlantState>,
    meas: Option<Measurement>,
    cmd: Option<Command>,
}

/// Buffers samples until a tick is complete, then yields its row in order.
#[derive(Debug)]
pub struct Joiner {
    pending: BTreeMap<u64, Parts>,
    period_s: f64,
    /// Rows whose parts did not all arrive (real time: dropped samples, or
    /// ticks the plant was frozen through).
    pub incomplete: u64,
    /// The newest tick emitted; parts of older ticks arrive too late.
    emitted: Option<u64>,
}

impl Joiner {
    /// `period_s`: the sensor period; a row's time is its tick times it,
    /// exactly as `RigFile::tick_time` computes it.
    pub fn new(period_s: f64) -> Joiner {
        Joiner {
            pending: BTreeMap::new(),
            period_s,
            incomplete: 0,
            emitted: None,
        }
    }

    /// The entry of tick `seq`, or `None` when its row is already out.
    fn entry(&mut self, seq: u64) -> Option<&mut Parts> {
        if self.emitted.is_some_and(|e| seq <= e) {
            return None;
        }
        Some(self.pending.entry(seq).or_default())
    }

    pub fn state(&mut self, s: &PlantState) {
        if let Some(p) = self.entry(s.seq) {
            p.state = Some(*s);
        }
    }

    pub fn measurement(&mut self, m: &Measurement) {
        if let Some(p) = self.entry(m.seq) {
            p.meas = Some(*m);
        }
    }

    pub fn command(&mut self, c: &Command) {
        if let Some(p) = self.entry(c.seq) {
            p.cmd = Some(*c);
        }
    }

    /// Whether tick `seq` has all three parts.
    pub fn complete(&self, seq: u64) -> bool {
        self.pending
            .get(&seq)
            .is_some_and(|p| p.state.is_some() && p.meas.is_some() && p.cmd.is_some())
    }

    /// What tick `seq` still lacks, in path order.
    pub fn missing(&self, seq: u64) -> Vec<&'static str> {
        let p = self.pending.get(&seq).copied().unwrap_or_default();
        let mut out = Vec::new();
        if p.state.is_none() {
            out.push("plant state");
        }
        if p.meas.is_none() {
            out.push("measurement");
        }
        if p.cmd.is_none() {
            out.push("command");
        }
        out
    }

    /// Emits, in order, every complete row, and every row older than
    /// `keep` ticks behind the newest seen (with NaN for what is missing).
    pub fn flush(&mut self, keep: u64, mut emit: impl FnMut(Row)) {
        let newest = self.pending.keys().next_back().copied().unwrap_or(0);
        while let Some((&seq, parts)) = self.pending.first_key_value() {
            let whole = parts.state.is_some() && parts.meas.is_some() && parts.cmd.is_some();
            if !whole && seq + keep > newest {
                break;
            }
            let parts = *parts;
            self.pending.remove(&seq);
            self.emitted = Some(seq);
            if parts.state.is_none() {
                // A row without the plant's state has no time or truth: skip it.
                self.incomplete += 1;
                continue;
            }
            if !whole {
                self.incomplete += 1;
            }
            emit(row(&parts, seq as f64 * self.period_s));
        }
    }

    /// Emits everything still pending.
    pub fn finish(&mut self, emit: impl FnMut(Row)) {
        self.flush(0, emit);
    }
}

fn row(p: &Parts, t_s: f64) -> Row {
    let nan = f64::NAN;
    let s = p.state.unwrap_or_default();
    Row {
        t_s,
        gap_m: s.gap_m,
        velocity_m_s: s.velocity_m_s,
        current_a: s.current_a,
        voltage_v: s.voltage_v,
        reference_m: p.cmd.map_or(nan, |c| c.reference_m),
        force_n: s.force_n,
        gap_meas_m: p.meas.map_or(nan, |m| m.gap_m),
        velocity_meas_m_s: p.meas.map_or(nan, |m| m.velocity_m_s),
        current_meas_a: p.meas.map_or(nan, |m| m.current_a),
        command_v: p.cmd.map_or(nan, |c| c.voltage_v),
        amp_mean_v: s.applied.mean_voltage_v,
        amp_safe: f64::from(s.applied.safe),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_come_out_in_order_once_complete() {
        let mut j = Joiner::new(0.0002);
        let mut out = vec![];
        for seq in [1u64, 0] {
            j.state(&PlantState {
                seq,
                t_sim_ns: seq * 200_000,
                gap_m: 0.006,
                ..Default::default()
            });
            j.measurement(&Measurement {
                seq,
                gap_m: 0.0061,
                ..Default::default()
            });
        }
        j.command(&Command {
            seq: 1,
            voltage_v: 25.0,
            ..Default::default()
        });
        j.flush(100, |r| out.push(r));
        assert!(out.is_empty(), "tick 0 is not complete yet");
        j.command(&Command {
            seq: 0,
            voltage_v: 24.0,
            ..Default::default()
        });
        j.flush(100, |r| out.push(r));
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].command_v, 24.0);
        assert_eq!(out[1].t_s, 0.0002);
        assert_eq!(out[1].gap_meas_m, 0.0061);
    }

    #[test]
    fn parts_arriving_after_their_row_are_dropped() {
        let mut j = Joiner::new(0.0002);
        let mut out = vec![];
        j.state(&PlantState {
            seq: 0,
            ..Default::default()
        });
        j.measurement(&Measurement {
            seq: 0,
            ..Default::default()
        });
        j.command(&Command {
            seq: 0,
            ..Default::default()
        });
        j.flush(0, |r| out.push(r));
        j.command(&Command {
            seq: 0,
            voltage_v: 9.0,
            ..Default::default()
        });
        j.finish(|r| out.push(r));
        assert_eq!(out.len(), 1);
        assert_eq!(j.incomplete, 0);
    }

    #[test]
    fn stale_incomplete_rows_are_emitted_with_nan() {
        let mut j = Joiner::new(0.0002);
        let mut out = vec![];
        j.state(&PlantState {
            seq: 0,
            ..Default::default()
        });
        for seq in 1..=5 {
            j.state(&PlantState {
                seq,
                ..Default::default()
            });
        }
        j.flush(3, |r| out.push(r));
        assert_eq!(out.len(), 3);
        assert!(out[0].command_v.is_nan());
        assert_eq!(j.incomplete, 3);
    }
}
