"""Chosen widths and the diffusion schedule: one place, used by training, export and evaluation."""
import models as M

RADAR = dict(d=96, layers=4, heads=4, pd=8, pr=16, dec=(32, 16, 8), ff=2)
VAE_ENC = dict(ch=(8, 16, 24, 32), blocks=(0, 0, 1, 1))
VAE_DEC = dict(ch=(4, 8, 24, 32), blocks=(0, 0, 1, 1))
UNET = dict(ch=(24, 32, 48), tdim=64)
UNET_X0_RESIDUAL = True  # see models.UNet: x0_hat = z_c + f, exported as v
GUIDE = dict(ch=UNET["ch"], stem=(8, 16, 32))
RGBD = dict(ch=(12, 24, 48, 64))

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


def build():
    return {
        "radar_depth": M.RadarDepth(**RADAR),
        "vae_encoder": M.VaeEncoder(**VAE_ENC),
        "vae_decoder": M.VaeDecoder(**VAE_DEC),
        "unet": M.UNet(**UNET, alphas_cumprod=_acp() if UNET_X0_RESIDUAL else None),
        "rgb_guidance": M.RgbGuidance(**GUIDE),
        "rgb_depth": M.RgbDepth(**RGBD),
    }
