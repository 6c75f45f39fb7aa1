"""GRADE-sim network definitions (PyTorch). Every module exports to ONNX with only ops that
tract 0.23 runs (Conv, Resize, MatMul, Softmax, LayerNormalization, ReduceMean, Sigmoid, Sin/Cos,
Reshape/Transpose, Log, Tanh). GroupNorm is written out by hand (ReduceMean formula) so the
exported graph does not depend on the opset's GroupNormalization semantics."""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

MAX_DEPTH_M = 11.18
LATENT_CH = 4


# ----------------------------------------------------------------------------- helpers
class ManualGroupNorm(nn.Module):
    """GroupNorm as Reshape + ReduceMean; per-channel affine. Numerically == nn.GroupNorm."""

    def __init__(self, groups, ch, eps=1e-5):
        super().__init__()
        self.g, self.c, self.eps = groups, ch, eps
        self.weight = nn.Parameter(torch.ones(ch))
        self.bias = nn.Parameter(torch.zeros(ch))

    def forward(self, x):
        n, c, h, w = x.shape
        y = x.reshape(n, self.g, (c // self.g) * h * w)
        mu = y.mean(dim=2, keepdim=True)
        d = y - mu
        var = (d * d).mean(dim=2, keepdim=True)
        y = d / torch.sqrt(var + self.eps)
        y = y.reshape(n, c, h, w)
        return y * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)


class LayerNormGroupNorm(nn.Module):
    """GroupNorm written as one LayerNormalization over each group's (C/G, H, W) values (ONNX
    opset 17 LayerNormalization, which tract runs as a single fused op) and a per-channel
    affine (a Mul and an Add). Numerically == nn.GroupNorm. The per-group size is a constant of
    the exported graph (int() under tracing) and the batch is -1, so a model exported with a
    symbolic batch (export.py BATCHED) keeps it."""

    def __init__(self, groups, ch, eps=1e-5):
        super().__init__()
        self.g, self.c, self.eps = groups, ch, eps
        self.weight = nn.Parameter(torch.ones(ch))
        self.bias = nn.Parameter(torch.zeros(ch))

    def forward(self, x):
        c, h, w = (int(d) for d in x.shape[1:])
        k = (c // self.g) * h * w
        y = F.layer_norm(x.reshape(-1, self.g, k), (k,), eps=self.eps).reshape(-1, c, h, w)
        return y * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)


class MatMulGroupNorm(ManualGroupNorm):
    """GroupNorm whose two means (of x and of its squared deviation) are MatMuls with a constant
    1/K column instead of ReduceMean: tract runs MatMul through its packed kernels and its
    ReduceMean through a generic loop. Numerically == nn.GroupNorm (to float rounding)."""

    def forward(self, x):
        n, c, h, w = x.shape
        k = (c // self.g) * h * w
        avg = torch.full((k, 1), 1.0 / k, dtype=x.dtype)
        y = x.reshape(n, self.g, k)
        d = y - torch.matmul(y, avg)
        y = d / torch.sqrt(torch.matmul(d * d, avg) + self.eps)
        return y.reshape(n, c, h, w) * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)


NORMS = {"matmul": MatMulGroupNorm, "manual": ManualGroupNorm, "layernorm": LayerNormGroupNorm, "none": lambda groups, ch: nn.Identity()}


def gn(ch, norm="manual"):
    return NORMS[norm](min(8, ch // 4) if ch >= 8 else 1, ch)


def space_to_depth(x, f):
    """[N, C, H, W] -> [N, C*f*f, H/f, W/f] (torch.pixel_unshuffle's channel order), as one
    Reshape-Transpose-Reshape: the full-resolution input becomes channels, so every conv runs at
    1/f resolution (tract's im2col of thin full-resolution convs was a quarter of its time)."""
    n, c, h, w = x.shape
    x = x.reshape(n, c, h // f, f, w // f, f).permute(0, 1, 3, 5, 2, 4)
    return x.reshape(n, c * f * f, h // f, w // f)


def depth_to_space(x, f):
    """Inverse of space_to_depth (torch.pixel_shuffle's order)."""
    n, c, h, w = x.shape
    x = x.reshape(n, c // (f * f), f, f, h, w).permute(0, 1, 4, 2, 5, 3)
    return x.reshape(n, c // (f * f), h * f, w * f)


def conv(ci, co, k=3, s=1, bias=True):
    return nn.Conv2d(ci, co, k, s, k // 2, bias=bias)


# ----------------------------------------------------------------------------- Stage 1
class RadarDepth(nn.Module):
    """Spectrum [1,64,2,8,256,2] -> metric depth [1,1,128,256].

    Tokenisation: patches of pd Doppler x pr range bins; each patch carries all
    elevation x azimuth x (magnitude, phase) values (pd*pr*2*8*2 = 4096 for 8x16). Input
    transform log1p on every value (it compresses the magnitude's 1e-3..1e4 range; on the phase
    in [0, 1] it is a monotone bijection, so nothing is lost). The linear patch embedding is
    written as a transpose-free conv: the spectrum viewed as [B*64/pd, pd, 16 (E*A), 512 (R*C)]
    (a pure reshape) and a Conv2d(pd, d, kernel (16, 2*pr), stride (16, 2*pr)), i.e. exactly
    Linear(4096, d) applied to each patch. Learned positional embedding, a transformer encoder
    (pre-LN, full self-attention over all (64/pd)*(256/pr) patches, GELU MLP), the tokens
    reshaped into the (64/pd) x (256/pr) grid, a CNN decoder (bilinear x2, conv, BatchNorm, ReLU
    per stage) to 64x128, a 3x3 head, bilinear x2 to 128x256, sigmoid * 11.18 m."""

    def __init__(self, d=96, layers=4, heads=4, pd=8, pr=16, dec=(32, 16, 8), ff=2, embed="conv",
                 angle=0, head="bilinear"):
        super().__init__()
        self.pd, self.pr = pd, pr
        self.gd, self.gr = 64 // pd, 256 // pr
        self.ntok = self.gd * self.gr
        self.d = d
        self.embed_kind, self.head_kind = embed, head
        # angle = k > 0 (v4): the 16 (elevation x azimuth) values of every (Doppler, range, C)
        # are first projected to k by one learned MatMul, so the patch embedding reads k/16 of
        # the values
        self.angle = nn.Parameter(torch.randn(angle, 16) / 4.0) if angle else None
        self.ea = ea = angle or 16
        if embed == "conv":
            self.embed = nn.Conv2d(pd, d, (ea, 2 * pr), (ea, 2 * pr))
        else:  # "matmul": Reshape + Transpose + MatMul, one Linear over each patch's values
            self.embed = nn.Linear(pd * ea * 2 * pr, d)
        self.pos = nn.Parameter(torch.randn(1, self.ntok, d) * 0.02)
        self.layers = nn.ModuleList()
        for _ in range(layers):
            self.layers.append(nn.ModuleDict(dict(
                ln1=nn.LayerNorm(d), qkv=nn.Linear(d, 3 * d), proj=nn.Linear(d, d),
                ln2=nn.LayerNorm(d), fc1=nn.Linear(d, ff * d), fc2=nn.Linear(ff * d, d))))
        self.heads = heads
        self.ln = nn.LayerNorm(d)
        chans = [d] + list(dec)
        self.dec = nn.ModuleList()
        for ci, co in zip(chans[:-1], chans[1:]):
            self.dec.append(nn.Sequential(conv(ci, co, bias=False), nn.BatchNorm2d(co), nn.ReLU()))
        if head == "bilinear":
            self.head = conv(chans[-1], 1)
        else:  # "shuffle" (v4): 16 channels at the last decoder stage's resolution -> depth_to_space(f)
            self.shuffle = 128 // (self.gd * 2 ** len(dec))
            self.head = conv(chans[-1], self.shuffle ** 2)
        self.out_h, self.out_w = 128, 256

    def tokens(self, x):
        # x: [B, 64(D), 2(E), 8(A), 256(R), 2(C)] -> [B, gD*gR, d], token order (Doppler, range)
        # (-1 / fixed sizes instead of x.shape so the ONNX graph has no Shape/Gather ops)
        x = torch.log1p(x).reshape(-1, 16, 512)
        if self.angle is not None:
            x = torch.matmul(self.angle, x)  # [B*64, k, 512]
        ea, d = self.ea, self.d
        if self.embed_kind == "conv":
            g = self.embed(x.reshape(-1, self.pd, ea, 512))  # [B*gD, d, 1, gR]
            return g.reshape(-1, self.gd, d, self.gr).permute(0, 1, 3, 2).reshape(-1, self.ntok, d)
        p = x.reshape(-1, self.pd * ea, self.gr, 2 * self.pr).permute(0, 2, 1, 3)
        return self.embed(p.reshape(-1, self.ntok, self.pd * ea * 2 * self.pr))

    def forward(self, spectrum):
        h = self.tokens(spectrum) + self.pos
        d = self.d
        nh, hd = self.heads, d // self.heads
        for L in self.layers:
            y = L["ln1"](h)
            qkv = L["qkv"](y).reshape(-1, self.ntok, 3, nh, hd).permute(2, 0, 3, 1, 4)
            q, k, v = qkv[0], qkv[1], qkv[2]
            a = torch.softmax(torch.matmul(q, k.transpose(-1, -2)) * (1.0 / math.sqrt(hd)), dim=-1)
            y = torch.matmul(a, v).permute(0, 2, 1, 3).reshape(-1, self.ntok, d)
            h = h + L["proj"](y)
            h = h + L["fc2"](F.gelu(L["fc1"](L["ln2"](h))))
        h = self.ln(h)
        g = h.transpose(1, 2).reshape(-1, d, self.gd, self.gr)
        for blk in self.dec:
            g = F.interpolate(g, scale_factor=2.0, mode="bilinear", align_corners=False)
            g = blk(g)
        g = self.head(g)
        if self.head_kind == "bilinear":
            g = F.interpolate(g, scale_factor=2.0, mode="bilinear", align_corners=False)  # 64x128 -> 128x256
        else:
            g = depth_to_space(g, self.shuffle)
        return torch.sigmoid(g) * MAX_DEPTH_M


# ----------------------------------------------------------------------------- TAESD-style AE
class Block(nn.Module):
    """TAESD Block: conv-ReLU-conv-ReLU-conv + skip, ReLU after."""

    def __init__(self, ci, co):
        super().__init__()
        self.conv = nn.Sequential(conv(ci, co), nn.ReLU(), conv(co, co), nn.ReLU(), conv(co, co))
        self.skip = nn.Conv2d(ci, co, 1, bias=False) if ci != co else nn.Identity()

    def forward(self, x):
        return F.relu(self.conv(x) + self.skip(x))


class Clamp(nn.Module):
    def forward(self, x):
        return torch.tanh(x / 3) * 3


class SpaceToDepth(nn.Module):
    def __init__(self, f):
        super().__init__()
        self.f = f

    def forward(self, x):
        return space_to_depth(x, self.f)


class DepthToSpace(nn.Module):
    def __init__(self, f):
        super().__init__()
        self.f = f

    def forward(self, x):
        return depth_to_space(x, self.f)


class VaeEncoder(nn.Module):
    """TAESD-style encoder over 4 levels (128x256 .. 16x32). unshuffle = f > 0 (v4): the input is
    folded into f*f channels (space_to_depth) and the first log2(f) levels are skipped, so no
    conv runs at full resolution."""

    def __init__(self, ch=(8, 16, 24, 32), blocks=(1, 1, 1, 1), cin=1, unshuffle=0):
        super().__init__()
        s = int(math.log2(unshuffle)) if unshuffle else 0
        L = [SpaceToDepth(unshuffle)] if unshuffle else []
        L += [conv(cin * max(unshuffle, 1) ** 2, ch[s])] + [Block(ch[s], ch[s]) for _ in range(blocks[s])]
        for i in range(s + 1, 4):
            L.append(conv(ch[i - 1], ch[i], s=2, bias=False))
            L += [Block(ch[i], ch[i]) for _ in range(blocks[i])]
        L.append(conv(ch[3], LATENT_CH))
        self.net = nn.Sequential(*L)

    def forward(self, depth):
        return self.net(depth)


class VaeDecoder(nn.Module):
    """TAESD-style decoder, 16x32 .. 128x256. unshuffle = f > 0 (v4): the last log2(f) levels
    are replaced by one conv to f*f channels and depth_to_space."""

    def __init__(self, ch=(8, 16, 24, 32), blocks=(1, 1, 1, 1), cout=1, unshuffle=0):
        super().__init__()
        s = int(math.log2(unshuffle)) if unshuffle else 0
        L = [Clamp(), conv(LATENT_CH, ch[3]), nn.ReLU()]
        L += [Block(ch[3], ch[3]) for _ in range(blocks[3])]
        for i in range(2, s - 1, -1):
            L += [nn.Upsample(scale_factor=2, mode="nearest"), conv(ch[i + 1], ch[i], bias=False)]
            L += [Block(ch[i], ch[i]) for _ in range(blocks[i])]
        L.append(conv(ch[s], cout * max(unshuffle, 1) ** 2))
        if unshuffle:
            L.append(DepthToSpace(unshuffle))
        self.net = nn.Sequential(*L)

    def forward(self, latent):
        return self.net(latent)


# ----------------------------------------------------------------------------- U-Net
def timestep_embedding(t, dim):
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    a = t.reshape(-1, 1).float() * freqs.reshape(1, -1)
    return torch.cat([torch.cos(a), torch.sin(a)], dim=1)


class ResBlock(nn.Module):
    def __init__(self, ci, co, tdim=None, norm="manual"):
        super().__init__()
        self.n1, self.c1 = gn(ci, norm), conv(ci, co)
        self.t = nn.Linear(tdim, co) if tdim else None
        self.n2, self.c2 = gn(co, norm), conv(co, co)
        self.skip = nn.Conv2d(ci, co, 1) if ci != co else nn.Identity()

    def forward(self, x, temb=None):
        h = self.c1(F.silu(self.n1(x)))
        if self.t is not None:
            h = h + self.t(temb).reshape(h.shape[0], -1, 1, 1)
        h = self.c2(F.silu(self.n2(h)))
        return h + self.skip(x)


class UNet(nn.Module):
    """Latent U-Net on 16x32: levels C0 @16x32, C1 @8x16, C2 @4x8 (mid).
    Guidance residuals: guidance_mid (C2 @4x8) added after the mid block, guidance_up2 (C1 @8x16)
    after the first decoder block, guidance_up1 (C0 @16x32) after the second decoder block."""

    def __init__(self, ch=(32, 48, 64), tdim=64, cin=2 * LATENT_CH, cout=LATENT_CH, alphas_cumprod=None,
                 norm="manual"):
        super().__init__()
        c0, c1, c2 = ch
        self.ch, self.tdim = ch, tdim
        # x0-residual parameterisation (alphas_cumprod given): the network body predicts a
        # correction f and x0_hat = z_c + f; the exported output is the v that gives this x0_hat
        # under the scheduler, v = (sqrt(a_t) z_t - x0_hat) / sqrt(1 - a_t), a_t looked up in the
        # scheduler's alphas_cumprod (Cast + Gather in ONNX). With f = 0 the DDIM sampler returns
        # exactly z_c, so the refiner starts from (and is trained as a correction of) its condition.
        self.x0_residual = alphas_cumprod is not None
        if self.x0_residual:
            self.register_buffer("acp", torch.as_tensor(alphas_cumprod, dtype=torch.float32), persistent=False)
        self.temb = nn.Sequential(nn.Linear(tdim, tdim), nn.SiLU(), nn.Linear(tdim, tdim))
        self.conv_in = conv(cin, c0)
        self.down1 = ResBlock(c0, c0, tdim, norm)
        self.ds1 = conv(c0, c1, s=2)
        self.down2 = ResBlock(c1, c1, tdim, norm)
        self.ds2 = conv(c1, c2, s=2)
        self.mid = ResBlock(c2, c2, tdim, norm)
        self.up2 = ResBlock(c2 + c1, c1, tdim, norm)
        self.up1 = ResBlock(c1 + c0, c0, tdim, norm)
        self.n_out, self.conv_out = gn(c0, norm), conv(c0, cout)

    def guidance_shapes(self, h=16, w=32):
        c0, c1, c2 = self.ch
        return [("guidance_mid", (1, c2, h // 4, w // 4)), ("guidance_up2", (1, c1, h // 2, w // 2)),
                ("guidance_up1", (1, c0, h, w))]

    def body(self, sample, timestep, guidance_mid, guidance_up2, guidance_up1):
        temb = self.temb(timestep_embedding(timestep, self.tdim))
        h0 = self.down1(self.conv_in(sample), temb)
        h1 = self.down2(self.ds1(h0), temb)
        m = self.mid(self.ds2(h1), temb) + guidance_mid
        u = F.interpolate(m, scale_factor=2.0, mode="nearest")
        u = self.up2(torch.cat([u, h1], 1), temb) + guidance_up2
        u = F.interpolate(u, scale_factor=2.0, mode="nearest")
        u = self.up1(torch.cat([u, h0], 1), temb) + guidance_up1
        return self.conv_out(F.silu(self.n_out(u)))

    def forward_x0(self, sample, timestep, *guidance):
        """x0_hat = z_c + f (x0-residual models only); used by the training losses."""
        return sample[:, LATENT_CH:] + self.body(sample, timestep, *guidance)

    def forward(self, sample, timestep, guidance_mid, guidance_up2, guidance_up1):
        out = self.body(sample, timestep, guidance_mid, guidance_up2, guidance_up1)
        if not self.x0_residual:
            return out
        zt, zc = sample[:, :LATENT_CH], sample[:, LATENT_CH:]
        a = self.acp[timestep.long().clamp(0, self.acp.shape[0] - 1)].reshape(-1, 1, 1, 1)
        return (torch.sqrt(a) * zt - (zc + out)) / torch.sqrt(1.0 - a)


# ----------------------------------------------------------------------------- Stage 3
class RgbGuidance(nn.Module):
    """ControlNet-style pixel-space encoder: RGB [1,3,128,256] -> stride-2 convs to 16x32, then a
    copy of the U-Net encoder's structure (conv_in, down1, ds1, down2, ds2, mid; no timestep),
    each tapped by a ZERO-initialised 1x1 conv producing the guidance_* residual."""

    def __init__(self, ch=(32, 48, 64), stem=(8, 16, 32), norm="manual", unshuffle=0):
        super().__init__()
        c0, c1, c2 = ch
        self.ch = ch
        # unshuffle = f > 0: the RGB is first folded into 3*f*f channels at 1/f resolution
        # (space_to_depth), and the stem's first log2(f) stride-2 convs are dropped
        self.unshuffle = unshuffle
        s = [3 * max(unshuffle, 1) ** 2] + list(stem)[int(math.log2(unshuffle)) if unshuffle else 0:]
        L = []
        for ci, co in zip(s[:-1], s[1:]):
            L += [conv(ci, co, s=2), nn.SiLU()]
        self.stem = nn.Sequential(*L)
        self.conv_in = conv(stem[-1], c0)
        self.down1 = ResBlock(c0, c0, norm=norm)
        self.ds1 = conv(c0, c1, s=2)
        self.down2 = ResBlock(c1, c1, norm=norm)
        self.ds2 = conv(c1, c2, s=2)
        self.mid = ResBlock(c2, c2, norm=norm)
        self.z_mid, self.z_up2, self.z_up1 = (nn.Conv2d(c, c, 1) for c in (c2, c1, c0))
        for z in (self.z_mid, self.z_up2, self.z_up1):
            nn.init.zeros_(z.weight)
            nn.init.zeros_(z.bias)

    def guidance_shapes(self, h=16, w=32):
        c0, c1, c2 = self.ch
        return [("guidance_mid", (1, c2, h // 4, w // 4)), ("guidance_up2", (1, c1, h // 2, w // 2)),
                ("guidance_up1", (1, c0, h, w))]

    def forward(self, rgb):
        if self.unshuffle:
            rgb = space_to_depth(rgb, self.unshuffle)
        h0 = self.down1(self.conv_in(self.stem(rgb)))
        h1 = self.down2(self.ds1(h0))
        m = self.mid(self.ds2(h1))
        return self.z_mid(m), self.z_up2(h1), self.z_up1(h0)


# ----------------------------------------------------------------------------- RGB baseline
class RgbDepth(nn.Module):
    """Monocular RGB-only baseline: small U-Net-style encoder-decoder, sigmoid * 11.18 m."""

    def __init__(self, ch=(12, 24, 48, 64)):
        super().__init__()
        c = ch
        self.e0 = nn.Sequential(conv(3, c[0], s=2), nn.BatchNorm2d(c[0]), nn.ReLU())        # 64x128
        self.e1 = nn.Sequential(conv(c[0], c[1], s=2), nn.BatchNorm2d(c[1]), nn.ReLU(),
                                conv(c[1], c[1]), nn.BatchNorm2d(c[1]), nn.ReLU())       # 32x64
        self.e2 = nn.Sequential(conv(c[1], c[2], s=2), nn.BatchNorm2d(c[2]), nn.ReLU(),
                                conv(c[2], c[2]), nn.BatchNorm2d(c[2]), nn.ReLU())       # 16x32
        self.e3 = nn.Sequential(conv(c[2], c[3], s=2), nn.BatchNorm2d(c[3]), nn.ReLU(),
                                conv(c[3], c[3]), nn.BatchNorm2d(c[3]), nn.ReLU())       # 8x16
        self.d2 = nn.Sequential(conv(c[3] + c[2], c[2]), nn.BatchNorm2d(c[2]), nn.ReLU())
        self.d1 = nn.Sequential(conv(c[2] + c[1], c[1]), nn.BatchNorm2d(c[1]), nn.ReLU())
        self.d0 = nn.Sequential(conv(c[1] + c[0], c[0]), nn.BatchNorm2d(c[0]), nn.ReLU())
        self.head = conv(c[0], 1)

    def forward(self, rgb):
        up = lambda x: F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        x0 = self.e0(rgb)
        x1 = self.e1(x0)
        x2 = self.e2(x1)
        x3 = self.e3(x2)
        y = self.d2(torch.cat([up(x3), x2], 1))
        y = self.d1(torch.cat([up(y), x1], 1))
        y = self.d0(torch.cat([up(y), x0], 1))
        return torch.sigmoid(self.head(up(y))) * MAX_DEPTH_M


# ----------------------------------------------------------------------------- refiner control
class Refiner(nn.Module):
    """The Stage-1 + CNN-refiner control (issue 16): radar depth [1,1,128,256] metres -> refined
    depth in metres, at the compute of the diffusion stack (count_macs.py). Normalisation inside
    (depth_normalization.json's 0 .. 11.18 m); space_to_depth(4) in, two levels of TAESD Blocks
    (32x64, 16x32) with a skip, depth_to_space(4) out, predicting a correction of its input:
    out = denorm(clamp(norm(radar) + f, -1, 1))."""

    def __init__(self, ch=(24, 32), blocks=(1, 4)):
        super().__init__()
        c0, c1 = ch
        self.inp = nn.Sequential(SpaceToDepth(4), conv(16, c0), nn.ReLU(), *[Block(c0, c0) for _ in range(blocks[0])])
        self.low = nn.Sequential(conv(c0, c1, s=2), nn.ReLU(), *[Block(c1, c1) for _ in range(blocks[1])])
        self.up = nn.Sequential(nn.Upsample(scale_factor=2, mode="nearest"), conv(c1, c0))
        self.out = nn.Sequential(Block(2 * c0, c0), conv(c0, 16), DepthToSpace(4))
        nn.init.zeros_(self.out[1].weight)  # starts as the identity on its input
        nn.init.zeros_(self.out[1].bias)

    def forward(self, radar_depth):
        x = radar_depth.clamp(0, MAX_DEPTH_M) * (2.0 / MAX_DEPTH_M) - 1.0
        h = self.inp(x)
        f = self.out(torch.cat([h, self.up(self.low(h))], 1))
        return ((x + f).clamp(-1.0, 1.0) + 1.0) * (0.5 * MAX_DEPTH_M)
