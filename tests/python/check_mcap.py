"""Reads an mpf recording with the official Python `mcap` package, as a user's tools would.

Checks: the summary is present, message counts per topic, every mpf JSON message validates
against the JSON schema embedded in its channel, every protobuf message (our channels and the
Foxglove views) decodes with the schema its channel carries, as the Foxglove app reads it, and our
protobuf channels decode with `mcap-protobuf-support`'s decoder too, as a Python user reads them.

With --no-summary the file may have none (a writer killed with SIGKILL leaves a complete file
without one): its messages are read with the same default reader, from the data section.

Usage: check_mcap.py FILE [--no-summary] [--expect-topic TOPIC --expect-count N]
"""

import argparse
import json
import sys

import jsonschema
from mcap.reader import make_reader

from foxglove_proto import message_class


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("file")
    parser.add_argument("--expect-topic")
    parser.add_argument("--expect-count", type=int)
    parser.add_argument("--no-summary", action="store_true")
    args = parser.parse_args()

    with open(args.file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None and not args.no_summary:
            print(f"{args.file}: no summary section", file=sys.stderr)
            return 1
        if summary is not None and args.no_summary:
            print(f"{args.file}: a summary section where none was expected", file=sys.stderr)
            return 1
        counts = {}
        validators = {}
        proto_topics = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema is not None and schema.encoding == "protobuf":
                proto_topics[channel.topic] = schema.name.startswith("mpf.")
                if schema.id not in validators:
                    validators[schema.id] = message_class(schema.name, schema.data)
                try:
                    decoded = validators[schema.id].FromString(message.data)
                except Exception as e:  # noqa: BLE001 - any decode failure is the finding
                    print(f"{channel.topic} ({schema.name}): does not decode: {e}", file=sys.stderr)
                    return 1
                if schema.name == "foxglove.FrameTransforms" and not decoded.transforms:
                    print(f"{channel.topic}: a FrameTransforms without transforms", file=sys.stderr)
                    return 1
                continue
            if schema is None or schema.encoding != "jsonschema":
                continue
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            body = json.loads(message.data)
            errors = list(validators[schema.id].iter_errors(body))
            if errors:
                print(f"{channel.topic} ({schema.name}): {errors[0].message}", file=sys.stderr)
                return 1
    ours = sorted(t for t, encoding in proto_topics.items() if encoding)
    if ours:
        from mcap_protobuf.decoder import DecoderFactory

        decoded = 0
        with open(args.file, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, message in reader.iter_decoded_messages(topics=ours):
                if not hasattr(message, "trace"):
                    print(f"{channel.topic}: mcap-protobuf-support gave a message without its trace", file=sys.stderr)
                    return 1
                decoded += 1
        if decoded != sum(counts[t] for t in ours):
            print(f"mcap-protobuf-support decoded {decoded} messages of {ours}", file=sys.stderr)
            return 1
    if summary is None:
        print(f"{args.file}: no summary, {sum(counts.values())} messages; per topic: {counts}")
    stats = summary.statistics if summary is not None else None
    if stats is not None:
        print(f"{args.file}: {stats.message_count} messages, {len(summary.channels)} channels; per topic: {counts}")
    if stats is not None and stats.message_count != sum(counts.values()):
        print("summary message count disagrees with the messages read", file=sys.stderr)
        return 1
    if args.expect_topic is not None:
        got = counts.get(args.expect_topic, 0)
        if args.expect_count is not None and got != args.expect_count:
            print(f"{args.expect_topic}: expected {args.expect_count} messages, read {got}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
