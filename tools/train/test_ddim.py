"""Cross-check ddim.py against diffusers' DDIMScheduler (needs diffusers). Prints timesteps and max abs diff."""
import os, sys; sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np
from ddim import DDIM
try:
    from diffusers import DDIMScheduler
except ImportError:
    print("no diffusers"); raise SystemExit
import torch
for cfg in [dict(beta_schedule='scaled_linear',beta_start=0.00085,beta_end=0.012,prediction_type='v_prediction',timestep_spacing='trailing',steps_offset=0,set_alpha_to_one=True,clip_sample=False),
            dict(beta_schedule='linear',prediction_type='epsilon',timestep_spacing='leading',steps_offset=1,set_alpha_to_one=False,clip_sample=True,clip_sample_range=1.0)]:
    a=DDIM(**cfg); b=DDIMScheduler(num_train_timesteps=1000,**cfg)
    a.set_timesteps(8); b.set_timesteps(8); print(a.timesteps, b.timesteps.numpy())
    rng=np.random.default_rng(0); x=rng.standard_normal((1,4,16,32)).astype(np.float32); xb=torch.from_numpy(x.copy())
    for t in a.timesteps:
        o=np.tanh(x)*0.5+0.1
        x,_=a.step(o,int(t),x); xb=b.step(torch.from_numpy((np.tanh(xb.numpy())*0.5+0.1).astype(np.float32)),int(t),xb).prev_sample
    print(np.abs(x-xb.numpy()).max())
