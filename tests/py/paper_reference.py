"""An independent PyTorch form of the `paper` preset's tracking loop (docs/paper-preset.md), and
the check that `sdftrack track --preset paper` gives the same poses.

Every gradient comes from torch autograd: the pose solve's loss is one scalar, `loss.backward()`,
`torch.optim.SGD([t, r], lr=0.1)` with `MultiStepLR(milestones=[100, 200, 300, 400],
gamma=0.5)` and the adaptive rule on `param_groups[0]["lr"]` as Python floats; the code fits are
`torch.optim.SGD([z], lr=1e-3)`. Nearest neighbours by brute force (exact squared distances,
the first of equals). Everything is float32. The seeded subsampling (SplitMix64, selection
sampling) and the frame-1 registration follow the doc step for step.

Logs are read with the `sdftrack` Python bindings (`sdftrack.read_log`), the reader the command
uses: reading a log is not what this checks, and so both sides see the same f32 points in the
same order.

    python3 tests/py/paper_reference.py LOG.mcap --frames 10            # track, print poses
    python3 tests/py/paper_reference.py LOG.mcap --jsonl out.jsonl      # also as JSON lines
    python3 tests/py/paper_reference.py --sdftrack target/release/sdftrack --frames 10 A.mcap B.mcap
    python3 tests/py/paper_reference.py LOG.mcap --frames 5 --time      # seconds per frame, 1 thread
    python3 tests/py/paper_reference.py --self-test

With `--sdftrack BIN` it runs `BIN track LOG --preset paper --model MODEL --json ...` on each
log, tracks the same log here, and checks the first N frames: |dx|, |dy|, |dz| <= 1e-3 m and
|dyaw| <= 1e-3 rad. It prints a table per log and exits non-zero on any miss, or when a log
cannot be read or tracked.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MODEL = REPO / "core" / "models" / "default.sdfm"

F32 = np.float32
MASK64 = (1 << 64) - 1

# The constants of docs/paper-preset.md.
SEED = 0x5EED_7A9E_0000_0001
MODEL_SIDE = F32(0.88)  # the first box's largest side maps to 0.88 model units
INIT_MAX = 4096  # `init` and `prev` keep at most this many points
AGG_MAX = 8192  # `agg` holds at most this many points (a reservoir once full)
FIT_POINTS = 2000  # the code fit's and the pose solve's seeded draws
REG_POINTS = 1000  # the frame-1 registration's sets
REG_GATES = (2.0, 1.0, 0.5, 0.25)
REG_ITERS = 5
CODE_LR = 1e-3
CODE_ITERS = 20
POSE_LR = 0.1
POSE_ITERS = 300
MILESTONES = [100, 200, 300, 400]
BETA = 0.05
CHAMFER_WEIGHT = 0.1
CODE_ZERO_WEIGHT = 10.0
CODE_ANCHOR_WEIGHT = 20.0
AGG_EVERY = 5
CODE_FIT_LAST_FRAME = 500

TOL_M = 1e-3
TOL_RAD = 1e-3


class ReferenceError(Exception):
    """An input this reference cannot use (a bad model blob, a log without a first box, ...)."""


# ---------------------------------------------------------------------------------------------
# Seeded draws


class SplitMix64:
    """SplitMix64 on Python ints masked to 64 bits."""

    def __init__(self, seed: int):
        self.state = seed & MASK64

    def next_u64(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        return z ^ (z >> 31)

    def below(self, k: int) -> int:
        """Uniform in [0, k): `((next_u64() >> 32) * k) >> 32`."""
        return ((self.next_u64() >> 32) * k) >> 32


def subsample(rng: SplitMix64, points: np.ndarray, m: int) -> np.ndarray:
    """Keeps `m` of the `n` points by selection sampling, in their order; a set of at most `m`
    points is kept whole and draws nothing. One draw per point walked (all `n` of them)."""
    n = len(points)
    if n <= m:
        return points
    keep = np.zeros(n, dtype=bool)
    kept = 0
    for i in range(n):
        if rng.below(n - i) < m - kept:
            keep[i] = True
            kept += 1
    return points[keep]


# ---------------------------------------------------------------------------------------------
# The model


def read_blob(data: bytes, where: str = "model") -> dict:
    """Parses an f32 model blob (`core/src/model/blob.rs`): header, payload, CRC-32."""
    if len(data) < 16:
        raise ReferenceError(f"{where}: {len(data)} bytes, shorter than the 16-byte header")
    magic = data[:4]
    version, fmt, layers, latent, hidden, dims, _reserved = struct.unpack_from("<HBBHHHH", data, 4)
    if magic != b"SDFM":
        raise ReferenceError(f"{where}: not a model blob (magic {magic!r}, expected b'SDFM')")
    if version != 1:
        raise ReferenceError(f"{where}: format version {version}, this reads 1")
    if fmt != 0:
        raise ReferenceError(f"{where}: number format {fmt}, this reads 0 (f32) only")
    if layers != 5 or dims != 3 or latent == 0 or hidden == 0:
        raise ReferenceError(
            f"{where}: dims (layers {layers}, latent {latent}, hidden {hidden}, point dims {dims}) "
            "are not (5, L, H, 3)"
        )
    h, lat = hidden, latent
    count = 3 * h + lat * h + h + 3 * (h * h + h) + h + 1 + lat
    need = 16 + 4 * count + 4
    if len(data) != need:
        raise ReferenceError(f"{where}: {len(data)} bytes, the dims need {need}")
    stored = struct.unpack_from("<I", data, need - 4)[0]
    computed = zlib.crc32(data[: need - 4]) & 0xFFFFFFFF
    if stored != computed:
        raise ReferenceError(
            f"{where}: CRC-32 mismatch (stored {stored:#010x}, computed {computed:#010x})"
        )
    payload = np.frombuffer(data, dtype="<f4", count=count, offset=16).astype(F32)
    if not np.all(np.isfinite(payload)):
        bad = int(np.argmin(np.isfinite(payload)))
        raise ReferenceError(f"{where}: parameter {bad} is not finite")
    off = 0

    def take(*shape):
        nonlocal off
        n = int(np.prod(shape))
        a = payload[off : off + n].reshape(shape)
        off += n
        return torch.from_numpy(a.copy())

    m = {"latent": lat, "hidden": h}
    m["w1p"] = take(3, h)
    m["w1z"] = take(lat, h)
    m["b1"] = take(h)
    for k in (2, 3, 4):
        m[f"w{k}"] = take(h, h)
        m[f"b{k}"] = take(h)
    m["w5"] = take(h)
    m["b5"] = take(1)
    m["mean_code"] = take(lat)
    assert off == count
    return m


class Decoder:
    """f(p, z) = w5 . relu(W4 relu(W3 relu(W2 relu(W1p p + W1z z + b1) + b2) + b3) + b4) + b5,
    weights input-major (`w[i][j]`: input i, output j), float32."""

    def __init__(self, blob: dict):
        self.m = blob
        self.latent = blob["latent"]
        self.mean_code = blob["mean_code"].clone()

    def __call__(self, p: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        m = self.m
        x = torch.relu(p @ m["w1p"] + (z @ m["w1z"] + m["b1"]))
        x = torch.relu(x @ m["w2"] + m["b2"])
        x = torch.relu(x @ m["w3"] + m["b3"])
        x = torch.relu(x @ m["w4"] + m["b4"])
        return x @ m["w5"] + m["b5"]


def load_model(path: Path) -> Decoder:
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise ReferenceError(f"{path}: cannot read the model ({e.strerror})") from e
    return Decoder(read_blob(data, str(path)))


# ---------------------------------------------------------------------------------------------
# Boxes and frames (numpy float32)


def wrap(a) -> np.float32:
    """An angle wrapped to (-pi, pi]."""
    a = float(a)
    a = math.fmod(a, 2.0 * math.pi)
    if a > math.pi:
        a -= 2.0 * math.pi
    elif a <= -math.pi:
        a += 2.0 * math.pi
    return F32(a)


def rot(yaw):
    y = F32(yaw)
    return F32(math.cos(y)), F32(math.sin(y))


def to_object(points: np.ndarray, box: np.ndarray) -> np.ndarray:
    """o = R(-yaw) (p - c)."""
    c, s = rot(box[3])
    d = points - box[:3]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)


def inside(obj: np.ndarray, box: np.ndarray, k: float) -> np.ndarray:
    """The strict k x box test on points in the box's object frame."""
    half = F32(k) * box[4:7] / F32(2.0)
    return (
        (np.abs(obj[:, 0]) < half[0])
        & (np.abs(obj[:, 1]) < half[1])
        & (np.abs(obj[:, 2]) < half[2])
    )


def crop(
    points: np.ndarray, box: np.ndarray, k: float, frame: np.ndarray | None = None
) -> np.ndarray:
    """The points in k x `box`, in scan order, in the object frame of `frame` (default `box`)."""
    obj = to_object(points, box)
    keep = inside(obj, box, k)
    if frame is None:
        return np.ascontiguousarray(obj[keep])
    return np.ascontiguousarray(to_object(points[keep], frame))


def moved(box: np.ndarray, m) -> np.ndarray:
    """`box` moved by `m = (x, y, z, yaw)` in its own frame."""
    c, s = rot(box[3])
    out = box.copy()
    mx, my, mz, myaw = (F32(v) for v in m)
    out[0] = box[0] + (c * mx - s * my)
    out[1] = box[1] + (s * mx + c * my)
    out[2] = box[2] + mz
    out[3] = wrap(box[3] + myaw)
    return out


# ---------------------------------------------------------------------------------------------
# Frame-1 registration (numpy float32, no autograd)


def nearest_sq(a: np.ndarray, b: np.ndarray):
    """For each point of `a`: the index of its nearest point of `b` (first of equals) and the
    squared distance, `dx*dx + dy*dy + dz*dz` in float32."""
    dx = a[:, None, 0] - b[None, :, 0]
    dy = a[:, None, 1] - b[None, :, 1]
    dz = a[:, None, 2] - b[None, :, 2]
    d2 = dx * dx + dy * dy + dz * dz
    j = np.argmin(d2, axis=1)
    return j, d2[np.arange(len(a)), j]


def register(src: np.ndarray, dst: np.ndarray):
    """The motion `x -> R(theta) x + tau` taking `src` onto `dst` (docs/paper-preset.md, Frame t
    >= 1, step 1): nearest pairs under a shrinking gate, closed-form 4-DoF update."""
    theta = F32(0.0)
    tau = np.zeros(3, dtype=F32)
    for g in REG_GATES:
        g2 = F32(g) * F32(g)
        for _ in range(REG_ITERS):
            c, s = rot(theta)
            mv = np.stack(
                [
                    c * src[:, 0] - s * src[:, 1] + tau[0],
                    s * src[:, 0] + c * src[:, 1] + tau[1],
                    src[:, 2] + tau[2],
                ],
                axis=1,
            )
            j, d2 = nearest_sq(mv, dst)
            sel = d2 < g2
            if int(sel.sum()) < 10:
                break
            a = mv[sel]
            b = dst[j[sel]]
            cs = a.mean(axis=0, dtype=F32)
            cd = b.mean(axis=0, dtype=F32)
            da = a - cs
            db = b - cd
            sxx = np.sum(da[:, 0] * db[:, 0], dtype=F32)
            sxy = np.sum(da[:, 0] * db[:, 1], dtype=F32)
            syx = np.sum(da[:, 1] * db[:, 0], dtype=F32)
            syy = np.sum(da[:, 1] * db[:, 1], dtype=F32)
            d = F32(math.atan2(float(sxy - syx), float(sxx + syy)))
            theta = F32(theta + d)
            cdd, sdd = rot(d)
            ux, uy = tau[0] - cs[0], tau[1] - cs[1]
            tau = np.array(
                [
                    cdd * ux - sdd * uy + cd[0],
                    sdd * ux + cdd * uy + cd[1],
                    tau[2] + (cd[2] - cs[2]),
                ],
                dtype=F32,
            )
    return tau, theta


# ---------------------------------------------------------------------------------------------
# Losses (torch, autograd)


def smooth_l1(x: torch.Tensor) -> torch.Tensor:
    """The mean of smoothL1(x) with beta 0.05 (`F.smooth_l1_loss` against zero)."""
    return F.smooth_l1_loss(x, torch.zeros_like(x), beta=BETA)


@torch.no_grad()
def nn_both(a: torch.Tensor, q: torch.Tensor, block: int = 256):
    """Nearest-neighbour indices both ways between `a` and `q` by brute force: for each a_i its
    nearest q, for each q_j its nearest a. Exact float32 squared distances `dx*dx + dy*dy +
    dz*dz` (no matrix-product shortcut), the first of equals; `a` in blocks of rows so that the
    distance block stays in cache."""
    na, nq = len(a), len(q)
    qx, qy, qz = (q[:, k].contiguous() for k in range(3))
    q_of_a = torch.empty(na, dtype=torch.long)
    best = torch.full((nq,), float("inf"))
    a_of_q = torch.zeros(nq, dtype=torch.long)
    buf = torch.empty(min(block, na), nq)
    tmp = torch.empty(min(block, na), nq)
    for s in range(0, na, block):
        e = min(na, s + block)
        d2, t = buf[: e - s], tmp[: e - s]
        torch.sub(a[s:e, 0:1], qx, out=d2)
        d2.mul_(d2)
        torch.sub(a[s:e, 1:2], qy, out=t)
        t.mul_(t)
        d2.add_(t)
        torch.sub(a[s:e, 2:3], qz, out=t)
        t.mul_(t)
        d2.add_(t)
        q_of_a[s:e] = torch.argmin(d2, dim=1)
        m, j = torch.min(d2, dim=0)
        closer = m < best  # strict: an earlier block keeps a tie
        best = torch.where(closer, m, best)
        a_of_q = torch.where(closer, j + s, a_of_q)
    return q_of_a, a_of_q


def chamfer(a: torch.Tensor, q: torch.Tensor, both: bool) -> torch.Tensor:
    """C(a, q) (both halves) or C'(a, q) (the q -> a half only); pairs held fixed."""
    q_of_a, a_of_q = nn_both(a, q.detach())
    second = smooth_l1(a[a_of_q] - q)
    if not both:
        return second
    return smooth_l1(q[q_of_a] - a) + second


def motion_term(t: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """(|t_xy| cos(r / 2) + t_x)^2; torch's vector norm has gradient 0 at t_xy = 0."""
    v = torch.linalg.vector_norm(t[0:2])
    mc = v * torch.cos(r[0] / 2) + t[0]
    return mc * mc


def fit_code(dec: Decoder, pts_model: torch.Tensor, z: torch.Tensor, anchor: torch.Tensor | None):
    """SGD lr 1e-3, at most 20 iterations, on mean|f(p, z)| + 10 mean|z| (+ 20 mean|z - z_0|);
    stop after the step of iteration i > 0 when |loss_i - loss_(i-1)| < 1e-3 loss_(i-1)."""
    z = z.detach().clone().requires_grad_(True)
    opt = torch.optim.SGD([z], lr=CODE_LR)
    prev = None
    iters = 0
    for i in range(CODE_ITERS):
        opt.zero_grad()
        loss = dec(pts_model, z).abs().mean() + CODE_ZERO_WEIGHT * z.abs().mean()
        if anchor is not None:
            loss = loss + CODE_ANCHOR_WEIGHT * (z - anchor).abs().mean()
        loss.backward()
        opt.step()
        iters = i
        cur = loss.detach()
        if i > 0 and torch.abs(cur - prev) < prev * 1e-3:
            break
        prev = cur
    return z.detach(), iters


# ---------------------------------------------------------------------------------------------
# The tracker


class PaperReference:
    """The loop of docs/paper-preset.md on one tracklet: `init(scan0, box)`, then `step(scan)`."""

    def __init__(self, dec: Decoder):
        self.dec = dec

    def init(self, points: np.ndarray, box: np.ndarray) -> dict:
        self.rng = SplitMix64(SEED)
        self.box0 = box.astype(F32).copy()
        self.box = self.box0.copy()
        self.scale = MODEL_SIDE / F32(max(box[4], box[5], box[6]))
        self.t = 0
        self.motions: list[np.ndarray] = []
        init = crop(points, self.box0, 1.0)
        init = subsample(self.rng, init, INIT_MAX)
        self.init_pts = init
        self.agg = init.copy()
        self.agg_seen = len(self.agg)  # points ever offered to `agg`
        self.prev = subsample(self.rng, crop(points, self.box0, 1.5), INIT_MAX)
        self.reg_src = crop(points, self.box0, 3.0)
        if len(init) < 10:
            self.z = torch.zeros(self.dec.latent)
        else:
            self.z, _ = fit_code(self.dec, self.model_frame(init), self.dec.mean_code, None)
        self.z0 = self.z.clone()
        return self.result(0)

    def model_frame(self, obj: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(obj * self.scale, dtype=F32))

    def result(self, iterations: int) -> dict:
        b = self.box
        return {
            "frame": self.t,
            "pose": {"x": float(b[0]), "y": float(b[1]), "z": float(b[2]), "yaw": float(b[3])},
            "iterations": iterations,
        }

    def step(self, points: np.ndarray) -> dict:
        self.t += 1
        t = self.t
        rng = self.rng
        b = self.box
        # 1. Proposal.
        if t == 1:
            src = self.reg_src
            dst = crop(points, b, 3.0)
            if len(src) > 10 and len(dst) > 10:
                src = subsample(rng, src, REG_POINTS)
                dst = subsample(rng, dst, REG_POINTS)
                tau, theta = register(src, dst)
                q_box = moved(b, (tau[0], tau[1], tau[2], theta))
            else:
                q_box = b.copy()
        elif self.motions:
            ms = np.stack(self.motions)
            mean = ms.sum(axis=0, dtype=F32) / F32(len(ms))
            m = F32(0.5) * mean + F32(0.5) * ms[-1]
            q_box = moved(b, m)
        else:
            q_box = b.copy()
        self.reg_src = None
        # 2. Points: in 1.5 x Q, in B's object frame.
        cur = crop(points, q_box, 1.5, frame=b)
        iterations = 0
        solved = False
        if len(cur) == 0 or len(self.prev) == 0:
            self.box = q_box
        else:
            # 3. Code fit.
            if t - 1 <= CODE_FIT_LAST_FRAME and len(self.agg) > 10:
                a = subsample(rng, self.agg, FIT_POINTS)
                self.z, _ = fit_code(self.dec, self.model_frame(a), self.z, self.z0)
            # 4. Pose solve.
            tt, r, iterations = self.solve(cur)
            # 5. Box: the object moved by the inverse of the points' motion.
            c, s = rot(-r)
            motion = np.array(
                [-(c * tt[0] - s * tt[1]), -(s * tt[0] + c * tt[1]), -tt[2], -r], dtype=F32
            )
            self.motions.append(motion)
            self.box = moved(b, motion)
            solved = True
        # 6. Sets for later frames.
        if solved and (t - 1) % AGG_EVERY == 0:
            new = crop(points, self.box, 1.0)
            room = max(AGG_MAX - len(self.agg), 0)
            self.agg = np.concatenate([self.agg, new[:room]]).astype(F32)
            self.agg_seen += min(room, len(new))
            # Once full, a reservoir: the k-th point offered (0-based) takes slot below(k + 1)
            # when that slot exists.
            for o in new[room:]:
                j = rng.below(self.agg_seen + 1)
                if j < AGG_MAX:
                    self.agg[j] = o
                self.agg_seen += 1
        self.prev = subsample(rng, crop(points, self.box, 1.5), INIT_MAX)
        return self.result(iterations)

    def solve(self, cur_np: np.ndarray):
        rng = self.rng
        terms = len(cur_np) >= 10 and len(self.prev) >= 10
        use_cd = terms and len(self.agg) > 0
        if use_cd:
            init = torch.from_numpy(subsample(rng, self.init_pts, FIT_POINTS))
            agg = torch.from_numpy(subsample(rng, self.agg, FIT_POINTS))
            prev = torch.from_numpy(subsample(rng, self.prev, FIT_POINTS))
        if terms:
            cur_np = subsample(rng, cur_np, FIT_POINTS)
        cur = torch.from_numpy(np.ascontiguousarray(cur_np, dtype=F32))
        z = self.z
        scale = torch.tensor(self.scale)
        t = torch.zeros(3, requires_grad=True)
        r = torch.zeros(1, requires_grad=True)
        opt = torch.optim.SGD([t, r], lr=POSE_LR)
        sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=MILESTONES, gamma=0.5)
        prev_loss = None
        last = 0
        for i in range(POSE_ITERS):
            cr, sr = torch.cos(r[0]), torch.sin(r[0])
            x, y = cur[:, 0], cur[:, 1]
            q = torch.stack(
                [cr * x - sr * y + t[0], sr * x + cr * y + t[1], cur[:, 2] + t[2]], dim=1
            )
            loss = motion_term(t, r)
            if terms:
                loss = smooth_l1(self.dec(q * scale, z)) + loss
            if use_cd:
                cd = chamfer(prev, q, True) + chamfer(init, q, True) + chamfer(agg, q, False)
                loss = loss + CHAMFER_WEIGHT * cd
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            last = i + 1
            cur_loss = loss.detach()
            if i > 0 and (
                torch.abs(cur_loss - prev_loss) < prev_loss * 1e-3 or cur_loss > prev_loss * 1.2
            ):
                g = opt.param_groups[0]
                g["lr"] = 0.1 * g["lr"] if g["lr"] > 0.001 else 0.9 * g["lr"]
                if g["lr"] < 1e-4 or torch.abs(cur_loss) < 1e-4:
                    break
            prev_loss = cur_loss
        tt = t.detach().numpy().astype(F32)
        return tt, F32(r.detach().numpy()[0]), last


# ---------------------------------------------------------------------------------------------
# Logs


def read_track(path: str, track_id: str | None = None):
    """The scans of a log's track as `sdftrack track` picks it (log/src/pipeline.rs
    `track_span_of`): the id is `track_id`, else "target" when the first scan with boxes has
    it, else that scan's first box; it is tracked from its first box to its last, or to the end
    of the log when all the log's boxes are on one scan. Returns (id, first box, [(scan index,
    points, truth box or None, log time in ns)])."""
    try:
        import sdftrack
    except ImportError as e:
        raise ReferenceError(
            "the sdftrack Python bindings are not installed (pip install target/wheels/sdftrack-*.whl)"
        ) from e
    try:
        log = sdftrack.read_log(path)
        scans = list(log)
    except sdftrack.SdftrackError as e:
        msg = str(e)
        raise ReferenceError(msg if path in msg else f"{path}: {msg}") from e
    if not scans:
        raise ReferenceError(f"{path}: no scans")
    boxes = [s.boxes for s in scans]
    if track_id is None:
        first = next((b for b in boxes if b), None)
        if first is None:
            raise ReferenceError(f"{path}: no box in the log to start from")
        track_id = "target" if "target" in first else next(iter(first))
    with_id = [i for i, b in enumerate(boxes) if track_id in b]
    if not with_id:
        raise ReferenceError(f"{path}: no box of track {track_id!r}")
    start, last = with_id[0], with_id[-1]
    labelled = sum(1 for b in boxes if b) > 1
    end = last + 1 if labelled else len(scans)
    first_box = np.array(boxes[start][track_id], dtype=F32)
    out = []
    for i in range(start, end):
        truth = boxes[i].get(track_id)
        pts = np.ascontiguousarray(scans[i].points, dtype=F32)
        out.append(
            (i, pts, None if truth is None else np.array(truth, dtype=F32), scans[i].time_ns)
        )
    return track_id, first_box, out


def track_log(
    dec: Decoder, path: str, frames: int | None, track_id: str | None = None, progress=None
):
    """Tracks the first `frames` frames (all when None) of a log; returns (id, results, seconds
    per frame of the tracking, [(truth box or None, log time)] per frame)."""
    tid, box, scans = read_track(path, track_id)
    if frames is not None:
        scans = scans[:frames]
    ref = PaperReference(dec)
    results = []
    truths = []
    t0 = time.perf_counter()
    for j, (_, pts, truth, time_ns) in enumerate(scans):
        res = ref.init(pts, box) if j == 0 else ref.step(pts)
        results.append(res)
        truths.append((truth, time_ns))
        if progress:
            progress(res, truth)
    secs = (time.perf_counter() - t0) / max(1, len(scans))
    return tid, results, secs, truths


def pose_tuple(res: dict):
    p = res["pose"]
    return (p["x"], p["y"], p["z"], p["yaw"])


def yaw_diff(a: float, b: float) -> float:
    d = math.fmod(a - b, 2.0 * math.pi)
    if d > math.pi:
        d -= 2.0 * math.pi
    elif d <= -math.pi:
        d += 2.0 * math.pi
    return d


# ---------------------------------------------------------------------------------------------
# Compare mode


def cut_log(src: str, dst: str, last_ns: int) -> bool:
    """Copies every message of `src` with a log time up to `last_ns` (and its schemas, channels
    and metadata) into `dst` with the `mcap` package, uncompressed. False when `mcap` is not
    installed. The tracker is causal, so its first frames on the copy are those on the log."""
    try:
        from mcap.reader import make_reader
        from mcap.writer import CompressionType, Writer
    except ImportError:
        return False
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        reader = make_reader(fi)
        w = Writer(fo, compression=CompressionType.NONE)
        w.start()
        schemas, channels = {}, {}
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            if msg.log_time > last_ns:
                continue
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas.get(channel.schema_id, 0),
                    channel.metadata,
                )
            w.add_message(
                channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        w.finish()
    return True


def run_sdftrack(
    binary: str, log: str, model: Path, track_id: str, last_ns: int | None
) -> tuple[dict, str]:
    """Runs `binary track LOG --preset paper --json` into a temporary folder, on a copy of the
    log cut after `last_ns` when given (and `mcap` is installed). Returns frame -> result and
    what was tracked."""
    with tempfile.TemporaryDirectory(prefix="paper-ref-") as tmp:
        what = "the whole log"
        src = log
        if last_ns is not None:
            cut = os.path.join(tmp, "cut.mcap")
            if cut_log(log, cut, last_ns):
                src, what = cut, "a copy of the log up to the last compared scan"
            else:
                what = "the whole log (the `mcap` package is not installed to cut it)"
        jsonl = os.path.join(tmp, "frames.jsonl")
        cmd = [
            binary,
            "track",
            src,
            "--preset",
            "paper",
            "--model",
            str(model),
            "--track-id",
            track_id,
            "--json",
            jsonl,
            "-o",
            os.path.join(tmp, "out.mcap"),
        ]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise ReferenceError(
                f"{log}: `{' '.join(cmd)}` failed (exit {p.returncode}): {p.stderr.strip()}"
            )
        out = {}
        with open(jsonl) as f:
            for n, line in enumerate(f, 1):
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError as e:
                    raise ReferenceError(f"{log}: line {n} of sdftrack's --json output: {e}") from e
                if rec.get("track_id", track_id) == track_id:
                    out[int(rec["frame"])] = rec
        return out, what


def compare(args, dec: Decoder) -> int:
    failed = []
    for log in args.logs:
        try:
            tid, ref, _, truths = track_log(dec, log, args.frames, args.track_id)
            last_ns = None if args.whole_log else truths[-1][1]
            t0 = time.perf_counter()
            rust, what = run_sdftrack(args.sdftrack, log, args.model, tid, last_ns)
            rust_s = time.perf_counter() - t0
        except ReferenceError as e:
            print(f"error: {e}", file=sys.stderr)
            failed.append(str(e))
            continue
        print(
            f"== {log} (track {tid!r}, {len(ref)} frames; sdftrack tracked {what} in {rust_s:.1f} s)"
        )
        print(
            f"{'frame':>5} | {'sdftrack x':>10} {'y':>10} {'z':>8} {'yaw':>9} | "
            f"{'reference x':>11} {'y':>10} {'z':>8} {'yaw':>9} | "
            f"{'dx':>8} {'dy':>8} {'dz':>8} {'dyaw':>8} | {'it':>3} {'it ref':>6}"
        )
        misses = 0
        if len(ref) < args.frames:
            failed.append(
                f"{log}: the track has {len(ref)} frames, fewer than --frames {args.frames}"
            )
        for res in ref:
            k = res["frame"]
            r = rust.get(k)
            if r is None:
                print(f"{k:>5} | sdftrack wrote no frame {k}")
                misses += 1
                continue
            a = pose_tuple(r)
            b = pose_tuple(res)
            d = (a[0] - b[0], a[1] - b[1], a[2] - b[2], yaw_diff(a[3], b[3]))
            bad = any(abs(v) > TOL_M for v in d[:3]) or abs(d[3]) > TOL_RAD
            misses += bad
            print(
                f"{k:>5} | {a[0]:>10.4f} {a[1]:>10.4f} {a[2]:>8.4f} {a[3]:>9.5f} | "
                f"{b[0]:>11.4f} {b[1]:>10.4f} {b[2]:>8.4f} {b[3]:>9.5f} | "
                f"{d[0]:>8.1e} {d[1]:>8.1e} {d[2]:>8.1e} {d[3]:>8.1e} | "
                f"{r.get('iterations', '?'):>3} {res['iterations']:>6}" + ("  MISS" if bad else "")
            )
        if misses:
            failed.append(
                f"{log}: {misses} of {len(ref)} frames differ by more than {TOL_M} m / {TOL_RAD} rad"
            )
    if failed:
        print(
            "FAILED: the reference and sdftrack --preset paper disagree or could not run:",
            file=sys.stderr,
        )
        for f in failed:
            print(f"  {f}", file=sys.stderr)
        return 1
    print(
        f"ok: {len(args.logs)} logs, the first {args.frames} frames within {TOL_M} m and {TOL_RAD} rad"
    )
    return 0


# ---------------------------------------------------------------------------------------------
# Self-test


def self_test(model_path: Path) -> int:
    checks = []

    def check(name, ok, detail=""):
        checks.append(ok)
        print(f"{'ok  ' if ok else 'FAIL'} {name}" + (f": {detail}" if detail else ""))

    g = SplitMix64(0)
    v = g.next_u64()
    check("SplitMix64(0) first output is 0xE220A8397B1DCDAF", v == 0xE220A8397B1DCDAF, f"{v:#018x}")
    g = SplitMix64(SEED)
    bounds = [k for k in (1, 2, 7, 1000, 2**32 - 1) for _ in range(50)]
    ks = [g.below(k) for k in bounds]
    check("below(k) stays in [0, k)", all(0 <= x < k for x, k in zip(ks, bounds)))
    # below(k) by hand for the first output of seed 0: ((0xE220A839 * 7) >> 32) = 6.
    check(
        "below(7) of seed 0 is ((0xE220A839 * 7) >> 32)",
        SplitMix64(0).below(7) == (0xE220A839 * 7) >> 32,
    )
    pts = np.arange(300, dtype=F32).reshape(100, 3)
    g1, g2 = SplitMix64(SEED), SplitMix64(SEED)
    s1 = subsample(g1, pts, 37)
    s2 = subsample(g2, pts, 37)
    check(
        "selection sampling keeps exactly m, in order, the same for the same seed",
        len(s1) == 37 and bool(np.all(np.diff(s1[:, 0]) > 0)) and np.array_equal(s1, s2),
    )
    # The same selection by hand: keep i when below(n - i) < m - kept.
    g5 = SplitMix64(SEED)
    kept, idx = 0, []
    for i in range(100):
        if ((g5.next_u64() >> 32) * (100 - i)) >> 32 < 37 - kept:
            idx.append(i)
            kept += 1
    check("selection sampling is the doc's rule", np.array_equal(s1, pts[idx]))
    g3 = SplitMix64(SEED)
    for _ in range(100):
        g3.next_u64()
    check("subsampling 37 of 100 draws 100 numbers", g1.state == g3.state)
    g4 = SplitMix64(SEED)
    whole = subsample(g4, pts, 100)
    check(
        "a set of at most m points is used whole and draws nothing",
        whole is pts and g4.state == SEED,
    )

    data = bytearray(Path(model_path).read_bytes())
    blob = read_blob(bytes(data), "model")
    check(
        "the model blob reads",
        blob["latent"] > 0 and blob["hidden"] > 0,
        f"latent {blob['latent']}, hidden {blob['hidden']}",
    )
    for name, mutate, words in [
        ("a flipped payload bit", lambda d: d.__setitem__(100, d[100] ^ 0x01), "CRC-32 mismatch"),
        ("a wrong magic", lambda d: d.__setitem__(0, ord("X")), "not a model blob"),
        (
            "a truncated blob",
            lambda d: d.__delitem__(slice(len(d) - 8, len(d))),
            "bytes, the dims need",
        ),
        ("wrong dims", lambda d: d.__setitem__(7, 4), "dims"),
    ]:
        bad = bytearray(data)
        mutate(bad)
        try:
            read_blob(bytes(bad), "model")
            check(f"the blob reader refuses {name}", False, "accepted")
        except ReferenceError as e:
            check(f"the blob reader refuses {name}", words in str(e), str(e))

    dec = Decoder(blob)
    torch.manual_seed(0)
    p = (torch.rand(16, 3) - 0.5).double()
    z = (dec.mean_code + 0.05 * torch.randn(dec.latent)).double()
    dec64 = Decoder({k: (v.double() if torch.is_tensor(v) else v) for k, v in blob.items()})
    p.requires_grad_(True)
    z.requires_grad_(True)
    dec64(p, z).sum().backward()
    eps = 1e-6
    worst = 0.0
    for i in range(4):
        for k in range(3):
            e = torch.zeros_like(p)
            e[i, k] = eps
            with torch.no_grad():
                fd = (dec64(p + e, z)[i] - dec64(p - e, z)[i]) / (2 * eps)
            worst = max(worst, abs(float(fd - p.grad[i, k])))
    for j in range(0, dec.latent, 7):
        e = torch.zeros_like(z)
        e[j] = eps
        with torch.no_grad():
            fd = (dec64(p, z + e).sum() - dec64(p, z - e).sum()) / (2 * eps)
        worst = max(worst, abs(float(fd - z.grad[j])))
    check(
        "decoder df/dp and df/dz agree with central differences (float64)",
        worst < 1e-6,
        f"max error {worst:.2e}",
    )
    p32 = p.detach().float()
    diff = float(
        (dec(p32, dec.mean_code).double() - dec64(p.detach(), dec.mean_code.double())).abs().max()
    )
    check("the float32 decoder agrees with its float64 form", diff < 1e-5, f"max {diff:.2e}")

    x = torch.tensor([-1.0, -0.06, -0.05, -0.049, -0.01, 0.0, 0.02, 0.05, 0.3, 2.0])
    by_formula = torch.where(x.abs() < BETA, 0.5 * x * x / BETA, x.abs() - 0.5 * BETA).mean()
    check(
        "smooth_l1 (beta 0.05) is the doc's formula",
        torch.allclose(smooth_l1(x), by_formula, rtol=0, atol=1e-7),
        f"{float(smooth_l1(x)):.7f} vs {float(by_formula):.7f}",
    )
    xa = torch.zeros(3, requires_grad=True)
    xa.abs().mean().backward()
    check("the gradient of |x| at 0 is 0", bool(torch.all(xa.grad == 0)))
    t0 = torch.zeros(3, requires_grad=True)
    r0 = torch.zeros(1, requires_grad=True)
    motion_term(t0, r0).backward()
    check(
        "the motion term has gradient 0 (not NaN) at t_xy = 0",
        bool(torch.all(t0.grad == 0) and torch.all(r0.grad == 0)),
        f"{t0.grad.tolist()} {r0.grad.tolist()}",
    )
    t1 = torch.tensor([0.3, -0.4, 0.1], dtype=torch.float64, requires_grad=True)
    r1 = torch.tensor([0.2], dtype=torch.float64, requires_grad=True)
    motion_term(t1, r1).backward()
    expect = (0.5 * math.cos(0.1) + 0.3) ** 2
    check("the motion term's value", abs(float(motion_term(t1, r1).detach()) - expect) < 1e-12)

    # Nearest neighbours: the first of equals.
    a = torch.tensor([[0.0, 0.0, 0.0]])
    qq = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    qa, _ = nn_both(a, qq)
    check("nearest neighbour: the first of equals", int(qa[0]) == 0)
    # The blocked search against the whole distance matrix, on a lattice full of ties.
    gen = torch.Generator().manual_seed(3)
    same = True
    for _ in range(6):
        na, nq = (int(v) for v in torch.randint(1, 600, (2,), generator=gen))
        a = torch.round(torch.rand(na, 3, generator=gen) * 8) / 4
        qq = torch.round(torch.rand(nq, 3, generator=gen) * 8) / 4
        d2 = (
            (a[:, None, 0] - qq[None, :, 0]) ** 2
            + (a[:, None, 1] - qq[None, :, 1]) ** 2
            + (a[:, None, 2] - qq[None, :, 2]) ** 2
        )
        first1 = torch.tensor([int((d2[i] == d2[i].min()).nonzero()[0]) for i in range(na)])
        first0 = torch.tensor([int((d2[:, j] == d2[:, j].min()).nonzero()[0]) for j in range(nq)])
        x1, x0 = nn_both(a, qq, block=64)
        same = same and torch.equal(first1, x1) and torch.equal(first0, x0)
    check("blocked nearest neighbours = the whole matrix's first of equals, both ways", same)
    check("yaw differences wrap", abs(yaw_diff(3.1, -3.1) - (6.2 - 2 * math.pi)) < 1e-12)

    # Registration recovers a known 4-DoF motion of a random cloud.
    rs = np.random.default_rng(1)
    src = (rs.random((400, 3), dtype=F32) * F32(4.0) - F32(2.0)).astype(F32)
    th = 0.05
    c, s = math.cos(th), math.sin(th)
    dst = np.stack(
        [
            c * src[:, 0] - s * src[:, 1] + 0.3,
            s * src[:, 0] + c * src[:, 1] - 0.2,
            src[:, 2] + 0.05,
        ],
        1,
    ).astype(F32)
    tau, theta = register(src, dst)
    err = max(abs(float(theta) - th), *(abs(float(u) - v) for u, v in zip(tau, (0.3, -0.2, 0.05))))
    check("the frame-1 registration recovers a known motion", err < 1e-4, f"max error {err:.1e}")

    # The decoder against the Rust one, through the bindings' mesh; and that a decoder off by
    # 1e-4 in its output bias fails that comparison.
    check_mesh(dec, model_path, check, True)
    off = dict(blob)
    off["b5"] = blob["b5"] + 1e-4
    check_mesh(Decoder(off), model_path, check, False)

    print(f"{sum(checks)} of {len(checks)} checks passed")
    return 0 if all(checks) else 1


def check_mesh(dec: Decoder, model_path: Path, check, expect_same: bool) -> None:
    """`sdftrack.mesh_code` samples the Rust decoder on a grid and puts each vertex on a grid
    edge at `t = va / (va - vb)`: the same vertices from this decoder's values on the same grid
    show that both decoders give the same SDF (sign and ratios) at every grid point."""
    try:
        import sdftrack
    except ImportError:
        check(
            "decoder against the Rust one (sdftrack bindings)", False, "sdftrack is not installed"
        )
        return
    size = (4.5, 1.8, 1.5)
    res = 10
    code = dec.mean_code.numpy().astype(F32)
    verts, _faces = sdftrack.mesh_code(code, size, model=str(model_path), resolution=res)
    verts = np.asarray(verts, dtype=np.float64)
    scale = F32(MODEL_SIDE / F32(max(size)))
    half = [F32(F32(0.5) * F32(v) * scale) for v in size]
    lo = [F32(-min(h + F32(0.06), F32(0.5))) for h in half]
    hi = [F32(min(h + F32(0.06), F32(0.5))) for h in half]
    axis = [
        np.array(
            [lo[k] + (hi[k] - lo[k]) * F32(F32(i) / F32(res)) for i in range(res + 1)], dtype=F32
        )
        for k in range(3)
    ]
    gx, gy, gz = np.meshgrid(axis[0], axis[1], axis[2], indexing="ij")
    grid = np.stack([gx, gy, gz], -1).reshape(-1, 3)
    with torch.no_grad():
        vals = dec(torch.from_numpy(grid), dec.mean_code).numpy().reshape(res + 1, res + 1, res + 1)
    # Every edge of the Kuhn split (corner pairs whose offsets are ordered) with a sign change.
    mine = []
    offsets = [(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    pairs = [
        (a, b) for a in offsets for b in offsets if a != b and all(x <= y for x, y in zip(a, b))
    ]
    for i in range(res):
        for j in range(res):
            for k in range(res):
                for a, b in pairs:
                    # only the edges of the six tetrahedra: a monotone path 0 -> 7 contains (a, b)
                    # when b - a is a 0/1 vector, which all ordered pairs are.
                    ia = (i + a[0], j + a[1], k + a[2])
                    ib = (i + b[0], j + b[1], k + b[2])
                    va, vb = vals[ia], vals[ib]
                    if (va < 0) != (vb < 0):
                        t = np.float32(va / (va - vb))
                        pa = np.array([axis[0][ia[0]], axis[1][ia[1]], axis[2][ia[2]]], dtype=F32)
                        pb = np.array([axis[0][ib[0]], axis[1][ib[1]], axis[2][ib[2]]], dtype=F32)
                        mine.append(pa + t * (pb - pa))
    mine = np.unique(np.round(np.array(mine, dtype=np.float64) / float(scale), 9), axis=0)
    if len(verts) == 0 or len(mine) == 0:
        check(
            "decoder against the Rust one (mesh of the mean code)",
            False,
            f"{len(verts)} and {len(mine)} vertices",
        )
        return
    d_rust = np.sqrt(((verts[:, None, :] - mine[None, :, :]) ** 2).sum(-1))
    worst = max(d_rust.min(axis=1).max(), d_rust.min(axis=0).max())
    detail = f"{len(verts)} Rust vertices, {len(mine)} here, farthest {worst:.1e} m"
    if expect_same:
        check(
            "decoder against the Rust one: sdftrack.mesh_code's vertices of the mean code from this decoder's grid values",
            worst < 5e-5,
            detail,
        )
    else:
        check(
            "the mesh comparison catches a decoder whose output is off by 1e-4",
            worst >= 5e-5,
            detail,
        )


# ---------------------------------------------------------------------------------------------


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description="PyTorch reference of the paper preset (docs/paper-preset.md) and its check against sdftrack.",
    )
    ap.add_argument("logs", nargs="*", help="input MCAP logs (one tracklet each)")
    ap.add_argument(
        "--model",
        type=Path,
        default=DEFAULT_MODEL,
        help="f32 model blob (default: core/models/default.sdfm)",
    )
    ap.add_argument(
        "--frames",
        type=int,
        default=None,
        help="frames to track (default: the whole track; 10 with --sdftrack)",
    )
    ap.add_argument(
        "--track-id", default=None, help="the track to follow (default: as sdftrack track)"
    )
    ap.add_argument(
        "--sdftrack", metavar="BIN", help="compare with `BIN track --preset paper` on each log"
    )
    ap.add_argument(
        "--whole-log",
        action="store_true",
        help="with --sdftrack: track the whole log there (default: a copy cut after the compared frames)",
    )
    ap.add_argument(
        "--jsonl", type=Path, help="write the reference's frames as JSON lines (one log only)"
    )
    ap.add_argument(
        "--threads", type=int, default=None, help="torch threads (torch.set_num_threads)"
    )
    ap.add_argument(
        "--time", action="store_true", help="report the reference's seconds per frame with 1 thread"
    )
    ap.add_argument("--self-test", action="store_true", help="run the self-checks and exit")
    args = ap.parse_args(argv)

    if args.time:
        args.threads = 1
    if args.threads is not None:
        if args.threads < 1:
            ap.error("--threads must be at least 1")
        torch.set_num_threads(args.threads)
    if args.frames is not None and args.frames < 1:
        ap.error("--frames must be at least 1")
    try:
        if args.self_test:
            return self_test(args.model)
        if not args.logs:
            ap.error("give at least one log (or --self-test)")
        dec = load_model(args.model)
        if args.sdftrack:
            if args.frames is None:
                args.frames = 10
            return compare(args, dec)
        if args.jsonl and len(args.logs) != 1:
            ap.error("--jsonl takes one log")
        for log in args.logs:
            print(f"== {log}")
            print(
                f"{'frame':>5} {'x':>10} {'y':>10} {'z':>8} {'yaw':>9} {'it':>4} {'to truth (m)':>12}"
            )

            def show(res, truth):
                x, y, z, yaw = pose_tuple(res)
                dist = "" if truth is None else f"{math.dist((x, y, z), truth[:3].tolist()):>12.4f}"
                print(
                    f"{res['frame']:>5} {x:>10.4f} {y:>10.4f} {z:>8.4f} {yaw:>9.5f} {res['iterations']:>4} {dist}",
                    flush=True,
                )

            tid, results, secs, _ = track_log(dec, log, args.frames, args.track_id, show)
            if args.time:
                print(
                    f"reference: {secs:.3f} s per frame over {len(results)} frames, 1 thread ({log})"
                )
            if args.jsonl:
                tmp = args.jsonl.with_name(args.jsonl.name + ".part")
                with open(tmp, "w") as f:
                    for r in results:
                        f.write(json.dumps({"track_id": tid, **r}) + "\n")
                os.replace(tmp, args.jsonl)
    except ReferenceError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
