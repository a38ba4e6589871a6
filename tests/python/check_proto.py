"""Checks mpf's protobuf view with Google's protobuf, an independent implementation: each
pinned `bus-types/tests/views/<type>.pb.hex` (the schema as a FileDescriptorSet, then three
samples) must decode with that schema to the very values of the JSON view's lines in
`<type>.json` (the same three samples).

    python3 tests/python/check_proto.py bus-types/tests/views
"""

import glob
import json
import math
import os
import sys

from google.protobuf import json_format

from foxglove_proto import message_class


def same(decoded, expected, path):
    """The JSON view's value against protobuf's dict (64-bit integers as strings, NaN as
    "NaN", floats as floats)."""
    if isinstance(expected, dict):
        for key, value in expected.items():
            assert key in decoded, f"{path}.{key}: missing from the protobuf message"
            same(decoded[key], value, f"{path}.{key}")
    elif isinstance(expected, list):
        assert isinstance(decoded, list) and len(decoded) == len(expected), f"{path}: {decoded!r} vs {expected!r}"
        for i, (d, e) in enumerate(zip(decoded, expected)):
            same(d, e, f"{path}[{i}]")
    elif expected is None:
        assert decoded == "NaN" or (isinstance(decoded, float) and math.isnan(decoded)), f"{path}: {decoded!r}"
    elif isinstance(expected, bool):
        assert decoded == expected, f"{path}: {decoded!r} vs {expected!r}"
    elif isinstance(expected, int):
        assert int(decoded) == expected, f"{path}: {decoded!r} vs {expected!r}"
    elif isinstance(expected, float):
        d = float(decoded)
        # A float (f32) field carries the f32 the JSON view widened to f64.
        assert d == expected or abs(d - expected) <= 1e-6 * max(1.0, abs(expected)), f"{path}: {d!r} vs {expected!r}"
    else:
        assert decoded == expected, f"{path}: {decoded!r} vs {expected!r}"


def main():
    folder = sys.argv[1]
    checked = 0
    for pb in sorted(glob.glob(os.path.join(folder, "*.pb.hex"))):
        type_name = os.path.basename(pb)[: -len(".pb.hex")]
        prefix, version = type_name.rsplit(".", 1)
        package, message = prefix.rsplit(".", 1)
        lines = open(pb).read().split()
        cls = message_class(f"{package}.{version}.{message}", bytes.fromhex(lines[0]))
        views = open(os.path.join(folder, f"{type_name}.json")).read().split("\n")[1:]
        views = [json.loads(v) for v in views if v.strip()]
        assert len(views) == len(lines) - 1, type_name
        for hex_message, view in zip(lines[1:], views):
            decoded = json_format.MessageToDict(
                cls.FromString(bytes.fromhex(hex_message)),
                preserving_proto_field_name=True,
                always_print_fields_with_no_presence=True,
            )
            same(decoded, view, type_name)
            checked += 1
    assert checked == 18, checked
    print(f"{checked} samples of 6 types decoded by Google's protobuf equal their JSON views")


if __name__ == "__main__":
    main()
