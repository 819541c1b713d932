"""Check a LeRobot v3.0 dataset written by vlamotor the way Python tooling reads it.

Usage: check_lerobot.py DATASET_DIR

Reads the dataset with pyarrow alone (and pandas, where installed), asserts what LeRobot
relies on, and prints a JSON summary for the Rust test to compare with what it wrote.
Exit status: 0 checked, 3 pyarrow is not installed (the caller may skip), anything else
a failed check.
"""

import glob
import json
import math
import os
import struct
import sys

try:
    import pyarrow as pa
    import pyarrow.parquet as pq
except ImportError as e:
    print(f"pyarrow is not installed: {e}", file=sys.stderr)
    sys.exit(3)

try:
    import pandas
except ImportError:
    pandas = None

STATS = ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"]
INDEX = ["timestamp", "frame_index", "episode_index", "index", "task_index"]
IMAGE_TYPE = pa.struct([("bytes", pa.binary()), ("path", pa.string())])


def png_size(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    assert data[12:16] == b"IHDR", "no IHDR chunk first"
    return struct.unpack(">II", data[16:24])


def shape(value):
    """The nested list shape of a stats value."""
    out = []
    while isinstance(value, list):
        out.append(len(value))
        value = value[0] if value else None
    return out


def main(root):
    info = json.load(open(os.path.join(root, "meta/info.json")))
    assert info["codebase_version"] == "v3.0", info["codebase_version"]
    assert info["video_path"] is None
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}, info["splits"]
    assert isinstance(info["fps"], int), "LeRobot reads fps as an integer"
    for key in ["chunks_size", "data_files_size_in_mb", "video_files_size_in_mb"]:
        assert isinstance(info[key], int) and info[key] > 0, key
    features = info["features"]
    assert list(features)[-5:] == INDEX, list(features)
    images = {k: f for k, f in features.items() if f["dtype"] == "image"}
    for key, f in images.items():
        assert f["names"] == ["height", "width", "channels"] and f["shape"][2] == 3, key

    # The tasks: a pandas frame indexed by the task text.
    tasks_table = pq.read_table(os.path.join(root, "meta/tasks.parquet"))
    meta = json.loads(tasks_table.schema.metadata[b"pandas"])
    assert meta["index_columns"] == ["task"], meta["index_columns"]
    assert [c["name"] for c in meta["columns"]] == ["task_index", "task"], meta["columns"]
    assert tasks_table.schema.field("task").type == pa.string()
    assert tasks_table.schema.field("task_index").type == pa.int64()
    task_text = tasks_table.column("task").to_pylist()
    assert tasks_table.column("task_index").to_pylist() == list(range(len(task_text)))
    assert len(task_text) == info["total_tasks"]
    if pandas is not None:
        frame = pandas.read_parquet(os.path.join(root, "meta/tasks.parquet"))
        assert frame.index.name == "task" and list(frame.index) == task_text
        assert int(frame.loc[task_text[0]].task_index) == 0

    # The episode metadata.
    episodes = []
    for path in sorted(glob.glob(os.path.join(root, "meta/episodes/chunk-*/file-*.parquet"))):
        table = pq.read_table(path)
        for name in ["episode_index", "length", "dataset_from_index", "dataset_to_index"]:
            assert table.schema.field(name).type == pa.int64(), name
        assert table.schema.field("tasks").type == pa.list_(pa.string())
        for key in features:
            for stat in STATS:
                assert f"stats/{key}/{stat}" in table.schema.names, (key, stat)
        episodes.extend(table.to_pylist())
    assert [e["episode_index"] for e in episodes] == list(range(info["total_episodes"]))
    for e in episodes:
        for key in images:
            assert shape(e[f"stats/{key}/mean"]) == [3, 1, 1]

    # The frames, file by file in order.
    data_files = sorted(glob.glob(os.path.join(root, "data/chunk-*/file-*.parquet")))
    rows = {}
    index = []
    for path in data_files:
        table = pq.read_table(path)
        schema = table.schema
        hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
        assert list(hf) == list(features), list(hf)
        for key, f in features.items():
            t = schema.field(key).type
            if f["dtype"] == "image":
                assert t == IMAGE_TYPE, (key, t)
                assert hf[key] == {"_type": "Image"}
            elif f["shape"] == [1]:
                assert t == (pa.float32() if f["dtype"] == "float32" else pa.int64()), (key, t)
            else:
                assert t == pa.list_(pa.float32(), f["shape"][0]), (key, t)
        chunk, file = os.path.relpath(path, root).split(os.sep)[1:3]
        where = (int(chunk[6:]), int(file[5:8]))
        columns = {name: table.column(name).to_pylist() for name in INDEX}
        index.extend(columns["index"])
        for r, e in enumerate(columns["episode_index"]):
            rows.setdefault(e, []).append((where, {n: columns[n][r] for n in INDEX}))
        for key, f in images.items():
            h, w = f["shape"][:2]
            for cell in table.column(key).to_pylist():
                assert png_size(cell["bytes"]) == (w, h), key
                assert cell["path"] in (None, ""), cell["path"]
    assert index == list(range(info["total_frames"])), "index is not continuous from 0"

    for e in episodes:
        mine = rows.get(e["episode_index"], [])
        assert len(mine) == e["length"] == e["dataset_to_index"] - e["dataset_from_index"]
        assert {w for w, _ in mine} == {(e["data/chunk_index"], e["data/file_index"])}
        assert [r["index"] for _, r in mine] == list(range(e["dataset_from_index"], e["dataset_to_index"]))
        assert [r["frame_index"] for _, r in mine] == list(range(e["length"]))
        for _, r in mine:
            assert math.isclose(r["timestamp"], r["frame_index"] / info["fps"], abs_tol=1e-4)
            assert task_text[r["task_index"]] == e["tasks"][0]

    stats = json.load(open(os.path.join(root, "meta/stats.json")))
    for key, f in features.items():
        assert sorted(stats[key]) == sorted(STATS), (key, sorted(stats[key]))
        assert shape(stats[key]["count"]) == [1], key
        want = [3, 1, 1] if f["dtype"] == "image" else f["shape"]
        for stat in STATS:
            if stat != "count":
                assert shape(stats[key][stat]) == want, (key, stat, shape(stats[key][stat]))
    assert stats["index"]["count"] == [info["total_frames"]]

    print(json.dumps({
        "episodes": len(episodes),
        "frames": len(index),
        "tasks": task_text,
        "files": len(data_files),
        "lengths": [e["length"] for e in episodes],
        "episode_tasks": [e["tasks"][0] for e in episodes],
        "kinds": [e["provenance/kind"] for e in episodes],
        "attempts": [e["provenance/attempt"] for e in episodes],
        "image_sizes": {k: f["shape"][:2] for k, f in images.items()},
        "pandas": pandas is not None,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
