//! The recording: one CSV row per sensor sample, true plant values first,
//! then what the sensors read and what the controller and chopper did.

use std::fmt::Write as _;

pub const COLUMNS: &[&str] = &[
    "t_s",
    "gap_m",
    "velocity_m_s",
    "current_a",
    "voltage_v",
    "reference_m",
    "force_n",
    "gap_meas_m",
    "velocity_meas_m_s",
    "current_meas_a",
    "command_v",
    "amp_mean_v",
    "amp_safe",
];

/// One row; fields missing from the stream are NaN.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    pub t_s: f64,
    pub gap_m: f64,
    pub velocity_m_s: f64,
    pub current_a: f64,
    pub voltage_v: f64,
    pub reference_m: f64,
    pub force_n: f64,
    pub gap_meas_m: f64,
    pub velocity_meas_m_s: f64,
    pub current_meas_a: f64,
    pub command_v: f64,
    pub amp_mean_v: f64,
    pub amp_safe: f64,
}

impl Row {
    /// The values in [`COLUMNS`] order.
    pub fn values(&self) -> [f64; 13] {
        [
            self.t_s,
            self.gap_m,
            self.velocity_m_s,
            self.current_a,
            self.voltage_v,
            self.reference_m,
            self.force_n,
            self.gap_meas_m,
            self.velocity_meas_m_s,
            self.current_meas_a,
            self.command_v,
            self.amp_mean_v,
            self.amp_safe,
        ]
    }

    /// Appends the row as CSV.
    pub fn write_csv(&self, out: &mut String) {
        write_csv(&self.values(), out);
    }
}

/// Appends `values` as one CSV line (shortest round-trip decimal form, so
/// equal runs give equal bytes).
pub fn write_csv(values: &[f64], out: &mut String) {
    for (n, v) in values.iter().enumerate() {
        if n > 0 {
            out.push(',');
        }
        let _ = write!(out, "{v}");
    }
    out.push('\n');
}

pub fn header() -> String {
    let mut h = COLUMNS.join(",");
    h.push('\n');
    h
}

/// A recording read back, column by column.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub columns: Vec<String>,
    pub data: Vec<Vec<f64>>,
}

impl Recording {
    pub fn parse(text: &str) -> Result<Recording, String> {
        let mut lines = text.lines();
        let columns: Vec<String> = lines
            .next()
            .ok_or("the recording is empty")?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut data = vec![Vec::new(); columns.len()];
        for (n, line) in lines.enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != columns.len() {
                return Err(format!(
                    "row {} has {} fields, the header {}",
                    n + 2,
                    fields.len(),
                    columns.len()
                ));
            }
            for (c, f) in fields.iter().enumerate() {
                let v = f
                    .parse::<f64>()
                    .map_err(|e| format!("row {} column {}: {e}", n + 2, columns[c]))?;
                data[c].push(v);
            }
        }
        Ok(Recording { columns, data })
    }

    /// The rows, each in column order.
    pub fn rows(&self) -> Vec<Vec<f64>> {
        let n = self.data.first().map_or(0, Vec::len);
        (0..n)
            .map(|r| self.data.iter().map(|c| c[r]).collect())
            .collect()
    }

    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .position(|c| c == name)
            .map(|i| self.data[i].as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip() {
        let r = Row {
            t_s: 0.0002,
            gap_m: 0.006,
            current_a: f64::NAN,
            ..Row::default()
        };
        let mut s = header();
        r.write_csv(&mut s);
        let rec = Recording::parse(&s).unwrap();
        assert_eq!(rec.column("t_s").unwrap(), &[0.0002]);
        assert_eq!(rec.column("gap_m").unwrap(), &[0.006]);
        assert!(rec.column("current_a").unwrap()[0].is_nan());
        assert!(rec.column("nope").is_none());
        assert!(Recording::parse("a,b\n1\n").is_err());
    }
}
