"""PrediNet as the relational head over the detector's objects (Shanahan, Nikiforou,
Creswell, Kaplanis, Barrett & Garnelo, 2020, "An Explicitly Relational Neural Network
Architecture", ICML).

PrediNet's module, as the paper defines it: the input is a set of entities ``L`` (here
the scene's seen objects, encoded as below, padded to ``MAX_OBJECTS`` and masked),
keys ``K = L W_k`` shared by all heads; each head ``h`` forms two queries from the
*flattened* input, ``q1_h = flatten(L) W_q1``, ``q2_h = flatten(L) W_q2``, and attends
with a softmax over the entities to pick two of them, ``E1_h = softmax(q1_h K^T) L``,
``E2_h`` alike; the head's relation vector compares them along ``j`` learnt dimensions,
``D_h = E1_h W_s - E2_h W_s``, and carries the attended entities' positions; the heads'
``[D_h, pos(E1_h), pos(E2_h)]`` are concatenated and read by an output MLP. (Our
reading of the public PyTorch port in taylorwwebb/emergent_symbols, ``models/PrediNet.py``,
agrees; this is our own implementation.)

The paper's entities are the cells of a convolutional feature map, i.e. a learnt
embedding of the pixels; ours are the detector's objects, so a shared entity encoder
(an MLP, ``embed`` wide) plays the CNN's part before the module. Queries over the
flattened raw 70-feature rows overfit the order of the slots on a thousand scenes
(test macro F1 0.485, validation flat from epoch 20 while the loss kept falling); over
the narrow embedding they do not.

The paper's tasks ask one question of a whole image. Ours asks one per atom, so the
question is put as the paper's tags are: every entity carries two flags, "is a" and
"is b", for the atom ``R(a, b)`` (``b`` none for ``Clear(a)``); the flattened input then
tells the queries which objects the question is about. Positions are each entity's box
centre x, y, bottom and top (standardised). One network answers every atom: its output
MLP gives the four pair relations' logits and Clear's; a pair query is scored on the
first four, a single-object query on the last. Trained by binary cross-entropy on the
seen objects' atoms (:mod:`.training`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from nesy_maniskill.perception.baselines.data import PAIR_RELATIONS, Batch
from nesy_maniskill.perception.baselines.features import BOTTOM, CX, CY, N_OBJECT, TOP
from nesy_maniskill.perception.baselines.nets import Standardiser, mlp
from nesy_maniskill.tasks.scenes import MAX_OBJECTS

POSITION = (CX, CY, BOTTOM, TOP)
N_TAGS = 2


@dataclass(frozen=True)
class PrediNetConfig:
    """The paper's sizes are 32 heads, 16 relations, key size 16; ours are smaller for
    the data we can render on a CPU."""

    heads: int = 16
    relations: int = 16
    key_size: int = 16
    hidden: int = 64
    embed: int = 16

    def __post_init__(self) -> None:
        for name in ("heads", "relations", "key_size", "hidden", "embed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")

    def to_dict(self) -> dict:
        return asdict(self)


class PrediNetRelations(nn.Module):
    """PrediNet over tagged object sets (module docstring)."""

    kind = "predinet"

    def __init__(self, config: PrediNetConfig = PrediNetConfig()) -> None:
        super().__init__()
        self.config = config
        c = config
        width = c.embed + len(POSITION) + N_TAGS
        self.norm = Standardiser()
        self.encode = mlp(N_OBJECT, c.hidden, c.embed, 1)
        self.w_k = nn.Linear(width, c.key_size, bias=False)
        self.w_q1 = nn.Linear(MAX_OBJECTS * width, c.heads * c.key_size, bias=False)
        self.w_q2 = nn.Linear(MAX_OBJECTS * width, c.heads * c.key_size, bias=False)
        self.w_s = nn.Linear(width, c.relations, bias=False)
        self.out = mlp(c.heads * (c.relations + 2 * len(POSITION)), c.hidden, len(PAIR_RELATIONS) + 1, 1)
        for w in (self.w_k, self.w_q1, self.w_q2, self.w_s):
            nn.init.xavier_normal_(w.weight)

    def relate(self, entities: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Logits (R, 5) of R questions: tagged entities (R, M, width), mask (R, M)."""
        c = self.config
        entities = entities * mask[..., None]
        keys = self.w_k(entities)  # (R, M, key)
        flat = entities.flatten(1)
        outs = []
        for w_q in (self.w_q1, self.w_q2):
            q = w_q(flat).view(-1, c.heads, c.key_size)  # (R, H, key)
            scores = torch.einsum("rhk,rmk->rhm", q, keys).masked_fill(~mask[:, None, :], -1e9)
            outs.append(torch.einsum("rhm,rmf->rhf", torch.softmax(scores, -1), entities))
        e1, e2 = outs
        d = self.w_s(e1) - self.w_s(e2)
        pos = slice(c.embed, c.embed + len(POSITION))
        r = torch.cat([d, e1[..., pos], e2[..., pos]], -1).flatten(1)
        return self.out(r)

    def logits(self, features: torch.Tensor, seen: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Pair logits (B, M, M, 4) and Clear logits (B, M) for every question over the
        scenes (raw features (B, M, N_OBJECT), seen (B, M)); rows about unseen objects
        are computed but meaningless."""
        b, m, _ = features.shape
        raw = self.norm.objects(features)
        x = torch.cat([self.encode(raw), raw[..., list(POSITION)]], -1)
        eye = torch.eye(m, dtype=x.dtype, device=x.device)
        # pair questions (a, b): tags [is a, is b] per entity
        tag_a = eye[:, None, :].expand(m, m, m)  # [a, b, entity]
        tag_b = eye[None, :, :].expand(m, m, m)
        tags = torch.stack([tag_a, tag_b], -1).reshape(1, m * m, m, N_TAGS).expand(b, -1, -1, -1)
        ent = torch.cat([x[:, None].expand(-1, m * m, -1, -1), tags], -1)
        pair = self.relate(ent.reshape(b * m * m, m, -1), seen.repeat_interleave(m * m, 0))
        # single-object questions (a, none)
        single = torch.stack([eye, torch.zeros_like(eye)], -1)[None].expand(b, -1, -1, -1)
        ent1 = torch.cat([x[:, None].expand(-1, m, -1, -1), single], -1)
        one = self.relate(ent1.reshape(b * m, m, -1), seen.repeat_interleave(m, 0))
        return pair[:, :4].reshape(b, m, m, 4), one[:, 4].reshape(b, m)

    def truths(self, features: torch.Tensor, seen: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        pair, clear = self.logits(features, seen)
        return torch.sigmoid(pair), torch.sigmoid(clear)

    def loss(self, batch: Batch) -> torch.Tensor:
        """Binary cross-entropy over the seen objects' atoms (pairs of distinct objects)."""
        pair, clear = self.logits(batch.features, batch.seen)
        m = batch.seen.shape[1]
        both = batch.seen[:, :, None] & batch.seen[:, None, :] & ~torch.eye(m, dtype=torch.bool, device=pair.device)
        l_pair = F.binary_cross_entropy_with_logits(pair[both], batch.pairs[both].float())
        l_clear = F.binary_cross_entropy_with_logits(clear[batch.seen], batch.clear[batch.seen].float())
        return l_pair + l_clear
