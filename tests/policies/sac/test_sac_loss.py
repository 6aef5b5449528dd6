"""Discrete SAC's losses against values worked out by hand on a two-action toy, with and
without a masked third action, and against torchrl's DiscreteSACLoss where it is installed."""

import math

import pytest
import torch

from nesy_maniskill.policies.sac.loss import Batch, sac_losses, target_entropy

# one state s, one next state s'; the toy's networks are tables
PI_LOGITS = {"s": [0.0, math.log(3.0)], "s'": [0.0, 0.0]}  # pi(s) = (1/4, 3/4), pi(s') = (1/2, 1/2)
Q = {"s": ([1.0, 2.0], [1.5, 1.0]), "s'": ([0.0, 0.0], [0.0, 0.0])}
Q_TARGET = {"s": ([0.0, 0.0], [0.0, 0.0]), "s'": ([2.0, 4.0], [3.0, 3.0])}
ALPHA, GAMMA, REWARD, ACTION, RATIO = 0.5, 0.9, 1.0, 1, 0.98


def _hand() -> dict[str, float]:
    """The paper's formulas, term by term."""
    pi, pi2 = (0.25, 0.75), (0.5, 0.5)
    v_next = sum(p * (min(q1, q2) - ALPHA * math.log(p)) for p, q1, q2 in zip(pi2, *Q_TARGET["s'"], strict=True))
    y = REWARD + GAMMA * v_next  # = 1 + 0.9 * (2.5 - 0.5 ln 0.5)
    critic = (Q["s"][0][ACTION] - y) ** 2 + (Q["s"][1][ACTION] - y) ** 2
    actor = sum(p * (ALPHA * math.log(p) - min(q1, q2)) for p, q1, q2 in zip(pi, *Q["s"], strict=True))
    entropy = -sum(p * math.log(p) for p in pi)
    alpha = math.log(ALPHA) * (entropy - RATIO * math.log(2))
    return {"critic": critic, "actor": actor, "alpha": alpha, "entropy": entropy}


def _toy(extra_action: bool):
    """Tables as 'networks'; obs 0 = s, 1 = s'. The extra action is masked, with a huge Q."""
    def pad(row, fill):
        return row + [fill] if extra_action else row

    def actor(obs, mask):
        logits = torch.tensor([pad(PI_LOGITS["s"], 5.0), pad(PI_LOGITS["s'"], 5.0)])[obs[:, 0].long()]
        return logits.masked_fill(~mask, float("-inf"))

    def table(t):
        return lambda obs: torch.stack([torch.tensor([pad(t["s"][i], 1e6), pad(t["s'"][i], 1e6)])[obs[:, 0].long()]
                                        for i in range(2)])

    mask = torch.tensor([[True, True] + ([False] if extra_action else [])])
    batch = Batch(torch.tensor([[0.0]]), mask, torch.tensor([ACTION]), torch.tensor([REWARD]),
                  torch.tensor([[1.0]]), mask.clone(), torch.tensor([0.0]))
    return batch, actor, table(Q), table(Q_TARGET)


@pytest.mark.parametrize("extra_action", [False, True])
def test_losses_match_the_hand_computed_two_action_toy(extra_action):
    batch, actor, critic, target = _toy(extra_action)
    log_alpha = torch.tensor(math.log(ALPHA), requires_grad=True)
    losses = sac_losses(batch, actor, critic, target, log_alpha, GAMMA, RATIO)
    hand = _hand()
    assert losses.critic.item() == pytest.approx(hand["critic"], rel=1e-5)
    assert losses.actor.item() == pytest.approx(hand["actor"], rel=1e-5)
    assert losses.alpha.item() == pytest.approx(hand["alpha"], rel=1e-5)
    assert losses.entropy.item() == pytest.approx(hand["entropy"], rel=1e-5)
    # the temperature falls when the policy's entropy is below target (hand: 0.562 < 0.679)
    losses.alpha.backward()
    assert log_alpha.grad.item() == pytest.approx(hand["entropy"] - RATIO * math.log(2), rel=1e-5)


def test_terminal_transitions_do_not_bootstrap():
    batch, actor, critic, target = _toy(False)
    done = Batch(*(getattr(batch, f) for f in ("obs", "mask", "action", "reward", "next_obs", "next_mask")),
                 torch.tensor([1.0]))
    losses = sac_losses(done, actor, critic, target, torch.tensor(math.log(ALPHA)), GAMMA, RATIO)
    assert losses.critic.item() == pytest.approx((2.0 - REWARD) ** 2 + (1.0 - REWARD) ** 2)


def test_target_entropy_scales_with_the_valid_actions():
    mask = torch.tensor([[True, True, False, False], [True, True, True, True], [True, False, False, False]])
    assert target_entropy(mask, 0.5).tolist() == pytest.approx([0.5 * math.log(2), 0.5 * math.log(4), 0.0])


@pytest.mark.filterwarnings("ignore:No target network updater")
def test_losses_agree_with_torchrl_discrete_sac():
    """torchrl's DiscreteSACLoss (l2 critic, TD(0), no mask) as the oracle on random networks."""
    pytest.importorskip("torchrl")
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor
    from torchrl.objectives import DiscreteSACLoss

    torch.manual_seed(0)
    n_obs, n_act, batch_size = 5, 3, 7
    actor_net, q_net = nn.Linear(n_obs, n_act), nn.Linear(n_obs, n_act)
    actor = ProbabilisticActor(TensorDictModule(actor_net, ["observation"], ["logits"]), in_keys=["logits"],
                               out_keys=["action"], distribution_class=torch.distributions.Categorical)
    qnet = TensorDictModule(q_net, ["observation"], ["action_value"])
    loss = DiscreteSACLoss(actor, qnet, action_space="categorical", num_actions=n_act, loss_function="l2",
                           alpha_init=0.3, target_entropy_weight=RATIO)
    loss.make_value_estimator(gamma=GAMMA)
    obs, nxt = torch.randn(batch_size, n_obs), torch.randn(batch_size, n_obs)
    action, reward = torch.randint(n_act, (batch_size,)), torch.randn(batch_size)
    done = torch.tensor([0, 0, 1, 0, 0, 0, 1], dtype=torch.bool)
    td = TensorDict({"observation": obs, "action": action,
                     "next": {"observation": nxt, "reward": reward[:, None], "done": done[:, None],
                              "terminated": done[:, None]}}, [batch_size])
    ref = loss(td)
    params = loss.qvalue_network_params  # torchrl draws its two heads afresh: read them back
    w, b = params["module", "weight"].detach(), params["module", "bias"].detach()

    def twin(o):
        return torch.einsum("bi,hai->hba", o, w) + b[:, None, :]

    mask = torch.ones(batch_size, n_act, dtype=torch.bool)
    ours = sac_losses(Batch(obs, mask, action, reward, nxt, mask, done.float()),
                      lambda o, m: actor_net(o).masked_fill(~m, float("-inf")),
                      twin, twin,  # target = online heads: no target update has happened
                      torch.tensor(math.log(0.3)), GAMMA, RATIO)
    assert ours.critic.item() == pytest.approx(ref["loss_qvalue"].item(), rel=1e-5)
    assert ours.actor.item() == pytest.approx(ref["loss_actor"].item(), rel=1e-5)
    assert ours.alpha.item() == pytest.approx(ref["loss_alpha"].item(), rel=1e-5)
