"""Benchmark datasets for tools/bench-lerobot, written the way LeRobot writes them
(Hugging Face `datasets`): the tendon arm (40 episodes x 60 frames) and a PR2
set (40 x 90 frames of 96x96 PNG, commands only: its state is the image latent).

Usage: bench_lerobot_data.py DIR   (writes DIR/tendon and DIR/pr2)
"""
import io, json, os, sys
import numpy as np, datasets
from PIL import Image

def hf(features):
    out = {}
    for k, ft in features.items():
        if ft["dtype"] == "image": out[k] = datasets.Image()
        elif ft["shape"] == [1]: out[k] = datasets.Value(ft["dtype"])
        else: out[k] = datasets.Sequence(length=ft["shape"][0], feature=datasets.Value(ft["dtype"]))
    return datasets.Features(out)

def make(root, n_eps, n_frames, state_names, n_action, fps, image):
    rng = np.random.default_rng(0)
    rows = {"action": [], "timestamp": [], "frame_index": [], "episode_index": [], "index": [], "task_index": []}
    feats = {"action": {"dtype": "float32", "shape": [n_action], "names": None}}
    if state_names:
        rows["observation.state"] = []
        feats["observation.state"] = {"dtype": "float32", "shape": [len(state_names)], "names": state_names}
    if image:
        rows["observation.images.head"] = []
        feats["observation.images.head"] = {"dtype": "image", "shape": [96, 96, 3], "names": ["height", "width", "channel"]}
    for k in ["timestamp"]: feats[k] = {"dtype": "float32", "shape": [1], "names": None}
    for k in ["frame_index", "episode_index", "index", "task_index"]: feats[k] = {"dtype": "int64", "shape": [1], "names": None}
    for e in range(n_eps):
        for k in range(n_frames):
            if state_names: rows["observation.state"].append(list(rng.uniform(0, 1, len(state_names))))
            rows["action"].append(list(rng.uniform(-0.1, 0.1, n_action)))
            if image:
                px = (rng.uniform(0, 255, (96, 96, 3))).astype(np.uint8)
                px[:, :48] = 30  # some flat area, like a real scene
                buf = io.BytesIO(); Image.fromarray(px).save(buf, format="PNG")
                rows["observation.images.head"].append({"bytes": buf.getvalue(), "path": None})
            rows["timestamp"].append(k / fps); rows["frame_index"].append(k)
            rows["episode_index"].append(e); rows["index"].append(len(rows["index"])); rows["task_index"].append(0)
    os.makedirs(f"{root}/data/chunk-000", exist_ok=True); os.makedirs(f"{root}/meta", exist_ok=True)
    datasets.Dataset.from_dict(rows, features=hf(feats)).to_parquet(f"{root}/data/chunk-000/file-000.parquet")
    info = {"codebase_version": "v3.0", "fps": fps, "total_episodes": n_eps, "total_frames": n_eps * n_frames, "features": feats}
    json.dump(info, open(f"{root}/meta/info.json", "w"))

make(sys.argv[1] + "/tendon", 40, 60, ["theta", "f0", "f1", "f2"], 3, 5, False)
make(sys.argv[1] + "/pr2", 40, 90, None, 7, 5, True)
