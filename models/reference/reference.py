"""PyTorch reference for flowrt-models' parity tests.

Writes small safetensors fixtures into models/tests/fixtures/ that the Rust tests compare against
(1e-4 relative error) without PyTorch. Run from the repository root with a venv outside it:

    python3 -m venv /work/venv-torch && /work/venv-torch/bin/pip install torch safetensors numpy diffusers
    /work/venv-torch/bin/python models/reference/reference.py

With `--time` it writes no fixtures: it times the same architectures and sizes as
`cargo run --release -p flowrt-benches --bin inference` (random weights, zero inputs, CPU) and prints
the same JSON, for a side-by-side comparison (docs/performance-inference.md):

    /work/venv-torch/bin/python models/reference/reference.py --time --preset tiny --threads 2 --json torch-tiny.json

- ConditionalUnet1D: a faithful copy of real-stanford/diffusion_policy's
  diffusion_policy/model/diffusion/conditional_unet1d.py (and conv1d_components.py,
  positional_embedding.py), same module structure, so state_dict names are the reference's.
- Schedulers: diffusers' DDPMScheduler / DDIMScheduler as Diffusion Policy configures them.
- ViT: DINOv2's block (timm layout, LayerScale, eps 1e-6) and interpolate_pos_encoding (bicubic,
  +0.1 offset in the scale factor), at ViT-S/14 width with a reduced depth.
- Losses: Eqs. 6-11 of the paper, the OR in the same log-space form as the Rust code.
- Flow predictor: the transformer over frame patches and the instruction token.
- Policy: the flow-conditioned policy (DINOv2 CLS of two views, flow CNN, proprio MLP, UNet,
  min-max normalizers as buffers) whose state_dict the Rust FlowPolicy loads by name.
"""

import argparse
import json
import math
import os
import time

import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.torch import save_file

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures")


# ---------------------------------------------------------------- diffusion_policy's UNet


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim

    def forward(self, x):
        device = x.device
        half_dim = self.dim // 2
        emb = math.log(10000) / (half_dim - 1)
        emb = torch.exp(torch.arange(half_dim, device=device) * -emb)
        emb = x[:, None] * emb[None, :]
        emb = torch.cat((emb.sin(), emb.cos()), dim=-1)
        return emb


class Downsample1d(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.conv = nn.Conv1d(dim, dim, 3, 2, 1)

    def forward(self, x):
        return self.conv(x)


class Upsample1d(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.conv = nn.ConvTranspose1d(dim, dim, 4, 2, 1)

    def forward(self, x):
        return self.conv(x)


class Conv1dBlock(nn.Module):
    """Conv1d --> GroupNorm --> Mish"""

    def __init__(self, inp_channels, out_channels, kernel_size, n_groups=8):
        super().__init__()
        self.block = nn.Sequential(
            nn.Conv1d(inp_channels, out_channels, kernel_size, padding=kernel_size // 2),
            nn.GroupNorm(n_groups, out_channels),
            nn.Mish(),
        )

    def forward(self, x):
        return self.block(x)


class Rearrange(nn.Module):
    """einops' Rearrange('batch t -> batch t 1') without einops."""

    def forward(self, x):
        return x.unsqueeze(-1)


class ConditionalResidualBlock1D(nn.Module):
    def __init__(self, in_channels, out_channels, cond_dim, kernel_size=3, n_groups=8, cond_predict_scale=False):
        super().__init__()
        self.blocks = nn.ModuleList(
            [
                Conv1dBlock(in_channels, out_channels, kernel_size, n_groups=n_groups),
                Conv1dBlock(out_channels, out_channels, kernel_size, n_groups=n_groups),
            ]
        )
        cond_channels = out_channels
        if cond_predict_scale:
            cond_channels = out_channels * 2
        self.cond_predict_scale = cond_predict_scale
        self.out_channels = out_channels
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, cond_channels), Rearrange())
        self.residual_conv = nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels else nn.Identity()

    def forward(self, x, cond):
        out = self.blocks[0](x)
        embed = self.cond_encoder(cond)
        if self.cond_predict_scale:
            embed = embed.reshape(embed.shape[0], 2, self.out_channels, 1)
            scale = embed[:, 0, ...]
            bias = embed[:, 1, ...]
            out = scale * out + bias
        else:
            out = out + embed
        out = self.blocks[1](out)
        out = out + self.residual_conv(x)
        return out


class ConditionalUnet1D(nn.Module):
    def __init__(
        self,
        input_dim,
        global_cond_dim=None,
        diffusion_step_embed_dim=256,
        down_dims=[256, 512, 1024],
        kernel_size=3,
        n_groups=8,
        cond_predict_scale=False,
    ):
        super().__init__()
        all_dims = [input_dim] + list(down_dims)
        start_dim = down_dims[0]

        dsed = diffusion_step_embed_dim
        diffusion_step_encoder = nn.Sequential(
            SinusoidalPosEmb(dsed),
            nn.Linear(dsed, dsed * 4),
            nn.Mish(),
            nn.Linear(dsed * 4, dsed),
        )
        cond_dim = dsed
        if global_cond_dim is not None:
            cond_dim += global_cond_dim

        in_out = list(zip(all_dims[:-1], all_dims[1:]))

        mid_dim = all_dims[-1]
        self.mid_modules = nn.ModuleList(
            [
                ConditionalResidualBlock1D(mid_dim, mid_dim, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
                ConditionalResidualBlock1D(mid_dim, mid_dim, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
            ]
        )

        down_modules = nn.ModuleList([])
        for ind, (dim_in, dim_out) in enumerate(in_out):
            is_last = ind >= (len(in_out) - 1)
            down_modules.append(
                nn.ModuleList(
                    [
                        ConditionalResidualBlock1D(dim_in, dim_out, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
                        ConditionalResidualBlock1D(dim_out, dim_out, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
                        Downsample1d(dim_out) if not is_last else nn.Identity(),
                    ]
                )
            )

        up_modules = nn.ModuleList([])
        for ind, (dim_in, dim_out) in enumerate(reversed(in_out[1:])):
            is_last = ind >= (len(in_out) - 1)
            up_modules.append(
                nn.ModuleList(
                    [
                        ConditionalResidualBlock1D(dim_out * 2, dim_in, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
                        ConditionalResidualBlock1D(dim_in, dim_in, cond_dim=cond_dim, kernel_size=kernel_size, n_groups=n_groups, cond_predict_scale=cond_predict_scale),
                        Upsample1d(dim_in) if not is_last else nn.Identity(),
                    ]
                )
            )

        final_conv = nn.Sequential(
            Conv1dBlock(start_dim, start_dim, kernel_size=kernel_size),
            nn.Conv1d(start_dim, input_dim, 1),
        )

        self.diffusion_step_encoder = diffusion_step_encoder
        self.up_modules = up_modules
        self.down_modules = down_modules
        self.final_conv = final_conv

    def forward(self, sample, timestep, global_cond=None):
        """sample: (B, T, input_dim), timestep: (B,), global_cond: (B, global_cond_dim)"""
        sample = sample.moveaxis(-1, -2)
        timesteps = timestep
        if not torch.is_tensor(timesteps):
            timesteps = torch.tensor([timesteps], dtype=torch.long, device=sample.device)
        elif torch.is_tensor(timesteps) and len(timesteps.shape) == 0:
            timesteps = timesteps[None].to(sample.device)
        timesteps = timesteps.expand(sample.shape[0])

        global_feature = self.diffusion_step_encoder(timesteps)
        if global_cond is not None:
            global_feature = torch.cat([global_feature, global_cond], axis=-1)

        x = sample
        h = []
        for resnet, resnet2, downsample in self.down_modules:
            x = resnet(x, global_feature)
            x = resnet2(x, global_feature)
            h.append(x)
            x = downsample(x)

        for mid_module in self.mid_modules:
            x = mid_module(x, global_feature)

        for resnet, resnet2, upsample in self.up_modules:
            x = torch.cat((x, h.pop()), dim=1)
            x = resnet(x, global_feature)
            x = resnet2(x, global_feature)
            x = upsample(x)

        x = self.final_conv(x)
        x = x.moveaxis(-1, -2)
        return x


# ---------------------------------------------------------------- DINOv2's ViT


class Attention(nn.Module):
    def __init__(self, dim, num_heads):
        super().__init__()
        self.num_heads = num_heads
        self.scale = (dim // num_heads) ** -0.5
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim, bias=True)

    def forward(self, x):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.num_heads, C // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0] * self.scale, qkv[1], qkv[2]
        attn = (q @ k.transpose(-2, -1)).softmax(dim=-1)
        x = (attn @ v).transpose(1, 2).reshape(B, N, C)
        return self.proj(x)


class Mlp(nn.Module):
    def __init__(self, dim, hidden):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class LayerScale(nn.Module):
    def __init__(self, dim, init_values=1.0):
        super().__init__()
        self.gamma = nn.Parameter(init_values * torch.ones(dim))

    def forward(self, x):
        return x * self.gamma


class Block(nn.Module):
    def __init__(self, dim, num_heads, mlp_ratio):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, num_heads)
        self.ls1 = LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, dim * mlp_ratio)
        self.ls2 = LayerScale(dim)

    def forward(self, x):
        x = x + self.ls1(self.attn(self.norm1(x)))
        x = x + self.ls2(self.mlp(self.norm2(x)))
        return x


class PatchEmbed(nn.Module):
    def __init__(self, patch_size, dim):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x):
        return self.proj(x).flatten(2).transpose(1, 2)


class DinoVisionTransformer(nn.Module):
    """DINOv2's vision_transformer.py without registers, masking or heads."""

    def __init__(self, img_size, patch_size, dim, depth, num_heads, mlp_ratio):
        super().__init__()
        self.patch_size = patch_size
        self.interpolate_offset = 0.1
        self.interpolate_antialias = False
        self.patch_embed = PatchEmbed(patch_size, dim)
        num_patches = (img_size // patch_size) ** 2
        self.cls_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.pos_embed = nn.Parameter(torch.randn(1, num_patches + 1, dim) * 0.02)
        self.blocks = nn.ModuleList([Block(dim, num_heads, mlp_ratio) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim, eps=1e-6)

    def interpolate_pos_encoding(self, x, w, h):
        previous_dtype = x.dtype
        npatch = x.shape[1] - 1
        N = self.pos_embed.shape[1] - 1
        if npatch == N and w == h:
            return self.pos_embed
        pos_embed = self.pos_embed.float()
        class_pos_embed = pos_embed[:, 0]
        patch_pos_embed = pos_embed[:, 1:]
        dim = x.shape[-1]
        w0 = w // self.patch_size
        h0 = h // self.patch_size
        M = int(math.sqrt(N))
        assert N == M * M
        kwargs = {}
        if self.interpolate_offset:
            sx = float(w0 + self.interpolate_offset) / M
            sy = float(h0 + self.interpolate_offset) / M
            kwargs["scale_factor"] = (sx, sy)
        else:
            kwargs["size"] = (w0, h0)
        patch_pos_embed = nn.functional.interpolate(
            patch_pos_embed.reshape(1, M, M, dim).permute(0, 3, 1, 2),
            mode="bicubic",
            antialias=self.interpolate_antialias,
            **kwargs,
        )
        assert (w0, h0) == patch_pos_embed.shape[-2:]
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, dim)
        return torch.cat((class_pos_embed.unsqueeze(0), patch_pos_embed), dim=1).to(previous_dtype)

    def forward(self, x):
        B, nc, w, h = x.shape
        x = self.patch_embed(x)
        x = torch.cat((self.cls_token.expand(x.shape[0], -1, -1), x), dim=1)
        x = x + self.interpolate_pos_encoding(x, w, h)
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x)[:, 0]


# ---------------------------------------------------------------- the paper's losses

DICE_EPS = 1e-6
LOG_FLOOR = 1e-30


def softplus(x):
    return F.relu(x) + torch.log1p(torch.exp(-x.abs()))


def focal_weighted(p, y, bce):
    h, w = p.shape[-2:]
    return ((p + y - p * y) ** 2 * bce).sum((-2, -1)) / (4 * h * w)


def focal(logits, y):
    bce = F.binary_cross_entropy_with_logits(logits, y, reduction="none")
    return focal_weighted(torch.sigmoid(logits), y, bce)


def dice(p, y):
    return -(2 * (p * y).sum((-2, -1)) + DICE_EPS) / (p.sum((-2, -1)) + y.sum((-2, -1)) + DICE_EPS)


def flow_loss(logits, y, alpha=5.0):
    k = logits.shape[1]
    p = torch.sigmoid(logits)
    l_ff = (dice(p, y) + focal(logits, y)).sum(1).add(k).mean()
    c = y.amax(1)
    s = softplus(logits).sum(1)  # -log(1 - c_hat)
    c_hat = -torch.expm1(-s)
    bce = -(c * torch.log(c_hat.clamp(min=LOG_FLOOR)) - (1 - c) * s)
    l_fc = (1 + dice(c_hat, c) + focal_weighted(c_hat, c, bce)).mean()
    return alpha * l_ff + l_fc, l_ff, l_fc


# ---------------------------------------------------------------- the flow-conditioned policy


class FlowCnn(nn.Module):
    def __init__(self, h_f, channels, n_groups, out_dim):
        super().__init__()
        dims = [h_f] + list(channels)
        self.convs = nn.ModuleList(
            [nn.Sequential(nn.Conv2d(a, b, 3, stride=2, padding=1), nn.GroupNorm(n_groups, b), nn.Mish()) for a, b in zip(dims[:-1], dims[1:])]
        )
        self.proj = nn.Linear(2 * dims[-1], out_dim)

    def forward(self, flow):
        x = flow
        for conv in self.convs:
            x = conv(x)
        return self.proj(spatial_soft_argmax(x))


def spatial_soft_argmax(x):
    """Per channel the expected (x, y) in [-1, 1] under its softmax over positions (robomimic's
    SpatialSoftmax without its keypoint conv), (B, C, H, W) -> (B, 2C)."""
    b, c, h, w = x.shape
    p = x.reshape(b, c, h * w).softmax(-1)
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
    coords = torch.stack([xs.reshape(-1), ys.reshape(-1)], -1)
    return (p @ coords).reshape(b, 2 * c)


class MinMax(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.register_buffer("min", torch.zeros(dim))
        self.register_buffer("max", torch.ones(dim))

    def scale_offset(self):
        rng = self.max - self.min
        rng = torch.where(rng < 1e-4, torch.full_like(rng, 2.0), rng)
        scale = 2.0 / rng
        return scale, -1.0 - scale * self.min

    def normalize(self, x):
        scale, offset = self.scale_offset()
        return x * scale + offset

    def unnormalize(self, x):
        scale, offset = self.scale_offset()
        return (x - offset) / scale


class Normalizer(nn.Module):
    def __init__(self, action_dim, proprio_dim):
        super().__init__()
        self.action = MinMax(action_dim)
        self.proprio = MinMax(proprio_dim)


class ObsEncoder(nn.Module):
    def __init__(self, vit, h_f, flow_channels, flow_groups, flow_dim, proprio_dim, proprio_hidden):
        super().__init__()
        self.dinov2 = DinoVisionTransformer(**vit)
        self.flow_encoder = FlowCnn(h_f, flow_channels, flow_groups, flow_dim)
        self.proprio_encoder = nn.Sequential(nn.Linear(proprio_dim, proprio_hidden), nn.Mish(), nn.Linear(proprio_hidden, proprio_hidden))

    def forward(self, agent, hand, proprio_n, flow):
        B, h_o = agent.shape[:2]
        with torch.no_grad():
            fa = self.dinov2(agent.flatten(0, 1)).view(B, h_o, -1)
            fh = self.dinov2(hand.flatten(0, 1)).view(B, h_o, -1)
        fp = self.proprio_encoder(proprio_n)
        steps = torch.cat([fa, fh, fp], dim=-1).flatten(1)
        return torch.cat([steps, self.flow_encoder(flow)], dim=-1)


class FlowPolicy(nn.Module):
    def __init__(self, vit, h_f, flow_channels, flow_groups, flow_dim, proprio_dim, proprio_hidden, action_dim, h_o, unet):
        super().__init__()
        self.obs_encoder = ObsEncoder(vit, h_f, flow_channels, flow_groups, flow_dim, proprio_dim, proprio_hidden)
        G = h_o * (2 * vit["dim"] + proprio_hidden) + flow_dim
        self.model = ConditionalUnet1D(action_dim, global_cond_dim=G, cond_predict_scale=True, **unet)
        self.normalizer = Normalizer(action_dim, proprio_dim)

    @torch.no_grad()
    def denoise(self, agent, hand, proprio, flow, scheduler, x_t):
        cond = self.obs_encoder(agent, hand, self.normalizer.proprio.normalize(proprio), flow)
        x = x_t
        for t in scheduler.timesteps:
            eps = self.model(x, t.expand(x.shape[0]).float(), cond)
            x = scheduler.step(eps, t, x).prev_sample
        return self.normalizer.action.unnormalize(x)


# ---------------------------------------------------------------- the object-flow predictor


class FlowPredictor(nn.Module):
    """Patch tokens of h_o frames + an instruction token through DINOv2 blocks; a linear head
    turns each token of the newest frame into h_f x (mask pixels per patch) logits."""

    def __init__(self, image_size, patch_size, dim, depth, heads, mlp_ratio, h_o, h_f, mask_size, instr_dim):
        super().__init__()
        self.grid = (image_size[0] // patch_size, image_size[1] // patch_size)
        gh, gw = self.grid
        self.h_f = h_f
        self.per_patch = (mask_size[0] // gh, mask_size[1] // gw)
        self.patch_embed = PatchEmbed(patch_size, dim)
        self.pos_embed = nn.Parameter(torch.randn(1, gh * gw, dim) * 0.02)
        self.time_embed = nn.Parameter(torch.randn(1, h_o, 1, dim) * 0.02)
        self.instr_proj = nn.Linear(instr_dim, dim)
        self.blocks = nn.ModuleList([Block(dim, heads, mlp_ratio) for _ in range(depth)])
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.head = nn.Linear(dim, h_f * self.per_patch[0] * self.per_patch[1])

    def forward(self, frames, instr):
        B, h_o = frames.shape[:2]
        (gh, gw), (ph, pw) = self.grid, self.per_patch
        x = self.patch_embed(frames.flatten(0, 1))
        n = x.shape[1]
        x = (x.view(B, h_o, n, -1) + self.pos_embed.unsqueeze(0) + self.time_embed).reshape(B, h_o * n, -1)
        x = torch.cat([self.instr_proj(instr).unsqueeze(1), x], dim=1)
        for blk in self.blocks:
            x = blk(x)
        newest = self.norm(x[:, 1 + (h_o - 1) * n :])
        y = self.head(newest).view(B, gh, gw, self.h_f, ph, pw).permute(0, 3, 1, 4, 2, 5)
        return y.reshape(B, self.h_f, gh * ph, gw * pw)


# ---------------------------------------------------------------- fixtures


def scheduler_fixtures(g):
    from diffusers import DDIMScheduler, DDPMScheduler

    out = {}
    base = dict(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True, prediction_type="epsilon")
    ddpm = DDPMScheduler(variance_type="fixed_small", **base)
    out["alphas_cumprod"] = ddpm.alphas_cumprod.double()
    out["betas"] = ddpm.betas.double()
    shape = (2, 4, 3)
    x0 = torch.randn(shape, generator=g).clamp(-1, 1)
    noise = torch.randn(shape, generator=g)
    t = torch.tensor([3, 71])
    out["add_noise.x0"], out["add_noise.noise"] = x0, noise
    out["add_noise.t"] = t.float()
    out["add_noise.out"] = ddpm.add_noise(x0, noise, t)
    cases = {
        "ddpm100": (DDPMScheduler(variance_type="fixed_small", **base), 100),
        "ddpm10": (DDPMScheduler(variance_type="fixed_small", **base), 10),
        "ddim10": (DDIMScheduler(set_alpha_to_one=True, steps_offset=0, **base), 10),
        "ddim8_alpha0": (DDIMScheduler(set_alpha_to_one=False, steps_offset=0, **base), 8),
    }
    for name, (s, n) in cases.items():
        s.set_timesteps(n)
        x = torch.randn(shape, generator=g) * 1.5
        out[f"{name}.timesteps"] = s.timesteps.float()
        out[f"{name}.x_T"] = x
        eps_all, noise_all, xs = [], [], []
        for t in s.timesteps:
            eps = torch.randn(shape, generator=g)
            if isinstance(s, DDPMScheduler):
                # diffusers draws the variance noise with randn_tensor(generator): replay it.
                gen = torch.Generator().manual_seed(1000 + int(t))
                z = torch.randn(shape, generator=torch.Generator().manual_seed(1000 + int(t)))
                x_next = s.step(eps, t, x, generator=gen).prev_sample
            else:
                z = torch.zeros(shape)
                x_next = s.step(eps, t, x, eta=0.0).prev_sample
            eps_all.append(eps)
            noise_all.append(z)
            xs.append(x_next)
            x = x_next
        out[f"{name}.eps"] = torch.stack(eps_all)
        out[f"{name}.noise"] = torch.stack(noise_all)
        out[f"{name}.samples"] = torch.stack(xs)
    return {k: v.contiguous() for k, v in out.items()}


def half_weights(module):
    """Rounds parameters and buffers to f16 values (stored as f16) so fixtures stay small and exact."""
    with torch.no_grad():
        for t in module.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.half().float())
    return {k: (v.half() if v.is_floating_point() else v).contiguous() for k, v in module.state_dict().items()}


def f16_exact(x):
    """Rounds to f16 values, so an input stored as f16 is exactly what the reference used."""
    return x.half().float()


def main():
    os.makedirs(OUT, exist_ok=True)
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)

    # UNet: reduced widths, the reference's layout and names.
    unet_cfg = dict(input_dim=7, global_cond_dim=24, diffusion_step_embed_dim=32, down_dims=[8, 16, 32], kernel_size=5, n_groups=8, cond_predict_scale=True)
    unet = ConditionalUnet1D(**unet_cfg).eval()
    # Non-trivial norms so GroupNorm's affine parameters matter.
    with torch.no_grad():
        for m in unet.modules():
            if isinstance(m, nn.GroupNorm):
                m.weight.normal_(1.0, 0.2, generator=g)
                m.bias.normal_(0.0, 0.2, generator=g)
    save_file(half_weights(unet), os.path.join(OUT, "unet_weights.safetensors"))
    sample = torch.randn(2, 16, 7, generator=g)
    timesteps = torch.tensor([7.0, 93.0])
    cond = torch.randn(2, 24, generator=g)
    with torch.no_grad():
        out = unet(sample, timesteps, cond).contiguous()
    save_file({"sample": sample, "timesteps": timesteps, "global_cond": cond, "out": out}, os.path.join(OUT, "unet_io.safetensors"))
    paper = ConditionalUnet1D(input_dim=7, global_cond_dim=1024, diffusion_step_embed_dim=128, down_dims=[256, 512, 1024], kernel_size=5, n_groups=8, cond_predict_scale=True)
    print("paper UNet parameters at input_dim 7, G 1024:", sum(p.numel() for p in paper.parameters()))

    save_file(scheduler_fixtures(g), os.path.join(OUT, "scheduler.safetensors"))

    # ViT-S/14 width (384, 6 heads, MLP 4x) at depth 1; an 8x8 position grid interpolated to a
    # 6x7 input grid (84x98 pixels) exercises the bicubic path with DINOv2's offset.
    vit = DinoVisionTransformer(img_size=112, patch_size=14, dim=384, depth=1, num_heads=6, mlp_ratio=4).eval()
    with torch.no_grad():
        for m in vit.modules():
            if isinstance(m, LayerScale):
                m.gamma.normal_(1.0, 0.3, generator=g)
            if isinstance(m, nn.LayerNorm):
                m.weight.normal_(1.0, 0.2, generator=g)
                m.bias.normal_(0.0, 0.2, generator=g)
    vit_w = half_weights(vit)
    image = f16_exact(torch.randn(1, 3, 84, 98, generator=g))
    native = f16_exact(torch.randn(1, 3, 112, 112, generator=g))
    with torch.no_grad():
        cls = vit(image)
        cls_native = vit(native)
    save_file(vit_w, os.path.join(OUT, "vit_weights.safetensors"))
    save_file({"image": image.half(), "cls": cls, "image_native": native.half(), "cls_native": cls_native}, os.path.join(OUT, "vit_io.safetensors"))

    # Losses on random logits and masks.
    logits = torch.randn(2, 4, 6, 5, generator=g) * 3
    # Pixels predicted absent in every frame: the OR's series branch (sum of softplus < 0.01).
    logits[:, :, 0, :] = -8.0
    logits[0, :, 1, :2] = -12.0
    target = (torch.rand(2, 4, 6, 5, generator=g) > 0.6).float()
    total, l_ff, l_fc = flow_loss(logits, target)
    save_file(
        {
            "logits": logits,
            "target": target,
            "focal": focal(logits, target),
            "dice": dice(torch.sigmoid(logits), target),
            "frame": l_ff.reshape(1),
            "combined": l_fc.reshape(1),
            "total": total.reshape(1),
        },
        os.path.join(OUT, "losses.safetensors"),
    )

    # A small policy: its state_dict loads into the Rust FlowPolicy by name.
    from diffusers import DDIMScheduler

    vit_cfg = dict(img_size=56, patch_size=14, dim=32, depth=1, num_heads=2, mlp_ratio=2)
    policy = FlowPolicy(
        vit=vit_cfg, h_f=4, flow_channels=[8, 16], flow_groups=4, flow_dim=16, proprio_dim=7, proprio_hidden=16,
        action_dim=7, h_o=2, unet=dict(diffusion_step_embed_dim=16, down_dims=[16, 32], kernel_size=5, n_groups=8),
    ).eval()
    with torch.no_grad():
        policy.normalizer.action.min.copy_(torch.tensor([-0.02, -0.02, -0.02, -0.1, -0.1, -0.1, 0.0]))
        policy.normalizer.action.max.copy_(torch.tensor([0.02, 0.02, 0.02, 0.1, 0.1, 0.1, 0.085]))
        policy.normalizer.proprio.min.copy_(torch.tensor([-0.5, -0.6, 0.0, -3.1, -3.1, -3.1, 0.0]))
        policy.normalizer.proprio.max.copy_(torch.tensor([0.5, 0.6, 0.4, 3.1, 3.1, 3.1, 0.085]))
    policy_w = half_weights(policy)
    agent = f16_exact(torch.randn(1, 2, 3, 56, 56, generator=g))
    hand = f16_exact(torch.randn(1, 2, 3, 56, 56, generator=g))
    proprio = torch.rand(1, 2, 7, generator=g) * 0.4
    flow = torch.rand(1, 4, 16, 16, generator=g)
    x_t = torch.randn(1, 8, 7, generator=g)
    sched = DDIMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True, set_alpha_to_one=True, steps_offset=0, prediction_type="epsilon")
    sched.set_timesteps(5)
    actions = policy.denoise(agent, hand, proprio, flow, sched, x_t).contiguous()
    save_file(policy_w, os.path.join(OUT, "policy_weights.safetensors"))
    save_file({"agent": agent.half(), "hand": hand.half(), "proprio": proprio, "flow": flow, "x_T": x_t, "actions": actions}, os.path.join(OUT, "policy_io.safetensors"))

    # The flow predictor at a reduced size (non-square frames and masks).
    predictor = FlowPredictor(
        image_size=(32, 40), patch_size=8, dim=32, depth=2, heads=2, mlp_ratio=2, h_o=2, h_f=3, mask_size=(8, 10), instr_dim=12
    ).eval()
    with torch.no_grad():
        for m in predictor.modules():
            if isinstance(m, LayerScale):
                m.gamma.normal_(1.0, 0.3, generator=g)
    predictor_w = half_weights(predictor)
    frames = f16_exact(torch.randn(2, 2, 3, 32, 40, generator=g))
    instr = torch.randn(2, 12, generator=g)
    with torch.no_grad():
        logits = predictor(frames, instr).contiguous()
    save_file(predictor_w, os.path.join(OUT, "predictor_weights.safetensors"))
    save_file({"frames": frames.half(), "instr": instr, "logits": logits}, os.path.join(OUT, "predictor_io.safetensors"))

    total = sum(os.path.getsize(os.path.join(OUT, f)) for f in os.listdir(OUT))
    print(f"fixtures: {total / 1e6:.2f} MB in {OUT}")


# ---------------------------------------------------------------- timing (--time)


# The presets of flowrt-models (flow_predictor::Config, policy::Config) and the DINOv2 input size
# flowrt-policy feeds (the tiny ViT's 56 px, ViT-S/14 at 224 px).
PRESETS = {
    "tiny": dict(
        predictor=dict(image_size=(96, 96), patch_size=8, dim=64, depth=2, heads=2, mlp_ratio=2, h_o=3, h_f=16, mask_size=(48, 48), instr_dim=32),
        vit=dict(img_size=56, patch_size=14, dim=64, depth=2, num_heads=2, mlp_ratio=2),
        flow=dict(flow_channels=[16, 32], flow_groups=8, flow_dim=64),
        proprio_hidden=32,
        unet=dict(diffusion_step_embed_dim=32, down_dims=[32, 64, 128], kernel_size=5, n_groups=8),
        image_px=56,
        samples=50,
    ),
    "paper": dict(
        predictor=dict(image_size=(224, 224), patch_size=14, dim=384, depth=12, heads=6, mlp_ratio=4, h_o=3, h_f=16, mask_size=(64, 64), instr_dim=768),
        vit=dict(img_size=518, patch_size=14, dim=384, depth=12, num_heads=6, mlp_ratio=4),
        flow=dict(flow_channels=[32, 64, 128], flow_groups=8, flow_dim=256),
        proprio_hidden=64,
        unet=dict(diffusion_step_embed_dim=128, down_dims=[256, 512, 1024], kernel_size=5, n_groups=8),
        image_px=224,
        samples=5,
    ),
}


def percentiles_ms(samples, f, warmup=2):
    for _ in range(warmup):
        f()
    times = []
    for _ in range(samples):
        t0 = time.perf_counter()
        f()
        times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    # Nearest rank, as HdrHistogram's value_at_quantile reports.
    rank = lambda q: times[min(len(times) - 1, max(0, math.ceil(q * len(times)) - 1))]
    return {"p50": rank(0.5), "p99": rank(0.99)}


@torch.inference_mode()
def time_preset(name, samples, ddim_steps):
    from diffusers import DDIMScheduler

    p = PRESETS[name]
    samples = samples or p["samples"]
    pc = p["predictor"]
    predictor = FlowPredictor(**pc).eval()
    frames = torch.zeros(1, pc["h_o"], 3, *pc["image_size"])
    instr = torch.zeros(1, pc["instr_dim"])
    predictor_ms = percentiles_ms(samples, lambda: predictor(frames, instr))

    h_o, px = pc["h_o"], p["image_px"]
    policy = FlowPolicy(vit=p["vit"], h_f=pc["h_f"], proprio_dim=7, proprio_hidden=p["proprio_hidden"], action_dim=7, h_o=h_o, unet=p["unet"], **p["flow"]).eval()
    agent = torch.zeros(1, h_o, 3, px, px)
    hand = torch.zeros(1, h_o, 3, px, px)
    proprio = torch.zeros(1, h_o, 7)
    flow = torch.zeros(1, pc["h_f"], *pc["mask_size"])
    sched = DDIMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True, set_alpha_to_one=True, steps_offset=0, prediction_type="epsilon")
    sched.set_timesteps(ddim_steps)
    policy_ms = percentiles_ms(samples, lambda: policy.denoise(agent, hand, proprio, flow, sched, torch.randn(1, 16, 7)))

    g = h_o * (2 * p["vit"]["dim"] + p["proprio_hidden"]) + p["flow"]["flow_dim"]
    unet = policy.model
    x, t, cond = torch.zeros(1, 16, 7), torch.full((1,), 50.0), torch.zeros(1, g)
    unet_ms = percentiles_ms(max(samples, 10), lambda: unet(x, t, cond))
    return {
        "preset": name,
        "predictor_ms": predictor_ms,
        "policy_ms": policy_ms,
        "unet_call_ms": {"p50": unet_ms["p50"]},
        "ddim_steps": ddim_steps,
        "threads": torch.get_num_threads(),
    }


def cli():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", action="store_true", help="time the presets instead of writing fixtures")
    ap.add_argument("--preset", choices=sorted(PRESETS), default="tiny")
    ap.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    ap.add_argument("--samples", type=int, default=None, help="timed calls (default 50 tiny, 5 paper)")
    ap.add_argument("--ddim-steps", type=int, default=10)
    ap.add_argument("--json", help="write the results here too")
    args = ap.parse_args()
    if not args.time:
        main()
        return
    torch.set_num_threads(args.threads)
    report = json.dumps(time_preset(args.preset, args.samples, args.ddim_steps))
    print(report)
    if args.json:
        with open(args.json, "w") as f:
            f.write(report)


if __name__ == "__main__":
    cli()
