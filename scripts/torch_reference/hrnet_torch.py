"""HRNet-W48-C, the classification HRNet of the official `relation` model
(model/backbones/hrnet/cls_hrnet.py, config cls_hrnet_w48), re-typed for
`grouprec-bench all --torch`: stem, layer1, transitions and stages 2-4 (HR-modules of
BasicBlocks, SUM fusion), incre_modules / downsamp_modules / final_layer, global average pool,
no classifier -> 2048-d features. Random weights, fp32, eval mode, no conv-BN fusion.

The parameter count is asserted against the analytic count of the official network
(75,420,864 without the classifier), so a structural slip fails loudly.

Usage: python3 hrnet_torch.py BATCH ITERS THREADS
Prints one line: `torch <ms per batch> <crops per second> <torch version> <peak RSS MiB>`.
"""
import resource
import sys
import time

import torch
from torch import nn

HRNET_W48_PARAMS = 75_420_864
BN_MOMENTUM = 0.1


def conv3x3(cin, cout, stride=1, bias=False):
    return nn.Conv2d(cin, cout, 3, stride, 1, bias=bias)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = conv3x3(inplanes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.conv2 = conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x):
        residual = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + residual)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x):
        residual = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + residual)


def make_layer(block, inplanes, planes, blocks, stride=1):
    downsample = None
    if stride != 1 or inplanes != planes * block.expansion:
        downsample = nn.Sequential(
            nn.Conv2d(inplanes, planes * block.expansion, 1, stride, bias=False),
            nn.BatchNorm2d(planes * block.expansion, momentum=BN_MOMENTUM),
        )
    layers = [block(inplanes, planes, stride, downsample)]
    inplanes = planes * block.expansion
    layers += [block(inplanes, planes) for _ in range(1, blocks)]
    return nn.Sequential(*layers)


class HighResolutionModule(nn.Module):
    """Branches of BasicBlocks, SUM fusion, multi-scale output."""

    def __init__(self, channels, num_blocks):
        super().__init__()
        nb = len(channels)
        self.branches = nn.ModuleList(
            [make_layer(BasicBlock, c, c, num_blocks) for c in channels])
        self.fuse_layers = None
        if nb > 1:
            fuse = []
            for i in range(nb):
                row = []
                for j in range(nb):
                    if j > i:
                        row.append(nn.Sequential(
                            nn.Conv2d(channels[j], channels[i], 1, 1, 0, bias=False),
                            nn.BatchNorm2d(channels[i], momentum=BN_MOMENTUM),
                            nn.Upsample(scale_factor=2 ** (j - i), mode="nearest")))
                    elif j == i:
                        row.append(None)
                    else:
                        chain = []
                        for k in range(i - j):
                            last = k == i - j - 1
                            cout = channels[i] if last else channels[j]
                            seq = [conv3x3(channels[j], cout, 2),
                                   nn.BatchNorm2d(cout, momentum=BN_MOMENTUM)]
                            if not last:
                                seq.append(nn.ReLU(False))
                            chain.append(nn.Sequential(*seq))
                        row.append(nn.Sequential(*chain))
                fuse.append(nn.ModuleList(row))
            self.fuse_layers = nn.ModuleList(fuse)
        self.relu = nn.ReLU(False)

    def forward(self, x):
        x = [branch(xi) for branch, xi in zip(self.branches, x)]
        if self.fuse_layers is None:
            return x
        out = []
        for i, row in enumerate(self.fuse_layers):
            y = x[0] if i == 0 else row[0](x[0])
            for j in range(1, len(x)):
                y = y + (x[j] if i == j else row[j](x[j]))
            out.append(self.relu(y))
        return out


def make_transition(pre, cur):
    layers = []
    for i, c in enumerate(cur):
        if i < len(pre):
            if c != pre[i]:
                layers.append(nn.Sequential(
                    conv3x3(pre[i], c), nn.BatchNorm2d(c, momentum=BN_MOMENTUM), nn.ReLU(True)))
            else:
                layers.append(None)
        else:
            chain = []
            for j in range(i + 1 - len(pre)):
                cin = pre[-1]
                cout = c if j == i - len(pre) else cin
                chain.append(nn.Sequential(
                    conv3x3(cin, cout, 2), nn.BatchNorm2d(cout, momentum=BN_MOMENTUM),
                    nn.ReLU(True)))
            layers.append(nn.Sequential(*chain))
    return nn.ModuleList(layers)


class HighResolutionNetCls(nn.Module):
    def __init__(self, c=(48, 96, 192, 384), modules=(1, 4, 3), blocks=4,
                 head=(32, 64, 128, 256), out=2048):
        super().__init__()
        self.conv1 = conv3x3(3, 64, 2)
        self.bn1 = nn.BatchNorm2d(64, momentum=BN_MOMENTUM)
        self.conv2 = conv3x3(64, 64, 2)
        self.bn2 = nn.BatchNorm2d(64, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU(inplace=True)
        self.layer1 = make_layer(Bottleneck, 64, 64, 4)
        self.transition1 = make_transition([256], list(c[:2]))
        self.stage2 = nn.Sequential(*[HighResolutionModule(c[:2], blocks) for _ in range(modules[0])])
        self.transition2 = make_transition(list(c[:2]), list(c[:3]))
        self.stage3 = nn.Sequential(*[HighResolutionModule(c[:3], blocks) for _ in range(modules[1])])
        self.transition3 = make_transition(list(c[:3]), list(c[:4]))
        self.stage4 = nn.Sequential(*[HighResolutionModule(c[:4], blocks) for _ in range(modules[2])])
        self.incre_modules = nn.ModuleList(
            [make_layer(Bottleneck, c[i], head[i], 1) for i in range(4)])
        down = []
        for i in range(3):
            cin, cout = head[i] * 4, head[i + 1] * 4
            down.append(nn.Sequential(
                nn.Conv2d(cin, cout, 3, 2, 1, bias=True),
                nn.BatchNorm2d(cout, momentum=BN_MOMENTUM), nn.ReLU(True)))
        self.downsamp_modules = nn.ModuleList(down)
        self.final_layer = nn.Sequential(
            nn.Conv2d(head[3] * 4, out, 1, 1, 0, bias=True),
            nn.BatchNorm2d(out, momentum=BN_MOMENTUM), nn.ReLU(True))

    @staticmethod
    def _stage(transition, stage, ys):
        xs = [t(ys[-1]) if t is not None else ys[i] for i, t in enumerate(transition)]
        return stage(xs)

    def forward(self, x):
        x = self.relu(self.bn1(self.conv1(x)))
        x = self.relu(self.bn2(self.conv2(x)))
        x = self.layer1(x)
        ys = [x]
        ys = self._stage(self.transition1, self.stage2, ys)
        ys = self._stage(self.transition2, self.stage3, ys)
        ys = self._stage(self.transition3, self.stage4, ys)
        y = self.incre_modules[0](ys[0])
        for k in range(1, 4):
            y = self.incre_modules[k](ys[k]) + self.downsamp_modules[k - 1](y)
        y = self.final_layer(y)
        return y.mean(dim=(2, 3))


def main():
    batch, iters, threads = (int(a) for a in sys.argv[1:4])
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = HighResolutionNetCls().eval()
    params = sum(p.numel() for p in model.parameters())
    if params != HRNET_W48_PARAMS:
        sys.exit(f"HRNet-W48-C has {params} parameters, expected {HRNET_W48_PARAMS}")
    x = torch.randn(batch, 3, 256, 192)
    with torch.inference_mode():
        out = model(x)
        if tuple(out.shape) != (batch, 2048):
            sys.exit(f"HRNet-W48-C output {tuple(out.shape)}, expected ({batch}, 2048)")
        model(x).sum().item()
        start = time.perf_counter()
        for _ in range(iters):
            model(x).sum().item()
        secs = (time.perf_counter() - start) / max(iters, 1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {secs * 1e3:.2f} {batch / secs:.2f} {torch.__version__} {rss:.1f}")


if __name__ == "__main__":
    main()
