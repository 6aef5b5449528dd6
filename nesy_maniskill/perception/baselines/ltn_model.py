"""Logic Tensor Networks over the detector's objects (Badreddine, Garcez, Serafini & Spranger,
2022, "Logic Tensor Networks", Artificial Intelligence 303), with ``ltntorch``.

The five relations are LTN predicates, each a small network grounding the symbol as a
truth value in [0, 1]: ``Clear`` on an object's features, ``On``, ``LeftOf``,
``CloseTo``, ``Touching`` on a pair's (both objects and their relative geometry,
:meth:`.nets.Standardiser.pairs`). Learning maximises the satisfaction of a knowledge
base, aggregated by ``ltn.fuzzy_ops.SatAgg`` (pMeanError over the formulas), made of

* the labels, as in LTN's classification examples: for every relation, ``forall``
  positive pairs ``R(x, y)`` and ``forall`` negative pairs ``not R(x, y)`` (guarded
  quantifiers over the batch's seen objects, pairs within one scene);
* the stacking axioms, which hold in every state of the task family
  (:mod:`nesy_maniskill.symbolic.predicates`): every pair relation is irreflexive; On is
  antisymmetric; an object stands on at most one thing; ``Clear(x) <-> not exists y
  On(y, x)``; LeftOf is asymmetric and does not hold across a stacked pair; CloseTo and
  Touching are symmetric; On implies Touching.

Connectives are LTN's stable product configuration (``AndProd``, ``OrProbSum``,
Reichenbach ``ImpliesReichenbach``, ``NotStandard``), ``forall`` is pMeanError (p = 2)
and ``exists`` pMean (p = 6). Individuals are feature rows prefixed by (scene, index):
the two ids only guard the quantifiers (same scene, distinct objects) and look up the
labels; the predicates read the features after them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import ltn
import torch
from torch import nn

from nesy_maniskill.perception.baselines.data import PAIR_RELATIONS, Batch
from nesy_maniskill.perception.baselines.features import N_OBJECT
from nesy_maniskill.perception.baselines.nets import PAIR_INPUT, Standardiser, mlp
from nesy_maniskill.symbolic.atoms import Relation

Not = ltn.Connective(ltn.fuzzy_ops.NotStandard())
And = ltn.Connective(ltn.fuzzy_ops.AndProd())
Implies = ltn.Connective(ltn.fuzzy_ops.ImpliesReichenbach())
Equiv = ltn.Connective(ltn.fuzzy_ops.Equiv(ltn.fuzzy_ops.AndProd(), ltn.fuzzy_ops.ImpliesReichenbach()))
Forall = ltn.Quantifier(ltn.fuzzy_ops.AggregPMeanError(p=2), quantifier="f")
Exists = ltn.Quantifier(ltn.fuzzy_ops.AggregPMean(p=6), quantifier="e")
SAT_AGG = ltn.fuzzy_ops.SatAgg(ltn.fuzzy_ops.AggregPMeanError(p=2))


@dataclass(frozen=True)
class LTNConfig:
    """Width and depth of every predicate's network."""

    hidden: int = 64
    layers: int = 2

    def __post_init__(self) -> None:
        for name in ("hidden", "layers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")

    def to_dict(self) -> dict:
        return asdict(self)


class LTNRelations(nn.Module):
    """The five grounded predicates (module docstring)."""

    kind = "ltn"

    def __init__(self, config: LTNConfig = LTNConfig()) -> None:
        super().__init__()
        self.config = config
        self.norm = Standardiser()
        self.clear_net = mlp(N_OBJECT, config.hidden, 1, config.layers)
        self.pair_nets = nn.ModuleList(mlp(PAIR_INPUT, config.hidden, 1, config.layers) for _ in PAIR_RELATIONS)
        self.predicates = {Relation.CLEAR: ltn.Predicate(func=lambda x: self.clear_truth(x[:, 2:]))}
        for k, rel in enumerate(PAIR_RELATIONS):
            self.predicates[rel] = ltn.Predicate(func=lambda x, y, k=k: self.pair_truth(k, x[:, 2:], y[:, 2:]))

    # ------------------------------------------------------------------ groundings
    def clear_truth(self, a: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.clear_net(self.norm.objects(a))).squeeze(-1)

    def pair_truth(self, k: int, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.pair_nets[k](self.norm.pairs(a, b))).squeeze(-1)

    def truths(self, features: torch.Tensor, seen: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Truth values of every atom: pairs (B, M, M, 4) and Clear (B, M) from raw
        features (B, M, N_OBJECT); rows about unseen objects (``seen`` False) are
        computed but meaningless (a predicate reads only its own arguments)."""
        a, b = features[:, :, None, :], features[:, None, :, :]
        pair = torch.stack([self.pair_truth(k, a, b) for k in range(len(PAIR_RELATIONS))], dim=-1)
        return pair, self.clear_truth(features)

    # ------------------------------------------------------------------ knowledge base
    def formulas(self, batch: Batch) -> tuple[list, list]:
        """(label formulas, axiom formulas) of the batch, each a closed LTN formula."""
        scene, index = torch.nonzero(batch.seen, as_tuple=True)
        rows = torch.cat([scene[:, None].float(), index[:, None].float(), batch.features[scene, index]], 1)
        x, y, z = (ltn.Variable(v, rows) for v in ("x", "y", "z"))
        P = self.predicates  # noqa: N806 - reads like the logic
        on, left, close, touch, clear = (P[r] for r in (*PAIR_RELATIONS, Relation.CLEAR))

        def ids(v):
            return v.value[:, 0].long(), v.value[:, 1].long()

        def pair_of(a, b):  # same scene, distinct objects
            (sa, ia), (sb, ib) = ids(a), ids(b)
            return (sa == sb) & (ia != ib)

        def label(k: int, want: bool):
            def cond(a, b):
                (s, i), (_, j) = ids(a), ids(b)
                return pair_of(a, b) & (batch.pairs[s, i, j, k] == want)
            return cond

        labels = []
        for k, rel in enumerate(PAIR_RELATIONS):
            labels.append(Forall([x, y], P[rel](x, y), cond_vars=[x, y], cond_fn=label(k, True)))
            labels.append(Forall([x, y], Not(P[rel](x, y)), cond_vars=[x, y], cond_fn=label(k, False)))
        labels.append(Forall(x, clear(x), cond_vars=[x], cond_fn=lambda a: batch.clear[ids(a)]))
        labels.append(Forall(x, Not(clear(x)), cond_vars=[x], cond_fn=lambda a: ~batch.clear[ids(a)]))

        def support_pair(a, b, c):  # x on y and on z, y != z, all in one scene
            (sa, ia), (sb, ib), (sc, ic) = ids(a), ids(b), ids(c)
            return (sa == sb) & (sb == sc) & (ib != ic) & (ia != ib) & (ia != ic)

        axioms = [Forall(ltn.diag(x, y), Not(P[rel](x, y))) for rel in PAIR_RELATIONS]
        guard = {"cond_vars": [x, y], "cond_fn": pair_of}
        axioms += [
            Forall([x, y], Not(And(on(x, y), on(y, x))), **guard),
            Forall([x, y, z], Not(And(on(x, y), on(x, z))), cond_vars=[x, y, z], cond_fn=support_pair),
            Forall(x, Equiv(clear(x), Not(Exists(y, on(y, x), **guard)))),
            Forall([x, y], Not(And(left(x, y), left(y, x))), **guard),
            Forall([x, y], Implies(on(x, y), And(Not(left(x, y)), Not(left(y, x)))), **guard),
            Forall([x, y], Equiv(close(x, y), close(y, x)), **guard),
            Forall([x, y], Equiv(touch(x, y), touch(y, x)), **guard),
            Forall([x, y], Implies(on(x, y), touch(x, y)), **guard),
        ]
        return labels, axioms

    def loss(self, batch: Batch) -> torch.Tensor:
        """``1 - SatAgg`` of the whole knowledge base (labels and axioms)."""
        labels, axioms = self.formulas(batch)
        return 1.0 - SAT_AGG(*labels, *axioms)

    @torch.no_grad()
    def axiom_satisfaction(self, batch: Batch) -> float:
        """``SatAgg`` of the axioms alone: how consistent the groundings are."""
        return float(SAT_AGG(*self.formulas(batch)[1]))
