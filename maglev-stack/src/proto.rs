//! The rig channels' MCAP messages in protobuf, the binary encoding
//! Foxglove, PlotJuggler and the `mcap` readers (`mcap-protobuf-support`)
//! decode from the schema the file carries.
//!
//! A channel's schema is a `FileDescriptorSet` of one file that defines
//! one message, named as the JSON schema of the live view is
//! ([`maglev::channels::schema_name_of`], `maglev.<kind>.<topic>`: package
//! `maglev.<kind>`, message `<topic>`). Its fields are all `double`: `t_s`
//! number 1, then the channel's columns, 2, 3, … in their order. A message
//! carries every field, in number order, zeros included (proto3 would
//! leave them out; writing them keeps each message's size and bytes a
//! function of the row alone), and NaN and ±∞ as they are: a row reads
//! back to the same bits.

use maglev::channels::Channel;
use prost::encoding::{decode_key, encode_key, skip_field, DecodeContext, WireType};
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// The MCAP schema encoding and message encoding of these channels.
pub const ENCODING: &str = "protobuf";

/// The largest field number a schema may give a channel's field when it
/// is read: far above any rig's columns, and small enough to index by.
const MAX_FIELD: usize = 1 << 12;

/// The fields of `channel`'s message, in number order (1, 2, …).
fn field_names(channel: &Channel) -> impl Iterator<Item = &'static str> {
    std::iter::once("t_s").chain(channel.columns.iter().copied())
}

/// The schema of `channel`'s messages, whose fully qualified name is
/// `schema_name` (`maglev.<kind>.<topic>`): a serialised
/// `FileDescriptorSet`.
pub fn schema(schema_name: &str, channel: &Channel) -> Vec<u8> {
    let (package, message) = schema_name
        .rsplit_once('.')
        .unwrap_or(("maglev", schema_name));
    let field = field_names(channel)
        .zip(1..)
        .map(|(name, number)| FieldDescriptorProto {
            name: Some(name.to_string()),
            number: Some(number),
            label: Some(Label::Optional as i32),
            r#type: Some(Type::Double as i32),
            json_name: Some(name.to_string()),
            ..FieldDescriptorProto::default()
        })
        .collect();
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some(format!("{}.proto", schema_name.replace('.', "/"))),
            package: Some(package.to_string()),
            message_type: vec![DescriptorProto {
                name: Some(message.to_string()),
                field,
                ..DescriptorProto::default()
            }],
            syntax: Some("proto3".to_string()),
            ..FileDescriptorProto::default()
        }],
    }
    .encode_to_vec()
}

/// Where each of a channel's fields sits in a row of the rig's columns,
/// found once so that encoding a row is a copy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fields {
    /// Index into the row of field number `n + 1`, if it is a column.
    at: Vec<Option<usize>>,
}

impl Fields {
    /// `channel`'s fields in rows of `columns` (the rig's
    /// `RigRecording::COLUMNS`, `t_s` first); a field the rig has no
    /// column for is refused by name.
    pub fn new(columns: &[&str], channel: &Channel) -> Result<Fields, String> {
        let at = field_names(channel)
            .map(|name| {
                columns
                    .iter()
                    .position(|c| *c == name)
                    .map(Some)
                    .ok_or_else(|| format!("the rig has no column '{name}'"))
            })
            .collect::<Result<_, _>>()?;
        Ok(Fields { at })
    }

    /// The fields as a recording's `schema` (named `schema_name`) numbers
    /// them, for reading its messages into rows of `columns`: each of
    /// `channel`'s fields must be there, as a `double`; fields of other
    /// names are skipped.
    pub fn from_schema(
        columns: &[&str],
        channel: &Channel,
        schema_name: &str,
        schema: &[u8],
    ) -> Result<Fields, String> {
        let set = FileDescriptorSet::decode(schema)
            .map_err(|e| format!("its schema is not a protobuf FileDescriptorSet: {e}"))?;
        let message = set
            .file
            .iter()
            .flat_map(|f| {
                f.message_type
                    .iter()
                    .map(move |m| (format!("{}.{}", f.package(), m.name()), m))
            })
            .find(|(name, _)| name == schema_name)
            .map(|(_, m)| m)
            .ok_or_else(|| format!("its schema defines no message {schema_name}"))?;
        let mut at = Vec::new();
        for name in field_names(channel) {
            let f = message
                .field
                .iter()
                .find(|f| f.name() == name)
                .ok_or_else(|| format!("its schema has no field '{name}'"))?;
            if f.r#type() != Type::Double {
                return Err(format!("its field '{name}' is not a double"));
            }
            let number = usize::try_from(f.number())
                .ok()
                .filter(|n| (1..=MAX_FIELD).contains(n))
                .ok_or_else(|| format!("its field '{name}' has number {}", f.number()))?;
            if at.len() < number {
                at.resize(number, None);
            }
            at[number - 1] = columns.iter().position(|c| *c == name);
        }
        Ok(Fields { at })
    }

    /// Appends the message of `row` to `out`; a value the row lacks is
    /// NaN. Does not allocate where `out` has room for it.
    pub fn encode(&self, row: &[f64], out: &mut Vec<u8>) {
        for (tag, i) in (1..).zip(&self.at) {
            encode_key(tag, WireType::SixtyFourBit, out);
            let v = i.and_then(|i| row.get(i)).copied().unwrap_or(f64::NAN);
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// Reads a message back into `row`: its fields' columns are set (a
    /// field the message leaves out is 0, as protobuf has it), the others
    /// left alone. Fields of other numbers are skipped; a field of ours
    /// that is not a `double` is refused.
    pub fn decode(&self, mut message: &[u8], row: &mut [f64]) -> Result<(), String> {
        for i in self.at.iter().flatten() {
            if let Some(v) = row.get_mut(*i) {
                *v = 0.0;
            }
        }
        while !message.is_empty() {
            let (tag, wire) =
                decode_key(&mut message).map_err(|e| format!("not a protobuf message: {e}"))?;
            let slot = usize::try_from(tag)
                .ok()
                .and_then(|t| t.checked_sub(1))
                .and_then(|k| self.at.get(k).copied().flatten());
            let Some(i) = slot else {
                skip_field(wire, tag, &mut message, DecodeContext::default())
                    .map_err(|e| format!("not a protobuf message: {e}"))?;
                continue;
            };
            if wire != WireType::SixtyFourBit {
                return Err(format!("field {tag} is not a double (wire type {wire:?})"));
            }
            let Some((bytes, rest)) = message.split_first_chunk::<8>() else {
                return Err(format!("field {tag} is cut short"));
            };
            if let Some(v) = row.get_mut(i) {
                *v = f64::from_le_bytes(*bytes);
            }
            message = rest;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COLUMNS: [&str; 5] = ["t_s", "a", "b", "c", "d"];
    const CHANNEL: Channel = Channel {
        topic: "state",
        columns: &["d", "a", "c"],
    };

    #[test]
    fn a_message_holds_each_field_as_a_double_in_number_order() {
        let f = Fields::new(&COLUMNS, &CHANNEL).expect("fields");
        let mut out = Vec::new();
        f.encode(&[0.5, 1.0, 2.0, 0.0, -3.0], &mut out);
        let mut want = vec![0x09];
        want.extend_from_slice(&0.5f64.to_le_bytes());
        want.push(0x11);
        want.extend_from_slice(&(-3.0f64).to_le_bytes());
        want.push(0x19);
        want.extend_from_slice(&1.0f64.to_le_bytes());
        want.push(0x21);
        want.extend_from_slice(&0.0f64.to_le_bytes());
        assert_eq!(out, want);
    }

    #[test]
    fn a_message_reads_back_to_the_same_bits() {
        let f = Fields::new(&COLUMNS, &CHANNEL).expect("fields");
        let row = [0.0002, 1.0e-7 / 3.0, 7.0, f64::NEG_INFINITY, f64::NAN];
        let mut out = Vec::new();
        f.encode(&row, &mut out);
        let mut back = [9.0; 5];
        f.decode(&out, &mut back).expect("decodes");
        assert_eq!(back[2], 9.0, "a column of another channel is left alone");
        for i in [0, 1, 3, 4] {
            assert!(
                row[i].to_bits() == back[i].to_bits(),
                "{i}: {} {}",
                row[i],
                back[i]
            );
        }
    }

    #[test]
    fn fields_of_other_numbers_are_skipped_and_a_wrong_type_refused() {
        let f = Fields::new(&COLUMNS, &CHANNEL).expect("fields");
        let mut row = [9.0; 5];
        // Field 7 as a varint (skipped), then t_s.
        let mut message = vec![0x38, 0x96, 0x01, 0x09];
        message.extend_from_slice(&2.5f64.to_le_bytes());
        f.decode(&message, &mut row).expect("decodes");
        assert_eq!(row, [2.5, 0.0, 9.0, 0.0, 0.0]);
        let e = f.decode(&[0x10, 0x01], &mut row).unwrap_err();
        assert!(e.contains("field 2 is not a double"), "{e}");
        let e = f.decode(&[0x09, 0x00, 0x01], &mut row).unwrap_err();
        assert!(e.contains("cut short"), "{e}");
        let e = Fields::new(&["t_s", "a"], &CHANNEL).unwrap_err();
        assert!(e.contains("'d'"), "{e}");
    }

    #[test]
    fn a_recording_s_schema_gives_the_numbers_its_messages_are_read_by() {
        let name = "maglev.bearing.state";
        let ours = schema(name, &CHANNEL);
        let f = Fields::from_schema(&COLUMNS, &CHANNEL, name, &ours).expect("our own schema");
        assert_eq!(f, Fields::new(&COLUMNS, &CHANNEL).expect("fields"));
        // Another writer's numbering, with a field of its own: read by it.
        let mut set = FileDescriptorSet::decode(ours.as_slice()).expect("set");
        let fields = &mut set.file[0].message_type[0].field;
        fields.reverse();
        for (f, n) in fields.iter_mut().zip([40, 30, 20, 10]) {
            f.number = Some(n);
        }
        let mut extra = fields[0].clone();
        extra.name = Some("other".into());
        extra.number = Some(5);
        fields.push(extra);
        let theirs = set.encode_to_vec();
        let f = Fields::from_schema(&COLUMNS, &CHANNEL, name, &theirs).expect("their schema");
        let mut message = Vec::new();
        for (n, v) in [(10u32, 0.5f64), (5, 8.0), (40, -3.0), (20, 1.0)] {
            encode_key(n, WireType::SixtyFourBit, &mut message);
            message.extend_from_slice(&v.to_le_bytes());
        }
        let mut row = [9.0; 5];
        f.decode(&message, &mut row).expect("decodes");
        // c is 40, a 30 (left out: 0), d 20, t_s 10; 5 is not ours.
        assert_eq!(row, [0.5, 0.0, 9.0, -3.0, 1.0]);
        set.file[0].message_type[0].field.remove(1);
        let e = Fields::from_schema(&COLUMNS, &CHANNEL, name, &set.encode_to_vec()).unwrap_err();
        assert!(e.contains("no field 'a'"), "{e}");
        let e = Fields::from_schema(&COLUMNS, &CHANNEL, "maglev.bearing.drive", &ours).unwrap_err();
        assert!(e.contains("no message maglev.bearing.drive"), "{e}");
        let e = Fields::from_schema(&COLUMNS, &CHANNEL, name, b"{}").unwrap_err();
        assert!(e.contains("not a protobuf"), "{e}");
    }

    #[test]
    fn the_schema_names_the_message_as_the_channel_s_schema() {
        let bytes = schema("maglev.bearing.state", &CHANNEL);
        let set = FileDescriptorSet::decode(bytes.as_slice()).expect("a descriptor set");
        let file = &set.file[0];
        assert_eq!(file.package(), "maglev.bearing");
        assert_eq!(file.name(), "maglev/bearing/state.proto");
        let m = &file.message_type[0];
        assert_eq!(m.name(), "state");
        let fields: Vec<(&str, i32)> = m.field.iter().map(|f| (f.name(), f.number())).collect();
        assert_eq!(fields, [("t_s", 1), ("d", 2), ("a", 3), ("c", 4)]);
        assert!(m.field.iter().all(|f| f.r#type() == Type::Double));
    }
}
