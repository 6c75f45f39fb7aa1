"""The resumable training loop every v4 stage runs (issue 16): a fixed step count, a warm-up +
cosine LR schedule over those steps, checkpoints every K steps, and a rerun of the same command
that continues from the latest checkpoint and ends with bit-identical weights.

Why it resumes exactly: all randomness of step s comes from seeds derived from (seed, s) — the
batch (an epoch permutation seeded by (seed, epoch)), the augmentation's numpy Generator and
torch's global generator (re-seeded every step) — so the data order position and the RNG
streams are functions of the step counter. The checkpoint still stores the global RNG states
(torch, numpy, random) next to model, optimiser, schedule and step, and restores them.

Files in --ckpt, per stage S:
  S.resume.pt        latest checkpoint (written to S.resume.pt.tmp, then renamed: atomic)
  S.log.jsonl        one JSON line per --log-every steps (lines past a resumed step are dropped)
  stages/S.json      the stage's manifest: args, seed, steps, wall time, validation figures and
                     the SHA-256 of every output file and of its weights; its presence marks the
                     stage done, so a rerun skips it
  <name>.pt          the outputs' state dicts
"""
import argparse
import hashlib
import json
import math
import os
import random
import time

import numpy as np
import torch


def parser(desc, steps, bs, lr):
    ap = argparse.ArgumentParser(description=desc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", default="/work/ckpt4")
    ap.add_argument("--steps", type=int, default=steps, help="optimiser steps in all")
    ap.add_argument("--bs", type=int, default=bs)
    ap.add_argument("--lr", type=float, default=lr, help="peak LR (linear warm-up over 5 %% of the steps, then cosine)")
    ap.add_argument("--wd", type=float, default=1e-2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ckpt-every", type=int, default=200, help="steps between resume checkpoints")
    ap.add_argument("--log-every", type=int, default=25, help="steps between JSON log lines")
    ap.add_argument("--val-buildings", type=int, nargs="+", default=[27, 28, 29],
                    help="building seeds held out of training for validation")
    return ap


def lr_factor(step, steps, warmup=0.05):
    """Linear warm-up over `warmup` of the steps, cosine to 1e-3 of the peak at the last step."""
    w = max(1, int(round(warmup * steps)))
    if step < w:
        return (step + 1) / w
    f = (step - w) / max(1, steps - w)
    return max(1e-3, 0.5 * (1 + math.cos(math.pi * f)))


def step_seed(seed, step, stream):
    """A 63-bit seed for (run seed, step, stream), independent of everything that ran before."""
    h = hashlib.sha256(f"{seed}/{step}/{stream}".encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def batch_at(idx, bs, seed, step):
    """The step's batch (sorted, for mmap locality): epoch permutations seeded by (seed, epoch)."""
    per_epoch = len(idx) // bs
    if per_epoch == 0:
        raise SystemExit(f"--bs {bs} is larger than the {len(idx)} training frames")
    epoch, j = divmod(step, per_epoch)
    p = np.random.default_rng(step_seed(seed, epoch, "epoch")).permutation(idx)
    return np.sort(p[j * bs:(j + 1) * bs])


def weights_sha256(state_dict):
    """SHA-256 of a state dict's content (names, dtypes, shapes, bytes in name order).
    torch.save's files are not byte-reproducible (a random serialization id), this is."""
    h = hashlib.sha256()
    for k in sorted(state_dict):
        t = state_dict[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    return h.hexdigest()


def file_sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_atomic(obj, path):
    tmp = path + ".tmp"
    torch.save(obj, tmp)
    os.replace(tmp, path)


def write_json_atomic(obj, path):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
        f.write("\n")
    os.replace(tmp, path)


def log(path, rec):
    rec = dict(rec, time=round(time.time(), 1))
    print(json.dumps(rec), flush=True)
    with open(path, "a") as f:
        f.write(json.dumps(rec) + "\n")


def stage_manifest_path(ckpt, stage):
    return os.path.join(ckpt, "stages", f"{stage}.json")


def load_state(ckpt, name):
    return torch.load(os.path.join(ckpt, f"{name}.pt"), map_location="cpu")


def setup(a):
    """Threads, deterministic kernels, the seed of the weight initialisation (called before the
    models are built), the ckpt directory."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(step_seed(a.seed, -1, "init"))
    np.random.seed(a.seed)
    random.seed(a.seed)
    torch.use_deterministic_algorithms(True)
    os.makedirs(os.path.join(a.ckpt, "stages"), exist_ok=True)


def already_done(a, stage):
    """Whether the stage's manifest exists (refused if it records other steps or seed)."""
    p = stage_manifest_path(a.ckpt, stage)
    if not os.path.exists(p):
        return False
    with open(p) as f:
        m = json.load(f)
    if m["args"]["steps"] != a.steps or m["args"]["seed"] != a.seed:
        raise SystemExit(f"{p} records steps {m['args']['steps']} seed {m['args']['seed']}, this command asks "
                         f"for steps {a.steps} seed {a.seed}: remove the stage's files to retrain it")
    print(f"{stage}: done ({p}), skipped", flush=True)
    return True


def _truncate_log(path, step):
    """Drop log lines written after the checkpoint a resumed run starts from."""
    if not os.path.exists(path):
        return
    with open(path) as f:
        keep = [line for line in f if json.loads(line).get("step", 0) <= step]
    with open(path + ".tmp", "w") as f:
        f.writelines(keep)
    os.replace(path + ".tmp", path)


def train(a, stage, modules, trainable, step_fn, outputs, validate=None, extra=None):
    """Run (or resume, or skip) stage `stage`.

    modules: {name: nn.Module} whose state is checkpointed (the trainable ones);
    trainable: their parameters the optimiser updates;
    step_fn(idx, rng) -> (loss, {name: float}): one batch's loss, idx the step's frame indices
        (from a.train_idx), rng the step's numpy Generator;
    outputs: names in `modules` written as <ckpt>/<name>.pt at the end;
    validate() -> {name: value} figures for the manifest (optional); extra: more manifest keys.
    The caller checks already_done(a, stage) first (before loading data and models).
    """
    opt = torch.optim.AdamW(trainable, lr=a.lr, weight_decay=a.wd)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: lr_factor(s, a.steps))
    resume = os.path.join(a.ckpt, f"{stage}.resume.pt")
    logp = os.path.join(a.ckpt, f"{stage}.log.jsonl")
    start, wall_before = 0, 0.0
    if os.path.exists(resume):
        ck = torch.load(resume, map_location="cpu", weights_only=False)
        if ck["steps"] != a.steps or ck["seed"] != a.seed:
            raise SystemExit(f"{resume} was written for steps {ck['steps']} seed {ck['seed']}, this command asks "
                             f"for steps {a.steps} seed {a.seed}: remove it to start over")
        for n, m in modules.items():
            m.load_state_dict(ck["modules"][n])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["lr_schedule"])
        torch.set_rng_state(ck["rng"]["torch"])
        np.random.set_state(ck["rng"]["numpy"])
        random.setstate(ck["rng"]["random"])
        start, wall_before = ck["step"], ck["wall_s"]
        _truncate_log(logp, start)
        log(logp, {"stage": stage, "step": start, "resumed_from": resume})
    elif os.path.exists(logp):
        os.remove(logp)  # a fresh start: no lines of an earlier, abandoned run
    for m in modules.values():
        m.train()
    t0 = time.time()
    t_log, s_log, c_log = t0, start, time.process_time()
    for step in range(start, a.steps):
        torch.manual_seed(step_seed(a.seed, step, "torch"))
        rng = np.random.default_rng(step_seed(a.seed, step, "numpy"))
        idx = batch_at(a.train_idx, a.bs, a.seed, step)
        loss, parts = step_fn(idx, rng)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(trainable, 1.0)
        opt.step()
        sched.step()
        done = step + 1
        if done % a.log_every == 0 or done == a.steps:
            now, cpu = time.time(), time.process_time()
            # CPU seconds per step as well as steps/s: on a shared machine the first is the
            # cost of a step, the second also says how busy the machine was
            log(logp, {"stage": stage, "step": done, "lr": opt.param_groups[0]["lr"], "loss": float(loss.detach()),
                       **parts, "steps_per_s": round((done - s_log) / max(now - t_log, 1e-9), 3),
                       "cpu_s_per_step": round((cpu - c_log) / max(done - s_log, 1), 4),
                       "wall_s": round(wall_before + now - t0, 1)})
            t_log, s_log, c_log = now, done, cpu
        if done % a.ckpt_every == 0 and done < a.steps:
            save_atomic({"stage": stage, "step": done, "steps": a.steps, "seed": a.seed,
                         "wall_s": wall_before + time.time() - t0,
                         "modules": {n: m.state_dict() for n, m in modules.items()},
                         "optimizer": opt.state_dict(), "lr_schedule": sched.state_dict(),
                         "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                                 "random": random.getstate()}}, resume)
            log(logp, {"stage": stage, "step": done, "checkpoint": resume})
    files = {}
    for n in outputs:
        p = os.path.join(a.ckpt, f"{n}.pt")
        sd = modules[n].state_dict()
        save_atomic(sd, p)
        files[n] = {"file": os.path.basename(p), "file_sha256": file_sha256(p), "weights_sha256": weights_sha256(sd)}
    for m in modules.values():
        m.eval()
    val = validate() if validate else {}
    manifest = {"stage": stage, "args": {k: v for k, v in vars(a).items() if k != "train_idx"},
                "train_frames": int(len(a.train_idx)), "wall_s": round(wall_before + time.time() - t0, 1),
                "torch": torch.__version__, "outputs": files, "validation": val, **(extra or {})}
    write_json_atomic(manifest, stage_manifest_path(a.ckpt, stage))
    log(logp, {"stage": stage, "step": a.steps, "done": True, **val})
    if os.path.exists(resume):
        os.remove(resume)
