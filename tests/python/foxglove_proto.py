"""Decoding Foxglove protobuf messages from the schema a channel carries (a serialized
FileDescriptorSet), as the Foxglove app does: nothing of the message types is compiled in."""

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def message_class(schema_name: str, schema_data: bytes):
    """The message class for `schema_name` (`foxglove.PoseInFrame`) built from its schema."""
    files = list(descriptor_pb2.FileDescriptorSet.FromString(schema_data).file)
    pool = descriptor_pool.DescriptorPool()
    # A file can only be added after the files it imports: add in passes until all are in.
    while files:
        left = []
        for file in files:
            try:
                pool.Add(file)
            except (TypeError, KeyError):
                left.append(file)
        if len(left) == len(files):
            raise ValueError(f"{schema_name}: schema files with unresolvable imports: {[f.name for f in left]}")
        files = left
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))
