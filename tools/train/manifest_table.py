"""Render export.py's training_manifest.json as the model card's tables: per stage its steps,
batch, learning rate, seed, wall time and validation figures, and per trained output the
SHA-256 of its weights; then the SHA-256 of every shipped file.

    python tools/train/manifest_table.py models/grade-sim/training_manifest.json
"""
import json
import sys

ORDER = ["stage1", "autoencoder", "conditions", "stage2", "refiner", "rgb_depth"]


def fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def main(path):
    m = json.load(open(path))
    stages = m["stages"]
    print("| stage | steps | batch | lr | seed | wall (h) | validation | weights SHA-256 (first 16 hex) |")
    print("|---|---:|---:|---:|---:|---:|---|---|")
    for name in sorted(stages, key=lambda s: ORDER.index(s) if s in ORDER else len(ORDER)):
        s = stages[name]
        a = s.get("args", {})
        val = ", ".join(f"{k} {fmt(v)}" for k, v in s.get("validation", {}).items())
        hashes = ", ".join(f"`{o}` {v['weights_sha256'][:16]}" for o, v in s.get("outputs", {}).items()
                           if isinstance(v, dict) and "weights_sha256" in v)
        cells = [name, a.get("steps", "–"), a.get("bs", "–"), a.get("lr", "–"), a.get("seed", "–"),
                 f"{s.get('wall_s', 0) / 3600:.2f}", val or "–", hashes or "–"]
        print("| " + " | ".join(str(c) for c in cells) + " |")
    print("\n| file | SHA-256 |\n|---|---|")
    for f, h in sorted(m["files_sha256"].items()):
        print(f"| `{f}` | `{h}` |")


if __name__ == "__main__":
    main(sys.argv[1])
