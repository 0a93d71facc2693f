"""Read a kata episode with Python's mcap + mcap-ros2-support, as Foxglove or
`ros2 bag` would: every message decoded through the schema in the file.

usage: mcap_read.py EPISODE.mcap
prints one JSON line per message:
  {"topic", "schema", "log_time", "publish_time", "fields": {...}}
then one line {"metadata": {name: {key: value}}}.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(msg):
    out = {}
    for name in msg.__slots__:
        v = getattr(msg, name)
        if hasattr(v, "__slots__"):
            v = plain(v)
        elif isinstance(v, (bytes, bytearray)):
            v = list(v)
        elif isinstance(v, (list, tuple)):
            v = [plain(x) if hasattr(x, "__slots__") else x for x in v]
        out[name] = v
    return out


def main():
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2", header.profile
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg", schema.encoding
            assert channel.message_encoding == "cdr", channel.message_encoding
            print(json.dumps({
                "topic": channel.topic,
                "schema": schema.name,
                "log_time": message.log_time,
                "publish_time": message.publish_time,
                "fields": plain(decoded),
            }))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        print(json.dumps({"metadata": meta}))


if __name__ == "__main__":
    main()
