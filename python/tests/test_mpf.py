"""The `mpf` package against the shipped model: the node's answers, streaming reaches, and
errors raised as Python exceptions (never a crash). Run: python3 python/tests/test_mpf.py
(from the workspace root, with the package installed).

With MPF_PREDICTIONS_MCAP set to a recording of the prediction graph (`mpf run
pipelines/replay.toml --set logger.config.file=...`), every hand sample the inference node
received is pushed through `mpf` in order, and every answer must equal what the node
published, bit for bit (`.ci/run` does this)."""

import json
import math
import os
import sys
import tempfile

import numpy as np

import mpf

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
MODEL = os.path.join(ROOT, "models", "mpfnet-7d-k100.safetensors")
SMALL = os.path.join(ROOT, "recordings", "small.mcap")


def reach_poses(n=240, start=0.45, end=0.06):
    """A straight min-jerk approach along x, hand upright, then a hold at the end point."""
    out = []
    for i in range(n):
        s = min(1.0, i / (0.75 * n))
        m = 10 * s**3 - 15 * s**4 + 6 * s**5
        out.append([start + (end - start) * m, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    return np.array(out)


def test_predict_gives_the_frame_answers_as_arrays():
    model = mpf.Model.load(MODEL)
    assert model.preshapes and model.objects and model.input == "7d"
    object_id = model.objects[0][0]
    poses = reach_poses(50)
    poses[7] = [math.nan, 0, 0, 0, 0, 0, 1]
    poses[8] = [0.2, 0, 0, 0, 0, 0, 2.0]  # not a unit quaternion
    out = model.predict(poses, object_id)
    assert out["valid"].shape == (50,) and out["wrist"].shape == (50, 7)
    assert out["runner_up_wrist"].shape == (50, 2, 7)
    assert not out["valid"][7] and not out["valid"][8]
    valid = out["valid"]
    assert valid.sum() == 48
    p = out["probability"][valid]
    assert np.all((p > 0) & (p <= 1))
    assert np.all(out["runner_up_probability"][valid][:, 0] <= p)
    assert np.all(out["preshape"][valid] < len(model.preshapes))
    q = out["wrist"][valid][:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
    # A frame's answer is its own: the same pose alone gives the same bits.
    again = model.predict(poses[20:21], object_id)
    assert again["cls"][0] == out["cls"][20]
    assert again["probability"][0].tobytes() == out["probability"][20].tobytes()


def test_a_streamed_reach_is_found_and_committed():
    model = mpf.Model.load(MODEL)
    object_id = model.objects[0][0]
    predictor = mpf.ReachPredictor(model)
    states = []
    for i, pose in enumerate(np.vstack([np.tile(reach_poses()[0], (120, 1)), reach_poses()])):
        states.append(predictor.push(i * 4_166_667, tuple(pose), object_id))
    assert all(s["valid"] for s in states)
    assert not states[50]["in_reach"], "at rest"
    assert any(s["in_reach"] for s in states), "the approach is a reach"
    assert any(s["at_contact"] for s in states), "it ends at contact"
    last = states[-1]
    assert last["committed"] and last["committed_preshape"] < len(model.preshapes)
    assert len(last["wrist"]) == 7
    started = [s["reach_start_ns"] for s in states if s["in_reach"]]
    # Dated back to the last rest: the approach leaves rest at frame 120 and min-jerk starts slowly.
    assert 115 * 4_166_667 <= started[0] <= 140 * 4_166_667, started[0]
    # A configuration is the node's TOML table; an unknown field is an error, not ignored.
    strict = mpf.ReachPredictor(model, "[commit]\nconfidence = 0.9\n")
    assert strict.push(0, tuple(reach_poses()[0]), object_id)["valid"]
    try:
        mpf.ReachPredictor(model, "[commit]\nconfidense = 0.9\n")
    except ValueError as e:
        assert "confidense" in str(e), e
    else:
        raise AssertionError("an unknown field was accepted")


def test_bad_input_raises_with_the_file_and_the_reason():
    try:
        mpf.Model.load("/nonexistent/model.safetensors")
    except OSError as e:
        assert "/nonexistent/model.safetensors" in str(e), e
    else:
        raise AssertionError("a missing file loaded")
    with tempfile.NamedTemporaryFile(suffix=".safetensors", delete=False) as f:
        f.write(b"not a model at all")
    try:
        mpf.Model.load(f.name)
    except ValueError as e:
        assert f.name in str(e), e
    else:
        raise AssertionError("garbage loaded")
    finally:
        os.unlink(f.name)
    model = mpf.Model.load(MODEL)
    for bad, words in [(np.zeros((3, 6)), "columns"), (np.zeros((3, 7)), "object 999")]:
        try:
            model.predict(bad, 999 if bad.shape[1] == 7 else model.objects[0][0])
        except ValueError as e:
            assert words in str(e), e
        else:
            raise AssertionError(f"{words}: accepted")


def test_the_node_s_recorded_answers_are_reproduced_bit_for_bit():
    recording = os.environ.get("MPF_PREDICTIONS_MCAP")
    if not recording:
        print("     (MPF_PREDICTIONS_MCAP not set: the comparison with a recorded run is skipped)")
        return
    hands, predictions = {}, {}
    topics = ["/transformer/hand_in_object", "/infer/prediction"]
    for topic, _, sample in json_messages(recording, topics):
        target = hands if topic == topics[0] else predictions
        target[sample["trace"]["origin_seq"]] = sample
    model = mpf.Model.load(MODEL)
    stream = mpf.ReachPredictor(model)
    f32 = lambda v: np.float32(v).tobytes()  # noqa: E731 - the bits of a published f32
    compared = in_reach = 0
    for seq in sorted(hands):
        hand, published = hands[seq], predictions.get(seq)
        assert published is not None, f"no prediction for hand sample {seq}"
        t = hand["pose"]["translation"]
        q = hand["pose"]["rotation_xyzw"]
        sigma = (hand["object_translation_sigma_m"], hand["object_rotation_sigma_rad"])
        world = hand["object_in_world"]["translation"] + hand["object_in_world"]["rotation_xyzw"]
        got = stream.push(hand["trace"]["capture_ns"], tuple(t + q), hand["object_id"], hand["flags"], sigma, tuple(world))
        assert got["valid"] == bool(published["flags"] & 1), seq
        if not got["valid"]:
            continue
        compared += 1
        best = published["best"]
        assert (got["frame_cls"], got["frame_preshape"]) == (best["cluster"], best["preshape"]), seq
        assert f32(got["frame_probability"]) == f32(best["probability"]), seq
        reach = published["reach"]
        assert got["in_reach"] == bool(reach["flags"] & 1), seq
        assert got["committed"] == bool(reach["flags"] & 4), seq
        if got["in_reach"]:
            in_reach += 1
            assert (got["preshape"], got["cls"], got["flips"]) == (reach["preshape"], reach["cluster"], reach["flips"]), seq
            assert f32(got["confidence"]) == f32(reach["preshape_confidence"]), seq
            assert got["reach_start_ns"] == reach["reach_start_ns"], seq
            wrist = reach["wrist_pose"]["translation"] + reach["wrist_pose"]["rotation_xyzw"]
            assert got["wrist"] == wrist, (seq, got["wrist"], wrist)
        frame = model.predict(np.array([t + q]), hand["object_id"])
        assert frame["cls"][0] == best["cluster"] and f32(frame["probability"][0]) == f32(best["probability"]), seq
    assert compared > 1000 and in_reach > 100, (compared, in_reach)
    print(f"     {compared} valid samples ({in_reach} in a reach) equal to the node's, of {len(hands)}")


def same_as_json(record, doc, where):
    """Every field of a structured-array record equals its JSON view's value (NaN as null; a
    filled array as its filled prefix, its count as the prefix's length)."""
    for name in record.dtype.names:
        value = record[name]
        if name.startswith("n_") and name[2:] in doc:
            assert int(value) == len(doc[name[2:]]), (where, name)
            continue
        expected = doc[name]
        if record.dtype[name].names is not None:
            same_as_json(value, expected, f"{where}.{name}")
        elif record.dtype[name].base.names is not None:
            for i, item in enumerate(expected):
                same_as_json(value[i], item, f"{where}.{name}[{i}]")
        elif isinstance(expected, str):
            assert value.decode() == expected, (where, name, value, expected)
        else:
            got = np.asarray(value, dtype=np.float64).ravel().tolist()
            want = np.asarray(expected if isinstance(expected, list) else [expected], dtype=np.float64)
            want = [math.nan if v is None else v for v in want.ravel().tolist()]
            assert all(g == w or (math.isnan(g) and math.isnan(w)) for g, w in zip(got, want)), (where, name)


def proto_view(message):
    """A decoded protobuf message as mpf's JSON view of the same sample: every field (proto3
    leaves zeros out), NaN as null."""
    from google.protobuf.descriptor import FieldDescriptor

    def value(field, v):
        if field.message_type is not None:
            return proto_view(v)
        if isinstance(v, float) and math.isnan(v):
            return None
        return v

    out = {}
    for field in message.DESCRIPTOR.fields:
        v = getattr(message, field.name)
        # `is_repeated` where this protobuf has it (`label` is deprecated there).
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == FieldDescriptor.LABEL_REPEATED
        out[field.name] = [value(field, x) for x in v] if repeated else value(field, v)
    return out


def json_messages(path, topics=None):
    """Python's own `mcap` reader: (topic, bus type name, JSON view) of every message of the
    mpf sample channels, json.loads for JSON ones, Google's protobuf with the channel's own
    schema for protobuf ones (`mpf.v1.MocapFrame` is `mpf.MocapFrame.v1`)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.reader import make_reader

    classes = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=True):
            if schema is None or not schema.name.startswith("mpf."):
                continue
            if channel.message_encoding == "json":
                yield channel.topic, schema.name, json.loads(message.data)
                continue
            if schema.id not in classes:
                pool = descriptor_pool.DescriptorPool()
                for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(file)
                classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            _, version, name = schema.name.split(".")
            yield channel.topic, f"mpf.{name}.{version}", proto_view(classes[schema.id].FromString(message.data))


def check_recording_against_json(path):
    rec = mpf.read_recording(path)
    seen = {}
    for topic, schema, doc in json_messages(path):
        if topic not in rec.types:
            # Not a sample channel (the logger's own counts): listed, not dropped silently.
            assert rec.other_channels.get(topic) == schema, (topic, schema)
            continue
        i = seen.get(topic, 0)
        seen[topic] = i + 1
        assert rec.types[topic] == schema
        same_as_json(rec[topic][i], doc, f"{topic}[{i}]")
    assert seen == {t: len(rec[t]) for t in rec}, (seen, {t: len(rec[t]) for t in rec})
    return rec


def test_read_recording_equals_python_s_mcap_reader_message_for_message():
    rec = check_recording_against_json(SMALL)
    frames = rec["rig.mocap"]
    assert len(frames) > 1000 and rec.segments == [SMALL] and rec.damage is None
    assert frames["bodies"]["name"][0, 0] == b"hand"
    assert "/tf" in rec.other_channels and len(rec.log_time["/rig/mocap"]) == len(frames)
    only = mpf.read_recording(SMALL, topics=["/rig/trials"])
    assert list(only) == ["/rig/trials"]


def test_read_recording_as_pandas_has_a_column_per_field():
    try:
        import pandas  # noqa: F401
    except ImportError:
        print("     (pandas not installed: skipped)")
        return
    rec = mpf.read_recording(SMALL, as_pandas=True)
    trials = rec["/rig/trials"]
    assert len(trials) == 12
    assert {"trace.capture_ns", "preshape", "grasp_in_object.translation[2]"} <= set(trials.columns)
    frames = rec["/rig/mocap"]
    assert (frames["bodies[0].name"] == b"hand").all()


def test_read_recording_errors_name_the_file():
    with tempfile.TemporaryDirectory() as d:
        bad = os.path.join(d, "notes.mcap")
        with open(bad, "w") as f:
            f.write("not a recording")
        for path, error in [(bad, ValueError), (os.path.join(d, "missing.mcap"), OSError)]:
            try:
                mpf.read_recording(path)
            except error as e:
                assert os.path.basename(path) in str(e), e
            else:
                raise AssertionError(f"{path}: no {error.__name__}")
    try:
        mpf.read_recording(SMALL, topics=["infer.nothing"])
    except KeyError as e:
        assert "/infer/nothing" in str(e), e
    else:
        raise AssertionError("an absent topic raised nothing")


def test_a_recorded_prediction_run_reads_as_its_json():
    path = os.environ.get("MPF_PREDICTIONS_MCAP")
    if not path:
        print("     (MPF_PREDICTIONS_MCAP not set: skipped)")
        return
    rec = check_recording_against_json(path)
    assert len(rec["/infer/prediction"]) > 1000

def test_synth_gives_the_session_mpf_synth_recorded_bit_for_bit():
    # recordings/small.mcap is `mpf synth --objects mug,tomato_soup_can,bowl --trials 12 --seed 1`.
    session = mpf.synth(seed=1, trials=12, objects=["mug", "tomato_soup_can", "bowl"])
    recorded = mpf.read_recording(SMALL)
    for topic in ["/rig/mocap", "/rig/trials"]:
        assert session[topic].tobytes() == recorded[topic].tobytes(), topic
    assert session.metadata["seed"] == "1"
    try:
        mpf.synth(objects=["teapot"])
    except ValueError as e:
        assert "teapot" in str(e), e
    else:
        raise AssertionError("an unknown object raised nothing")


def test_synth_times_the_same_trials_by_another_kinematic_family():
    plain = mpf.synth(seed=3, trials=6, objects=["mug"])
    human = mpf.synth(seed=3, trials=6, objects=["mug"], kinematics="human")
    # The same trials (who reached for which grasp), timed differently.
    for field in ["subject", "object_id", "preshape", "grasp_id"]:
        assert (plain["/rig/trials"][field] == human["/rig/trials"][field]).all(), field
    assert plain["/rig/mocap"].tobytes() != human["/rig/mocap"].tobytes()
    try:
        mpf.synth(trials=2, kinematics="robotic")
    except ValueError as e:
        assert "robotic" in str(e), e
    else:
        raise AssertionError("an unknown family raised nothing")

def test_annotate_labels_a_session_as_mpf_annotate_does():
    raw, protocol, annotated = (os.environ.get(k) for k in ["MPF_RAW_SESSION", "MPF_RAW_PROTOCOL", "MPF_ANNOTATED"])
    if not raw:
        print("     (MPF_RAW_SESSION not set: skipped)")
        return
    labels = mpf.annotate(mpf.read_recording(raw), protocol)
    by_cli = mpf.read_recording(annotated)["/annotate/trials"]
    assert len(labels["trials"]) == len(by_cli) > 0
    assert labels["trials"].tobytes() == by_cli.tobytes(), "the same annotations, bit for bit"
    assert len(labels["found"]) >= len(by_cli) and labels["rate_hz"] > 200
    try:
        mpf.annotate(mpf.read_recording(raw), protocol, hand_body="wrist")
    except ValueError as e:
        assert "wrist" in str(e), e
    else:
        raise AssertionError("an absent body raised nothing")


def test_evaluate_scores_every_reach_of_a_recording():
    model = mpf.Model.load(MODEL)
    scores = mpf.evaluate(model, SMALL, score_every=4)
    commit = scores["commit"]
    assert scores["trials"] == 12 and len(commit["first_commit_at"]) == 12
    assert 0.0 <= commit["committed_right"] <= commit["committed"] <= 1.0
    assert commit["median_first_commit"] == np.sort(commit["first_commit_at"])[6]
    fused = scores["methods"]["mpfnet-fused"]
    assert fused["samples"].sum() > 0 and np.all((fused["preshape_accuracy"] >= 0) & (fused["preshape_accuracy"] <= 1))
    try:
        mpf.evaluate(model, "no-such.mcap")
    except ValueError as e:
        assert "no-such.mcap" in str(e), e
    else:
        raise AssertionError("a missing file raised nothing")

if __name__ == "__main__":
    failed = 0
    for name, test in sorted(globals().items()):
        if name.startswith("test_") and callable(test):
            try:
                test()
                print(f"ok   {name}")
            except Exception as e:  # noqa: BLE001 - report every failing test
                failed += 1
                print(f"FAIL {name}: {e!r}")
    sys.exit(1 if failed else 0)
