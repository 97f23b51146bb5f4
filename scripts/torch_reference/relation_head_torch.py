"""The official GroupRec relation head (model/relation_head.py with MS_HGNN_oridinary and
MS_HGNN_hyper, re-typed from the reference specification) and its SMPL decode, for
`grouprec-bench all --torch`.

Module names and nesting follow the official state dict, so
`relation_head_weights.safetensors` loads with `strict=True`. Before anything is timed, every
mode runs the zero-noise forward on the inputs of `relation_head_golden.safetensors` and
compares each `zero.*` output (the module hooks and the decoded predictions) at 1e-4 relative
L2; a mismatch exits with status 1 and the worst key, so no number is printed for a head that
is not the official one.

Modes (REF = the reference fixtures directory, with smpl_synthetic.npz and
J_regressor_halpe.npy next to the goldens):
  check REF                              the golden check only
  infer REF SAMPLES PEOPLE ITERS THREADS relation head (sampled Gumbel noise, as the official
                                         inference) + SMPL decode, no_grad
  train REF SAMPLES PEOPLE ITERS THREADS one head-only training step: forward, decode, GT
                                         meshes, the official losses (pose, betas, 2D
                                         keypoints, vertices, 3D joints, crowd), backward,
                                         AdamW with the SGDR learning rate and weight decay
An optional last argument WEIGHTS names the weights file (default
REF/relation_head_weights.safetensors; a clone rebuilds it elsewhere).
Prints one line: `torch <ms per iteration> <items per second> <torch version> <peak RSS MiB>`
(items: people for infer, samples for train); `check` prints `golden ok <worst rel L2>`.
"""
import json
import math
import os
import resource
import struct
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from smpl_torch import SMPLModel

TOLERANCE = 1e-4
HIDDEN = 256
FEATURES = 2048
TAU = 0.5
GUMBEL_EPS = 1e-10
HALPE2LSP = [16, 14, 12, 11, 13, 15, 10, 8, 6, 5, 7, 9, 18, 17]


def load_safetensors(path):
    """safetensors' own loader when installed, else a reader of the format's header + data."""
    try:
        from safetensors.torch import load_file

        return load_file(path)
    except ImportError:
        pass
    dtypes = {"F32": np.float32, "F64": np.float64, "F16": np.float16, "I64": np.int64,
              "I32": np.int32, "I16": np.int16, "I8": np.int8, "U8": np.uint8, "BOOL": np.bool_}
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8:8 + n])
    out = {}
    for key, info in header.items():
        if key == "__metadata__":
            continue
        start, end = info["data_offsets"]
        arr = np.frombuffer(data[8 + n + start:8 + n + end], dtype=dtypes[info["dtype"]])
        out[key] = torch.from_numpy(arr.reshape(info["shape"]).copy())
    return out


class MLP(nn.Module):
    """Linear layers with ReLU between them, none after the last (dropout -1: none)."""

    def __init__(self, dims):
        super().__init__()
        self.layers = nn.ModuleList([nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:])])

    def forward(self, x):
        for k, layer in enumerate(self.layers):
            x = layer(x)
            if k + 1 < len(self.layers):
                x = torch.relu(x)
        return x


class NmpStart(nn.Module):
    def __init__(self, types):
        super().__init__()
        self.init_MLP = MLP([64, 128, 64])
        self.MLP_distribution = MLP([64, 128, types])
        self.MLP_factor = MLP([64, 128, 1])


class EdgeAggregation(nn.Module):
    def __init__(self, types):
        super().__init__()
        self.agg_mlp = nn.ModuleList([MLP([256, 128, 256]) for _ in range(types)])
        self.mlp = MLP([256, 128, 256])  # unused by the official forward, has parameters


class GraphModule(nn.Module):
    """MS_HGNN_oridinary (6 edge types, N^2 pair edges) / MS_HGNN_hyper (10, top-K rows)."""

    def __init__(self, types, hyper):
        super().__init__()
        self.node2edge_start_mlp = nn.ModuleList([MLP([HIDDEN, 256, 64])])
        self.attention_mlp = nn.ModuleList([MLP([128, 32, 1])])
        self.nmp_mlp_start = NmpStart(types)
        self.edge_aggregation_list = nn.ModuleList([EdgeAggregation(types)])
        self.nmp_mlp_end = MLP([512, 128, 256])
        if hyper:  # unused by the official forward, have parameters
            self.spatial_embedding = nn.Linear(2, 256)
            self.spatial_transform = nn.Linear(256, 256)

    def forward(self, h, H, noise):
        """h (B, N, 256), incidence H (B, E, N), noise: None (g = 0), "sample" or (B, E, T)."""
        b, n, _ = h.shape
        e = H.shape[1]
        x = self.node2edge_start_mlp[0](h)
        s = H @ x
        pair = torch.cat([x.unsqueeze(1).expand(b, e, n, 64), s.unsqueeze(2).expand(b, e, n, 64)], -1)
        a = self.attention_mlp[0](pair).squeeze(-1)  # raw logits, (B, E, N)
        u = (a * H) @ x
        z = self.nmp_mlp_start.init_MLP(u)
        logits = self.nmp_mlp_start.MLP_distribution(z)
        if isinstance(noise, str):
            uni = torch.rand(logits.shape)
            logits = logits - torch.log(GUMBEL_EPS - torch.log(uni + GUMBEL_EPS))
        elif noise is not None:
            logits = logits + noise
        dist = torch.softmax(logits / TAU, dim=-1)
        edge = torch.sigmoid(self.nmp_mlp_start.MLP_factor(z)) * dist
        S = H @ h
        agg = self.edge_aggregation_list[0].agg_mlp
        msg = sum(edge[..., t:t + 1] * mlp(S) for t, mlp in enumerate(agg))
        node_in = torch.cat([H.transpose(1, 2) @ msg, h], dim=-1) / n
        return self.nmp_mlp_end(node_in)


def pair_incidence(mask):
    """(B, N^2, N): edge e = i*N + j holds receiver j (weight v_j) and sender i (v_i v_j)."""
    n = mask.shape[1]
    eye = torch.eye(n)
    tiled = mask.repeat(1, n, 1)  # row e -> M[j, :]
    return eye.repeat(n, 1) * tiled + eye.repeat_interleave(n, 0) * tiled


def hyper_incidence(v, mask, k):
    """(B, N, N): row i = the top-K of node i's affinity row, masked by the pair mask."""
    vn = F.normalize(v, dim=-1)
    affinity = vn @ vn.transpose(1, 2)
    idx = affinity.topk(k, dim=-1).indices
    return torch.zeros_like(affinity).scatter_(2, idx, 1.0) * mask


class PastEncoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.interaction = GraphModule(6, False)
        self.interaction_hyper = GraphModule(10, True)
        self.interaction_hyper2 = GraphModule(10, True)

    def forward(self, v, valid, b, n, noise, hooks):
        v = (v * valid[:, None]).reshape(b, n, HIDDEN)
        vm = valid.reshape(b, n)
        mask = vm[:, :, None] * vm[:, None, :]
        outs = [v]
        for k, (name, module, incidence) in enumerate([
            ("interaction", self.interaction, pair_incidence(mask)),
            ("interaction_hyper", self.interaction_hyper, hyper_incidence(v, mask, 3)),
            ("interaction_hyper2", self.interaction_hyper2, hyper_incidence(v, mask, 5)),
        ]):
            g = noise if isinstance(noise, str) or noise is None else noise[k]
            out = module(v, incidence, g)
            hooks[f"past_encoder.{name}"] = out
            outs.append(out)
        return torch.cat(outs, dim=-1).reshape(b * n, 4 * HIDDEN)


def linear_head(dim_in, dim_out):
    return nn.Sequential(nn.LayerNorm(dim_in), nn.Linear(dim_in, dim_out))


class RelationHead(nn.Module):
    def __init__(self):
        super().__init__()
        self.project = linear_head(FEATURES + 3, HIDDEN)
        self.project1 = linear_head(FEATURES, 1024)
        self.past_encoder = PastEncoder()
        self.head = linear_head(2051, 144)
        self.shape_head = linear_head(2051, 10)
        self.cam_head = linear_head(2051, 3)

    def forward(self, inp, noise, hooks):
        feats, valid = inp["features"], inp["valid"]
        b, n, _ = feats.shape
        f = inp["focal_length"]
        bbox = torch.stack([
            2.8 * (inp["center"][..., 0] - inp["img_w"] / 2) / f,
            2.8 * (inp["center"][..., 1] - inp["img_h"] / 2) / f,
            (200 * inp["scale"] - 0.24 * f) / (0.06 * f),
        ], dim=-1).reshape(b * n, 3)
        q = feats.reshape(b * n, FEATURES)
        v = self.project(torch.cat([q, bbox], dim=-1))
        p = self.project1(q)
        hooks["project"], hooks["project1"] = v, p
        rel = self.past_encoder(v, valid.reshape(-1), b, n, noise, hooks)
        hooks["past_encoder"] = rel
        keep = valid.reshape(-1) > 0
        xc = torch.cat([p[keep], rel[keep], bbox[keep]], dim=-1)
        out = {"pose6d": self.head(xc), "betas": self.shape_head(xc), "cam": self.cam_head(xc)}
        hooks["head"], hooks["shape_head"], hooks["cam_head"] = out["pose6d"], out["betas"], out["cam"]
        return out


def rotation_6d_to_matrix(d):
    """PyTorch3D convention: rows b1, b2, b3."""
    a1, a2 = d[..., :3], d[..., 3:]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    return torch.stack((b1, b2, torch.cross(b1, b2, dim=-1)), dim=-2)


def _sqrt_positive_part(x):
    ret = torch.zeros_like(x)
    positive = x > 0
    ret[positive] = torch.sqrt(x[positive])
    return ret


def matrix_to_axis_angle(m):
    """PyTorch3D: matrix -> quaternion (candidate method) -> axis-angle."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = torch.unbind(m.reshape(m.shape[:-2] + (9,)), -1)
    q_abs = _sqrt_positive_part(torch.stack([
        1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22,
        1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], dim=-1))
    cands = torch.stack([
        torch.stack([q_abs[..., 0] ** 2, m21 - m12, m02 - m20, m10 - m01], dim=-1),
        torch.stack([m21 - m12, q_abs[..., 1] ** 2, m10 + m01, m02 + m20], dim=-1),
        torch.stack([m02 - m20, m10 + m01, q_abs[..., 2] ** 2, m12 + m21], dim=-1),
        torch.stack([m10 - m01, m20 + m02, m21 + m12, q_abs[..., 3] ** 2], dim=-1),
    ], dim=-2)
    cands = cands / (2.0 * q_abs[..., None].max(torch.tensor(0.1)))
    pick = F.one_hot(q_abs.argmax(dim=-1), num_classes=4) > 0.5
    quat = cands[pick, :].reshape(m.shape[:-2] + (4,))
    norms = torch.norm(quat[..., 1:], p=2, dim=-1, keepdim=True)
    half = torch.atan2(norms, quat[..., :1])
    angles = 2 * half
    small = angles.abs() < 1e-6
    s = torch.where(small, 0.5 - angles * angles / 48, torch.sin(half) / torch.where(small, 1.0, angles))
    return quat[..., 1:] / s


def decode(out, inp, smpl):
    """Rotations, SMPL (zero translation, Halpe joints), full-image camera, 2D keypoints."""
    valid = inp["valid"].reshape(-1) > 0
    sel = lambda k: inp[k].reshape((-1,) + inp[k].shape[2:])[valid]
    center, scale, focal = sel("center"), sel("scale"), sel("focal_length")
    img_h, img_w = sel("img_h"), sel("img_w")
    rotmat = rotation_6d_to_matrix(out["pose6d"].reshape(-1, 24, 6))
    pose = matrix_to_axis_angle(rotmat).reshape(-1, 72)
    nv = pose.shape[0]
    verts, joints = smpl(out["betas"], pose, torch.zeros(nv, 3))
    cam = out["cam"]
    bs = 200 * scale * cam[:, 0] + 1e-9
    cam_t = torch.stack([2 * (center[:, 0] - img_w / 2) / bs + cam[:, 1],
                         2 * (center[:, 1] - img_h / 2) / bs + cam[:, 2],
                         2 * focal / bs], dim=-1)
    pts = joints + cam_t[:, None]
    xy = pts[..., :2] / pts[..., 2:3] * focal[:, None, None]
    xy = xy + torch.stack([img_w, img_h], dim=-1)[:, None] / 2
    return {"pred_rotmat": rotmat, "pred_pose": pose, "pred_shape": out["betas"],
            "pred_cam_t": cam_t, "pred_verts": verts, "pred_joints": joints,
            "pred_keypoints_2d": (xy - center[:, None]) / 256, "focal_length": focal}


def golden_check(ref, model, smpl):
    g = load_safetensors(os.path.join(ref, "relation_head_golden.safetensors"))
    inp = {k[len("input."):]: v for k, v in g.items() if k.startswith("input.")}
    worst = (0.0, "")
    for mode, noise in [("zero", None), ("noisy", [g["gumbel.0"], g["gumbel.1"], g["gumbel.2"]])]:
        hooks = {}
        with torch.no_grad():
            preds = decode(model(inp, noise, hooks), inp, smpl)
        ours = {**{f"hook.{k}": v for k, v in hooks.items()}, **preds}
        for key, want in g.items():
            if not key.startswith(mode + "."):
                continue
            name = key[len(mode) + 1:]
            if name not in ours:
                sys.exit(f"golden check: no output for {key}")
            got = ours[name]
            if got.shape != want.shape:
                sys.exit(f"golden check: {key} shape {tuple(got.shape)} != {tuple(want.shape)}")
            rel = float((got - want).norm() / want.norm().clamp_min(1e-30))
            if not rel <= TOLERANCE:
                sys.exit(f"golden check FAILED: {key} relative L2 {rel:.3e} > {TOLERANCE:g}")
            worst = max(worst, (rel, key))
    return worst


def random_input(samples, people):
    ones = torch.ones(samples, people)
    return {
        "features": torch.rand(samples, people, FEATURES) * 2.0,
        "valid": ones,
        "center": 300.0 + torch.rand(samples, people, 2) * 600.0,
        "scale": 0.5 + torch.rand(samples, people) * 1.5,
        "img_h": ones * 1080.0,
        "img_w": ones * 1920.0,
        "focal_length": ones * 2202.9,
    }


def batch_rodrigues(theta):
    """SPIN's utils.geometry.batch_rodrigues (the GT rotations of SMPL_Loss)."""
    angle = torch.norm(theta + 1e-8, p=2, dim=1).unsqueeze(-1)
    half = angle * 0.5
    quat = torch.cat([torch.cos(half), torch.sin(half) * theta / angle], dim=1)
    quat = quat / quat.norm(p=2, dim=1, keepdim=True)
    w, x, y, z = quat.unbind(1)
    w2, x2, y2, z2 = w * w, x * x, y * y, z * z
    wx, wy, wz, xy, xz, yz = w * x, w * y, w * z, x * y, x * z, y * z
    return torch.stack([w2 + x2 - y2 - z2, 2 * xy - 2 * wz, 2 * wy + 2 * xz,
                        2 * wz + 2 * xy, w2 - x2 + y2 - z2, 2 * yz - 2 * wx,
                        2 * xz - 2 * wy, 2 * wx + 2 * yz, w2 - x2 - y2 + z2], dim=1).view(-1, 3, 3)


def losses(pred, gt, samples, people):
    """The released trainer's terms (loss_func.py) with their effective weights (x60)."""
    n = pred["pred_rotmat"].shape[0]
    gt_rot = batch_rodrigues(gt["pose"].reshape(-1, 3)).reshape(n, 24, 3, 3)
    pose = F.mse_loss(pred["pred_rotmat"], gt_rot)
    betas = F.mse_loss(pred["pred_shape"], gt["betas"])
    kp = gt["keypoints_2d"][:, HALPE2LSP]
    keyp = (kp[..., 2:] * (pred["pred_keypoints_2d"][:, HALPE2LSP] - kp[..., :2]) ** 2).mean()
    keyp = torch.where(keyp > 300, torch.zeros_like(keyp), keyp)
    vert = (pred["pred_verts"] - gt["verts"]).abs().mean()
    pj = pred["pred_joints"][:, HALPE2LSP]
    gj = gt["joints"][:, HALPE2LSP]
    pj = pj - (pj[:, 2:3] + pj[:, 3:4]) / 2
    gjc = gj[..., :3] - (gj[:, 2:3, :3] + gj[:, 3:4, :3]) / 2
    joint = (gj[..., 3:] * (pj - gjc) ** 2).mean()
    # Plane_Loss: per image, std of the hip-midpoint heights along the mean body axis.
    joints = pred["pred_joints"].reshape(samples, people, 26, 3)
    up = joints[:, :, 17] - (joints[:, :, 15] + joints[:, :, 16]) / 2
    axis = (up / up.norm(dim=-1, keepdim=True)).mean(dim=1, keepdim=True)
    height = (((joints[:, :, 11] + joints[:, :, 12]) / 2) * axis).sum(-1)
    plane = height.std(dim=1, unbiased=True).sum() / samples
    return 60 * pose + 0.06 * betas + 600 * keyp + 300 * vert + 300 * joint + 60 * plane


def main():
    mode, ref = sys.argv[1], sys.argv[2]
    threads = int(sys.argv[6]) if len(sys.argv) > 6 else 2
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = RelationHead()
    path = sys.argv[7] if len(sys.argv) > 7 else os.path.join(ref, "relation_head_weights.safetensors")
    weights = load_safetensors(path)
    model.load_state_dict(weights, strict=True)
    smpl = SMPLModel(os.path.join(ref, "smpl_synthetic.npz"), os.path.join(ref, "J_regressor_halpe.npy"))
    worst, key = golden_check(ref, model, smpl)
    if mode == "check":
        print(f"golden ok {worst:.2e} {key}")
        return
    samples, people, iters = (int(a) for a in sys.argv[3:6])
    inp = random_input(samples, people)
    if mode == "infer":
        model.eval()

        def step():
            with torch.no_grad():
                p = decode(model(inp, "sample", {}), inp, smpl)
                (p["pred_verts"].sum() + p["pred_keypoints_2d"].sum()).item()

        items = samples * people
    elif mode == "train":
        model.train()
        n = samples * people
        with torch.no_grad():
            gt_pose, gt_betas = torch.randn(n, 72) * 0.3, torch.randn(n, 10)
            gt_verts, gt_joints = smpl(gt_betas, gt_pose, torch.zeros(n, 3))
        kp = torch.cat([torch.randn(n, 26, 2) * 0.3, torch.ones(n, 26, 1)], dim=-1)
        gt = {"pose": gt_pose, "betas": gt_betas, "keypoints_2d": kp,
              "joints": torch.cat([gt_joints, torch.ones(n, 26, 1)], dim=-1)}
        params = [p for p in model.parameters() if p.requires_grad]
        opt = torch.optim.AdamW(params, lr=1e-4, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.01)
        t = [0]

        def step():
            # SGDR (CyclicLRWithRestarts, period 10 epochs): lr and weight decay per batch.
            eta = 0.5 * (1 + math.cos(math.pi * (t[0] % 100) / 1000))
            for group in opt.param_groups:
                group["lr"] = 1e-7 + (1e-4 - 1e-7) * eta
                group["weight_decay"] = 0.01 * eta * math.sqrt(samples / (samples * 100 * 10))
            with torch.no_grad():  # GT meshes, as the trainer builds them every step
                gt["verts"] = smpl(gt["betas"], gt["pose"], torch.zeros(n, 3))[0]
            pred = decode(model(inp, "sample", {}), inp, smpl)
            loss = losses(pred, gt, samples, people)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in params if p.grad is not None]))
            if not math.isfinite(loss.item()) or not math.isfinite(norm.item()):
                sys.exit(f"non-finite loss {loss.item()} or gradient norm {norm.item()}")
            opt.step()
            t[0] += 1

        items = samples
    else:
        sys.exit(f"unknown mode {mode}")
    step()
    start = time.perf_counter()
    for _ in range(iters):
        step()
    secs = (time.perf_counter() - start) / max(iters, 1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {secs * 1e3:.2f} {items / secs:.2f} {torch.__version__} {rss:.1f}")


if __name__ == "__main__":
    main()
