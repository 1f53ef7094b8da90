#!/usr/bin/env python3
"""Rewrites an MCAP file with the Python `mcap` writer and a chosen chunk compression.

Usage: python3 tests/py/rewrite_mcap.py IN.mcap OUT.mcap --compression lz4|zstd|none

Every schema, channel, message (log and publish time, sequence) and metadata record is copied
through the independent writer (lz4 through the `lz4` package's frame format with linked
blocks, zstd through `zstandard`), so sdftrack's readers are checked against files another
library compressed. Prints one line with the output's size and compression; exits 1 on error.
"""

import argparse
import sys

try:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
except ImportError as e:  # pragma: no cover - environment problem
    sys.exit(f"rewrite_mcap: missing package ({e}); run: pip install mcap lz4 zstandard")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--compression", choices=["lz4", "zstd", "none"], required=True)
    args = ap.parse_args()
    kind = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}
    try:
        with open(args.input, "rb") as f, open(args.output, "wb") as out:
            reader = make_reader(f, validate_crcs=True)
            w = Writer(out, compression=kind[args.compression])
            w.start(profile="", library="python mcap (tests/py/rewrite_mcap.py)")
            schemas = {}
            channels = {}
            count = 0
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                if channel.id not in channels:
                    channels[channel.id] = w.register_channel(
                        channel.topic,
                        channel.message_encoding,
                        schemas.get(channel.schema_id, 0),
                        channel.metadata,
                    )
                w.add_message(
                    channels[channel.id],
                    message.log_time,
                    message.data,
                    message.publish_time,
                    message.sequence,
                )
                count += 1
            for m in reader.iter_metadata():
                w.add_metadata(m.name, m.metadata)
            w.finish()
    except Exception as e:
        print(f"rewrite_mcap: {args.input} -> {args.output}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    import os

    print(f"{args.output}: {count} messages, {os.path.getsize(args.output)} bytes, {args.compression} chunks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
