"""Check an RLDS dataset written by vlamotor with readers that are not vlamotor's.

Usage: python3 check_rlds.py DATASET_DIR

Reads every shard with the PyPI `tfrecord` package (records and `tf.train.Example`
parsing), verifies both CRC-32C checksums of every record independently (PyPI `crc32c`),
decodes the features the way `features.json` declares them (what TFDS would parse),
and checks `dataset_info.json` and `dataset_statistics.json` against the records.
Where `tensorflow_datasets` and Pillow are installed (not required: TFDS is large), TFDS
itself also loads the folder with `tfds.builder_from_directory` and decodes every episode
with its NumPy parser, the one that needs no TensorFlow.
Prints a JSON summary on stdout for the Rust test to compare.

Exit codes: 0 passed, 1 a check failed (AssertionError), 3 a module is missing.
"""

import json
import os
import re
import struct
import sys

try:
    import crc32c
    import numpy as np
    from tfrecord import example_pb2
    from tfrecord.reader import tfrecord_loader
except ImportError as e:  # the Rust test skips on this code unless Python is required
    print(f"missing Python module: {e}", file=sys.stderr)
    sys.exit(3)

PNG = b"\x89PNG\r\n\x1a\n"
PY = "tensorflow_datasets.core.features."


def masked_crc(data):
    crc = crc32c.crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def framed_records(path):
    """The records of a TFRecord file, both checksums verified."""
    with open(path, "rb") as f:
        data = f.read()
    offset, out = 0, []
    while offset < len(data):
        assert len(data) - offset >= 16, f"{path}: truncated header at {offset}"
        (length,) = struct.unpack_from("<Q", data, offset)
        (length_crc,) = struct.unpack_from("<I", data, offset + 8)
        assert length_crc == masked_crc(data[offset : offset + 8]), f"length CRC at {offset}"
        body = data[offset + 12 : offset + 12 + length]
        assert len(body) == length, f"{path}: truncated record at {offset}"
        (data_crc,) = struct.unpack_from("<I", data, offset + 12 + length)
        assert data_crc == masked_crc(body), f"data CRC at {offset}"
        out.append(bytes(body))
        offset += 16 + length
    return out


def leaves(feature, prefix):
    """Flattened `features.json` leaves: path -> feature JSON, as TFDS flattens them."""
    cls = feature.get("pythonClassName", "")
    if "featuresDict" in feature:
        out = {}
        for name, sub in feature["featuresDict"]["features"].items():
            out.update(leaves(sub, f"{prefix}{name}/"))
        return out
    if "sequence" in feature:
        assert cls == PY + "dataset_feature.Dataset", cls
        assert feature["sequence"]["length"] == "-1"
        return {k: dict(v, _in_steps=True) for k, v in leaves(feature["sequence"]["feature"], prefix).items()}
    return {prefix.rstrip("/"): feature}


def tfds_check(root, episodes):
    """Load the folder through TFDS itself, if it is installed; False when it is not."""
    try:
        import PIL  # noqa: F401  (TFDS decodes PNG with it when OpenCV is absent)
        import tensorflow_datasets as tfds
    except ImportError:
        return False
    builder = tfds.builder_from_directory(root)
    split = builder.info.splits["train"]
    assert split.num_examples == len(episodes), split
    decoded = []
    for path in split.filepaths:
        for body in framed_records(path):
            example = builder.info.features.deserialize_example_np(body)
            steps = example["steps"]
            decoded.append((example["episode_metadata"], [steps[i] for i in range(len(steps))]))
    for (meta, steps), want in zip(decoded, episodes):
        assert meta["case_id"].decode() == want["case_id"]
        assert len(steps) == want["steps"]
        assert [bool(s["is_first"]) for s in steps] == [k == 0 for k in range(len(steps))]
        assert [bool(s["is_last"]) for s in steps] == [k + 1 == len(steps) for k in range(len(steps))]
        assert steps[0]["language_instruction"].decode() == want["task"]
        assert np.array_equal(steps[0]["action"], np.asarray(want["first_action"], np.float32))
        assert np.array_equal(steps[-1]["observation"]["state"], np.asarray(want["last_state"], np.float32))
        for name, feature in builder.info.features["steps"]["observation"].items():
            if isinstance(feature, tfds.features.Image):
                image = steps[0]["observation"][name]
                assert image.shape == feature.shape and image.dtype == np.uint8, (name, image.shape)
    return True


def main(root):
    info = json.load(open(os.path.join(root, "dataset_info.json")))
    features = json.load(open(os.path.join(root, "features.json")))
    stats = json.load(open(os.path.join(root, "dataset_statistics.json")))
    spec = json.load(open(os.path.join(root, "vlamotor.json")))

    assert info["version"] == "1.0.0" and info["fileFormat"] == "tfrecord", info
    (split,) = info["splits"]
    assert split["name"] == "train"
    assert split["filepathTemplate"] == "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"
    lengths = [int(n) for n in split["shardLengths"]]
    assert all(isinstance(n, str) for n in split["shardLengths"]), "int64 as strings"
    count = len(lengths)
    pattern = re.compile(re.escape(info["name"]) + r"-train\.tfrecord-(\d{5})-of-(\d{5})$")
    shards = sorted(f for f in os.listdir(root) if pattern.match(f))
    assert shards == [f"{info['name']}-train.tfrecord-{i:05d}-of-{count:05d}" for i in range(count)], shards
    assert int(split["numBytes"]) == sum(os.path.getsize(os.path.join(root, s)) for s in shards)

    assert features["pythonClassName"] == PY + "features_dict.FeaturesDict"
    declared = leaves(features, "")
    kind_of = {}
    for path, f in declared.items():
        cls = f["pythonClassName"]
        if cls.endswith("image_feature.Image"):
            assert f["image"]["dtype"] == "uint8" and f["image"]["encodingFormat"] == "png"
            kind_of[path] = "byte"
        elif cls.endswith("text_feature.Text"):
            kind_of[path] = "byte"
        elif f["tensor"]["dtype"] == "float32":
            kind_of[path] = "float"
        else:
            assert f["tensor"]["dtype"] in ("bool", "int64"), f
            kind_of[path] = "int"

    episodes = []
    all_actions, all_states = [], []
    for shard, expected in zip(shards, lengths):
        path = os.path.join(root, shard)
        raw = framed_records(path)
        assert len(raw) == expected, (shard, len(raw), expected)
        # The tfrecord package's own loader, typed by features.json: a type mismatch raises.
        loaded = list(tfrecord_loader(path, None, kind_of))
        assert len(loaded) == expected
        for body, ex in zip(raw, loaded):
            parsed = example_pb2.Example()
            parsed.ParseFromString(body)
            keys = set(parsed.features.feature.keys())
            assert keys == set(declared), (keys ^ set(declared))
            t = len(parsed.features.feature["steps/is_first"].int64_list.value)
            assert t >= 1
            for key, f in declared.items():
                feat = parsed.features.feature[key]
                n = t if f.get("_in_steps") else 1
                if kind_of[key] == "byte":
                    values = list(feat.bytes_list.value)
                    assert len(values) == n, key
                    if f["pythonClassName"].endswith("Image"):
                        h, w, c = (int(d) for d in f["image"]["shape"]["dimensions"])
                        for png in values:
                            assert png[:8] == PNG, key
                            iw, ih = struct.unpack(">II", png[16:24])
                            assert (iw, ih, c) == (w, h, 3), (key, iw, ih)
                else:
                    dims = [int(d) for d in f["tensor"]["shape"].get("dimensions", [])]
                    size = int(np.prod(dims)) if dims else 1
                    arr = np.asarray(ex[key])
                    assert arr.size == n * size, (key, arr.size, n, size)
            steps = lambda key: np.asarray(ex[key]).reshape(t)
            want_first = np.zeros(t, np.int64)
            want_first[0] = 1
            want_last = np.zeros(t, np.int64)
            want_last[-1] = 1
            assert (steps("steps/is_first") == want_first).all()
            assert (steps("steps/is_last") == want_last).all()
            assert (steps("steps/is_terminal") == want_last).all()
            assert (steps("steps/reward") == want_last.astype(np.float32)).all()
            assert (steps("steps/discount") == 1.0).all()
            instructions = set(parsed.features.feature["steps/language_instruction"].bytes_list.value)
            assert len(instructions) == 1
            action = np.asarray(ex["steps/action"], np.float32).reshape(t, len(spec["action_names"]))
            state = np.asarray(ex["steps/observation/state"], np.float32).reshape(t, len(spec["state_names"]))
            all_actions.append(action)
            all_states.append(state)
            meta = lambda k: parsed.features.feature[f"episode_metadata/{k}"].bytes_list.value[0].decode()
            episodes.append(
                {
                    "steps": t,
                    "task": instructions.pop().decode(),
                    "case_id": meta("case_id"),
                    "file_path": meta("file_path"),
                    "kind": meta("kind"),
                    "first_action": action[0].tolist(),
                    "last_state": state[-1].tolist(),
                }
            )
    assert sum(lengths) == len(episodes)

    actions, states = np.concatenate(all_actions), np.concatenate(all_states)
    assert set(stats) == {"action", "proprio", "num_transitions", "num_trajectories"}, set(stats)
    assert set(stats["action"]) == {"mean", "std", "max", "min", "q01", "q99", "mask"}
    assert set(stats["proprio"]) == {"mean", "std", "max", "min", "q01", "q99"}
    for name, values in (("action", actions), ("proprio", states)):
        s = stats[name]
        for key, want in (
            ("mean", values.astype(np.float64).mean(0)),
            ("std", values.astype(np.float64).std(0)),
            ("max", values.max(0)),
            ("min", values.min(0)),
            ("q01", np.quantile(values.astype(np.float64), 0.01, axis=0)),
            ("q99", np.quantile(values.astype(np.float64), 0.99, axis=0)),
        ):
            assert np.allclose(s[key], want, rtol=1e-6, atol=1e-6), (name, key, s[key], want)
    mask = stats["action"]["mask"]
    assert mask == [True] * (len(mask) - 1) + [False], mask
    assert stats["num_transitions"] == len(actions)
    assert stats["num_trajectories"] == len(episodes)

    image_keys = sorted(k for k, f in declared.items() if f["pythonClassName"].endswith("Image"))
    print(
        json.dumps(
            {
                "name": info["name"],
                "shards": count,
                "shard_lengths": lengths,
                "episodes": episodes,
                "image_keys": image_keys,
                "mask": mask,
                "num_transitions": stats["num_transitions"],
                "tfds": tfds_check(root, episodes),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
