"""LeRobot datasets v3.0 read and written by outside code, for tests/integration/interop_lerobot.rs.

`read DIR`: load a dataset the way LeRobot's `LeRobotDatasetMetadata` and
`load_nested_dataset` do (Hugging Face `datasets` with the features that
LeRobot derives from `meta/info.json`, pandas for `meta/tasks.parquet`),
check it, and print one JSON object of what it holds.

`video DIR OUT`: decode every episode's camera frames from the dataset's
MP4 files the way LeRobot's `decode_video_frames_pyav` does (PyAV: seek to
the episode's `videos/<key>/from_timestamp` plus the frame's timestamp,
decode forward, take the frame within LeRobot's default tolerance of
1e-4 s), write them to OUT as raw RGB bytes in dataset order, and print
what the stream says of itself (LeRobot's `get_video_info`) as JSON.

`write DIR`: write a small dataset the way LeRobot's own writer does
(`datasets.Dataset.from_dict(...).to_parquet`, pandas `to_parquet` for the
tasks), with the tendon arm's features, and print the values written.
"""

import glob
import json
import os
import sys

import av
import datasets
import numpy as np
import pandas as pd
import pyarrow.parquet as pq

FPS = 5
STATE_NAMES = ["theta", "f0", "f1", "f2"]
ACTION_NAMES = ["lref0", "lref1", "lref2"]


def hf_features(features):
    """LeRobot's `get_hf_features_from_features` (feature_utils.py)."""
    out = {}
    for key, ft in features.items():
        shape = tuple(ft["shape"])
        if ft["dtype"] == "video":
            continue
        if ft["dtype"] == "image":
            out[key] = datasets.Image()
        elif shape == (1,):
            out[key] = datasets.Value(dtype=ft["dtype"])
        elif len(shape) == 1:
            out[key] = datasets.Sequence(length=shape[0], feature=datasets.Value(dtype=ft["dtype"]))
        else:
            raise ValueError(f"unexpected feature {key}: {ft}")
    return datasets.Features(out)


def read(root):
    with open(os.path.join(root, "meta/info.json")) as f:
        info = json.load(f)
    assert info["codebase_version"] == "v3.0", info["codebase_version"]
    assert isinstance(info["fps"], int), info["fps"]
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert key in info["features"], key
    paths = sorted(glob.glob(os.path.join(root, "data/*/*.parquet")))
    assert paths, "no data files"
    for p in paths:
        rel = os.path.relpath(p, root)
        chunk, file = rel.split("/")[1], rel.split("/")[2]
        assert chunk.startswith("chunk-") and file.startswith("file-"), rel
    data = datasets.Dataset.from_parquet(paths, features=hf_features(info["features"]))
    assert len(data) == info["total_frames"], (len(data), info["total_frames"])
    tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
    tasks.index.name = "task"
    task_of = {int(row.task_index): task for task, row in tasks.iterrows()}
    episodes = datasets.Dataset.from_parquet(sorted(glob.glob(os.path.join(root, "meta/episodes/*/*.parquet"))))
    assert len(episodes) == info["total_episodes"]
    with open(os.path.join(root, "meta/stats.json")) as f:
        stats = json.load(f)
    state = np.array(list(data["observation.state"]), dtype=np.float64)
    action = np.array(list(data["action"]), dtype=np.float64)
    for key, values in (("observation.state", state), ("action", action)):
        for stat, fn in (("min", np.min), ("max", np.max), ("mean", np.mean), ("std", np.std)):
            np.testing.assert_allclose(stats[key][stat], fn(values, axis=0), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(stats[key]["q50"], np.quantile(values, 0.5, axis=0), rtol=1e-6, atol=1e-9)
        assert stats[key]["count"] == [len(values)]
    image_keys = [k for k, ft in info["features"].items() if ft["dtype"] == "image"]
    out_episodes = []
    for ep in episodes:
        lo, hi = ep["dataset_from_index"], ep["dataset_to_index"]
        rows = data.select(range(lo, hi))
        assert list(rows["episode_index"]) == [ep["episode_index"]] * (hi - lo)
        assert list(rows["frame_index"]) == list(range(hi - lo))
        assert ep["length"] == hi - lo
        np.testing.assert_allclose(list(rows["timestamp"]), np.arange(hi - lo) / info["fps"], rtol=1e-6)
        assert ep["tasks"] == [task_of[rows["task_index"][0]]]
        image_shape = None
        for key in image_keys:
            img = rows[0][key]  # a PIL image, decoded by datasets.Image
            image_shape = [img.height, img.width, len(img.getbands())]
            assert image_shape == info["features"][key]["shape"], (image_shape, info["features"][key])
        out_episodes.append(
            {
                "index": ep["episode_index"],
                "id": ep.get("kata/id"),
                "labels": json.loads(ep["kata/labels"]) if ep.get("kata/labels") else None,
                "p": ep.get("kata/p"),
                "task": ep["tasks"][0],
                "state": [list(r) for r in rows["observation.state"]],
                "action": [list(r) for r in rows["action"]],
                "image_shape": image_shape,
                "data_file": [ep["data/chunk_index"], ep["data/file_index"]],
            }
        )
    print(
        json.dumps(
            {
                "fps": info["fps"],
                "robot_type": info["robot_type"],
                "state_names": info["features"]["observation.state"]["names"],
                "tasks": [task_of[i] for i in sorted(task_of)],
                "episodes": out_episodes,
                "row_groups": sum(pq.ParquetFile(p).num_row_groups for p in paths),
            }
        )
    )


def video(root, out):
    with open(os.path.join(root, "meta/info.json")) as f:
        info = json.load(f)
    keys = [k for k, ft in info["features"].items() if ft["dtype"] == "video"]
    assert len(keys) == 1, keys
    key = keys[0]
    episodes = pd.read_parquet(sorted(glob.glob(os.path.join(root, "meta/episodes/*/*.parquet")))[0])
    data = pd.concat(pd.read_parquet(p) for p in sorted(glob.glob(os.path.join(root, "data/*/*.parquet"))))
    assert key not in data.columns, "video frames are not in the data files"
    fps = info["fps"]
    tolerance_s = 1e-4
    streams = {}
    lengths = []
    with open(out, "wb") as sink:
        for _, ep in episodes.iterrows():
            path = os.path.join(root, info["video_path"].format(
                video_key=key,
                chunk_index=int(ep[f"videos/{key}/chunk_index"]),
                file_index=int(ep[f"videos/{key}/file_index"])))
            start = float(ep[f"videos/{key}/from_timestamp"])
            rows = data[data["episode_index"] == ep["episode_index"]]
            wanted = [start + float(ts) for ts in rows["timestamp"]]
            assert abs(float(ep[f"videos/{key}/to_timestamp"]) - (start + len(rows) / fps)) < 1e-6
            with av.open(path) as container:
                stream = container.streams.video[0]
                streams[path] = {
                    "video.height": stream.height,
                    "video.width": stream.width,
                    "video.codec": stream.codec.canonical_name,
                    "video.pix_fmt": stream.pix_fmt,
                    "video.fps": int(stream.base_rate),
                }
                container.seek(round(wanted[0] / stream.time_base) - 1, backward=True,
                               any_frame=False, stream=stream)
                loaded = []
                for frame in container.decode(stream):
                    ts = float(frame.pts * stream.time_base)
                    loaded.append((ts, frame.to_ndarray(format="rgb24")))
                    if ts >= wanted[-1]:
                        break
            for t in wanted:
                ts, rgb = min(loaded, key=lambda item: abs(item[0] - t))
                assert abs(ts - t) <= tolerance_s, (path, t, ts)
                sink.write(np.ascontiguousarray(rgb).tobytes())
            lengths.append(len(wanted))
    print(json.dumps({"key": key, "info": info["features"][key].get("info"),
                      "streams": list(streams.values()), "lengths": lengths}))


def value(e, k, j):
    """Entry j of frame k of episode e (exact in float32)."""
    return 0.25 * (e + 1) + 0.125 * k + j


def write(root):
    lengths = [6, 9, 4]
    rows = {"observation.state": [], "action": [], "timestamp": [], "frame_index": [],
            "episode_index": [], "index": [], "task_index": []}
    for e, n in enumerate(lengths):
        for k in range(n):
            rows["observation.state"].append([value(e, k, j) for j in range(4)])
            rows["action"].append([-value(e, k, j) / 8 for j in range(3)])
            rows["timestamp"].append(k / FPS)
            rows["frame_index"].append(k)
            rows["episode_index"].append(e)
            rows["index"].append(len(rows["index"]))
            rows["task_index"].append(e % 2)
    features = {
        "observation.state": {"dtype": "float32", "shape": [4], "names": {"motors": STATE_NAMES}},
        "action": {"dtype": "float32", "shape": [3], "names": {"motors": ACTION_NAMES}},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    os.makedirs(os.path.join(root, "data/chunk-000"), exist_ok=True)
    os.makedirs(os.path.join(root, "meta/episodes/chunk-000"), exist_ok=True)
    data = datasets.Dataset.from_dict(rows, features=hf_features(features))
    data.to_parquet(os.path.join(root, "data/chunk-000/file-000.parquet"))
    task_names = ["reach the target", "reach it gently"]
    tasks = pd.DataFrame({"task_index": range(2)}, index=pd.Index(task_names, name="task"))
    tasks.to_parquet(os.path.join(root, "meta/tasks.parquet"))
    starts = np.cumsum([0] + lengths)
    episodes = datasets.Dataset.from_dict(
        {
            "episode_index": list(range(len(lengths))),
            "tasks": [[task_names[e % 2]] for e in range(len(lengths))],
            "length": lengths,
            "dataset_from_index": [int(s) for s in starts[:-1]],
            "dataset_to_index": [int(s) for s in starts[1:]],
            "data/chunk_index": [0] * len(lengths),
            "data/file_index": [0] * len(lengths),
        }
    )
    episodes.to_parquet(os.path.join(root, "meta/episodes/chunk-000/file-000.parquet"))
    info = {
        "codebase_version": "v3.0",
        "robot_type": "tendon-1dof",
        "total_episodes": len(lengths),
        "total_frames": int(starts[-1]),
        "total_tasks": 2,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": f"0:{len(lengths)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features,
    }
    with open(os.path.join(root, "meta/info.json"), "w") as f:
        json.dump(info, f, indent=4)
    print(json.dumps({"lengths": lengths, "state": rows["observation.state"], "action": rows["action"],
                      "tasks": [task_names[e % 2] for e in range(len(lengths))]}))


if __name__ == "__main__":
    {"read": read, "write": write, "video": video}[sys.argv[1]](*sys.argv[2:])
