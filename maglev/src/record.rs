//! The recording of any rig: one CSV row per tick, in the rig's
//! [`RigRecording::COLUMNS`](crate::rigs::RigRecording::COLUMNS), written and read back.

/// Appends `values` as one CSV line (shortest round-trip decimal form, so
/// equal runs give equal bytes).
pub fn write_csv(values: &[f64], out: &mut String) {
    for (n, v) in values.iter().enumerate() {
        if n > 0 {
            out.push(',');
        }
        write_number(*v, out);
    }
    out.push('\n');
}

/// Appends `v` exactly as `format!("{v}")` writes it (the shortest digits
/// that read back to the same `f64`, in positional notation: `0.0000001`,
/// `602000000000000000000000`, `-0`, `NaN`, `inf`), twice as fast: zmij
/// finds the digits, and they are placed here as `Display` places them.
/// Where two shortest forms lie equally near `v` the two break the tie
/// differently (`1.0000076293945312` against `…313` for 1 + 2⁻¹⁷), so a
/// tie is left to `Display`.
pub fn write_number(v: f64, out: &mut String) {
    if !v.is_finite() {
        out.push_str(if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "inf"
        } else {
            "-inf"
        });
        return;
    }
    let mut buffer = zmij::Buffer::new();
    let text = buffer.format_finite(v);
    if is_tie(v, text) {
        use std::fmt::Write as _;
        let _ = write!(out, "{v}");
        return;
    }
    write_shortest(text, out);
}

/// Whether finite `v` lies exactly halfway between two of its shortest
/// forms, `text` being one. Its exact decimal value then has one digit
/// more than they have, the last a 5. A value with `k` bits after the
/// binary point, odd `m / 2^k`, is exactly `m·5^k / 10^k`: the digits of
/// `m·5^k`. Beyond k = 25 those are more than 18, one more than the
/// longest shortest form; an integer ties only beyond 2⁵³.
fn is_tie(v: f64, text: &str) -> bool {
    let bits = v.to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (mantissa, power) = if exponent == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), exponent - 1075)
    };
    if mantissa == 0 {
        return false;
    }
    let zeros = mantissa.trailing_zeros();
    let places = -(power + zeros as i32);
    if places <= 0 {
        return v.abs() >= 9_007_199_254_740_992.0;
    }
    if places > 25 {
        return false;
    }
    let exact = u128::from(mantissa >> zeros) * 5u128.pow(places as u32);
    exact.ilog10() + 1 == significant_digits(text) + 1
}

/// How many significant digits zmij's `text` has (`0.00120` → 2).
fn significant_digits(text: &str) -> u32 {
    let mantissa = text.split('e').next().unwrap_or(text).as_bytes();
    let digits = || mantissa.iter().filter(|b| b.is_ascii_digit());
    let leading = digits().take_while(|&&b| b == b'0').count();
    let trailing = digits().rev().take_while(|&&b| b == b'0').count();
    digits().count().saturating_sub(leading + trailing) as u32
}

/// [`write_number`] for zmij's `text` of a finite value that is no tie.
fn write_shortest(text: &str, out: &mut String) {
    // zmij writes `d.ddd`, `ddd.0` and `0.000ddd` as `Display` does, but
    // for the `.0`; and `d.ddde±x` where `Display` places the point.
    let Some(e) = text.find('e') else {
        out.push_str(text.strip_suffix(".0").unwrap_or(text));
        return;
    };
    let (mantissa, exponent) = (
        &text.as_bytes()[..e],
        parse_exponent(&text.as_bytes()[e + 1..]),
    );
    let (negative, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    // `d` or `d.ddd`: the digits, the point after the first of them.
    let mut digits = [0u8; 24];
    let mut n = 0usize;
    for &b in mantissa.iter().filter(|b| b.is_ascii_digit()) {
        if n < digits.len() {
            digits[n] = b;
            n += 1;
        }
    }
    let digits = &digits[..n];
    let point = 1 + exponent;
    let mut line = [0u8; 340];
    let mut k = 0usize;
    let mut put = |b: u8| {
        if k < line.len() {
            line[k] = b;
            k += 1;
        }
    };
    if negative {
        put(b'-');
    }
    let len = digits.len() as i32;
    if point <= 0 {
        put(b'0');
        put(b'.');
        (0..-point).for_each(|_| put(b'0'));
        digits.iter().for_each(|&d| put(d));
    } else if point >= len {
        digits.iter().for_each(|&d| put(d));
        (0..point - len).for_each(|_| put(b'0'));
    } else {
        digits[..point as usize].iter().for_each(|&d| put(d));
        put(b'.');
        digits[point as usize..].iter().for_each(|&d| put(d));
    }
    // Only ASCII digits, signs and points were put.
    out.push_str(std::str::from_utf8(&line[..k]).unwrap_or_default());
}

/// `+23`, `-7`, `308` as a number (zmij's exponents are at most three
/// digits).
fn parse_exponent(text: &[u8]) -> i32 {
    let (sign, digits) = match text.split_first() {
        Some((b'-', rest)) => (-1, rest),
        Some((b'+', rest)) => (1, rest),
        _ => (1, text),
    };
    sign * digits
        .iter()
        .fold(0i32, |e, &b| e * 10 + i32::from(b.wrapping_sub(b'0')))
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

    fn as_written(v: f64) -> String {
        let mut s = String::new();
        write_number(v, &mut s);
        s
    }

    #[test]
    fn a_number_is_written_as_display_writes_it() {
        let edges = [
            0.0,
            -0.0,
            1.0,
            -1.5,
            1e-7,
            1.0e-7 / 3.0,
            6.02e23,
            1e15,
            1e16,
            1e21,
            1e22,
            123456.0,
            0.000012345,
            12345678901234567.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.0 + 2f64.powi(-17),
            f64::from_bits(0x4317_9085_685d_83c9),
            0.25,
            9_007_199_254_740_993.0,
        ];
        for v in edges {
            assert_eq!(as_written(v), format!("{v}"), "{v:e}");
        }
        // Every exponent and sign, and the short decimals a run is full of.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for i in 0..400_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            assert_eq!(as_written(v), format!("{v}"), "bits {x:#x}");
            let short = (x % 2_000_001) as f64 * 10f64.powi(-((i % 12) as i32)) - 1000.0;
            assert_eq!(as_written(short), format!("{short}"), "{short:e}");
            // Few bits after the point: where the ties are.
            let few = (x >> 11) as f64 * 2f64.powi(-((i % 70) as i32));
            assert_eq!(as_written(few), format!("{few}"), "{few:e}");
        }
    }
}
