#!/bin/bash
# The whole GRADE-sim recipe, in order (about 80 min wall-clock on the 2-core dev machine):
#   A: Stage 1 (radar_depth, 25 min, 1 thread) || autoencoder (13 min) then rgb_depth (11 min)
#   B: latent cache + Stage 2 (unet, 22 min, 2 threads)
#   C: Stage 3 (rgb_guidance, 15 min, 2 threads), export + parity, held-out eval, ORT bench
# Env: PY (python), DATA (train split), TEST (test split), CK (checkpoints), LOGS, OUT,
#      S1_MIN VAE_MIN RGBD_MIN S2_MIN S3_MIN (minute budgets).
set -e
D="$(dirname "$0")"
"$D/phaseA.sh"
"$D/phaseBC.sh"
