"""Progressive distillation (Salimans & Ho, 2022) of the diffusion refiner's DDIM sampler: a
student U-Net taking N/2 steps learns to land, in one step, where two of its teacher's N steps
land, on the same z_c and guidance. One halving per run (8 -> 4 -> 2 -> 1), each student
starting from its teacher's weights. The control a student must beat is its teacher run at
the student's step count, undistilled (steps_sweep.py).

Per sample: a timestep t of the student's own trailing schedule, x_t = add_noise(E(gt), noise, t)
(cache_conditions.py's z0), guidance as in Stage 2 (the frozen rgb_guidance on the paper's
smoke augmentation, zeroed with probability --p-zero, black images --p-black). The teacher
takes DDIM steps t -> t - T/N -> t'' = t - 2T/N; the target is the x0 that one DDIM step of
the student from x_t to t'' must predict to land on the teacher's x_t'':
    x0~ = (x_t'' - (s''/s) x_t) / (a'' - (s''/s) a),   a = sqrt(acp_t), s = sqrt(1 - acp_t)
(at the last step, t'' < 0 and acp = 1: x0~ is the teacher's x0). Loss: MSE(x0_hat, x0~) in
latent space, weighted by max(SNR_t, 1) (the paper's truncated-SNR weighting).

    python tools/train/train_distill.py --ckpt CK --teacher unet --teacher-steps 8 --steps 3000
    python tools/train/train_distill.py --ckpt CK --teacher unet_4step --teacher-steps 4 --steps 3000

Needs <ckpt>/<teacher>.pt, rgb_guidance.pt, vae_decoder.pt (from_onnx.py rebuilds them from
shipped files) and the cached conditions. Output: <ckpt>/unet_<N/2>step.pt; manifest
stages/distill_<N/2>step.json with the student's and the teacher's validation MAE."""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cache_conditions  # noqa: E402
import common as C  # noqa: E402
import data as D  # noqa: E402
import diffusion_common as DC  # noqa: E402
from config import SCHEDULER_CONFIG, build_one  # noqa: E402
from ddim import DDIM  # noqa: E402
from fog import rgb_batch  # noqa: E402


def coef(acp, t, like):
    """alphas_cumprod at per-sample timesteps t (negative: 1, set_alpha_to_one) as [B,1,1,1]."""
    a = np.where(t >= 0, acp[np.clip(t, 0, None)], 1.0).astype(np.float32)
    return like.new_tensor(a).reshape(-1, 1, 1, 1)


def ddim_to(acp, x0, x_t, t, t_next):
    """One DDIM (eta 0) step from x_t at t to t_next, given the predicted x0."""
    a_t, a_n = coef(acp, t, x_t), coef(acp, t_next, x_t)
    eps = (x_t - a_t.sqrt() * x0) / (1 - a_t).sqrt()
    return a_n.sqrt() * x0 + (1 - a_n).sqrt() * eps


def distill_target(acp, x_t, t, x_next, t_next):
    """The x0 whose DDIM step from (x_t, t) lands on x_next at t_next."""
    a_t, a_n = coef(acp, t, x_t), coef(acp, t_next, x_t)
    r = (1 - a_n).sqrt() / (1 - a_t).sqrt()
    return (x_next - r * x_t) / (a_n.sqrt() - r * a_t.sqrt())


def main():
    ap = C.parser(__doc__, steps=3000, bs=16, lr=1e-4)
    ap.add_argument("--teacher", default="unet", help="the teacher's checkpoint name in --ckpt")
    ap.add_argument("--teacher-steps", type=int, default=8)
    ap.add_argument("--p-zero", type=float, default=0.5)
    ap.add_argument("--p-black", type=float, default=0.05)
    a = ap.parse_args()
    n_t = a.teacher_steps
    if n_t < 2 or n_t % 2:
        raise SystemExit(f"--teacher-steps {n_t}: must be even, ≥ 2")
    n_s = n_t // 2
    stage, out = f"distill_{n_s}step", f"unet_{n_s}step"
    if C.already_done(a, stage):
        return
    C.setup(a)
    s = D.open_split(a)
    _, z0_all, zc_all = cache_conditions.load(a.ckpt)
    teacher, student = build_one("unet"), build_one("unet")
    teacher.load_state_dict(C.load_state(a.ckpt, a.teacher))
    student.load_state_dict(C.load_state(a.ckpt, a.teacher))
    teacher = DC.frozen(teacher)
    guide, dec = build_one("rgb_guidance"), build_one("vae_decoder")
    guide.load_state_dict(C.load_state(a.ckpt, "rgb_guidance"))
    dec.load_state_dict(C.load_state(a.ckpt, "vae_decoder"))
    guide, dec = DC.frozen(guide), DC.frozen(dec)
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    acp = sched.alphas_cumprod
    student_ts = sched.set_timesteps(n_s).copy()
    stride = sched.T // n_t  # the teacher's step, as DDIM.step takes it

    def step(idx, rng):
        z0, zc = torch.from_numpy(z0_all[idx]), torch.from_numpy(zc_all[idx])
        with torch.no_grad():
            rgb = rgb_batch(s, idx, rng)
            rgb[torch.from_numpy(rng.random(len(idx)) < a.p_black)] = 0.0
            keep = torch.from_numpy((rng.random(len(idx)) >= a.p_zero).astype(np.float32)).reshape(-1, 1, 1, 1)
            g = [r * keep for r in guide(rgb)]
            t = rng.choice(student_ts, size=len(idx))
            x_t = sched.add_noise(z0, torch.randn_like(z0), t)
            x, tt = x_t, t
            for _ in range(2):
                x0 = teacher.forward_x0(torch.cat([x, zc], 1), torch.from_numpy(tt.astype(np.float32)), *g)
                x, tt = ddim_to(acp, x0, x, tt, tt - stride), tt - stride
            target = distill_target(acp, x_t, t, x, tt)
        x0_hat = student.forward_x0(torch.cat([x_t, zc], 1), torch.from_numpy(t.astype(np.float32)), *g)
        a_t = coef(acp, t, x_t)
        w = torch.clamp(a_t / (1 - a_t), min=1.0)  # max(SNR, 1)
        loss = (w * (x0_hat - target).pow(2)).mean()
        return loss, {"mse": float((x0_hat - target).pow(2).mean().detach())}

    @torch.no_grad()
    def validate():
        va = s.indices("val")
        vi = va[:: max(1, len(va) // 64)][:64]
        gt, zc = D.t_depth(s, vi), torch.from_numpy(zc_all[vi])
        zero, rgb = DC.zero_guidance(student, len(vi)), list(guide(D.t_rgb(s.rgb[vi])))
        return {"val_frames": int(len(vi)),
                f"val_student_ddim{n_s}_mae_m_zero_guidance": DC.ddim_val(student, dec, zc, gt, zero, steps=n_s),
                f"val_teacher_ddim{n_t}_mae_m_zero_guidance": DC.ddim_val(teacher, dec, zc, gt, zero, steps=n_t),
                f"val_student_ddim{n_s}_mae_m_rgb": DC.ddim_val(student, dec, zc, gt, rgb, steps=n_s),
                f"val_teacher_ddim{n_t}_mae_m_rgb": DC.ddim_val(teacher, dec, zc, gt, rgb, steps=n_t)}

    C.train(a, stage, {out: student}, list(student.parameters()), step, [out], validate,
            extra={"teacher": {"name": a.teacher, "steps": n_t,
                               "weights_sha256": C.weights_sha256(C.load_state(a.ckpt, a.teacher))},
                   "frozen": {n: C.weights_sha256(C.load_state(a.ckpt, n)) for n in ("rgb_guidance", "vae_decoder")},
                   "conditions": cache_conditions.inputs(a.ckpt)})


if __name__ == "__main__":
    main()
