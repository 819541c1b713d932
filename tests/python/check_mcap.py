"""Check two vlamotor MCAP recordings of one run the way Foxglove users read them.

Usage: check_mcap.py PLAIN.mcap ZSTD.mcap

Reads both with the `mcap` package: the first must have uncompressed chunks, the second zstd
ones (which needs `zstandard`), and both the same messages. Asserts that every `/tf` sample's
frames form trees rooted at `world` and that the one `/scene` SceneUpdate has positive sizes
and finite poses in frames `/tf` knows, then prints a JSON summary for the Rust test to compare
with the robot and the scene. Exit status: 0 checked, 3 `mcap` or `zstandard` is not
installed (the caller may skip), anything else a failed check.
"""

import json
import math
import sys

try:
    import zstandard  # noqa: F401  (the reader needs it for zstd chunks)
    from mcap.reader import make_reader
except ImportError as e:
    print(f"the Python mcap reader is not installed: {e}", file=sys.stderr)
    sys.exit(3)


def read(path):
    """Messages as (topic, schema, log time, JSON body), and the chunks' compressions."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        compressions = sorted({c.compression for c in summary.chunk_indexes})
        messages = [
            (channel.topic, schema.name, message.log_time, json.loads(message.data))
            for schema, channel, message in reader.iter_messages(log_time_order=True)
        ]
    return messages, compressions


def finite(*values):
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def check_pose(pose, where):
    p, q = pose["position"], pose["orientation"]
    assert finite(p["x"], p["y"], p["z"]), f"{where}: position {p}"
    assert finite(q["x"], q["y"], q["z"], q["w"]), f"{where}: orientation {q}"
    norm = math.sqrt(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2)
    assert abs(norm - 1.0) < 1e-6, f"{where}: quaternion of norm {norm}"


def tree_frames(transforms):
    """The frames of one FrameTransforms message, each checked to reach `world`."""
    parent = {}
    for t in transforms:
        child = t["child_frame_id"]
        assert child not in parent, f"frame {child} has two parents"
        tr, rot = t["translation"], t["rotation"]
        assert finite(tr["x"], tr["y"], tr["z"], rot["x"], rot["y"], rot["z"], rot["w"]), t
        parent[child] = t["parent_frame_id"]
    for frame in parent:
        seen, at = set(), frame
        while at != "world":
            assert at in parent, f"{frame} does not reach world ({at} has no parent)"
            assert at not in seen, f"{frame}: a cycle through {at}"
            seen.add(at)
            at = parent[at]
    return parent


plain, plain_chunks = read(sys.argv[1])
zstd, zstd_chunks = read(sys.argv[2])
assert plain_chunks == [""], f"the plain recording's chunks: {plain_chunks}"
assert zstd_chunks == ["zstd"], f"the zstd recording's chunks: {zstd_chunks}"
assert plain == zstd, "the zstd recording holds other messages"

frames = None
samples = 0
scenes = [m for m in plain if m[0] == "/scene"]
for topic, schema, _, body in plain:
    if topic != "/tf":
        continue
    assert schema == "foxglove.FrameTransforms", schema
    parent = tree_frames(body["transforms"])
    if list(parent) == ["camera"]:
        continue
    samples += 1
    assert frames is None or parent == {k: frames[k] for k in parent}, "a link changed parents"
    assert frames is None or set(parent) == set(frames), "samples carry different frames"
    frames = parent

assert len(scenes) == 1, f"{len(scenes)} scene updates"
topic, schema, log_time, scene = scenes[0]
assert schema == "foxglove.SceneUpdate", schema
assert log_time == min(m[2] for m in plain), "the scene comes first"
entities = {}
for entity in scene["entities"]:
    where = entity["id"]
    assert where not in entities, f"entity {where} twice"
    frame = entity["frame_id"]
    assert frame == "world" or frame in frames, f"{where}: frame {frame} is not on /tf"
    assert entity["lifetime"] == {"sec": 0, "nsec": 0}, where
    counts = {}
    for kind in ["cubes", "spheres", "cylinders"]:
        for primitive in entity[kind]:
            check_pose(primitive["pose"], where)
            size = primitive["size"]
            assert finite(size["x"], size["y"], size["z"]), f"{where}: size {size}"
            assert min(size.values()) > 0, f"{where}: size {size}"
            c = primitive["color"]
            assert all(0 <= c[k] <= 1 for k in "rgba"), f"{where}: colour {c}"
            if kind == "cylinders":
                assert primitive["bottom_scale"] == primitive["top_scale"] == 1, where
        counts[kind] = len(entity[kind])
    assert sum(counts.values()) > 0, f"{where} has no shapes"
    entities[where] = {"frame_id": frame, "frame_locked": entity["frame_locked"], **counts}

print(json.dumps({
    "messages": len(plain),
    "tf_samples": samples,
    "frames": frames,
    "entities": entities,
}))
