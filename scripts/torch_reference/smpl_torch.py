"""Times the official GroupRec SMPL layer (utils/smpl_torch_batch.py, re-typed here with the
same tensor operations) so `grouprec-bench all --torch` can print PyTorch and burn in one run.

Usage: python3 smpl_torch.py NPZ HALPE_NPY BATCH ITERS THREADS
Prints one line: `torch <ms per batch> <meshes per second> <torch version> <peak RSS MiB>`.
"""
import resource
import sys
import time

import numpy as np
import torch


class SMPLModel(torch.nn.Module):
    def __init__(self, npz, halpe):
        super().__init__()
        m = np.load(npz)
        f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))
        self.J_regressor = f32(m["J_regressor"])
        self.weights = f32(m["weights"])
        self.posedirs = f32(m["posedirs"])
        self.v_template = f32(m["v_template"])
        self.shapedirs = f32(m["shapedirs"])
        kt = m["kintree_table"]
        id_to_col = {kt[1, i]: i for i in range(kt.shape[1])}
        self.parent = {i: id_to_col[kt[0, i]] for i in range(1, kt.shape[1])}
        self.joint_regressor_halpe = f32(np.load(halpe))

    @staticmethod
    def rodrigues(r):
        eps = r.clone().normal_(std=1e-8)
        theta = torch.norm(r + eps, dim=(1, 2), keepdim=True)
        n = theta.shape[0]
        r_hat = r / theta
        cos = torch.cos(theta)
        z = torch.zeros(n, dtype=r.dtype)
        m = torch.stack((z, -r_hat[:, 0, 2], r_hat[:, 0, 1], r_hat[:, 0, 2], z, -r_hat[:, 0, 0],
                         -r_hat[:, 0, 1], r_hat[:, 0, 0], z), dim=1).reshape(-1, 3, 3)
        i_cube = torch.eye(3, dtype=r.dtype).unsqueeze(0) + torch.zeros((n, 3, 3), dtype=r.dtype)
        dot = torch.matmul(r_hat.permute(0, 2, 1), r_hat)
        return cos * i_cube + (1 - cos) * dot + torch.sin(theta) * m

    @staticmethod
    def with_zeros(x):
        ones = torch.tensor([[[0.0, 0.0, 0.0, 1.0]]], dtype=x.dtype).expand(x.shape[0], -1, -1)
        return torch.cat((x, ones), dim=1)

    @staticmethod
    def pack(x):
        zeros43 = torch.zeros((x.shape[0], x.shape[1], 4, 3), dtype=x.dtype)
        return torch.cat((zeros43, x), dim=3)

    def forward(self, betas, thetas, trans):
        b = betas.shape[0]
        v_shaped = torch.tensordot(betas, self.shapedirs, dims=([1], [2])) + self.v_template
        J = torch.matmul(self.J_regressor, v_shaped)
        R_big = self.rodrigues(thetas.view(-1, 1, 3)).reshape(b, -1, 3, 3)
        R = R_big[:, 1:]
        I = torch.eye(3).unsqueeze(0) + torch.zeros((b, R.shape[1], 3, 3))
        lrotmin = (R - I).reshape(b, -1)
        v_posed = v_shaped + torch.tensordot(lrotmin, self.posedirs, dims=([1], [2]))
        results = [self.with_zeros(torch.cat((R_big[:, 0], J[:, 0, :].reshape(-1, 3, 1)), dim=2))]
        for i in range(1, 24):
            p = self.parent[i]
            local = torch.cat((R_big[:, i], (J[:, i, :] - J[:, p, :]).reshape(-1, 3, 1)), dim=2)
            results.append(torch.matmul(results[p], self.with_zeros(local)))
        stacked = torch.stack(results, dim=1)
        jh = torch.cat((J, torch.zeros((b, 24, 1))), dim=2).reshape(b, 24, 4, 1)
        results = stacked - self.pack(torch.matmul(stacked, jh))
        T = torch.tensordot(results, self.weights, dims=([1], [1])).permute(0, 3, 1, 2)
        rest_h = torch.cat((v_posed, torch.ones((b, v_posed.shape[1], 1))), dim=2)
        v = torch.matmul(T, rest_h.reshape(b, -1, 4, 1)).reshape(b, -1, 4)[:, :, :3]
        result = v + trans.reshape(b, 1, 3)
        joints = torch.tensordot(result, self.joint_regressor_halpe, dims=([1], [1])).transpose(1, 2)
        return result, joints


def main():
    npz, halpe, batch, iters, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = SMPLModel(npz, halpe)
    betas = torch.randn(batch, 10)
    thetas = torch.randn(batch, 72) * 0.3
    trans = torch.zeros(batch, 3)
    with torch.no_grad():
        for _ in range(3):
            model(betas, thetas, trans)
        start = time.perf_counter()
        for _ in range(iters):
            model(betas, thetas, trans)
        secs = (time.perf_counter() - start) / iters
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {secs * 1e3:.3f} {batch / secs:.1f} {torch.__version__} {rss:.1f}")


if __name__ == "__main__":
    main()
