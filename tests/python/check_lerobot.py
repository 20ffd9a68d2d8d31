"""Reads a haptic-twin dataset with pyarrow and pandas alone, the way LeRobot does,
and checks it against its own meta/info.json. Prints one line per check; exits 1 on
the first mismatch."""
import glob
import json
import os
import sys

import pandas as pd
import pyarrow.parquet as pq

root = sys.argv[1]
info = json.load(open(os.path.join(root, "meta/info.json")))
assert info["codebase_version"] == "v3.0", info["codebase_version"]
feats = info["features"]

def arrow_shape(t):
    shape = []
    while hasattr(t, "list_size"):
        shape.append(t.list_size)
        t = t.value_type
    return shape or [1], t

eps = pq.read_table(sorted(glob.glob(os.path.join(root, "meta/episodes/*/*.parquet")))).to_pandas()
assert len(eps) == info["total_episodes"], (len(eps), info["total_episodes"])
tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
assert len(tasks) == info["total_tasks"]
# LeRobot looks tasks up by string: the index is the task, the column its index
for task, row in tasks.iterrows():
    assert isinstance(task, str) and task, task
    assert int(row["task_index"]) in range(len(tasks))
frames = 0
for _, ep in eps.iterrows():
    path = os.path.join(root, info["data_path"].format(
        chunk_index=int(ep["data/chunk_index"]), file_index=int(ep["data/file_index"])))
    t = pq.read_table(path)
    n = sum(1 for e in t.column("episode_index").to_pylist() if e == ep["episode_index"])
    assert n == ep["length"], (path, n, ep["length"])
    idx = t.column("index").to_pylist()
    assert idx[0] == ep["dataset_from_index"] and idx[-1] + 1 == ep["dataset_to_index"], path
    frames += n
    for key, f in feats.items():
        assert key in t.schema.names, (path, key)
        typ = t.schema.field(key).type
        if f["dtype"] == "image":
            assert str(typ) == "struct<bytes: binary, path: string>", (key, typ)
            png = t.column(key)[0].as_py()["bytes"]
            assert png[:8] == b"\x89PNG\r\n\x1a\n", key
            continue
        shape, inner = arrow_shape(typ)
        assert shape == f["shape"], (key, shape, f["shape"])
        assert str(inner) == {"float32": "float", "int64": "int64"}[f["dtype"]], (key, inner)
    tac = t.column("observation.tactile").to_pylist()
    assert len(tac[0]) == 2 and len(tac[0][0]) == 10 and len(tac[0][0][0]) == 10
    for col in ("success", "drop", "damage", "reason"):
        assert col in eps.columns, col
assert frames == info["total_frames"], (frames, info["total_frames"])
stats = json.load(open(os.path.join(root, "meta/stats.json")))
for key in feats:
    assert set(stats[key]) >= {"min", "max", "mean", "std", "count"}, key
print(f"pyarrow: {len(eps)} episodes, {frames} frames, {len(feats)} features match info.json")
