"""Reference DDIM sampler with diffusers' DDIMScheduler semantics (eta = 0).

Implements: betas (linear, scaled_linear), alphas_cumprod, final_alpha_cumprod from
set_alpha_to_one, set_timesteps with linspace / leading (+ steps_offset) / trailing spacing,
epsilon / v_prediction / sample prediction, clip_sample with clip_sample_range, and
add_noise / get_velocity for training. Works on numpy arrays and torch tensors alike."""
import json

import numpy as np


class DDIM:
    def __init__(self, num_train_timesteps=1000, beta_start=0.0001, beta_end=0.02,
                 beta_schedule="linear", prediction_type="epsilon", timestep_spacing="leading",
                 steps_offset=0, set_alpha_to_one=True, clip_sample=True, clip_sample_range=1.0,
                 **_ignored):
        T = num_train_timesteps
        if beta_schedule == "linear":
            betas = np.linspace(beta_start, beta_end, T, dtype=np.float32)
        elif beta_schedule == "scaled_linear":
            betas = np.linspace(beta_start ** 0.5, beta_end ** 0.5, T, dtype=np.float32) ** 2
        else:
            raise ValueError(f"unsupported beta_schedule {beta_schedule}")
        self.T = T
        self.betas = betas
        self.alphas_cumprod = np.cumprod(1.0 - betas, axis=0).astype(np.float32)
        self.final_alpha_cumprod = np.float32(1.0) if set_alpha_to_one else self.alphas_cumprod[0]
        self.prediction_type = prediction_type
        self.timestep_spacing = timestep_spacing
        self.steps_offset = steps_offset
        self.clip_sample, self.clip_sample_range = clip_sample, clip_sample_range
        self.timesteps = None

    @classmethod
    def from_config(cls, path_or_dict):
        cfg = path_or_dict
        if isinstance(cfg, str):
            with open(cfg) as f:
                cfg = json.load(f)
        return cls(**{k: v for k, v in cfg.items() if not k.startswith("_")})

    def set_timesteps(self, n):
        T = self.T
        self.num_inference_steps = n
        if self.timestep_spacing == "linspace":
            ts = np.linspace(0, T - 1, n).round()[::-1].copy().astype(np.int64)
        elif self.timestep_spacing == "leading":
            ratio = T // n
            ts = (np.arange(0, n) * ratio).round()[::-1].copy().astype(np.int64)
            ts += self.steps_offset
        elif self.timestep_spacing == "trailing":
            ratio = T / n
            ts = np.round(np.arange(T, 0, -ratio)).astype(np.int64)
            ts -= 1
        else:
            raise ValueError(f"unsupported timestep_spacing {self.timestep_spacing}")
        self.timesteps = ts
        return ts

    def step(self, model_output, t, sample):
        """One DDIM step (eta=0). Returns (prev_sample, pred_original_sample)."""
        prev_t = t - self.T // self.num_inference_steps
        a_t = self.alphas_cumprod[t]
        a_prev = self.alphas_cumprod[prev_t] if prev_t >= 0 else self.final_alpha_cumprod
        b_t = 1 - a_t
        if self.prediction_type == "epsilon":
            x0 = (sample - b_t ** 0.5 * model_output) / a_t ** 0.5
            eps = model_output
        elif self.prediction_type == "sample":
            x0 = model_output
            eps = (sample - a_t ** 0.5 * x0) / b_t ** 0.5
        elif self.prediction_type == "v_prediction":
            x0 = a_t ** 0.5 * sample - b_t ** 0.5 * model_output
            eps = a_t ** 0.5 * model_output + b_t ** 0.5 * sample
        else:
            raise ValueError(self.prediction_type)
        if self.clip_sample:
            r = self.clip_sample_range
            x0 = x0.clip(-r, r) if isinstance(x0, np.ndarray) else x0.clamp(-r, r)
        prev = a_prev ** 0.5 * x0 + (1 - a_prev) ** 0.5 * eps
        return prev, x0

    # ---- training helpers (per-sample timesteps t: integer array/tensor [B])
    def _coef(self, t, like):
        a = self.alphas_cumprod[np.asarray(t)] if not hasattr(t, "cpu") else \
            self.alphas_cumprod[t.cpu().numpy()]
        if hasattr(like, "new_tensor"):
            a = like.new_tensor(a)
        return a.reshape(-1, *([1] * (like.ndim - 1)))

    def add_noise(self, x0, noise, t):
        a = self._coef(t, x0)
        return a ** 0.5 * x0 + (1 - a) ** 0.5 * noise

    def get_velocity(self, x0, noise, t):
        a = self._coef(t, x0)
        return a ** 0.5 * noise - (1 - a) ** 0.5 * x0

    def pred_x0(self, model_output, x_t, t):
        a = self._coef(t, x_t)
        if self.prediction_type == "v_prediction":
            return a ** 0.5 * x_t - (1 - a) ** 0.5 * model_output
        if self.prediction_type == "epsilon":
            return (x_t - (1 - a) ** 0.5 * model_output) / a ** 0.5
        return model_output

    def target(self, x0, noise, t):
        if self.prediction_type == "v_prediction":
            return self.get_velocity(x0, noise, t)
        if self.prediction_type == "epsilon":
            return noise
        return x0


def sample(unet_fn, z_c, sched, steps, noise):
    """Run DDIM from `noise` ([B,4,h,w]) conditioned on z_c; unet_fn(sample8, t_float) -> output."""
    sched.set_timesteps(steps)
    x = noise
    for t in sched.timesteps:
        cat = np.concatenate([x, z_c], 1) if isinstance(x, np.ndarray) else __import__("torch").cat([x, z_c], 1)
        out = unet_fn(cat, int(t))
        x, _ = sched.step(out, int(t), x)
    return x
