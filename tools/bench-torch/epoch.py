#!/usr/bin/env python3
"""PyTorch reference for one kata training epoch (`kata bench model`, train_epoch_ms).

The paper's RNNPB for the tendon arm (RnnpbConfig::paper(4, 3, 2)):
  input  x_t = (z_t, p_k), N_in = N_x + N_p = 7 + 2
  pre    Linear+tanh 500, 300, 100
  lstm   2 x LSTM(100) (gate order i, f, g, o; b_ih and b_hh)
  post   Linear+tanh 100, 300, 500, then Linear to N_x (no activation)
541,407 weights + 15 x N_p parametric biases.

One epoch, as kata's Trainer::step does it: inputs z_t (+ Gaussian noise,
kata's DEFAULT_INPUT_NOISE_Z = 0.1, fresh each epoch; --noise 0 for plain
teacher forcing) concatenated with p_k at every tick, forward over all 60
ticks of all 15 episodes from zero LSTM state, MSE of row t against the clean
z_{t+1} over the 59 transitions x 7 channels of every episode, BPTT over the
whole sequence, one Adam step (lr 1e-3, PyTorch defaults) on the weights and
on every p_k. Data is random z-scores (timing does not depend on values).
"""
import argparse
import json
import time

import torch
import torch.nn as nn


class Rnnpb(nn.Module):
    def __init__(self, n_x, n_pb, pre=(500, 300, 100), lstm=(100, 100), post=(100, 300, 500)):
        super().__init__()
        w = n_x + n_pb
        self.pre = nn.ModuleList()
        for h in pre:
            self.pre.append(nn.Linear(w, h))
            w = h
        self.lstm = nn.ModuleList()
        for h in lstm:
            self.lstm.append(nn.LSTM(w, h, batch_first=True))
            w = h
        self.post = nn.ModuleList()
        for h in list(post) + [n_x]:
            self.post.append(nn.Linear(w, h))
            w = h

    def forward(self, x):  # [B, T, N_in] -> [B, T, N_x]
        for l in self.pre:
            x = torch.tanh(l(x))
        for l in self.lstm:
            x, _ = l(x)
        last = len(self.post) - 1
        for i, l in enumerate(self.post):
            x = l(x)
            if i < last:
                x = torch.tanh(x)
        return x


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=15)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--n-state", type=int, default=4)
    ap.add_argument("--n-command", type=int, default=3)
    ap.add_argument("--n-pb", type=int, default=2)
    ap.add_argument("--noise", type=float, default=0.1, help="input noise sigma [z]; 0: none")
    ap.add_argument("--dtype", choices=["f32", "bf16"], default="f32",
                    help="bf16: forward under torch.autocast('cpu', bfloat16); informative only")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    n_x = a.n_state + a.n_command
    net = Rnnpb(n_x, a.n_pb)
    n_params = sum(p.numel() for p in net.parameters())
    pb = nn.Parameter(torch.zeros(a.episodes, a.n_pb))
    z = torch.randn(a.episodes, a.steps, n_x)
    opt = torch.optim.Adam(list(net.parameters()) + [pb], lr=1e-3)

    def epoch():
        opt.zero_grad(set_to_none=True)
        x = z + a.noise * torch.randn_like(z) if a.noise > 0 else z
        x = torch.cat([x, pb.unsqueeze(1).expand(-1, a.steps, -1)], dim=2)
        if a.dtype == "bf16":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                y = net(x)
            y = y.float()
        else:
            y = net(x)
        loss = torch.mean((y[:, :-1] - z[:, 1:]) ** 2)
        loss.backward()
        opt.step()
        return loss.item()

    for _ in range(a.warmup):
        epoch()
    ms = []
    for _ in range(a.reps):
        t = time.perf_counter()
        epoch()
        ms.append((time.perf_counter() - t) * 1e3)
    s = sorted(ms)
    q = lambda f: s[min(len(s) - 1, round((len(s) - 1) * f))]
    print(json.dumps({
        "train_epoch_ms": {"median": round(s[len(s) // 2], 3), "p10": round(q(0.1), 3),
                           "min": round(s[0], 3), "max": round(s[-1], 3)},
        "reps": a.reps, "batch": [a.episodes, a.steps], "dtype": a.dtype, "noise": a.noise,
        "parameters": n_params, "pb_parameters": pb.numel(),
        "threads": torch.get_num_threads(), "torch": torch.__version__,
        "mkldnn": torch.backends.mkldnn.is_available(),
    }, indent=2))


if __name__ == "__main__":
    main()
