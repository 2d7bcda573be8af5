#!/usr/bin/env python3
"""Reads a maglev MCAP recording with the Python `mcap` reader (what
Foxglove's own tooling uses) and its protobuf decoder
(`mcap-protobuf-support`), and prints a JSON summary for
tests/tests/mcap.rs: per channel its schema, encodings, message count,
whether its log times rise strictly (in file order) and equal each
message's own `t_s`, and the fields of its first message with their
values (NaN as null); and the file's metadata records.

Usage: read_mcap.py FILE.mcap
"""
import json
import math
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def as_dict(schema, channel, data, protobuf):
    """A message's fields and values: JSON as it is, protobuf through the
    decoder the schema in the file gives."""
    if channel.message_encoding == "json":
        return json.loads(data)
    message = protobuf.decoder_for(channel.message_encoding, schema)(data)
    out = {}
    for f in message.DESCRIPTOR.fields:
        v = getattr(message, f.name)
        out[f.name] = None if isinstance(v, float) and math.isnan(v) else v
    return out


def schema_ok(schema):
    """A JSON schema with properties, or a protobuf one that defines the
    message the schema names."""
    if schema is None:
        return False
    if schema.encoding == "jsonschema":
        return "properties" in json.loads(schema.data)
    from google.protobuf.descriptor_pb2 import FileDescriptorSet
    files = FileDescriptorSet.FromString(schema.data).file
    return any(f.package + "." + m.name == schema.name for f in files for m in f.message_type)


def main(path):
    channels = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            channels[ch.topic] = {
                "schema": schema.name if schema else None,
                "schema_encoding": schema.encoding if schema else None,
                "schema_ok": schema_ok(schema),
                "message_encoding": ch.message_encoding,
                "messages": 0,
                "increasing": True,
                "log_time_is_t_s": True,
                "fields": None,
                "first": None,
            }
        protobuf = DecoderFactory()
        last = {}
        for schema, ch, msg in reader.iter_messages(log_time_order=False):
            c = channels[ch.topic]
            c["messages"] += 1
            if ch.topic in last and msg.log_time <= last[ch.topic]:
                c["increasing"] = False
            last[ch.topic] = msg.log_time
            if msg.publish_time != msg.log_time:
                c["log_time_is_t_s"] = False
            body = as_dict(schema, ch, msg.data, protobuf)
            if round(body["t_s"] * 1e9) != msg.log_time and body["t_s"] > 0:
                c["log_time_is_t_s"] = False
            if c["fields"] is None:
                c["fields"] = sorted(body.keys())
                c["first"] = body
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    print(json.dumps({
        "library": header.library,
        "channels": channels,
        "metadata": metadata,
        "message_count": summary.statistics.message_count if summary.statistics else None,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
