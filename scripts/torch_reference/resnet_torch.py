"""Times a PyTorch ResNet-50 trunk (no fc, 224x224 crops) so `grouprec-bench all --torch` can
print PyTorch and burn in one run: torchvision's `resnet50()` when torchvision is installed,
else the same architecture re-typed below (torchvision's Bottleneck layout, stride on the 3x3).

Usage: python3 resnet_torch.py BATCH ITERS THREADS
Prints one line: `torch <ms per batch> <crops per second> <torch version> <source> <peak RSS MiB>`.
"""
import resource
import sys
import time

import torch
from torch import nn


class Bottleneck(nn.Module):
    def __init__(self, inplanes, planes, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or inplanes != planes * 4:
            self.downsample = nn.Sequential(
                nn.Conv2d(inplanes, planes * 4, 1, stride, bias=False), nn.BatchNorm2d(planes * 4)
            )

    def forward(self, x):
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        identity = x if self.downsample is None else self.downsample(x)
        return self.relu(out + identity)


class ResNet50(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        layers, inplanes = [], 64
        for planes, blocks, stride in [(64, 3, 1), (128, 4, 2), (256, 6, 2), (512, 3, 2)]:
            seq = []
            for i in range(blocks):
                seq.append(Bottleneck(inplanes, planes, stride if i == 0 else 1))
                inplanes = planes * 4
            layers.append(nn.Sequential(*seq))
        self.layer1, self.layer2, self.layer3, self.layer4 = layers
        self.avgpool = nn.AvgPool2d(7, 7)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.avgpool(x).flatten(1)


def main():
    batch, iters, threads = (int(a) for a in sys.argv[1:4])
    torch.set_num_threads(threads)
    try:
        import torchvision

        model = torchvision.models.resnet50()
        model.fc = nn.Identity()
        source = f"torchvision-{torchvision.__version__}"
    except ImportError:
        model = ResNet50()
        source = "re-typed(no-torchvision)"
    model.eval()
    x = torch.randn(batch, 3, 224, 224)
    with torch.inference_mode():
        for _ in range(2):
            model(x).sum().item()
        start = time.perf_counter()
        for _ in range(iters):
            model(x).sum().item()
        secs = (time.perf_counter() - start) / max(iters, 1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"torch {secs * 1e3:.2f} {batch / secs:.1f} {torch.__version__} {source} {rss:.1f}")


if __name__ == "__main__":
    main()
