"""Golden vectors for the diffusion node's DDIM sampler, from diffusers' DDIMScheduler.

For each scheduler config below: the timesteps for 8 (and 3) inference steps, and a whole
η = 0 sampling loop on a 16-value sample with a fixed analytic "model"
(model_output = 0.8·x − 0.1 + 1e-4·t), so the Rust sampler is checked end to end.

    python3 -m venv /tmp/ddim && /tmp/ddim/bin/pip install torch diffusers==0.43.0
    /tmp/ddim/bin/python tools/golden/ddim_golden.py > nodes/diffusion/tests/golden/ddim.json
"""

import json

import diffusers
import torch
from diffusers import DDIMScheduler

CONFIGS = [
    dict(beta_schedule="scaled_linear", beta_start=0.00085, beta_end=0.012,
         prediction_type="v_prediction", timestep_spacing="trailing", set_alpha_to_one=False,
         clip_sample=False),
    dict(beta_schedule="scaled_linear", beta_start=0.00085, beta_end=0.012,
         prediction_type="epsilon", timestep_spacing="leading", steps_offset=1,
         set_alpha_to_one=False, clip_sample=False),
    dict(beta_schedule="linear", prediction_type="epsilon", timestep_spacing="linspace",
         clip_sample=True, clip_sample_range=1.0),
    dict(beta_schedule="squaredcos_cap_v2", prediction_type="sample",
         timestep_spacing="trailing", clip_sample=False),
    dict(beta_schedule="scaled_linear", beta_start=0.00085, beta_end=0.012,
         prediction_type="v_prediction", timestep_spacing="trailing",
         rescale_betas_zero_snr=True, clip_sample=False, set_alpha_to_one=False),
]


def main():
    cases = []
    x_init = torch.linspace(-2.0, 2.0, 16, dtype=torch.float32)
    for config in CONFIGS:
        for steps in (8, 3):
            s = DDIMScheduler(num_train_timesteps=1000, **config)
            s.set_timesteps(steps)
            x = x_init.clone()
            trajectory = []
            for t in s.timesteps:
                out = 0.8 * x - 0.1 + 1e-4 * float(t)
                x = s.step(out, t, x, eta=0.0).prev_sample
                trajectory.append(x.tolist())
            cases.append(dict(config=dict(num_train_timesteps=1000, **config), steps=steps,
                              timesteps=[int(t) for t in s.timesteps],
                              initial=x_init.tolist(), trajectory=trajectory))
    print(json.dumps(dict(diffusers=diffusers.__version__, cases=cases), indent=1))


if __name__ == "__main__":
    main()
