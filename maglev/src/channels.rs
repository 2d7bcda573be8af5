//! The recording's columns grouped into channels, as MCAP files and live
//! views (Foxglove) carry them; here the live views' encoding: one JSON
//! message per channel and tick, with a JSON schema that a viewer plots
//! without configuration (an MCAP recording carries the same fields in
//! protobuf, `maglev_stack::proto`, and `export` still reads JSON).
//!
//! A message is `{"t_s": …, "<column>": …, …}`, numbers in the shortest
//! form that reads back to the same `f64` (as the CSV writes them), so a
//! recording converts back to the CSV byte for byte. JSON has no NaN or
//! infinity: NaN (a value the tick lacks) is `null`, ±∞ the strings
//! `"inf"` and `"-inf"`.

use crate::rig::RigKind;
use crate::rigs::Rig;

/// One channel: a topic and the columns of [`RigRecording::COLUMNS`] it carries
/// (`t_s`, the first column, is in every message and named by none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// `state`, `measurement`, `command`, `drive`.
    pub topic: &'static str,
    pub columns: &'static [&'static str],
}

/// The name of a channel's schema: `maglev.<rig kind>.<topic>`.
pub fn schema_name<R: Rig>(channel: &Channel) -> String {
    schema_name_of(R::KIND, channel.topic)
}

/// [`schema_name`] of a topic of a rig known by its kind (telemetry), also
/// for topics that are no rig's columns (`processes`, `latency`).
pub fn schema_name_of(kind: RigKind, topic: &str) -> String {
    format!("maglev.{}.{topic}", kind.as_str())
}

/// The JSON schema of a channel's messages.
pub fn schema(channel: &Channel) -> serde_json::Value {
    let mut properties = serde_json::Map::new();
    properties.insert("t_s".into(), serde_json::json!({ "type": "number" }));
    for c in channel.columns {
        properties.insert(
            (*c).into(),
            serde_json::json!({ "type": ["number", "string", "null"] }),
        );
    }
    serde_json::json!({
        "type": "object",
        "properties": properties,
        "required": ["t_s"],
    })
}

/// Appends one value as JSON.
fn write_value(v: f64, out: &mut String) {
    if v.is_nan() {
        out.push_str("null");
    } else if v.is_infinite() {
        out.push_str(if v > 0.0 { "\"inf\"" } else { "\"-inf\"" });
    } else {
        crate::record::write_number(v, out);
    }
}

/// Writes (replacing `out`) the message of `channel` for `row`, a row of
/// `columns` (the rig's [`RigRecording::COLUMNS`]). Does not allocate once `out`
/// has grown to a message's size.
pub fn write_message(columns: &[&str], channel: &Channel, row: &[f64], out: &mut String) {
    let value = |name: &str| {
        columns
            .iter()
            .position(|c| *c == name)
            .and_then(|i| row.get(i).copied())
            .unwrap_or(f64::NAN)
    };
    out.clear();
    out.push_str("{\"t_s\":");
    write_value(row.first().copied().unwrap_or(f64::NAN), out);
    for c in channel.columns {
        out.push_str(",\"");
        out.push_str(c);
        out.push_str("\":");
        write_value(value(c), out);
    }
    out.push('}');
}

/// Reads a message of `channel` back into `row` (a row of `columns`):
/// `t_s` and the channel's columns are set, the others left alone.
pub fn read_message(
    columns: &[&str],
    channel: &Channel,
    message: &[u8],
    row: &mut [f64],
) -> Result<(), String> {
    let v: serde_json::Value =
        serde_json::from_slice(message).map_err(|e| format!("not a JSON message: {e}"))?;
    let obj = v
        .as_object()
        .ok_or_else(|| "a message is not a JSON object".to_string())?;
    let number = |name: &str| -> Result<f64, String> {
        match obj.get(name) {
            None => Err(format!("the message has no field '{name}'")),
            Some(serde_json::Value::Null) => Ok(f64::NAN),
            Some(serde_json::Value::String(s)) if s == "inf" => Ok(f64::INFINITY),
            Some(serde_json::Value::String(s)) if s == "-inf" => Ok(f64::NEG_INFINITY),
            Some(x) => x
                .as_f64()
                .ok_or_else(|| format!("field '{name}' is not a number: {x}")),
        }
    };
    for name in std::iter::once(&"t_s").chain(channel.columns) {
        let i = columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| format!("the rig has no column '{name}'"))?;
        if let Some(slot) = row.get_mut(i) {
            *slot = number(name)?;
        }
    }
    Ok(())
}

/// Checks that `channels` carry each of `columns` but `t_s` exactly once.
pub fn check_cover(columns: &[&str], channels: &[Channel]) -> Result<(), String> {
    for c in columns.iter().skip(1) {
        let n = channels
            .iter()
            .flat_map(|ch| ch.columns)
            .filter(|x| *x == c)
            .count();
        if n != 1 {
            return Err(format!("column '{c}' is in {n} channels"));
        }
    }
    for ch in channels {
        for c in ch.columns {
            if !columns.contains(c) {
                return Err(format!("channel '{}' names no column '{c}'", ch.topic));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigs::registry::Presentation;
    use crate::rigs::suspension::SuspensionRig;
    use crate::rigs::RigRecording;

    #[test]
    fn every_rig_s_channels_carry_each_column_once() {
        for kind in RigKind::ALL {
            let p = Presentation::for_kind(kind);
            check_cover(p.columns, p.channels).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        }
    }

    #[test]
    fn a_missing_or_doubled_column_is_found() {
        let cols = ["t_s", "a", "b"];
        let one = [Channel {
            topic: "state",
            columns: &["a"],
        }];
        assert!(check_cover(&cols, &one).unwrap_err().contains("'b'"));
        let two = [
            Channel {
                topic: "state",
                columns: &["a", "b"],
            },
            Channel {
                topic: "command",
                columns: &["b", "c"],
            },
        ];
        let e = check_cover(&cols, &two).unwrap_err();
        assert!(e.contains("'b' is in 2"), "{e}");
    }

    #[test]
    fn a_message_reads_back_to_the_same_bits() {
        let cols = ["t_s", "a", "b", "c", "d"];
        let ch = Channel {
            topic: "state",
            columns: &["a", "b", "c", "d"],
        };
        let row = [0.0002, 1.0e-7 / 3.0, f64::NAN, f64::NEG_INFINITY, -6.02e23];
        let mut text = String::new();
        write_message(&cols, &ch, &row, &mut text);
        assert_eq!(
            text,
            "{\"t_s\":0.0002,\"a\":0.000000033333333333333334,\"b\":null,\"c\":\"-inf\",\"d\":-602000000000000000000000}"
        );
        let mut back = [9.0; 5];
        read_message(&cols, &ch, text.as_bytes(), &mut back).unwrap();
        for (x, y) in row.iter().zip(back) {
            assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
        }
    }

    #[test]
    fn any_bit_pattern_reads_back() {
        let cols = ["t_s", "a"];
        let ch = Channel {
            topic: "state",
            columns: &["a"],
        };
        let (mut x, mut text, mut back) = (0x9e37_79b9_7f4a_7c15u64, String::new(), [0.0; 2]);
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            write_message(&cols, &ch, &[1.0, v], &mut text);
            read_message(&cols, &ch, text.as_bytes(), &mut back).unwrap();
            assert!(
                back[1].to_bits() == v.to_bits() || (v.is_nan() && back[1].is_nan()),
                "{v:e} read back as {:e}",
                back[1]
            );
        }
    }

    #[test]
    fn a_bad_message_is_refused_by_name() {
        let cols = ["t_s", "a"];
        let ch = Channel {
            topic: "state",
            columns: &["a"],
        };
        let mut row = [0.0; 2];
        let e = read_message(&cols, &ch, b"{\"t_s\":1}", &mut row).unwrap_err();
        assert!(e.contains("no field 'a'"), "{e}");
        let e = read_message(&cols, &ch, b"{\"t_s\":1,\"a\":true}", &mut row).unwrap_err();
        assert!(e.contains("'a' is not a number"), "{e}");
        assert!(read_message(&cols, &ch, b"[", &mut row).is_err());
    }

    #[test]
    fn the_schema_names_every_field() {
        let ch = SuspensionRig::CHANNELS[0];
        let s = schema(&ch);
        let props = s["properties"].as_object().unwrap();
        assert_eq!(props.len(), ch.columns.len() + 1);
        assert!(props.contains_key("gap_m"));
        assert_eq!(schema_name::<SuspensionRig>(&ch), "maglev.suspension.state");
    }
}
