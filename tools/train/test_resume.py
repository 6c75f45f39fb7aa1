"""Proof that a stage resumes exactly (kept out of CI: it trains). For each stage script given,
N steps uninterrupted, against N/2 steps, a SIGKILL, and the same command rerun to N: the
final weights' SHA-256 (common.weights_sha256) must be identical, and the rerun must have
resumed (its log says from which step). Exits 1 on any mismatch.

    python tools/train/test_resume.py --data /tmp/v4dev/train --val-buildings 5 --steps 40
        [--stages stage1 autoencoder ...] [--work /tmp/resume-test]

Stages: stage1, autoencoder, rgb_depth (from the data alone) and, after those, refiner and
stage2 (their inputs are made once by cache_conditions.py from the first run's weights and
shared by both runs)."""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = {"stage1": "train_stage1.py", "autoencoder": "train_autoencoder.py", "rgb_depth": "train_rgb_depth.py",
           "refiner": "train_refiner.py", "stage2": "train_stage2.py"}
NEEDS_CONDITIONS = ("refiner", "stage2")
SHARED = ("radar_depth.pt", "vae_encoder.pt", "vae_decoder.pt", "radar_pred.npy", "latents.npz")


def command(a, stage, ckpt):
    return [sys.executable, os.path.join(HERE, SCRIPTS[stage]), "--data", a.data, "--ckpt", ckpt,
            "--steps", str(a.steps), "--ckpt-every", str(a.steps // 4), "--log-every", str(a.steps // 4),
            "--threads", str(a.threads), "--val-buildings", *map(str, a.val_buildings), "--bs", str(a.bs)]


def hashes(ckpt, stage):
    with open(os.path.join(ckpt, "stages", f"{stage}.json")) as f:
        return {n: o["weights_sha256"] for n, o in json.load(f)["outputs"].items()}


def log_lines(ckpt, stage):
    p = os.path.join(ckpt, f"{stage}.log.jsonl")
    if not os.path.exists(p):
        return []
    with open(p) as f:
        return [json.loads(line) for line in f if line.strip()]


def killed_at_half(a, stage, ckpt):
    """Start the stage, SIGKILL it once its checkpoint at N/2 (or later) exists, return that step."""
    p = subprocess.Popen(command(a, stage, ckpt), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while p.poll() is None:
        done = [r["step"] for r in log_lines(ckpt, stage) if "checkpoint" in r]
        if done and done[-1] >= a.steps // 2:
            p.send_signal(signal.SIGKILL)
            p.wait()
            return done[-1]
        time.sleep(0.05)
    raise SystemExit(f"{stage}: finished before it could be killed (raise --steps)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--val-buildings", type=int, nargs="+", default=[27, 28, 29])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--bs", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--stages", nargs="+", default=list(SCRIPTS))
    ap.add_argument("--work", default="/tmp/resume-test")
    a = ap.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    straight, resumed = os.path.join(a.work, "straight"), os.path.join(a.work, "resumed")
    for d in (straight, resumed):
        os.makedirs(d)
    failed = False
    for stage in a.stages:
        if stage in NEEDS_CONDITIONS and not os.path.exists(os.path.join(straight, "latents.npz")):
            for pre in ("stage1", "autoencoder"):
                if not os.path.exists(os.path.join(straight, f"{pre}.pt")):
                    subprocess.run(command(a, pre, straight), check=True, stdout=subprocess.DEVNULL)
            subprocess.run([sys.executable, os.path.join(HERE, "cache_conditions.py"), "--data", a.data,
                            "--ckpt", straight, "--threads", str(a.threads)], check=True, stdout=subprocess.DEVNULL)
            for f in SHARED:
                shutil.copy(os.path.join(straight, f), resumed)
        t0 = time.time()
        subprocess.run(command(a, stage, straight), check=True, stdout=subprocess.DEVNULL)
        t1 = time.time()
        at = killed_at_half(a, stage, resumed)
        subprocess.run(command(a, stage, resumed), check=True, stdout=subprocess.DEVNULL)
        res = [r["step"] for r in log_lines(resumed, stage) if "resumed_from" in r]
        h1, h2 = hashes(straight, stage), hashes(resumed, stage)
        ok = h1 == h2 and res == [at]
        failed |= not ok
        print(json.dumps({"stage": stage, "steps": a.steps, "killed_after_checkpoint": at, "resumed_from": res,
                          "identical": h1 == h2, "weights_sha256": h1, "straight_s": round(t1 - t0, 1),
                          "ok": ok}), flush=True)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
