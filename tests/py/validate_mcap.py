#!/usr/bin/env python3
"""Independent check of MCAP files written by sdftrack.

Usage: python3 tests/py/validate_mcap.py [--schemas DIR] [--compression NAME] FILE...

For each file, with the PyPI packages `mcap`, `jsonschema` and `mcap-ros2-support` (the
latter two only when the files need them; lz4 and zstd chunks need `lz4` and `zstandard`):
  * reads it through the summary (make_reader(f, validate_crcs=True), iter_messages), which
    checks every chunk CRC, and again linearly (StreamReader, validate_crcs=True), which also
    checks the data-section CRC; both must see the same messages;
  * decodes every JSON message and validates it against its channel's schema as stored in the
    file and, when a schema directory is in use, against the file of that name there
    (foxglove.PointCloud -> DIR/PointCloud.json);
  * decodes every CDR message against its `ros2msg` schema with `mcap-ros2-support` and checks
    what sdftrack writes: MarkerArray markers (CUBE with a positive size, TRIANGLE_LIST in a
    locked frame with whole triangles, DELETE), TFMessage transforms (unit quaternions);
  * with --compression, requires every chunk to use it ("none" = uncompressed).
The schema directory defaults to ../shared/schemas/foxglove relative to the repository root,
when it exists. Prints "FILE: N messages on K channels valid" per file; exits 1 on any failure.
"""

import argparse
import json
import os
import sys

try:
    import jsonschema
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap.records import Message
except ImportError as e:  # pragma: no cover - environment problem, not a file problem
    sys.exit(f"validate_mcap: missing package ({e}); run: pip install mcap jsonschema")


REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_SCHEMAS = os.path.join(REPO_ROOT, "..", "shared", "schemas", "foxglove")


class Invalid(Exception):
    """A file failed a check; the message says which and where."""


def make_validator(schema):
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def first_error(validator, instance):
    best = jsonschema.exceptions.best_match(validator.iter_errors(instance))
    if best is None:
        return None
    path = "/".join(str(p) for p in best.absolute_path) or "(root)"
    return f"{path}: {best.message}"


def check_ros2(where, schema, message):
    """Decodes a CDR message against its schema; checks the messages sdftrack writes."""
    try:
        from mcap_ros2.decoder import DecoderFactory
    except ImportError as e:
        raise Invalid(f"{where}: CDR message, but no mcap-ros2-support to decode it ({e})")
    decoder = DecoderFactory().decoder_for("cdr", schema)
    if decoder is None:
        raise Invalid(f"{where}: no CDR decoder for schema {schema.name}")
    try:
        msg = decoder(message.data)
    except Exception as e:
        raise Invalid(f"{where}: CDR does not decode as {schema.name}: {type(e).__name__}: {e}")
    if schema.name == "visualization_msgs/msg/MarkerArray":
        if not msg.markers:
            raise Invalid(f"{where}: empty MarkerArray")
        for m in msg.markers:
            at = f"{where}: marker {m.ns}/{m.id}"
            if m.action == 2:
                continue
            if m.action != 0:
                raise Invalid(f"{at}: action {m.action}")
            q = m.pose.orientation
            if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 1e-6:
                raise Invalid(f"{at}: orientation is not a unit quaternion")
            if m.type == 1:
                if not (m.scale.x > 0 and m.scale.y > 0 and m.scale.z > 0):
                    raise Invalid(f"{at}: cube of size {m.scale}")
            elif m.type == 11:
                if not m.points or len(m.points) % 3 != 0:
                    raise Invalid(f"{at}: {len(m.points)} triangle corners")
                if not m.frame_locked:
                    raise Invalid(f"{at}: a shape in an object frame must be frame_locked")
            else:
                raise Invalid(f"{at}: type {m.type}, sdftrack writes CUBE (1) and TRIANGLE_LIST (11)")
            if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec != message.log_time:
                raise Invalid(f"{at}: stamp differs from the log time")
    elif schema.name == "tf2_msgs/msg/TFMessage":
        for t in msg.transforms:
            q = t.transform.rotation
            if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 1e-6:
                raise Invalid(f"{where}: transform {t.child_frame_id} has no unit quaternion")
    return schema.name


def validate_file(path, schema_dir, compression=None):
    stored = {}  # schema id -> validator from the file
    external = {}  # schema name -> validator from schema_dir
    channels = set()
    count = 0
    non_json = 0
    cdr = {}
    seen = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        used = sorted({c.compression or "none" for c in summary.chunk_indexes}) if summary else []
        if compression is not None and used != [compression]:
            raise Invalid(f"chunks are {used or 'absent'}, expected {compression}")
        for schema, channel, message in reader.iter_messages():
            count += 1
            channels.add(channel.id)
            seen.append((channel.id, message.log_time, message.sequence))
            where = f"{channel.topic} at log time {message.log_time}"
            if channel.message_encoding == "cdr" and schema is not None and schema.encoding == "ros2msg":
                name = check_ros2(where, schema, message)
                cdr[name] = cdr.get(name, 0) + 1
                continue
            if channel.message_encoding != "json":
                non_json += 1
                continue
            try:
                value = json.loads(message.data)
            except ValueError as e:
                raise Invalid(f"{where}: message is not JSON ({e})")
            if schema is None or schema.encoding != "jsonschema":
                raise Invalid(f"{where}: JSON message without a jsonschema schema")
            if schema.id not in stored:
                try:
                    stored[schema.id] = make_validator(json.loads(schema.data))
                except Exception as e:
                    raise Invalid(f"{where}: stored schema {schema.name} is not a JSON schema ({e})")
            err = first_error(stored[schema.id], value)
            if err:
                raise Invalid(f"{where}: invalid against the stored {schema.name}: {err}")
            if schema_dir is not None:
                if schema.name not in external:
                    short = schema.name.split(".", 1)[-1]
                    file = os.path.join(schema_dir, short + ".json")
                    if not os.path.exists(file):
                        raise Invalid(f"{where}: no schema file {file} for {schema.name}")
                    with open(file) as sf:
                        external[schema.name] = make_validator(json.load(sf))
                err = first_error(external[schema.name], value)
                if err:
                    raise Invalid(f"{where}: invalid against {schema.name} in {schema_dir}: {err}")
        metadata = sum(1 for _ in reader.iter_metadata())
    # Linear pass: data-section CRC, and the same messages as the indexed pass.
    linear = []
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Message):
                linear.append((record.channel_id, record.log_time, record.sequence))
    if sorted(linear) != sorted(seen):
        raise Invalid(
            f"the summary-indexed read saw {len(seen)} messages, the linear read {len(linear)}"
        )
    extra = f", {non_json} neither JSON nor CDR (not checked)" if non_json else ""
    if cdr:
        extra += ", CDR decoded: " + ", ".join(f"{n} {k}" for k, n in sorted(cdr.items()))
    chunks = "/".join(used) or "no"
    return f"{count} messages on {len(channels)} channels valid, {chunks} chunks ({metadata} metadata records{extra})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--schemas", metavar="DIR", help="directory of Foxglove JSON schemas")
    ap.add_argument("--compression", metavar="NAME", help="require every chunk to use it (none, zstd, lz4)")
    ap.add_argument("files", nargs="+", metavar="FILE")
    args = ap.parse_args()
    schema_dir = args.schemas
    if schema_dir is None and os.path.isdir(DEFAULT_SCHEMAS):
        schema_dir = os.path.normpath(DEFAULT_SCHEMAS)
    if schema_dir is not None and not os.path.isdir(schema_dir):
        print(f"validate_mcap: schema directory {schema_dir} does not exist", file=sys.stderr)
        return 2
    print(
        f"validate_mcap: schemas {'from ' + schema_dir if schema_dir else 'stored in the files only'}",
        file=sys.stderr,
    )
    failed = False
    for path in args.files:
        try:
            print(f"{path}: {validate_file(path, schema_dir, args.compression)}")
        except Invalid as e:
            failed = True
            print(f"{path}: INVALID: {e}")
        except Exception as e:  # the mcap package's CRC, EOF and format errors
            failed = True
            print(f"{path}: INVALID: {type(e).__name__}: {e}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
