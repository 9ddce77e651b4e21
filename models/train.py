"""Train tandem's drone detector from scratch on a `tandem dataset` folder and export it to ONNX.

A compact YOLO-style single-class detector: a five-stage CNN backbone (stride 32), a small FPN
back to stride 8, and an anchor-free head predicting per cell an objectness and a box (centre
offset, log size). Box decoding is inside the exported graph: the ONNX output is [1, N, 5] rows of
(score, cx, cy, w, h) in input pixels, for any input size divisible by 32 (320, 416, 512, 608).

Objectness is trained toward 1 on the cells assigned to a drone (as YOLO does), so a score means
"this is a drone" and the paper's 0.9 gate keeps the recall.

Reproducible: seeded Python, NumPy and torch RNGs, deterministic torch algorithms, one data
loading thread. A checkpoint after each epoch (`OUT.ckpt`) holds the model, the optimiser and every
RNG state, so `--resume` continues an interrupted run to the same weights. `--device cuda` trains
on a GPU with the same script. Usage (see models/README.md):

    python models/train.py --data runs/ds --out models/uav_detector.onnx --epochs 7 --seed 1
"""
import argparse
import json
import math
import os
import random
import time

os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # deterministic cuBLAS with --device cuda
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image
from tqdm import tqdm

STRIDE = 8


def conv(c_in, c_out, k=3, s=1):
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False), nn.BatchNorm2d(c_out), nn.SiLU(inplace=True))


class Block(nn.Module):
    """Residual 1x1 -> 3x3 bottleneck."""

    def __init__(self, c):
        super().__init__()
        self.a = conv(c, c // 2, 1)
        self.b = conv(c // 2, c, 3)

    def forward(self, x):
        return x + self.b(self.a(x))


class Detector(nn.Module):
    def __init__(self):
        super().__init__()
        self.s2 = nn.Sequential(conv(3, 16, 3, 2))
        self.s4 = nn.Sequential(conv(16, 32, 3, 2), Block(32))
        self.s8 = nn.Sequential(conv(32, 64, 3, 2), Block(64))
        self.s16 = nn.Sequential(conv(64, 96, 3, 2), Block(96))
        self.s32 = nn.Sequential(conv(96, 128, 3, 2), Block(128))
        self.lat32 = conv(128, 64, 1)
        self.fuse16 = conv(96 + 64, 64, 3)
        self.fuse8 = nn.Sequential(conv(64 + 64, 64, 3), Block(64))
        self.head = nn.Conv2d(64, 5, 1)
        # Start with a low objectness everywhere (focal-loss prior), boxes of one cell.
        nn.init.constant_(self.head.bias, 0.0)
        with torch.no_grad():
            self.head.bias[0] = -4.6

    def raw(self, x):
        f8 = self.s8(self.s4(self.s2(x)))
        f16 = self.s16(f8)
        f32 = self.lat32(self.s32(f16))
        p16 = self.fuse16(torch.cat([f16, F.interpolate(f32, scale_factor=2.0, mode="nearest")], 1))
        p8 = self.fuse8(torch.cat([f8, F.interpolate(p16, scale_factor=2.0, mode="nearest")], 1))
        return self.head(p8)  # [B, 5, H/8, W/8]

    def forward(self, x):
        """Decoded: [B, N, 5] rows of (score, cx, cy, w, h) in input pixels."""
        out = self.raw(x)
        b, _, h, w = out.shape
        gy, gx = torch.meshgrid(torch.arange(h, dtype=x.dtype, device=x.device), torch.arange(w, dtype=x.dtype, device=x.device), indexing="ij")
        score = torch.sigmoid(out[:, 0])
        cx = (gx + torch.sigmoid(out[:, 1]) * 2.0 - 0.5) * STRIDE
        cy = (gy + torch.sigmoid(out[:, 2]) * 2.0 - 0.5) * STRIDE
        bw = torch.exp(out[:, 3].clamp(-4.0, 6.0)) * STRIDE
        bh = torch.exp(out[:, 4].clamp(-4.0, 6.0)) * STRIDE
        return torch.stack([score, cx, cy, bw, bh], -1).reshape(b, h * w, 5)


class Data(torch.utils.data.Dataset):
    """YOLO-layout images as the detector sees them letterboxed to `size` (scaled to fit, centred
    on grey 114), augmented (scale, flip, rotation, colour), cut to `crop` windows around the drone."""

    def __init__(self, roots, split, size, crop, augment, backgrounds=True, seed=0):
        self.split, self.size, self.crop, self.augment = split, size, crop, augment
        self.items = []
        for root in roots:
            for n in sorted(os.listdir(os.path.join(root, "images", split))):
                boxes = []
                with open(os.path.join(root, "labels", split, n[:-4] + ".txt")) as f:
                    for line in f:
                        c, cx, cy, w, h = map(float, line.split())
                        boxes.append((cx, cy, w, h))
                if boxes or backgrounds:
                    self.items.append((os.path.join(root, "images", split, n), boxes))
        self.rng = random.Random(seed)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        """A `crop`-sized window of the image as the letterbox at `size` (times a random scale)
        would show it, cut from the original first so the augmentation works on few pixels."""
        path, boxes = self.items[i]
        img = Image.open(path).convert("RGB")
        W, H = img.size
        xyxy = [((cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H) for cx, cy, w, h in boxes]
        r = self.rng
        s = self.size / max(W, H) * (r.uniform(0.7, 1.3) if self.augment else 1.0)
        k = self.crop if self.crop else self.size
        win = k / s  # the window's side in original pixels
        if self.crop and xyxy and r.random() < 0.9:
            x0, y0, x1, y1 = xyxy[0]
            ox, oy = (x0 + x1) / 2 - r.uniform(0.15, 0.85) * win, (y0 + y1) / 2 - r.uniform(0.15, 0.85) * win
        elif self.crop:
            ox, oy = r.uniform(-0.1 * W, W - 0.9 * win), r.uniform(-0.1 * H, H - 0.9 * win)
        else:  # the whole letterbox
            ox, oy = (W - win) / 2, (H - win) / 2
        canvas = Image.new("RGB", (W + 2 * int(win) + 2, H + 2 * int(win) + 2), (114, 114, 114))
        pad = int(win) + 1
        canvas.paste(img, (pad, pad))
        box = (ox + pad, oy + pad, ox + pad + win, oy + pad + win)
        crop = canvas.resize((k, k), Image.BILINEAR, box=box)
        xyxy = [((x0 - ox) * s, (y0 - oy) * s, (x1 - ox) * s, (y1 - oy) * s) for x0, y0, x1, y1 in xyxy]
        if self.augment:
            a = np.asarray(crop).astype(np.float32)
            a = a * r.uniform(0.6, 1.4) + r.uniform(-20, 20)  # brightness
            mean = a.mean()
            a = (a - mean) * r.uniform(0.7, 1.3) + mean  # contrast
            gray = a.mean(2, keepdims=True)
            a = gray + (a - gray) * r.uniform(0.6, 1.4)  # saturation
            if r.random() < 0.1:  # hue: swap channels
                a = a[:, :, r.choice([[1, 2, 0], [2, 0, 1], [0, 2, 1]])]
            crop = Image.fromarray(a.clip(0, 255).astype(np.uint8))
            if r.random() < 0.5:  # flip
                crop = crop.transpose(Image.FLIP_LEFT_RIGHT)
                xyxy = [(k - x1, y0, k - x0, y1) for x0, y0, x1, y1 in xyxy]
            angle = r.uniform(-10, 10)  # rotation about the centre; the box of the rotated box
            crop = crop.rotate(angle, resample=Image.BILINEAR, fillcolor=(114, 114, 114))
            t = math.radians(-angle)
            c, sn = math.cos(t), math.sin(t)
            rot = []
            for x0, y0, x1, y1 in xyxy:
                pts = [((x - k / 2) * c - (y - k / 2) * sn + k / 2, (x - k / 2) * sn + (y - k / 2) * c + k / 2) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
                xs, ys = [p[0] for p in pts], [p[1] for p in pts]
                # Shrink halfway back: the rotated rectangle's box overstates a drone's extent.
                bx0, by0, bx1, by1 = min(xs), min(ys), max(xs), max(ys)
                mx, my = (bx1 - bx0 - (x1 - x0)) / 4, (by1 - by0 - (y1 - y0)) / 4
                rot.append((bx0 + mx, by0 + my, bx1 - mx, by1 - my))
            xyxy = rot
        kept = []
        for x0, y0, x1, y1 in xyxy:
            cb = (max(x0, 0), max(y0, 0), min(x1, k), min(y1, k))
            if cb[2] - cb[0] > 2 and cb[3] - cb[1] > 2 and (cb[2] - cb[0]) * (cb[3] - cb[1]) > 0.4 * (x1 - x0) * (y1 - y0):
                kept.append(cb)
        a = np.asarray(crop).astype(np.float32) / 255.0
        t = torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))
        return t, torch.tensor(kept, dtype=torch.float32).reshape(-1, 4)


def collate(batch):
    imgs = torch.stack([b[0] for b in batch])
    return imgs, [b[1] for b in batch]


def giou(a, b):
    """a, b: [N, 4] xyxy."""
    ix0, iy0 = torch.max(a[:, 0], b[:, 0]), torch.max(a[:, 1], b[:, 1])
    ix1, iy1 = torch.min(a[:, 2], b[:, 2]), torch.min(a[:, 3], b[:, 3])
    inter = (ix1 - ix0).clamp(0) * (iy1 - iy0).clamp(0)
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
    union = area(a) + area(b) - inter + 1e-9
    cx0, cy0 = torch.min(a[:, 0], b[:, 0]), torch.min(a[:, 1], b[:, 1])
    cx1, cy1 = torch.max(a[:, 2], b[:, 2]), torch.max(a[:, 3], b[:, 3])
    hull = (cx1 - cx0) * (cy1 - cy0) + 1e-9
    iou = inter / union
    return iou - (hull - union) / hull, iou


def loss_fn(model, imgs, targets):
    """Objectness over every cell, trained toward 1 on the cells assigned to a box (the one holding
    its centre and the neighbours whose centres fall in the box's middle half): plain cross-entropy
    on those, so nothing stops short of 1, and focal on the rest (most cells are easy negatives).
    GIoU on the assigned cells' boxes."""
    pred = model(imgs)  # decoded [B, N, 5]
    b, n, _ = pred.shape
    dev = imgs.device
    h, w = imgs.shape[2] // STRIDE, imgs.shape[3] // STRIDE
    obj_t = torch.zeros(b, n, device=dev)
    box_loss, npos = 0.0, 0
    gy, gx = torch.meshgrid(torch.arange(h, device=dev), torch.arange(w, device=dev), indexing="ij")
    centres = torch.stack([(gx.flatten() + 0.5) * STRIDE, (gy.flatten() + 0.5) * STRIDE], 1)
    for i, t in enumerate(targets):
        for box in t.to(dev):
            x0, y0, x1, y1 = box.tolist()
            cx, cy, bw, bh = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
            inside = (abs(centres[:, 0] - cx) <= max(bw / 4, STRIDE * 0.75)) & (abs(centres[:, 1] - cy) <= max(bh / 4, STRIDE * 0.75))
            idx = inside.nonzero().flatten()
            if len(idx) == 0:
                idx = torch.tensor([min(int(cy // STRIDE), h - 1) * w + min(int(cx // STRIDE), w - 1)], device=dev)
            p = pred[i, idx]
            pb = torch.stack([p[:, 1] - p[:, 3] / 2, p[:, 2] - p[:, 4] / 2, p[:, 1] + p[:, 3] / 2, p[:, 2] + p[:, 4] / 2], 1)
            g, _ = giou(pb, box.expand_as(pb))
            box_loss = box_loss + (1 - g).sum()
            obj_t[i, idx] = 1.0
            npos += len(idx)
    score = pred[..., 0].clamp(1e-6, 1 - 1e-6)
    bce = F.binary_cross_entropy(score, obj_t, reduction="none")
    obj = torch.where(obj_t > 0, bce, bce * score**2 * 0.25).sum()
    npos = max(npos, 1)
    return (obj + 2.0 * box_loss) / npos


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+", help="one or more `tandem dataset` folders")
    ap.add_argument("--out", required=True, help="the .onnx to write (metrics go beside it as .json, the checkpoint as .ckpt)")
    ap.add_argument("--epochs", type=int, default=7)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--size", type=int, default=416)
    ap.add_argument("--crop", type=int, default=192, help="train on crops of the letterboxed image (0: whole)")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--no-backgrounds", action="store_true", help="drop the background-only images (the ablation)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu", help="cpu, or cuda where a GPU is available")
    ap.add_argument("--resume", action="store_true", help="continue from OUT.ckpt (same arguments)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    if a.device.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit(f"--device {a.device}: torch sees no CUDA device (use --device cpu)")
    for d in a.data:
        if not os.path.isdir(os.path.join(d, "images", "train")):
            raise SystemExit(f"--data {d}: no images/train folder (expected a `tandem dataset` folder)")

    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)
    # CUDA has no deterministic kernel for the FPN's upsampling gradient: there torch warns
    # instead, and a GPU run is reproducible only up to that sum's order.
    torch.use_deterministic_algorithms(True, warn_only=a.device.startswith("cuda"))
    torch.set_num_threads(a.threads)
    dev = torch.device(a.device)

    train = Data(a.data, "train", a.size, a.crop, True, backgrounds=not a.no_backgrounds, seed=a.seed)
    if len(train) == 0:
        raise SystemExit(f"--data {' '.join(a.data)}: no training images")
    gen = torch.Generator().manual_seed(a.seed)
    loader = torch.utils.data.DataLoader(train, batch_size=a.batch, shuffle=True, collate_fn=collate, num_workers=0, generator=gen)
    model = Detector().to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=5e-4)
    steps = a.epochs * len(loader)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.1)
    params = sum(p.numel() for p in model.parameters())
    ckpt_path = os.path.splitext(a.out)[0] + ".ckpt"
    settings = {k: v for k, v in vars(a).items() if k not in ("resume", "threads", "device")}
    history, first, spent = [], 0, 0.0
    if a.resume:
        if not os.path.isfile(ckpt_path):
            raise SystemExit(f"--resume: no checkpoint at {ckpt_path}")
        ck = torch.load(ckpt_path, map_location=dev, weights_only=False)
        if ck["settings"] != settings:
            diff = [f"{k} (was {ck['settings'].get(k)}, now {v})" for k, v in settings.items() if ck["settings"].get(k) != v]
            raise SystemExit(f"--resume: {ckpt_path} was made with other arguments: {', '.join(diff)}")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        sched.load_state_dict(ck["sched"])
        gen.set_state(ck["loader_rng"])
        train.rng.setstate(ck["data_rng"])
        torch.set_rng_state(ck["torch_rng"])
        history, first, spent = ck["history"], ck["epoch"], ck["seconds"]
        print(f"resuming after epoch {first} from {ckpt_path}", flush=True)
    print(f"{len(train)} training images, {params} parameters, {steps} steps on {a.device}", flush=True)
    started = time.time() - spent
    for epoch in range(first, a.epochs):
        model.train()
        total = 0.0
        bar = tqdm(loader, desc=f"epoch {epoch + 1}/{a.epochs}", unit="batch", mininterval=10, dynamic_ncols=True)
        for k, (imgs, targets) in enumerate(bar):
            loss = loss_fn(model, imgs.to(dev), targets)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            total += loss.item()
            bar.set_postfix(loss=f"{total / (k + 1):.4f}", refresh=False)
        history.append(total / len(loader))
        print(f"epoch {epoch + 1}/{a.epochs}: loss {history[-1]:.4f} ({time.time() - started:.0f} s)", flush=True)
        ck = {"settings": settings, "model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(), "loader_rng": gen.get_state(),
              "data_rng": train.rng.getstate(), "torch_rng": torch.get_rng_state(), "history": history, "epoch": epoch + 1, "seconds": time.time() - started}
        torch.save(ck, ckpt_path + ".tmp")
        os.replace(ckpt_path + ".tmp", ckpt_path)  # a checkpoint is whole or absent

    model = model.cpu().eval()
    example = torch.zeros(1, 3, a.size, a.size)
    torch.onnx.export(model, example, a.out, opset_version=17, dynamo=False, input_names=["images"], output_names=["detections"],
                      dynamic_axes={"images": {2: "height", 3: "width"}, "detections": {1: "cells"}})
    # A fixed input and PyTorch's output on it, for the ort-equals-PyTorch test.
    # A pattern the Rust side rebuilds exactly: value = ((7x + 13y + 29c) mod 255) / 255.
    c, y, x = torch.meshgrid(torch.arange(3), torch.arange(320), torch.arange(320), indexing="ij")
    probe = (((7 * x + 13 * y + 29 * c) % 255).float() / 255.0)[None]
    with torch.no_grad():
        ref = model(probe)
    top = torch.argsort(ref[0, :, 0], descending=True)[:16]
    metrics = {
        "parameters": params,
        "epochs": a.epochs,
        "train_images": len(train),
        "backgrounds": not a.no_backgrounds,
        "seed": a.seed,
        "data": [os.path.basename(os.path.normpath(d)) for d in a.data],
        "device": a.device,
        "train_seconds": round(time.time() - started, 1),
        "loss_per_epoch": [round(x, 5) for x in history],
        "torch": torch.__version__,
        "probe": {"pattern": "((7x + 13y + 29c) mod 255) / 255", "size": 320, "cells": top.tolist(), "rows": ref[0, top].tolist(), "checksum": float(ref.sum())},
    }
    with open(os.path.splitext(a.out)[0] + ".json", "w") as f:
        json.dump(metrics, f, indent=1)
    print(f"wrote {a.out} ({os.path.getsize(a.out) / 1e6:.2f} MB) in {time.time() - started:.0f} s", flush=True)


if __name__ == "__main__":
    main()
