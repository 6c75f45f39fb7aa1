"""Loading the simulator's dataset directories (gradeflow-sim-v1, see meta.json)."""
import json
import os

import numpy as np
import torch

from losses import l1
from models import MAX_DEPTH_M

VAL_BUILDINGS = (27, 28, 29)  # held out of the train split for validation; the test split is never trained on


class Split:
    def __init__(self, root, load_radar=False, val_buildings=VAL_BUILDINGS):
        self.root, self.val_buildings = root, tuple(val_buildings)
        if not os.path.exists(os.path.join(root, "meta.json")):
            raise SystemExit(f"{root}: no meta.json (not a `gradeflow simulate` dataset directory)")
        with open(os.path.join(root, "meta.json")) as f:
            self.meta = json.load(f)
        L = lambda n, mm="r": np.load(os.path.join(root, n), mmap_mode=mm)
        self.radar = L("radar.npy")
        if load_radar:
            self.radar = np.ascontiguousarray(self.radar)
        self.rgb = L("rgb.npy")
        self.clear = L("clear.npy")
        self.depth = np.ascontiguousarray(L("depth.npy"))
        self.smoke = np.asarray(L("smoke.npy"))
        self.intr = np.asarray(L("intrinsics.npy"))
        self.building = np.asarray(L("building.npy")).astype(np.int64)
        self.n = len(self.depth)

    def indices(self, part):
        """part: 'train' (buildings not in val_buildings), 'val', or 'all'."""
        v = np.isin(self.building, self.val_buildings)
        if part == "train":
            return np.nonzero(~v)[0]
        if part == "val":
            if not v.any():
                raise SystemExit(f"{self.root}: none of the validation buildings {self.val_buildings} is in the "
                                 f"data (buildings {sorted(set(self.building.tolist()))}); set --val-buildings")
            return np.nonzero(v)[0]
        return np.arange(self.n)


def t_radar(split, idx):
    return torch.from_numpy(np.asarray(split.radar[idx], np.float32))


def t_depth(split, idx):
    return torch.from_numpy(split.depth[idx][:, None].astype(np.float32))  # NaN = invalid


@torch.no_grad()
def batched_mae(predict, split, frames, batch=16):
    """Stage 1's validation MAE: masked L1 over the valid pixels of each batch of `batch`
    frames, the batches' mean. predict(split, idx) -> [B,1,H,W] depth in metres."""
    return float(np.mean([float(l1(predict(split, frames[i:i + batch]), t_depth(split, frames[i:i + batch])))
                          for i in range(0, len(frames), batch)]))


def t_rgb(arr_u8):
    return torch.from_numpy(np.ascontiguousarray(arr_u8)).permute(0, 3, 1, 2).float() / 255.0


def norm_depth(d_m):
    """metres -> [-1, 1] (depth_normalization.json: min 0, max 11.18); NaN -> far (11.18)."""
    d = torch.nan_to_num(d_m, nan=MAX_DEPTH_M).clamp(0, MAX_DEPTH_M)
    return d / MAX_DEPTH_M * 2.0 - 1.0


def denorm_depth(x):
    return (x + 1.0) * 0.5 * MAX_DEPTH_M


def open_split(a):
    """The split of a stage's --data with its --val-buildings; sets a.train_idx."""
    s = Split(a.data, val_buildings=a.val_buildings)
    a.train_idx = s.indices("train")
    return s
