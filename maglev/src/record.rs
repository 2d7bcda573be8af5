//! The recording of any rig: one CSV row per tick, in the rig's
//! [`Rig::COLUMNS`](crate::rigs::Rig::COLUMNS), written and read back.

use std::fmt::Write as _;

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

/// The header line of a recording with `columns`.
pub fn header(columns: &[&str]) -> String {
    let mut h = columns.join(",");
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
        let mut s = header(&["t_s", "gap_m", "current_a"]);
        write_csv(&[0.0002, 0.006, f64::NAN], &mut s);
        let rec = Recording::parse(&s).unwrap();
        assert_eq!(rec.column("t_s").unwrap(), &[0.0002]);
        assert_eq!(rec.column("gap_m").unwrap(), &[0.006]);
        assert!(rec.column("current_a").unwrap()[0].is_nan());
        assert!(rec.column("nope").is_none());
        assert!(Recording::parse("a,b\n1\n").is_err());
    }
}
