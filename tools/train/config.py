"""Chosen widths and the diffusion schedule: one place, used by training, export and evaluation.
V4 is what models/grade-sim/ ships, the v4 recipe's structure (issue 15: no full-resolution
convs, GroupNorm as LayerNormalization, the radar patch embedding as a MatMul); V3 the one
before, for export_candidates.py and compare_structures.py."""
import ast

import models as M

V3 = dict(
    radar_depth=dict(d=96, layers=4, heads=4, pd=8, pr=16, dec=(32, 16, 8), ff=2),
    vae_encoder=dict(ch=(8, 16, 24, 32), blocks=(0, 0, 1, 1)),
    vae_decoder=dict(ch=(4, 8, 24, 32), blocks=(0, 0, 1, 1)),
    unet=dict(ch=(24, 32, 48), tdim=64),
    rgb_guidance=dict(ch=(24, 32, 48), stem=(8, 16, 32)),
    rgb_depth=dict(ch=(12, 24, 48, 64)),
)
V4 = dict(
    radar_depth=dict(d=96, layers=4, heads=4, pd=8, pr=16, dec=(32, 16), ff=2, embed="matmul", angle=4,
                     head="shuffle"),
    vae_encoder=dict(ch=(8, 16, 24, 32), blocks=(0, 0, 1, 1), unshuffle=4),
    vae_decoder=dict(ch=(4, 8, 24, 32), blocks=(0, 0, 1, 1), unshuffle=4),
    unet=dict(ch=(16, 24, 32), tdim=64, norm="layernorm"),
    rgb_guidance=dict(ch=(16, 24, 32), stem=(8, 16, 32), norm="layernorm", unshuffle=4),
    rgb_depth=dict(ch=(12, 24, 48, 64)),
    refiner=dict(ch=(24, 32), blocks=(1, 4)),
)
VERSIONS = {"v3": V3, "v4": V4}
UNET_X0_RESIDUAL = True  # see models.UNet: x0_hat = z_c + f, exported as v

SCHEDULER_CONFIG = {
    "_class_name": "DDIMScheduler",
    "num_train_timesteps": 1000,
    "beta_start": 0.00085,
    "beta_end": 0.012,
    "beta_schedule": "scaled_linear",
    "prediction_type": "v_prediction",
    "timestep_spacing": "trailing",
    "steps_offset": 0,
    "set_alpha_to_one": True,
    "clip_sample": False,
    "clip_sample_range": 1.0,
}
DEPTH_NORMALIZATION = {"min_m": 0.0, "max_m": M.MAX_DEPTH_M}


def _acp():
    from ddim import DDIM
    return DDIM.from_config(SCHEDULER_CONFIG).alphas_cumprod


CLASSES = {"radar_depth": M.RadarDepth, "vae_encoder": M.VaeEncoder, "vae_decoder": M.VaeDecoder,
           "unet": M.UNet, "rgb_guidance": M.RgbGuidance, "rgb_depth": M.RgbDepth, "refiner": M.Refiner}


# The autoencoder distilled from the frozen one (train_distill_autoencoder.py): its structure
# with the 32x64 level's Block dropped, the same latent space at less compute (issue 17).
FAST_AUTOENCODER = {"vae_encoder_fast": ("vae_encoder", dict(blocks=(0, 0, 0, 1))),
                    "vae_decoder_fast": ("vae_decoder", dict(blocks=(0, 0, 0, 1)))}


def parse_overrides(pairs):
    """["d=192", "heads=6"] -> {"d": 192, "heads": 6}: structure overrides given on a command line."""
    return {k: ast.literal_eval(v) for k, v in (kv.split("=", 1) for kv in pairs)}


def build_one(name, version="v4", **override):
    if name in FAST_AUTOENCODER:
        base, fast = FAST_AUTOENCODER[name]
        return build_one(base, version, **dict(fast, **override))
    kw = dict(VERSIONS[version][name], **override)
    if name == "unet" and UNET_X0_RESIDUAL:
        kw["alphas_cumprod"] = _acp()
    return CLASSES[name](**kw)


def build(version="v4"):
    return {name: build_one(name, version) for name in VERSIONS[version]}
