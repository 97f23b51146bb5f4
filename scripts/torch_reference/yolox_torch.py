"""YOLOX (Megvii-BaseDetection/YOLOX, Apache-2.0) re-typed for `grouprec-bench all --torch`:
the same architecture as the Rust detector (CSPDarknet + PAFPN + decoupled head, SiLU, BN eps
1e-3), random weights, fp32, eval mode, no conv-BN fusion, decode as `decode_in_inference`.

usage: yolox_torch.py DEPTH WIDTH CLASSES H W ITERS THREADS
prints: torch <ms per image> <images/s> <torch version> <peak RSS MiB>
"""
import resource
import sys
import time

import torch
import torch.nn as nn


class BaseConv(nn.Module):
    def __init__(self, cin, cout, k, s):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, s, (k - 1) // 2, bias=False)
        self.bn = nn.BatchNorm2d(cout, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    def __init__(self, cin, cout, shortcut=True, expansion=0.5):
        super().__init__()
        hidden = int(cout * expansion)
        self.conv1 = BaseConv(cin, hidden, 1, 1)
        self.conv2 = BaseConv(hidden, cout, 3, 1)
        self.use_add = shortcut and cin == cout

    def forward(self, x):
        y = self.conv2(self.conv1(x))
        return y + x if self.use_add else y


class SPPBottleneck(nn.Module):
    def __init__(self, cin, cout, ks=(5, 9, 13)):
        super().__init__()
        hidden = cin // 2
        self.conv1 = BaseConv(cin, hidden, 1, 1)
        self.m = nn.ModuleList([nn.MaxPool2d(k, 1, k // 2) for k in ks])
        self.conv2 = BaseConv(hidden * (len(ks) + 1), cout, 1, 1)

    def forward(self, x):
        x = self.conv1(x)
        return self.conv2(torch.cat([x] + [m(x) for m in self.m], dim=1))


class CSPLayer(nn.Module):
    def __init__(self, cin, cout, n=1, shortcut=True, expansion=0.5):
        super().__init__()
        hidden = int(cout * expansion)
        self.conv1 = BaseConv(cin, hidden, 1, 1)
        self.conv2 = BaseConv(cin, hidden, 1, 1)
        self.conv3 = BaseConv(2 * hidden, cout, 1, 1)
        self.m = nn.Sequential(*[Bottleneck(hidden, hidden, shortcut, 1.0) for _ in range(n)])

    def forward(self, x):
        return self.conv3(torch.cat((self.m(self.conv1(x)), self.conv2(x)), dim=1))


class Focus(nn.Module):
    def __init__(self, cin, cout, k=3):
        super().__init__()
        self.conv = BaseConv(cin * 4, cout, k, 1)

    def forward(self, x):
        tl, tr = x[..., ::2, ::2], x[..., ::2, 1::2]
        bl, br = x[..., 1::2, ::2], x[..., 1::2, 1::2]
        return self.conv(torch.cat((tl, bl, tr, br), dim=1))


class CSPDarknet(nn.Module):
    def __init__(self, dep, wid):
        super().__init__()
        c = int(wid * 64)
        d = max(round(dep * 3), 1)
        self.stem = Focus(3, c)
        self.dark2 = nn.Sequential(BaseConv(c, c * 2, 3, 2), CSPLayer(c * 2, c * 2, d))
        self.dark3 = nn.Sequential(BaseConv(c * 2, c * 4, 3, 2), CSPLayer(c * 4, c * 4, d * 3))
        self.dark4 = nn.Sequential(BaseConv(c * 4, c * 8, 3, 2), CSPLayer(c * 8, c * 8, d * 3))
        self.dark5 = nn.Sequential(
            BaseConv(c * 8, c * 16, 3, 2), SPPBottleneck(c * 16, c * 16),
            CSPLayer(c * 16, c * 16, d, shortcut=False))

    def forward(self, x):
        x = self.dark2(self.stem(x))
        d3 = self.dark3(x)
        d4 = self.dark4(d3)
        return d3, d4, self.dark5(d4)


class PAFPN(nn.Module):
    def __init__(self, dep, wid, ch=(256, 512, 1024)):
        super().__init__()
        self.backbone = CSPDarknet(dep, wid)
        c = [int(v * wid) for v in ch]
        n = round(3 * dep)
        self.upsample = nn.Upsample(scale_factor=2, mode="nearest")
        self.lateral_conv0 = BaseConv(c[2], c[1], 1, 1)
        self.C3_p4 = CSPLayer(2 * c[1], c[1], n, False)
        self.reduce_conv1 = BaseConv(c[1], c[0], 1, 1)
        self.C3_p3 = CSPLayer(2 * c[0], c[0], n, False)
        self.bu_conv2 = BaseConv(c[0], c[0], 3, 2)
        self.C3_n3 = CSPLayer(2 * c[0], c[1], n, False)
        self.bu_conv1 = BaseConv(c[1], c[1], 3, 2)
        self.C3_n4 = CSPLayer(2 * c[1], c[2], n, False)

    def forward(self, x):
        x2, x1, x0 = self.backbone(x)
        fpn0 = self.lateral_conv0(x0)
        f = self.C3_p4(torch.cat([self.upsample(fpn0), x1], 1))
        fpn1 = self.reduce_conv1(f)
        p3 = self.C3_p3(torch.cat([self.upsample(fpn1), x2], 1))
        p4 = self.C3_n3(torch.cat([self.bu_conv2(p3), fpn1], 1))
        p5 = self.C3_n4(torch.cat([self.bu_conv1(p4), fpn0], 1))
        return p3, p4, p5


class Head(nn.Module):
    def __init__(self, classes, wid, ch=(256, 512, 1024), strides=(8, 16, 32)):
        super().__init__()
        h = int(256 * wid)
        self.strides = strides
        self.stems = nn.ModuleList([BaseConv(int(c * wid), h, 1, 1) for c in ch])
        tower = lambda: nn.Sequential(BaseConv(h, h, 3, 1), BaseConv(h, h, 3, 1))
        self.cls_convs = nn.ModuleList([tower() for _ in ch])
        self.reg_convs = nn.ModuleList([tower() for _ in ch])
        self.cls_preds = nn.ModuleList([nn.Conv2d(h, classes, 1) for _ in ch])
        self.reg_preds = nn.ModuleList([nn.Conv2d(h, 4, 1) for _ in ch])
        self.obj_preds = nn.ModuleList([nn.Conv2d(h, 1, 1) for _ in ch])

    def forward(self, feats):
        outs, shapes = [], []
        for k, x in enumerate(feats):
            x = self.stems[k](x)
            c = self.cls_convs[k](x)
            r = self.reg_convs[k](x)
            o = torch.cat([self.reg_preds[k](r), self.obj_preds[k](r).sigmoid(),
                           self.cls_preds[k](c).sigmoid()], 1)
            shapes.append(o.shape[-2:])
            outs.append(o.flatten(start_dim=2))
        out = torch.cat(outs, dim=2).permute(0, 2, 1)
        grids, strides = [], []
        for (hs, ws), s in zip(shapes, self.strides):
            yv, xv = torch.meshgrid(torch.arange(hs), torch.arange(ws), indexing="ij")
            g = torch.stack((xv, yv), 2).view(1, -1, 2)
            grids.append(g)
            strides.append(torch.full((*g.shape[:2], 1), s))
        grids = torch.cat(grids, 1).type(out.dtype)
        strides = torch.cat(strides, 1).type(out.dtype)
        return torch.cat([(out[..., :2] + grids) * strides,
                          torch.exp(out[..., 2:4]) * strides, out[..., 4:]], -1)


def main():
    dep, wid = float(sys.argv[1]), float(sys.argv[2])
    classes, h, w, iters, threads = (int(v) for v in sys.argv[3:8])
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    backbone, head = PAFPN(dep, wid).eval(), Head(classes, wid).eval()
    x = torch.randn(1, 3, h, w)
    with torch.no_grad():
        head(backbone(x))
        start = time.perf_counter()
        for _ in range(iters):
            head(backbone(x))
        sec = (time.perf_counter() - start) / max(iters, 1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {sec * 1e3:.1f} {1.0 / sec:.3f} {torch.__version__} {rss:.1f}")


if __name__ == "__main__":
    main()
