"""The paper's path network: ResNet-18 on RGB-D, a heatmap at half the input resolution.

- ResNet-18 (He et al. 2016, basic blocks [2, 2, 2, 2]) whose first convolution takes four
  channels (RGB and depth); written out here, as torchvision is not a dependency.
- The average pool and the fully connected layer are replaced by two transposed convolutions
  (each 4x up, stride 32 -> 8 -> 2) and a 1-channel 1x1 convolution: one logit per pixel of a
  heatmap at half the input resolution (cropped to it when the input is not a multiple of 32).

Input normalization (``normalize``), the one place it is defined:
- RGB: 0..255 -> 0..1, then per channel (x - mean) / std with the ImageNet statistics
  (0.485, 0.456, 0.406) / (0.229, 0.224, 0.225);
- depth: millimetres -> metres, clipped to [0, ``DEPTH_MAX_M``] (10 m, the D435's useful range),
  invalid (0) stays 0, then d / DEPTH_MAX_M * 2 - 1, so -1 is "no return or at the camera" and
  +1 is 10 m or further.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
from torch import nn

DEPTH_MAX_M = 10.0
RGB_MEAN = (0.485, 0.456, 0.406)
RGB_STD = (0.229, 0.224, 0.225)


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.down is None else self.down(x)
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.relu(y + idt)


class PathNet(nn.Module):
    """(N, 4, H, W) normalized RGB-D -> (N, 1, H/2, W/2) logits of the path heatmap."""

    def __init__(self, in_channels: int = 4, decoder: tuple[int, int] = (128, 64)):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        layers, cin = [], 64
        for cout, stride in ((64, 1), (128, 2), (256, 2), (512, 2)):
            layers.append(nn.Sequential(BasicBlock(cin, cout, stride), BasicBlock(cout, cout)))
            cin = cout
        self.layer1, self.layer2, self.layer3, self.layer4 = layers
        d1, d2 = decoder
        self.up1 = nn.Sequential(nn.ConvTranspose2d(512, d1, 4, 4, bias=False), nn.BatchNorm2d(d1), nn.ReLU(inplace=True))
        self.up2 = nn.Sequential(nn.ConvTranspose2d(d1, d2, 4, 4, bias=False), nn.BatchNorm2d(d2), nn.ReLU(inplace=True))
        self.head = nn.Conv2d(d2, 1, 1)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.normal_(self.head.weight, std=0.01)
        nn.init.constant_(self.head.bias, -4.0)  # start near an empty heatmap: most pixels are off the path
        for blk in self.modules():
            if isinstance(blk, BasicBlock):
                nn.init.zeros_(blk.bn2.weight)  # each residual block starts as the identity

    def second_stage(self, x: torch.Tensor) -> torch.Tensor:
        """The encoder's second stage, (N, 128, H/8, W/8)."""
        return self.layer2(self.layer1(self.maxpool(self.relu(self.bn1(self.conv1(x))))))

    def stages(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The encoder's second stage and its last, (N, 512, H/32, W/32)."""
        y = self.second_stage(x)
        return y, self.layer4(self.layer3(y))

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """The encoder's last stage, (N, 512, H/32, W/32)."""
        return self.stages(x)[1]

    def forward_with_description(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The logits and the encoder's description of the frame: the mean and the standard
        deviation over the image of each channel of its second stage, (N, 256) (the novelty
        score's input, model/novelty.py ``DESCRIPTION_DIM``): statistics of texture and colour,
        which is where a frame unlike the training differs."""
        mid, e = self.stages(x)
        return self._decode(e, x), describe(mid)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._decode(self.encode(x), x)

    def _decode(self, e: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """The heatmap's logits from the last stage, cropped to half the input ``x``."""
        return self.head(self.up2(self.up1(e)))[..., : x.shape[-2] // 2, : x.shape[-1] // 2]

    def description(self, x: torch.Tensor) -> torch.Tensor:
        return describe(self.second_stage(x))


def describe(stage: torch.Tensor) -> torch.Tensor:
    """(N, C, h, w) -> (N, 2C): each channel's mean and standard deviation over the image."""
    return torch.cat([stage.mean(dim=(2, 3)), stage.std(dim=(2, 3))], 1)


def fit(rgb: np.ndarray, depth_mm: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A frame at the network input ``size`` (W, H): RGB by area, depth by nearest neighbour (a
    mean would mix invalid zeros into valid depths)."""
    w, h = size
    if rgb.shape[1] != w or rgb.shape[0] != h:
        rgb = cv2.resize(np.asarray(rgb), (w, h), interpolation=cv2.INTER_AREA)
        depth_mm = cv2.resize(np.asarray(depth_mm), (w, h), interpolation=cv2.INTER_NEAREST)
    return rgb, depth_mm


def normalize(rgb: np.ndarray, depth_mm: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB and (H, W) uint16 depth -> (4, H, W) float32 network input."""
    out = np.empty((4, *rgb.shape[:2]), np.float32)
    for c in range(3):
        out[c] = (rgb[:, :, c] * (1 / 255.0) - RGB_MEAN[c]) / RGB_STD[c]
    out[3] = np.minimum(depth_mm * (1 / 1000.0), DEPTH_MAX_M) * (2 / DEPTH_MAX_M) - 1.0
    return out


def normalize_batch(rgb: torch.Tensor, depth_m: torch.Tensor) -> torch.Tensor:
    """Torch version for training batches: (N, 3, H, W) RGB in 0..1 and (N, 1, H, W) metres."""
    mean = torch.tensor(RGB_MEAN, dtype=rgb.dtype, device=rgb.device).view(1, 3, 1, 1)
    std = torch.tensor(RGB_STD, dtype=rgb.dtype, device=rgb.device).view(1, 3, 1, 1)
    d = depth_m.clamp(0, DEPTH_MAX_M) * (2 / DEPTH_MAX_M) - 1.0
    return torch.cat([(rgb - mean) / std, d], 1)


def count_parameters(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
