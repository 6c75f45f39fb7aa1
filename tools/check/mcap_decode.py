"""Decode every message of a gradeflow recording with the reference Python `mcap` library
(independent of the Rust writer): tensor messages by their documented layout, Foxglove
views by their schemas (protobuf, from the descriptors in the file) and JSON.

    pip install mcap mcap-protobuf-support numpy     # in a venv
    python3 tools/check/mcap_decode.py rec.mcap

Prints per topic the message count and what the last message decoded to; exits non-zero
on any message that does not decode.
"""

import json
import sys
from collections import Counter

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

DTYPES = {1: "u1", 2: "<u2", 3: "<i2", 4: "<i4", 5: "<u4", 6: "<u8", 7: "<f4", 8: "<f8", 9: "<c8"}


def tensor(data: bytes):
    version = int.from_bytes(data[0:2], "little")
    assert version == 1, f"header version {version}"
    dtype, rank = data[2], data[3]
    shape = tuple(int(d) for d in np.frombuffer(data[8:56], "<u8")[:rank])
    frame_id = int.from_bytes(data[56:64], "little")
    array = np.frombuffer(data[96:], DTYPES[dtype]).reshape(shape)
    return frame_id, array


def main(path: str) -> int:
    counts: Counter = Counter()
    last = {}
    last_frame = {}
    bad = 0
    protobuf = DecoderFactory()
    decoders = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            try:
                if channel.message_encoding == "gradeflow.tensor.v1":
                    frame_id, array = tensor(message.data)
                    prev = last_frame.get(channel.topic)
                    assert prev is None or frame_id > prev, f"frame {frame_id} after {prev}"
                    last_frame[channel.topic] = frame_id
                    last[channel.topic] = f"frame {frame_id} {array.dtype}{list(array.shape)}"
                elif channel.message_encoding == "json":
                    last[channel.topic] = "json keys " + ",".join(json.loads(message.data))
                elif channel.message_encoding == "protobuf":
                    if channel.id not in decoders:
                        decoders[channel.id] = protobuf.decoder_for("protobuf", schema)
                    m = decoders[channel.id](message.data)
                    if schema.name == "foxglove.RawImage":
                        assert len(m.data) == m.step * m.height
                        last[channel.topic] = f"RawImage {m.width}x{m.height} {m.encoding}"
                    elif schema.name == "foxglove.CompressedImage":
                        last[channel.topic] = f"CompressedImage {m.format} {len(m.data)} bytes"
                    elif schema.name == "foxglove.PointCloud":
                        last[channel.topic] = f"PointCloud {len(m.data) // m.point_stride} points"
                    else:
                        last[channel.topic] = schema.name
                else:
                    raise ValueError(f"unknown encoding {channel.message_encoding}")
            except Exception as e:  # noqa: BLE001 - report every undecodable message
                bad += 1
                print(f"{channel.topic}: message {counts[channel.topic]}: {e}")
    for topic in sorted(counts):
        print(f"{topic:28} {counts[topic]:7} messages, last: {last.get(topic)}")
    if summary is not None and summary.statistics is not None:
        print(f"summary: {summary.statistics.message_count} messages")
    print(f"{sum(counts.values())} messages, {bad} undecodable")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
