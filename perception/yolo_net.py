"""A small one-stage YOLO-family detector in torch (training only; run time is OpenCV DNN).

Written for this project (BSD-3-Clause), no code from ultralytics (AGPL-3.0) or darknet.

- **Backbone**: five stride-2 stages (conv 3x3 + BN + SiLU, then a residual
  :class:`Block` of a 1x1 and a 3x3 conv) to stride 32;
- **Neck**: a top-down path (upsample x2, concatenate with the stride-16 and stride-8
  features, a conv each) to one stride-8 map, so every cell sees the stride-32 context;
- **Head**: per cell and per anchor (``A = len(anchors)``) ``5 + C`` numbers: box
  ``t_x, t_y, t_w, t_h``, objectness and ``C`` class logits (YOLOv3-style sigmoid classes).

Box decode (YOLOv5's bounded form): ``c = (2 σ(t_xy) - 0.5 + cell) * stride`` and
``wh = (2 σ(t_wh))² * anchor`` (0-4 anchors). :meth:`TinyYolo.forward` with
``export=True`` returns the decoded rows ``[cx, cy, w, h, obj, p_1 .. p_C]`` in input
pixels, shape (1, cells * A, 5 + C): the ``"yolov4"`` layout that
:class:`~.dnn_detector.DnnDetector` reads.

Training targets (:func:`build_targets`): each ground-truth box goes to the anchors whose
width and height ratios to it are within ``ANCHOR_T`` (the best anchor if none), in its
centre cell and the two neighbouring cells nearest to the centre (as YOLOv5); the loss is
``1 - CIoU`` for the boxes, BCE of the objectness against the (detached) IoU of the
assigned prediction, and BCE of the classes.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

STRIDE = 8
ANCHORS_PX = ((14.0, 14.0), (48.0, 48.0), (150.0, 150.0))
"""Anchor sizes [input px] at a 384 x 288 input (a bearing seen edge-on ~5 x 16 px, a
shaft up to ~330 px)."""
ANCHOR_T = 4.0


def conv(c_in: int, c_out: int, k: int = 3, s: int = 1) -> nn.Sequential:
    """Conv + BatchNorm + SiLU."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False), nn.BatchNorm2d(c_out), nn.SiLU()
    )


class Block(nn.Module):
    """Residual bottleneck: x + conv3x3(conv1x1(x))."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.a = conv(c, c // 2, 1)
        self.b = conv(c // 2, c, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.b(self.a(x))


class TinyYolo(nn.Module):
    """See the module docstring. ``num_classes``; ``width``: channels of the first stage."""

    def __init__(self, num_classes: int, width: int = 16, anchors=ANCHORS_PX) -> None:
        super().__init__()
        w = width
        self.num_classes = int(num_classes)
        self.register_buffer("anchors", torch.tensor(anchors, dtype=torch.float32))
        self.na = len(anchors)
        self.s1 = nn.Sequential(conv(3, w, 3, 2))  # /2
        self.s2 = nn.Sequential(conv(w, 2 * w, 3, 2), Block(2 * w))  # /4
        self.s3 = nn.Sequential(conv(2 * w, 4 * w, 3, 2), Block(4 * w))  # /8
        self.s4 = nn.Sequential(conv(4 * w, 6 * w, 3, 2), Block(6 * w), Block(6 * w))  # /16
        self.s5 = nn.Sequential(conv(6 * w, 8 * w, 3, 2), Block(8 * w), conv(8 * w, 8 * w))  # /32
        self.n4 = nn.Sequential(conv(8 * w + 6 * w, 6 * w, 1), conv(6 * w, 6 * w))
        self.n3 = nn.Sequential(conv(6 * w + 4 * w, 4 * w, 1), conv(4 * w, 4 * w))
        self.head = nn.Conv2d(4 * w, self.na * (5 + self.num_classes), 1)
        with torch.no_grad():  # YOLOv5's prior: few objects per cell, classes at 1/C
            b = self.head.bias.view(self.na, 5 + self.num_classes)
            b[:, 4] = -6.0
            b[:, 5:] = -2.0

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """Head logits (B, A, H, W, 5 + C) at stride 8."""
        p3 = self.s3(self.s2(self.s1(x)))
        p4 = self.s4(p3)
        p5 = self.s5(p4)
        u = self.n4(torch.cat([F.interpolate(p5, scale_factor=2.0, mode="nearest"), p4], 1))
        u = self.n3(torch.cat([F.interpolate(u, scale_factor=2.0, mode="nearest"), p3], 1))
        out = self.head(u)
        b, _, h, w = out.shape
        return out.view(b, self.na, 5 + self.num_classes, h, w).permute(0, 1, 3, 4, 2)

    def decode_boxes(self, raw: torch.Tensor) -> torch.Tensor:
        """Boxes (B, A, H, W, 4) ``cx, cy, w, h`` [input px] from the logits."""
        _, _, h, w, _ = raw.shape
        gy, gx = torch.meshgrid(
            torch.arange(h, dtype=raw.dtype), torch.arange(w, dtype=raw.dtype), indexing="ij"
        )
        grid = torch.stack([gx, gy], -1).view(1, 1, h, w, 2)
        xy = (raw[..., :2].sigmoid() * 2.0 - 0.5 + grid) * STRIDE
        wh = (raw[..., 2:4].sigmoid() * 2.0) ** 2 * self.anchors.view(1, self.na, 1, 1, 2)
        return torch.cat([xy, wh], -1)

    def forward(self, x: torch.Tensor, export: bool = False) -> torch.Tensor:
        r = self.raw(x)
        if not export:
            return r
        box = self.decode_boxes(r)
        rest = r[..., 4:].sigmoid()
        rows = torch.cat([box, rest], -1)
        return rows.reshape(x.shape[0], -1, 5 + self.num_classes)


def build_targets(
    targets: list[torch.Tensor], shape_ahw: tuple[int, int, int], anchors: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Assignments of the ground truth to head cells.

    ``targets``: per image a (n, 5) tensor ``[class, cx, cy, w, h]`` [input px].
    Returns ``index`` (M, 4) long ``(image, anchor, gy, gx)``, ``boxes`` (M, 4) the
    assigned truth ``cx, cy, w, h`` and ``classes`` (M,) long.
    """
    na, h, w = shape_ahw
    idx, boxes, classes = [], [], []
    for b, t in enumerate(targets):
        if len(t) == 0:
            continue
        wh = t[:, 3:5]
        ratio = wh[:, None, :] / anchors[None, :, :]  # (n, A, 2)
        worst = torch.max(ratio, 1.0 / ratio).max(-1).values  # (n, A)
        ok = worst < ANCHOR_T
        ok[torch.arange(len(t)), worst.argmin(1)] = True
        g = t[:, 1:3] / STRIDE  # centre in cells
        cell = g.floor()
        frac = g - cell
        offsets = [torch.zeros_like(g)]
        offsets.append(torch.where(frac[:, :1] < 0.5, -1.0, 1.0) * torch.tensor([1.0, 0.0]))
        offsets.append(torch.where(frac[:, 1:] < 0.5, -1.0, 1.0) * torch.tensor([0.0, 1.0]))
        for off in offsets:
            c = cell + off
            inside = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
            for a in range(na):
                m = ok[:, a] & inside
                if not m.any():
                    continue
                n = int(m.sum())
                idx.append(
                    torch.stack(
                        [
                            torch.full((n,), b, dtype=torch.long),
                            torch.full((n,), a, dtype=torch.long),
                            c[m, 1].long(),
                            c[m, 0].long(),
                        ],
                        1,
                    )
                )
                boxes.append(t[m, 1:5])
                classes.append(t[m, 0].long())
    if not idx:
        return torch.zeros((0, 4), dtype=torch.long), torch.zeros((0, 4)), torch.zeros(0).long()
    return torch.cat(idx), torch.cat(boxes), torch.cat(classes)


def _xyxy(b: torch.Tensor) -> torch.Tensor:
    return torch.cat([b[:, :2] - b[:, 2:] / 2, b[:, :2] + b[:, 2:] / 2], 1)


def yolo_loss(
    model: TinyYolo, raw: torch.Tensor, targets: list[torch.Tensor]
) -> tuple[torch.Tensor, dict[str, float]]:
    """The training loss (module docstring) and its parts."""
    from torchvision.ops import box_iou, complete_box_iou_loss

    b, na, h, w, _ = raw.shape
    index, tbox, tcls = build_targets(targets, (na, h, w), model.anchors)
    obj_target = torch.zeros(raw.shape[:4])
    box_l = cls_l = torch.zeros(())
    if len(index):
        i, a, gy, gx = index.unbind(1)
        pred = raw[i, a, gy, gx]
        pbox = model.decode_boxes(raw)[i, a, gy, gx]
        pb, tb = _xyxy(pbox), _xyxy(tbox)
        box_l = complete_box_iou_loss(pb, tb, reduction="mean")
        iou = box_iou(pb, tb).diagonal().detach().clamp(0)
        # Several truths may claim one cell: keep the best IoU.
        obj_target.index_put_((i, a, gy, gx), iou, accumulate=False)
        onehot = F.one_hot(tcls, model.num_classes).float()
        cls_l = F.binary_cross_entropy_with_logits(pred[:, 5:], onehot)
    obj_l = F.binary_cross_entropy_with_logits(raw[..., 4], obj_target)
    loss = b * (0.05 * box_l + 1.0 * obj_l * 4.0 + 0.5 * cls_l)
    parts = {k: float(v.detach()) for k, v in (("box", box_l), ("obj", obj_l), ("cls", cls_l))}
    return loss, parts
