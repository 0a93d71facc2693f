#!/usr/bin/env python3
"""Independent NumPy forward of the autoencoder with the golden tensors of
src/model/autoencoder/tests.rs (golden_params / golden_input), in float64 from the
float32 tensors. Prints the values pasted into the golden test.

    python3 tests/golden/autoencoder_golden.py
"""
import numpy as np

CH = [16, 32, 64, 128, 256]
DEC = [128, 64, 32, 16, 3]
EPS = 1e-5
import os
WF = float(os.environ.get("WF", "0.7"))
XF = float(os.environ.get("XF", "0.37"))


def layers():
    out, c = [], 3
    for i, co in enumerate(CH):
        out.append((f"enc.conv{i}", "conv", c, co, True))
        c = co
    out += [("enc.fc0", "lin", 2304, 256, True), ("enc.fc1", "lin", 256, 12, False),
            ("dec.fc0", "lin", 12, 256, True), ("dec.fc1", "lin", 256, 2304, True)]
    c = 256
    for i, co in enumerate(DEC):
        out.append((f"dec.deconv{i}", "deconv", c, co, i < 4))
        c = co
    return out


def golden_params():
    p, k = {}, 0
    for name, kind, ci, co, bn in layers():
        shape = {"conv": (co, ci, 3, 3), "deconv": (ci, co, 3, 3), "lin": (co, ci)}[kind]
        fan = {"conv": ci * 9, "deconv": co * 9, "lin": ci}[kind]
        tensors = [("weight", shape), ("bias", (co,))]
        if bn:
            tensors += [(f"bn.{t}", (co,)) for t in ["weight", "bias", "running_mean", "running_var"]]
        for t, shp in tensors:
            n = int(np.prod(shp))
            arg = np.float32(WF) * np.arange(n, dtype=np.float32) + np.float32(k)
            s = np.sin(arg.astype(np.float64)).astype(np.float32)
            v = {"weight": s / np.float32(np.sqrt(np.float32(fan))), "bias": s / np.float32(np.sqrt(np.float32(fan))),
                 "bn.weight": 1 + np.float32(0.2) * s, "bn.bias": np.float32(0.1) * s,
                 "bn.running_mean": np.float32(0.1) * s,
                 "bn.running_var": 1 + np.float32(0.5) * s * s}[t]
            p[f"{name}.{t}"] = v.astype(np.float32).astype(np.float64).reshape(shp)
            k += 1
    return p


def conv(x, w, b):  # stride 2, pad 1, k 3; x [B, C, H, W]
    B, C, H, W = x.shape
    xp = np.zeros((B, C, H + 2, W + 2)); xp[:, :, 1:-1, 1:-1] = x
    Ho = H // 2
    y = np.zeros((B, w.shape[0], Ho, Ho))
    for ky in range(3):
        for kx in range(3):
            patch = xp[:, :, ky:ky + 2 * Ho:2, kx:kx + 2 * Ho:2]
            y += np.einsum("bchw,oc->bohw", patch, w[:, :, ky, kx])
    return y + b[None, :, None, None]


def deconv(x, w, b):  # transposed: stride 2, pad 1, output_padding 1; w [Ci, Co, 3, 3]
    B, C, h, _ = x.shape
    H = 2 * h
    yp = np.zeros((B, w.shape[1], H + 2, H + 2))  # index oy + 1, oy = 2 iy - 1 + ky
    for ky in range(3):
        for kx in range(3):
            yp[:, :, ky:ky + 2 * h:2, kx:kx + 2 * h:2] += np.einsum("bchw,co->bohw", x, w[:, :, ky, kx])
    return yp[:, :, 1:H + 1, 1:H + 1] + b[None, :, None, None]


def bn_relu(x, p, name, train):
    axes = (0,) if x.ndim == 2 else (0, 2, 3)
    shp = (1, -1) if x.ndim == 2 else (1, -1, 1, 1)
    if train:
        mean, var = x.mean(axis=axes), x.var(axis=axes)
    else:
        mean, var = p[f"{name}.bn.running_mean"], p[f"{name}.bn.running_var"]
    y = (x - mean.reshape(shp)) / np.sqrt(var.reshape(shp) + EPS)
    y = y * p[f"{name}.bn.weight"].reshape(shp) + p[f"{name}.bn.bias"].reshape(shp)
    return np.maximum(y, 0)


def forward(x, p, train):
    z = None
    for name, kind, ci, co, bn in layers():
        w, b = p[f"{name}.weight"], p[f"{name}.bias"]
        if kind == "conv":
            x = conv(x, w, b)
        elif kind == "deconv":
            if x.ndim == 2:
                x = x.reshape(x.shape[0], 256, 3, 3)
            x = deconv(x, w, b)
        else:
            if x.ndim == 4:
                x = x.reshape(x.shape[0], -1)
            x = x @ w.T + b
        if bn:
            x = bn_relu(x, p, name, train)
        if name == "enc.fc1":
            z = x.copy()
    return z, 1 / (1 + np.exp(-x))


def main():
    p = golden_params()
    n = 2 * 3 * 96 * 96
    arg = np.float32(XF) * np.arange(n, dtype=np.float32)
    x = (np.float32(0.5) + np.float32(0.5) * np.sin(arg.astype(np.float64)).astype(np.float32))
    x = x.astype(np.float64).reshape(2, 3, 96, 96)
    idx = [0, 1000, 9216 + 4321, 27647, 27648 + 777, 55295]
    for train in (False, True):
        z, y = forward(x, p, train)
        flat = y.reshape(-1)
        loss = ((y - x) ** 2).mean()
        print(f"train={train}")
        print("  z[0] =", ", ".join(f"{v:.6e}" for v in z[0]))
        print("  z[1] =", ", ".join(f"{v:.6e}" for v in z[1]))
        print("  y[idx] =", ", ".join(f"{flat[i]:.6e}" for i in idx))
        print(f"  loss = {loss:.8e}")


if __name__ == "__main__":
    main()
