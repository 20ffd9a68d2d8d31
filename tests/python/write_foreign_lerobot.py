"""Writes a small LeRobot v3 dataset the way LeRobot's own writer lays it out (two
episodes in one data file, pandas-indexed tasks, fixed-size list features) but
without tactile columns, to check that haptic-twin reads other people's data."""
import json
import os
import sys

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

root = sys.argv[1]
os.makedirs(os.path.join(root, "meta/episodes/chunk-000"), exist_ok=True)
os.makedirs(os.path.join(root, "data/chunk-000"), exist_ok=True)
names = [f"{j}.pos" for j in ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]]
features = {
    "observation.state": {"dtype": "float32", "shape": [6], "names": names},
    "action": {"dtype": "float32", "shape": [6], "names": names},
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
lengths = [3, 4]
rows = {k: [] for k in features}
i = 0
for e, n in enumerate(lengths):
    for f in range(n):
        rows["observation.state"].append([float(i + k) for k in range(6)])
        rows["action"].append([float(-i - k) for k in range(6)])
        rows["timestamp"].append(f / 30.0)
        rows["frame_index"].append(f)
        rows["episode_index"].append(e)
        rows["index"].append(i)
        rows["task_index"].append(0)
        i += 1
vec = pa.list_(pa.float32(), 6)
table = pa.table({
    "observation.state": pa.array(rows["observation.state"], type=vec),
    "action": pa.array(rows["action"], type=vec),
    "timestamp": pa.array(rows["timestamp"], type=pa.float32()),
    "frame_index": pa.array(rows["frame_index"], type=pa.int64()),
    "episode_index": pa.array(rows["episode_index"], type=pa.int64()),
    "index": pa.array(rows["index"], type=pa.int64()),
    "task_index": pa.array(rows["task_index"], type=pa.int64()),
})
pq.write_table(table, os.path.join(root, "data/chunk-000/file-000.parquet"))
pd.DataFrame({"task_index": [0]}, index=pd.Index(["Pick up the cube."], name="task")).to_parquet(
    os.path.join(root, "meta/tasks.parquet"))
starts = [0, lengths[0]]
eps = pd.DataFrame({
    "episode_index": [0, 1],
    "tasks": [["Pick up the cube."], ["Pick up the cube."]],
    "length": lengths,
    "data/chunk_index": [0, 0],
    "data/file_index": [0, 0],
    "dataset_from_index": starts,
    "dataset_to_index": [s + n for s, n in zip(starts, lengths)],
    "meta/episodes/chunk_index": [0, 0],
    "meta/episodes/file_index": [0, 0],
})
eps.to_parquet(os.path.join(root, "meta/episodes/chunk-000/file-000.parquet"))
info = {
    "codebase_version": "v3.0", "robot_type": "so101_follower", "total_episodes": 2,
    "total_frames": sum(lengths), "total_tasks": 1, "chunks_size": 1000,
    "data_files_size_in_mb": 100, "video_files_size_in_mb": 500, "fps": 30,
    "splits": {"train": "0:2"},
    "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
    "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
    "features": features,
}
json.dump(info, open(os.path.join(root, "meta/info.json"), "w"), indent=4)
print("wrote", root)
