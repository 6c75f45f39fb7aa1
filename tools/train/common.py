"""Shared training utilities: seeds, wall-clock-budgeted cosine LR, logging."""
import argparse
import json
import math
import os
import random
import time

import numpy as np
import torch


def parser(desc, minutes, bs, lr):
    ap = argparse.ArgumentParser(description=desc)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", default="/work/ckpt")
    ap.add_argument("--minutes", type=float, default=minutes, help="wall-clock training budget")
    ap.add_argument("--bs", type=int, default=bs)
    ap.add_argument("--lr", type=float, default=lr)
    ap.add_argument("--wd", type=float, default=1e-2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after N steps (0 = budget only)")
    return ap


def setup(a):
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    random.seed(a.seed)
    os.makedirs(a.ckpt, exist_ok=True)
    return np.random.default_rng(a.seed)


class Budget:
    """Cosine LR decay over a wall-clock budget (5 % linear warm-up); done() when it is spent."""

    def __init__(self, opt, minutes, lr, max_steps=0):
        self.opt, self.total, self.lr, self.max_steps = opt, minutes * 60.0, lr, max_steps
        self.t0 = time.time()
        self.step = 0

    def frac(self):
        return min(1.0, (time.time() - self.t0) / self.total)

    def tick(self):
        f = self.frac()
        lr = self.lr * (f / 0.05 if f < 0.05 else 0.5 * (1 + math.cos(math.pi * (f - 0.05) / 0.95)))
        for g in self.opt.param_groups:
            g["lr"] = max(lr, self.lr * 1e-3)
        self.step += 1
        return lr

    def done(self):
        return self.frac() >= 1.0 or (self.max_steps and self.step >= self.max_steps)

    def elapsed(self):
        return time.time() - self.t0


def log(path, rec):
    rec = dict(rec, time=round(time.time(), 1))
    print(json.dumps(rec), flush=True)
    with open(path, "a") as f:
        f.write(json.dumps(rec) + "\n")
