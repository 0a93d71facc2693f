#!/usr/bin/env python3
"""PyTorch reference for kata's autoencoder training step (`kata bench pr2`, ae_train_images_per_s).

The paper's image autoencoder (AutoencoderConfig::paper()), 96x96 RGB:
  encoder  five Conv2d(k3, s2, p1) 3->16->32->64->128->256 (96 -> 3 pixels),
           each + BatchNorm2d + ReLU; flatten 2304; Linear 256 + BatchNorm1d
           + ReLU; Linear 12 (the latent, linear)
  decoder  Linear 256 + BN + ReLU; Linear 2304 + BatchNorm1d(2304) + ReLU;
           reshape 256x3x3; five ConvTranspose2d(k3, s2, p1, output_padding 1)
           256->128->64->32->16->3, each + BN + ReLU but the last (sigmoid)
One training step: a batch of 64 images in [0, 1], training-mode forward
(batch statistics), MSE of the reconstruction, backward, one Adam step
(lr 1e-3, PyTorch defaults). Prints images per second (batch / step time)
and the batch-1 eval-mode encode time.
"""
import argparse
import json
import time

import torch
import torch.nn as nn


def conv_block(c_in, c_out):
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, 2, 1), nn.BatchNorm2d(c_out), nn.ReLU())


def deconv_block(c_in, c_out, last):
    layers = [nn.ConvTranspose2d(c_in, c_out, 3, 2, 1, output_padding=1)]
    layers += [nn.Sigmoid()] if last else [nn.BatchNorm2d(c_out), nn.ReLU()]
    return nn.Sequential(*layers)


class Autoencoder(nn.Module):
    def __init__(self, channels=(16, 32, 64, 128, 256), hidden=256, latent=12, side=96):
        super().__init__()
        self.bottom = side // 2 ** len(channels)
        flat = channels[-1] * self.bottom ** 2
        c, enc = 3, []
        for w in channels:
            enc.append(conv_block(c, w))
            c = w
        self.enc = nn.Sequential(*enc, nn.Flatten(),
                                 nn.Linear(flat, hidden), nn.BatchNorm1d(hidden), nn.ReLU(),
                                 nn.Linear(hidden, latent))
        self.dec_fc = nn.Sequential(nn.Linear(latent, hidden), nn.BatchNorm1d(hidden), nn.ReLU(),
                                    nn.Linear(hidden, flat), nn.BatchNorm1d(flat), nn.ReLU())
        outs = list(reversed(channels[:-1])) + [3]
        dec, c = [], channels[-1]
        for i, w in enumerate(outs):
            dec.append(deconv_block(c, w, i + 1 == len(outs)))
            c = w
        self.dec = nn.Sequential(*dec)
        self.c_bottom = channels[-1]

    def forward(self, x):
        z = self.enc(x)
        h = self.dec_fc(z).view(-1, self.c_bottom, self.bottom, self.bottom)
        return self.dec(h)


def stats(values):
    s = sorted(values)
    q = lambda f: s[min(len(s) - 1, round((len(s) - 1) * f))]
    return {"median": round(s[len(s) // 2], 3), "p99": round(q(0.99), 3),
            "min": round(s[0], 3), "max": round(s[-1], 3)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--encodes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    net = Autoencoder()
    n_params = sum(p.numel() for p in net.parameters())
    x = torch.rand(a.batch, 3, 96, 96)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)

    def step():
        opt.zero_grad(set_to_none=True)
        loss = torch.mean((net(x) - x) ** 2)
        loss.backward()
        opt.step()
        return loss.item()

    net.train()
    for _ in range(a.warmup):
        step()
    rates = []
    for _ in range(a.reps):
        t = time.perf_counter()
        step()
        rates.append(a.batch / (time.perf_counter() - t))

    net.eval()
    one = torch.rand(1, 3, 96, 96)
    enc_ms = []
    with torch.no_grad():
        for i in range(a.encodes + 10):
            t = time.perf_counter()
            net.enc(one)
            if i >= 10:
                enc_ms.append((time.perf_counter() - t) * 1e3)

    s = sorted(rates)
    print(json.dumps({
        "ae_train_images_per_s": {"median": round(s[len(s) // 2], 1), "max": round(s[-1], 1),
                                  "min": round(s[0], 1)},
        "encode_ms": stats(enc_ms),
        "batch": a.batch, "reps": a.reps, "parameters": n_params,
        "threads": torch.get_num_threads(), "torch": torch.__version__,
    }, indent=2))


if __name__ == "__main__":
    main()
