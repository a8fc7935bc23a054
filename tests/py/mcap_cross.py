#!/usr/bin/env python3
"""Cross-implementation check of wormtouch's MCAP session layout (recordings/README.md)
with the official Python `mcap` + `mcap-protobuf-support` packages.

    mcap_cross.py read FILE EXPECT.json   decode a session wormtouch wrote; check values
    mcap_cross.py write FILE              write a session from the documented layout

Run by tests/mcap/python.rs. Nothing here imports wormtouch code: the schema below is
built from the layout document alone.
"""
import json
import struct
import sys

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_protobuf.decoder import DecoderFactory


def rotl(x, n):
    return ((x << n) | (x >> (64 - n))) & 0xFFFFFFFFFFFFFFFF


def bits(v):
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def read(path, expect_path):
    expect = json.load(open(expect_path))
    samples = {}
    units = {}
    sweeps = 0
    last_t = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic == "/sweeps":
                assert schema.name == "wormtouch.SweepMarker", schema.name
                assert decoded.start_ns == message.log_time
                sweeps += 1
                continue
            assert schema.name == "wormtouch.SampleBlock", schema.name
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            assert decoded.t0_ns == message.log_time, (decoded.t0_ns, message.log_time)
            assert decoded.dt_ns > 0
            samples.setdefault(channel.topic, []).extend(decoded.samples)
            units[channel.topic] = channel.metadata.get("unit")
            assert message.log_time >= last_t.get(channel.topic, 0), "log time goes back"
            last_t[channel.topic] = message.log_time
        metadata = {}
        for m in reader.iter_metadata():
            metadata.setdefault(m.name, []).append(m.metadata)
        attachments = [a.name for a in reader.iter_attachments()]
    for topic, want in expect.items():
        got = samples.get(topic, [])
        assert len(got) == want["count"], (topic, len(got), want["count"])
        x = 0
        for v in got:
            x = x ^ rotl(bits(v), 7) ^ 0x5BD1E995
        assert str(x) == want["xor"], (topic, "sample bits differ")
        assert got[0] == want["first"] and got[-1] == want["last"], topic
    assert units["/current"] == "A", units
    assert len(metadata.get("wormtouch.cell", [])) == 2, metadata.keys()
    assert len(metadata.get("wormtouch.series", [])) == 4
    assert metadata["wormtouch.rig"][0]["volts_per_um"] == "0.418"
    print(f"topics {len(samples)} sweeps {sweeps} attachments {len(attachments)}")
    for topic in sorted(samples):
        print(f"  {topic}: {len(samples[topic])} samples, unit {units[topic]}")


def layout_descriptor():
    """wormtouch/session.proto as the layout document states it."""
    fdp = descriptor_pb2.FileDescriptorProto()
    fdp.name = "wormtouch/session.proto"
    fdp.package = "wormtouch"
    fdp.syntax = "proto3"
    F = descriptor_pb2.FieldDescriptorProto
    opt, rep = F.LABEL_OPTIONAL, F.LABEL_REPEATED
    block = fdp.message_type.add(name="SampleBlock")
    for name, num, label, ty in [
        ("t0_ns", 1, opt, F.TYPE_UINT64),
        ("dt_ns", 2, opt, F.TYPE_UINT64),
        ("samples", 3, rep, F.TYPE_DOUBLE),
        ("sample_interval_s", 4, opt, F.TYPE_DOUBLE),
    ]:
        block.field.add(name=name, number=num, label=label, type=ty)
    marker = fdp.message_type.add(name="SweepMarker")
    for name, num, ty in [
        ("group", 1, F.TYPE_UINT32),
        ("series", 2, F.TYPE_UINT32),
        ("sweep", 3, F.TYPE_UINT32),
        ("label", 4, F.TYPE_STRING),
        ("start_ns", 5, F.TYPE_UINT64),
        ("end_ns", 6, F.TYPE_UINT64),
    ]:
        marker.field.add(name=name, number=num, label=opt, type=ty)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(fdp)
    cls = lambda n: message_factory.GetMessageClass(pool.FindMessageTypeByName(n))
    return fds.SerializeToString(), cls("wormtouch.SampleBlock"), cls("wormtouch.SweepMarker")


def write(path):
    schema_data, SampleBlock, SweepMarker = layout_descriptor()
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="mcap_cross.py")
        block_schema = w.register_schema("wormtouch.SampleBlock", "protobuf", schema_data)
        marker_schema = w.register_schema("wormtouch.SweepMarker", "protobuf", schema_data)
        sweeps = w.register_channel("/sweeps", "protobuf", marker_schema)
        cur = w.register_channel(
            "/current", "protobuf", block_schema,
            {"kind": "current", "label": "Imon", "unit": "A"})
        cmd = w.register_channel(
            "/command", "protobuf", block_schema,
            {"kind": "command", "label": "stim", "unit": "V"})
        w.add_metadata("wormtouch.session", {"synthetic": "true", "layout_version": "1"})
        w.add_metadata("wormtouch.rig", {"volts_per_um": "0.418"})
        w.add_metadata("wormtouch.cell", {
            "group": "0", "label": "py cell", "worm": "py-worm", "neuron": "ALM",
            "series_resistance_mohm": "95.5", "holding_mv": "-60", "synthetic": "true"})
        w.add_metadata("wormtouch.series", {"group": "0", "series": "0", "label": "py steps"})
        w.add_attachment(0, 0, "protocol/py.toml", "application/toml", b'name = "py"\n')
        dt_ns = 50_000
        seq = 0
        for sweep in range(2):
            start = sweep * 1_500_000_000
            m = SweepMarker(group=0, series=0, sweep=sweep, label=f"sweep {sweep + 1}",
                            start_ns=start, end_ns=0)
            w.add_message(sweeps, start, m.SerializeToString(), start, sweep)
            for b in range(4):  # four blocks of 250 samples
                t0 = start + b * 250 * dt_ns
                idx = range(b * 250, (b + 1) * 250)
                c = SampleBlock(t0_ns=t0, dt_ns=dt_ns, samples=[1e-12 * (i % 50) for i in idx])
                w.add_message(cur, t0, c.SerializeToString(), t0, seq)
                s = SampleBlock(t0_ns=t0, dt_ns=dt_ns,
                                samples=[0.418 * 5.0 if i >= 200 else 0.0 for i in idx])
                w.add_message(cmd, t0, s.SerializeToString(), t0, seq)
                seq += 1
        w.finish()


if __name__ == "__main__":
    if sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3])
    elif sys.argv[1] == "write":
        write(sys.argv[2])
    else:
        sys.exit("usage: mcap_cross.py read FILE EXPECT.json | write FILE")
