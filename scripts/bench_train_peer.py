#!/usr/bin/env python3
"""PyTorch peer of `cargo bench --bench train`: the same denoiser as
src/model/network.rs (same layers, widths and parameter count), one
training step at a time on random data of the real shapes, timed as
forward (to the loss), backward, and the optimiser (clipping + AdamW).

Usage: bench_train_peer.py --config configs/paper.toml --batch 16
       --repeats 3 --threads 2
Prints one JSON object: parameters, and median seconds of each phase.

With --inference N (the peer of `cargo bench --bench sample`) it times
instead N denoiser calls at batch 1 under torch.inference_mode(), as a
PyTorch sampler makes them (the whole network every step), and prints the
median seconds per call.
"""

import argparse
import json
import math
import statistics
import time
import tomllib

import torch
from torch import nn

HISTORY, TARGET, STORED, AUDIO = 4, 30, 34, 36266


class Attention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.q, self.k, self.v, self.o = (nn.Linear(d, d) for _ in range(4))
        self.heads = heads

    def forward(self, x, context):
        b, t, d = x.shape
        s = context.shape[1]
        dh = d // self.heads

        def split(y, n):
            return y.reshape(b, n, self.heads, dh).transpose(1, 2)

        q, k, v = split(self.q(x), t), split(self.k(context), s), split(self.v(context), s)
        scores = q @ k.transpose(2, 3) / math.sqrt(dh)
        mixed = torch.softmax(scores, dim=-1) @ v
        return self.o(mixed.transpose(1, 2).reshape(b, t, d))


class Block(nn.Module):
    def __init__(self, c):
        super().__init__()
        d = c["d_model"]
        self.norm_self = nn.LayerNorm(d)
        self.self_attention = Attention(d, c["heads"])
        self.workspace = c["workspace"]
        if self.workspace:
            self.norm_cross = nn.LayerNorm(d)
            self.cross = Attention(d, c["heads"])
        self.norm_mlp = nn.LayerNorm(d)
        self.mlp = nn.Sequential(nn.Linear(d, c["ffn"]), nn.GELU(), nn.Linear(c["ffn"], d))

    def forward(self, x, tokens):
        h = self.norm_self(x)
        x = x + self.self_attention(h, h)
        if self.workspace:
            x = x + self.cross(self.norm_cross(x), tokens)
        return x + self.mlp(self.norm_mlp(x))


class Denoiser(nn.Module):
    def __init__(self, c):
        super().__init__()
        f = 123 if c["representation"] == "factorised" else 111
        heads = [33, 90] if f == 123 else [111]
        d, a = c["d_model"], c["audio_dim"]
        self.time_dim = c["time_dim"]
        self.input = nn.Linear(2 * f + 1 + a, d)
        self.position = nn.Parameter(torch.randn(STORED, d) * 0.02)
        self.time = nn.Sequential(nn.Linear(self.time_dim, d), nn.SiLU(), nn.Linear(d, d))
        w = [1, *c["audio_channels"], a]
        layers = []
        for i, (s, p) in enumerate([(5, 1600), (6, 0), (6, 0), (6, 0)]):
            layers.append(nn.Conv1d(w[i], w[i + 1], 15, stride=s, padding=p))
            if i < 3:
                layers.append(nn.LeakyReLU(0.3))
        self.audio = nn.Sequential(*layers)
        self.use_workspace = c["workspace"]
        if self.use_workspace:
            self.ws = nn.Sequential(nn.Linear(1, d), nn.SiLU(), nn.Linear(d, d))
            self.identity = nn.Parameter(torch.randn(6, d) * 0.02)
        self.blocks = nn.ModuleList(Block(c) for _ in range(c["blocks"]))
        self.final_norm = nn.LayerNorm(d)
        self.heads = nn.ModuleList(nn.Linear(d, h) for h in heads)

    def step_embedding(self, steps):
        half = self.time_dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half) / half)
        angles = steps[:, None].float() * freqs[None]
        return torch.cat([angles.sin(), angles.cos()], dim=1)

    def forward(self, noisy, history, audio, workspace, steps):
        b, _, f = noisy.shape
        motion = torch.cat([noisy.new_zeros(b, HISTORY, f), noisy], 1)
        hist = torch.cat([history, history.new_zeros(b, TARGET, f)], 1)
        flag = (torch.arange(STORED) < HISTORY).float()[None, :, None].expand(b, STORED, 1)
        speech = self.audio(audio[:, None, :]).transpose(1, 2)
        x = self.input(torch.cat([motion, hist, flag, speech], 2)) + self.position
        x = x + self.time(self.step_embedding(steps))[:, None, :]
        tokens = self.ws(workspace[:, :, None]) + self.identity if self.use_workspace else None
        for block in self.blocks:
            x = block(x, tokens)
        x = self.final_norm(x[:, HISTORY:])
        return torch.cat([head(x) for head in self.heads], 2)


def inference(model, f, args, config):
    """Median seconds per denoiser call at batch 1 over `args.inference`
    calls, after one warm-up call, `args.repeats` times."""
    model.eval()
    history, audio = torch.randn(1, HISTORY, f), torch.randn(1, AUDIO) * 0.1
    workspace = torch.randn(1, 6)
    k = config["diffusion"]["steps"]
    per_call = []
    with torch.inference_mode():
        model(torch.randn(1, TARGET, f), history, audio, workspace, torch.tensor([k]))
        for _ in range(args.repeats):
            x = torch.randn(1, TARGET, f)
            t0 = time.perf_counter()
            for i in range(args.inference):
                step = torch.tensor([max(1, k - i * k // args.inference)])
                x = x - 0.01 * model(x, history, audio, workspace, step)
            per_call.append((time.perf_counter() - t0) / args.inference)
    return {"torch": torch.__version__, "threads": args.threads,
            "parameters": sum(p.numel() for p in model.parameters()),
            "seconds_per_call": statistics.median(per_call)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--inference", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    with open(args.config, "rb") as f:
        config = tomllib.load(f)
    c, t = config["model"], config["train"]
    model = Denoiser(c)
    f = 123 if c["representation"] == "factorised" else 111
    if args.inference:
        print(json.dumps(inference(model, f, args, config)))
        return
    b = args.batch
    opt = torch.optim.AdamW(model.parameters(), lr=t["lr"], betas=(t["beta1"], t["beta2"]),
                            eps=t["eps"], weight_decay=t["weight_decay"])
    phases = {"forward": [], "backward": [], "optimiser": []}
    for repeat in range(args.repeats + 1):
        noisy, history = torch.randn(b, TARGET, f), torch.randn(b, HISTORY, f)
        audio, workspace = torch.randn(b, AUDIO) * 0.1, torch.randn(b, 6)
        noise = torch.randn(b, TARGET, f)
        steps = torch.randint(1, config["diffusion"]["steps"] + 1, (b,))
        t0 = time.perf_counter()
        loss = torch.mean((model(noisy, history, audio, workspace, steps) - noise) ** 2)
        t1 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t2 = time.perf_counter()
        torch.nn.utils.clip_grad_norm_(model.parameters(), t["clip_norm"])
        opt.step()
        t3 = time.perf_counter()
        if repeat > 0:  # the first step warms up allocators and caches
            for name, s in zip(phases, (t1 - t0, t2 - t1, t3 - t2)):
                phases[name].append(s)
    out = {"torch": torch.__version__, "threads": args.threads,
           "parameters": sum(p.numel() for p in model.parameters())}
    out.update({k: statistics.median(v) for k, v in phases.items()})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
