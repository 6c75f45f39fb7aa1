"""Stage 1 or the autoencoder trained with another version's structure (config.VERSIONS), the
same script, data, steps and seed otherwise: the accuracy side of a structure change.

    python tools/train/compare_structures.py stage1 v3 --data /tmp/v4dev/train --ckpt /tmp/acc/stage1_v3 \\
        --steps 300 --bs 8 --val-buildings 5 --threads 1
    (then v4, and autoencoder with --bs 32; the figures are in each ckpt's stages/*.json)
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import config  # noqa: E402
import train_autoencoder  # noqa: E402
import train_stage1  # noqa: E402

SCRIPTS = {"stage1": train_stage1, "autoencoder": train_autoencoder}


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in SCRIPTS or sys.argv[2] not in config.VERSIONS:
        raise SystemExit(f"usage: compare_structures.py {{{','.join(SCRIPTS)}}} {{{','.join(config.VERSIONS)}}} "
                         "[the stage script's arguments]")
    script, version = SCRIPTS[sys.argv[1]], sys.argv[2]
    sys.argv = [sys.argv[0]] + sys.argv[3:]
    script.build_one = lambda name, _version="v4", **kw: config.build_one(name, version, **kw)
    script.main()


if __name__ == "__main__":
    main()
