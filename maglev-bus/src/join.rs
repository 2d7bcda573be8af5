//! Joins the three streams of one tick (plant state, measurement, command)
//! into one recording row, by sequence number.

use maglev::rigs::{Rig, Sample};
use std::collections::BTreeMap;

/// Columns a row may have, for every rig.
pub const MAX_COLUMNS: usize = 16;

/// One recording row: the rig's columns, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub seq: u64,
    pub values: [f64; MAX_COLUMNS],
    pub len: usize,
}

impl Row {
    pub fn values(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// Appends the row as CSV.
    pub fn write_csv(&self, out: &mut String) {
        maglev::record::write_csv(self.values(), out);
    }
}

struct Parts<R: Rig> {
    state: Option<R::State>,
    meas: Option<R::Measurement>,
    cmd: Option<R::Command>,
}

impl<R: Rig> Default for Parts<R> {
    fn default() -> Self {
        Parts {
            state: None,
            meas: None,
            cmd: None,
        }
    }
}

impl<R: Rig> Parts<R> {
    fn whole(&self) -> bool {
        self.state.is_some() && self.meas.is_some() && self.cmd.is_some()
    }
}

/// Buffers samples until a tick is complete, then yields its row in order.
pub struct Joiner<R: Rig> {
    rig: R,
    pending: BTreeMap<u64, Parts<R>>,
    /// Rows whose parts did not all arrive (real time: dropped samples, or
    /// ticks the plant was frozen through).
    pub incomplete: u64,
    /// The newest tick emitted; parts of older ticks arrive too late.
    emitted: Option<u64>,
}

impl<R: Rig> Joiner<R> {
    /// A row's time is its tick times the rig's period.
    pub fn new(rig: &R) -> Joiner<R> {
        assert!(
            R::COLUMNS.len() <= MAX_COLUMNS,
            "a rig has at most {MAX_COLUMNS} columns"
        );
        Joiner {
            rig: rig.clone(),
            pending: BTreeMap::new(),
            incomplete: 0,
            emitted: None,
        }
    }

    /// The entry of tick `seq`, or `None` when its row is already out.
    fn entry(&mut self, seq: u64) -> Option<&mut Parts<R>> {
        if self.emitted.is_some_and(|e| seq <= e) {
            return None;
        }
        Some(self.pending.entry(seq).or_default())
    }

    pub fn state(&mut self, s: &R::State) {
        if let Some(p) = self.entry(s.seq()) {
            p.state = Some(*s);
        }
    }

    pub fn measurement(&mut self, m: &R::Measurement) {
        if let Some(p) = self.entry(m.seq()) {
            p.meas = Some(*m);
        }
    }

    pub fn command(&mut self, c: &R::Command) {
        if let Some(p) = self.entry(c.seq()) {
            p.cmd = Some(*c);
        }
    }

    /// Whether tick `seq` has all three parts.
    pub fn complete(&self, seq: u64) -> bool {
        self.pending.get(&seq).is_some_and(Parts::whole)
    }

    /// What tick `seq` still lacks, in path order.
    pub fn missing(&self, seq: u64) -> Vec<&'static str> {
        let mut out = Vec::new();
        let p = self.pending.get(&seq);
        if p.is_none_or(|p| p.state.is_none()) {
            out.push("plant state");
        }
        if p.is_none_or(|p| p.meas.is_none()) {
            out.push("measurement");
        }
        if p.is_none_or(|p| p.cmd.is_none()) {
            out.push("command");
        }
        out
    }

    /// Emits, in order, every complete row, and every row older than
    /// `keep` ticks behind the newest seen (with NaN for what is missing).
    pub fn flush(&mut self, keep: u64, mut emit: impl FnMut(Row)) {
        let newest = self.pending.keys().next_back().copied().unwrap_or(0);
        while let Some((&seq, parts)) = self.pending.first_key_value() {
            let whole = parts.whole();
            if !whole && seq + keep > newest {
                break;
            }
            let Some(parts) = self.pending.remove(&seq) else {
                break;
            };
            self.emitted = Some(seq);
            let Some(state) = parts.state else {
                // A row without the plant's state has no time or truth: skip it.
                self.incomplete += 1;
                continue;
            };
            if !whole {
                self.incomplete += 1;
            }
            let mut row = Row {
                seq,
                values: [f64::NAN; MAX_COLUMNS],
                len: R::COLUMNS.len(),
            };
            let t_s = seq as f64 * self.rig.period_s();
            self.rig.row(
                t_s,
                &state,
                parts.meas.as_ref(),
                parts.cmd.as_ref(),
                &mut row.values,
            );
            emit(row);
        }
    }

    /// Emits everything still pending.
    pub fn finish(&mut self, emit: impl FnMut(Row)) {
        self.flush(0, emit);
    }
}

/// The CSV header of a recording of these columns (a rig's
/// [`RigRecording::COLUMNS`]).
pub fn header(columns: &[&str]) -> String {
    let mut h = columns.join(",");
    h.push('\n');
    h
}
