"""The learned neural-symbolic translator's network, in plain torch.

ResNet-18 image backbone -> 512-d feature map -> N learnable object queries that
attend to it (8-head cross-attention, then self-attention among the queries) -> per
query a detection head (box + objectness) -> a graph network over the objects' ordered
pairs (hidden 256, two message-passing layers, 18-d geometric edge features) -> a
relation classifier: one sigmoid per ordered pair for On, LeftOf, CloseTo and Touching,
one per object for Clear.

The backbone (:class:`~nesy_maniskill.learning.resnet.ResNet18`, shared with the
``end-to-end`` policy) is trained from scratch: nothing loads pretrained weights (and
torchvision is not used), so everything the translator knows comes from our own
rendered scenes.

Object identity is not the network's job: query slots are matched to the scene's
segmented objects (:func:`~nesy_maniskill.perception.learned.features.match_slots`),
and the graph network runs over the matched slots in the objects' order, so its
outputs are indexed like the dense arrays of a ``ProbabilisticSymbolicState``.

Two widths are settings rather than fixed, because of what the shipped checkpoint may
weigh: ``attn_dim``, the inner width of the attention projections (512 in the paper
configuration; ResNet-18 alone is 22.4 MB in fp16, so the shipped model uses a narrower
one to stay under 25 MB), and ``output_stride``, 32 as in ResNet-18, or 16 with a
dilated last stage, which keeps a 128-px input at an 8 x 8 map instead of 4 x 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from nesy_maniskill.learning.resnet import FEATURE_DIM, IMAGE_MEAN, IMAGE_STD, ResNet18
from nesy_maniskill.perception.learned.config import ModelConfig
from nesy_maniskill.perception.learned.features import (
    NUM_EDGE_FEATURES,
    edge_features,
    match_slots,
)
from nesy_maniskill.symbolic.atoms import Relation

PAIR_RELATIONS: tuple[Relation, ...] = (
    Relation.ON, Relation.LEFT_OF, Relation.CLOSE_TO, Relation.TOUCHING
)
"""The binary relations, in the order of the pair classifier's outputs."""


def put_pair_probs(probs: dict[Relation, np.ndarray], idx: np.ndarray, pair: np.ndarray) -> None:
    """Write the pair classifier's probabilities ``pair`` (k, k, len(PAIR_RELATIONS)) about
    the objects ``idx`` into the belief arrays ``probs``: a symmetric relation's two
    directions are averaged (the network scores them separately), the diagonal is 0."""
    for k, rel in enumerate(PAIR_RELATIONS):
        p = pair[..., k]
        if rel.symmetric:
            p = (p + p.T) / 2
        p = p.copy()
        np.fill_diagonal(p, 0.0)
        probs[rel][np.ix_(idx, idx)] = p




def sine_positions(h: int, w: int, dim: int, device: torch.device) -> torch.Tensor:
    """(h * w, dim) fixed 2D sine/cosine encoding of feature-map cells (as in DETR)."""
    quarter = dim // 4
    freq = 1.0 / (10000 ** (torch.arange(quarter, device=device, dtype=torch.float32) / quarter))
    ys = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h * 2 * math.pi
    xs = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w * 2 * math.pi
    py = ys[:, None] * freq[None]  # (h, q)
    px = xs[:, None] * freq[None]  # (w, q)
    enc_y = torch.cat([py.sin(), py.cos()], -1)[:, None, :].expand(h, w, 2 * quarter)
    enc_x = torch.cat([px.sin(), px.cos()], -1)[None, :, :].expand(h, w, 2 * quarter)
    return torch.cat([enc_y, enc_x], -1).reshape(h * w, 4 * quarter)


# ---------------------------------------------------------------------- attention
class Attention(nn.Module):
    """Multi-head attention of ``dim``-wide tokens through an ``inner``-wide projection."""

    def __init__(self, dim: int, inner: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, inner)
        self.k = nn.Linear(dim, inner)
        self.v = nn.Linear(dim, inner)
        self.out = nn.Linear(inner, dim)

    def forward(self, query: torch.Tensor, key: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
        b = query.shape[0]

        def split(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(b, x.shape[1], self.heads, -1).transpose(1, 2)

        att = F.scaled_dot_product_attention(
            split(self.q(query)), split(self.k(key)), split(self.v(value))
        )
        return self.out(att.transpose(1, 2).reshape(b, query.shape[1], -1))


class QueryDecoder(nn.Module):
    """Learnable object queries: cross-attention to the feature map, then self-attention."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.queries = nn.Parameter(torch.randn(config.num_queries, FEATURE_DIM) * 0.1)
        self.cross = Attention(FEATURE_DIM, config.attn_dim, config.num_heads)
        self.self_attn = Attention(FEATURE_DIM, config.attn_dim, config.num_heads)
        self.norm_memory = nn.LayerNorm(FEATURE_DIM)
        self.norm1 = nn.LayerNorm(FEATURE_DIM)
        self.norm2 = nn.LayerNorm(FEATURE_DIM)

    def forward(self, fmap: torch.Tensor) -> torch.Tensor:
        b, c, h, w = fmap.shape
        memory = self.norm_memory(fmap.flatten(2).transpose(1, 2))  # (B, HW, C)
        keys = memory + sine_positions(h, w, c, fmap.device)[None]
        q = self.queries[None].expand(b, -1, -1)
        x = self.norm1(q + self.cross(q, keys, memory))
        return self.norm2(x + self.self_attn(x, x, x))


# ---------------------------------------------------------------------- graph network
def _mlp(*dims: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for k in range(len(dims) - 1):
        layers.append(nn.Linear(dims[k], dims[k + 1]))
        if k < len(dims) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class MessagePassing(nn.Module):
    """One layer: ``m_ij = relu(A h_i + B h_j + e_ij)``, ``h_i += C mean_j m_ij``.

    The mean runs over the other *valid* objects j of the scene, so padding slots and
    unmatched queries neither send nor receive anything.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.receiver = nn.Linear(hidden, hidden)
        self.sender = nn.Linear(hidden, hidden, bias=False)
        self.update = nn.Linear(hidden, hidden)
        self.norm = nn.LayerNorm(hidden)

    def forward(self, h: torch.Tensor, e: torch.Tensor, pair_mask: torch.Tensor) -> torch.Tensor:
        m = F.relu(self.receiver(h)[:, :, None] + self.sender(h)[:, None, :] + e)
        w = pair_mask.to(h.dtype)[..., None]
        agg = (m * w).sum(2) / w.sum(2).clamp(min=1.0)
        return self.norm(h + self.update(agg))


class RelationGNN(nn.Module):
    """Node features (B, M, 512) + edge features (B, M, M, 18) -> relation logits."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        hid = config.gnn_hidden
        self.node_in = nn.Sequential(nn.Linear(FEATURE_DIM, hid), nn.LayerNorm(hid))
        self.edge_in = _mlp(NUM_EDGE_FEATURES, hid, hid)
        self.layers = nn.ModuleList(MessagePassing(hid) for _ in range(config.gnn_layers))
        self.pair_head = _mlp(3 * hid, config.cls_hidden, len(PAIR_RELATIONS))
        self.clear_head = _mlp(hid, config.cls_hidden, 1)

    def forward(
        self, nodes: torch.Tensor, edges: torch.Tensor, valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(pair_logits (B, M, M, 4), clear_logits (B, M))``; ``valid`` is (B, M) bool."""
        m = nodes.shape[1]
        eye = torch.eye(m, dtype=torch.bool, device=nodes.device)
        pair_mask = valid[:, :, None] & valid[:, None, :] & ~eye
        h = self.node_in(nodes)
        e = self.edge_in(edges)
        for layer in self.layers:
            h = layer(h, e, pair_mask)
        hi = h[:, :, None].expand(-1, -1, m, -1)
        hj = h[:, None, :].expand(-1, m, -1, -1)
        pair = self.pair_head(torch.cat([hi, hj, e], -1))
        return pair, self.clear_head(h)[..., 0]


# ---------------------------------------------------------------------- the whole net
class RelationNet(nn.Module):
    """Backbone + query decoder + detection head + relation GNN (see module docstring).

    :meth:`detect` runs the image part; :meth:`relate` the graph part on slots already
    matched to objects, so that matching (outside the network) sits between them.
    """

    def __init__(self, config: ModelConfig = ModelConfig()) -> None:
        super().__init__()
        self.config = config
        self.backbone = ResNet18(config.output_stride)
        self.decoder = QueryDecoder(config)
        self.det_head = _mlp(FEATURE_DIM, config.det_hidden, 5)
        self.gnn = RelationGNN(config)
        self.register_buffer("mean", torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGE_STD).view(1, 3, 1, 1), persistent=False)

    def detect(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``images`` (B, 3, H, W) uint8 or float in [0, 1] -> slots (B, N, 512),
        boxes (B, N, 4) normalised (cx, cy, w, h), objectness logits (B, N)."""
        if images.dtype == torch.uint8:
            images = images.float() / 255.0
        slots = self.decoder(self.backbone((images - self.mean) / self.std))
        out = self.det_head(slots)
        return slots, torch.sigmoid(out[..., :4]), out[..., 4]

    def relate(
        self, slots: torch.Tensor, edges: torch.Tensor, valid: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Relation logits for matched slots (B, M, 512) in object order."""
        return self.gnn(slots, edges, valid)


def gather_slots(values: torch.Tensor, slots: torch.Tensor) -> torch.Tensor:
    """``values`` (B, N, ...) picked at slot indices (B, M) -> (B, M, ...)."""
    index = slots.reshape(*slots.shape, *([1] * (values.dim() - 2)))
    return torch.take_along_dim(values, index.expand(-1, -1, *values.shape[2:]), dim=1)


@dataclass(frozen=True, eq=False)
class MatchedOutput:
    """One forward pass with slots matched to objects (N = query slots, M = objects).

    ``slots`` (B, M) is the slot given to each object (0 for padding objects);
    ``pair_logits`` (B, M, M, 4) and ``clear_logits`` (B, M) are in object order.
    """

    boxes: torch.Tensor
    objectness: torch.Tensor
    slots: torch.Tensor
    pair_logits: torch.Tensor
    clear_logits: torch.Tensor


def match_batch(pred_boxes: torch.Tensor, target_boxes: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(B, M) slot of every valid target box, by Hungarian matching per image."""
    pred = pred_boxes.detach().float().cpu().numpy()
    target = target_boxes.detach().float().cpu().numpy()
    ok = valid.detach().cpu().numpy()
    slots = np.zeros(ok.shape, dtype=np.int64)
    for b in range(len(ok)):
        idx = np.flatnonzero(ok[b])
        slots[b, idx] = match_slots(pred[b], target[b, idx])
    return torch.from_numpy(slots).to(pred_boxes.device)


def forward_matched(
    model: RelationNet,
    images: torch.Tensor,
    target_boxes: torch.Tensor,
    valid: torch.Tensor,
    points: torch.Tensor,
) -> MatchedOutput:
    """Detect, match slots to the objects' segmentation boxes, relate the matched slots.

    The same function serves training and inference, so both feed the graph network
    alike: node features of the matched slots, edge features from their *predicted*
    boxes (detached: the relation loss does not move the boxes) and the objects' 3D
    points (median back-projection of their segments).
    """
    slot_feats, boxes, objectness = model.detect(images)
    slots = match_batch(boxes, target_boxes, valid)
    nodes = gather_slots(slot_feats, slots)
    edges = edge_features(gather_slots(boxes.detach(), slots), points)
    pair, clear = model.relate(nodes, edges, valid)
    return MatchedOutput(boxes, objectness, slots, pair, clear)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
