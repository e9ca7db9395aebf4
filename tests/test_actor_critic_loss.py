"""HGATActorCriticLoss on hand-made batches: eq. 15–17, terminal and dead agents, gradients, soft updates."""
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from tensordict.utils import unravel_key
from torchrl.envs import TransformedEnv
from torchrl.objectives import SoftUpdate

from torchrl_hgat.envs import PredatorPreyEnv
from torchrl_hgat.modules import HGATActor, HGATCritic, eps_categorical_policy, make_recurrent_transform
from torchrl_hgat.objectives import HGATActorCriticLoss

LN2 = math.log(2.0)


class Linear(TensorDictModule):
    """out(s) = W s for group ``g``: a transparent actor (``"logits"``) or critic (``"action_value"``)."""

    def __init__(self, out, weight, group="uav"):
        weight = torch.as_tensor(weight, dtype=torch.float32)
        linear = torch.nn.Linear(weight.shape[1], weight.shape[0], bias=False)
        with torch.no_grad():
            linear.weight.copy_(weight)
        super().__init__(linear, in_keys=[(group, "state")], out_keys=[(group, out)])
        self.group = group


def batch(state, action, reward, next_state, terminated, group="uav", alive=None, next_alive=None):
    """One-world-per-row transitions: state ``[B, n_a, d]``, action ``[B, n_a]``, reward ``[B, n_a]``."""
    action = torch.as_tensor(action)
    B, n = action.shape
    cur = {"state": torch.as_tensor(state), "action": action}
    nxt = {"state": torch.as_tensor(next_state), "reward": torch.as_tensor(reward).unsqueeze(-1)}
    if alive is not None:
        cur["alive"], nxt["alive"] = torch.as_tensor(alive), torch.as_tensor(next_alive)
    return TensorDict({group: TensorDict(cur, [B, n]),
                       "next": TensorDict({group: TensorDict(nxt, [B, n]),
                                           "terminated": torch.as_tensor(terminated)}, [B])}, [B])


# Online actor: logits = (s0, s1, 0); online critic: Q = (s0, s1, s0 + s1).
ACTOR_W = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]
CRITIC_W = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
# Target actor: logits' = (0, s0', 0); target critic: Q' = (2 s0', 2 s1', 0).
TARGET_ACTOR_W = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]
TARGET_CRITIC_W = [[2.0, 0.0], [0.0, 2.0], [0.0, 0.0]]


def setup(gamma=0.5, group="uav", distinct_targets=True, **kwargs):
    actor, critic = Linear("logits", ACTOR_W, group), Linear("action_value", CRITIC_W, group)
    loss = HGATActorCriticLoss(actor, critic, gamma=gamma, **kwargs)
    if distinct_targets:  # so that the target networks are really the ones used for y
        with torch.no_grad():
            loss.target_actor_network_params.flatten_keys()["module.weight"].copy_(torch.tensor(TARGET_ACTOR_W))
            loss.target_critic_network_params.flatten_keys()["module.weight"].copy_(torch.tensor(TARGET_CRITIC_W))
    return loss


def softmax(logits):
    z = [math.exp(x) for x in logits]
    return [x / sum(z) for x in z]


def actor_terms(logits, q):
    """Hand-computed (pi, b, entropy) of one agent from its logits and Q-values."""
    pi = softmax(logits)
    b = sum(p * v for p, v in zip(pi, q))
    return pi, b, -sum(p * math.log(p) for p in pi)


def test_losses_equal_the_formulas():
    loss = setup()
    # agent 0: s = (1, 2), a = 2, r = 1, s' = (ln 2, 1); agent 1: s = (3, -1), a = 0, r = -1, s' = (0, -2)
    td = batch([[[1.0, 2.0], [3.0, -1.0]]], [[2, 0]], [[1.0, -1.0]], [[[LN2, 1.0], [0.0, -2.0]]], [[False]])
    out = loss(td)
    # Critic target, eq. 15: pi'(s') = softmax(0, s0', 0), Q'(s') = (2 s0', 2 s1', 0).
    #   agent 0: pi' = (1/4, 1/2, 1/4), Q' = (2 ln 2, 2, 0) -> E[Q'] = ln 2 / 2 + 1
    #   agent 1: pi' = (1/3, 1/3, 1/3), Q' = (0, -4, 0)     -> E[Q'] = -4/3
    y = [1.0 + 0.5 * (LN2 / 2 + 1.0), -1.0 + 0.5 * (-4.0 / 3.0)]
    # Online: agent 0 logits (1, 2, 0), Q (1, 2, 3), a = 2; agent 1 logits (3, -1, 0), Q (3, -1, 2), a = 0.
    q_chosen = [3.0, 3.0]
    (_, b0, h0), (_, b1, h1) = actor_terms([1.0, 2.0, 0.0], [1.0, 2.0, 3.0]), \
        actor_terms([3.0, -1.0, 0.0], [3.0, -1.0, 2.0])
    # Baseline, eq. 17, written out for agent 0: b = (e·1 + e²·2 + 1·3) / (e + e² + 1).
    e = math.e
    assert b0 == pytest.approx((e * 1 + e**2 * 2 + 3) / (e + e**2 + 1))
    assert out["loss_critic"].item() == pytest.approx(((y[0] - 3.0) ** 2 + (y[1] - 3.0) ** 2) / 2)
    # Eq. 16 as an exact expectation over the current policy: sum_a pi(a) (Q(a) - b) = 0 by construction.
    assert out["loss_actor"].item() == pytest.approx(0.0, abs=1e-6)
    assert out["loss_entropy"].item() == 0.0  # entropy_coef = 0: the paper's objective
    assert out["entropy"].item() == pytest.approx((h0 + h1) / 2)
    assert out["policy_gap"].item() == pytest.approx(((3.0 - b0) + (3.0 - b1)) / 2)
    assert out["q_value"].item() == pytest.approx(sum(q_chosen) / 2)
    assert out["td_error"].item() == pytest.approx((abs(y[0] - 3.0) + abs(y[1] - 3.0)) / 2)
    for key in ("entropy", "policy_gap", "q_value", "td_error"):
        assert not out[key].requires_grad
    assert out["loss_actor"].requires_grad and out["loss_critic"].requires_grad


def hand_actor_gradient(states, logits, qs, n_live, scale=1.0):
    """d loss_actor / d W of the linear actor, by hand: for agent i with logits z = W s_i,
    d/dz_k [-sum_a pi_a (Q_a - b)] / n = -pi_k (Q_k - b) / n (b is a constant and sum_a pi_a (Q_a - b) = 0),
    and d z_k / d W[k, j] = s_i[j]."""
    grad = [[0.0] * len(states[0]) for _ in logits[0]]
    for s, z, q in zip(states, logits, qs):
        pi, b, _ = actor_terms(z, q)
        for k in range(len(z)):
            for j in range(len(s)):
                grad[k][j] += -pi[k] * (q[k] - b) / n_live / scale * s[j]
    return torch.tensor(grad)


def test_actor_gradient_is_the_exact_expectation_of_eq_16():
    loss = setup()
    states = [[1.0, 2.0], [3.0, -1.0]]
    td = batch([states], [[2, 0]], [[1.0, -1.0]], [[[LN2, 1.0], [0.0, -2.0]]], [[False]])
    logits = [[1.0, 2.0, 0.0], [3.0, -1.0, 0.0]]
    qs = [[1.0, 2.0, 3.0], [3.0, -1.0, 2.0]]
    grad = _grads(loss(td)["loss_actor"], loss.actor_network_params)[("module", "weight")]
    torch.testing.assert_close(grad, hand_actor_gradient(states, logits, qs, 2))
    # The replayed actions do not matter: the expectation is over pi, not over the actions in the buffer.
    td["uav", "action"] = torch.tensor([[0, 1]])
    torch.testing.assert_close(_grads(loss(td)["loss_actor"], loss.actor_network_params)[("module", "weight")], grad)


def test_normalized_advantage_and_entropy_bonus():
    loss = setup(entropy_coef=0.5, normalize_advantage=True)
    states = [[1.0, 2.0], [3.0, -1.0]]
    td = batch([states], [[2, 0]], [[1.0, -1.0]], [[[LN2, 1.0], [0.0, -2.0]]], [[False]])
    logits = [[1.0, 2.0, 0.0], [3.0, -1.0, 0.0]]
    qs = [[1.0, 2.0, 3.0], [3.0, -1.0, 2.0]]
    # sigma = mean over agents of the (unbiased) std of Q over actions: std(1, 2, 3) = 1, std(3, -1, 2) = sqrt(13/3)
    sigma = (1.0 + math.sqrt(13.0 / 3.0)) / 2
    out = loss(td)
    grad = _grads(out["loss_actor"], loss.actor_network_params)[("module", "weight")]
    torch.testing.assert_close(grad, hand_actor_gradient(states, logits, qs, 2, scale=sigma))
    h = [actor_terms(z, q)[2] for z, q in zip(logits, qs)]
    assert out["loss_entropy"].item() == pytest.approx(-0.5 * sum(h) / 2)
    # The entropy bonus pushes pi towards uniform: a step against its gradient raises the entropy.
    w = loss.actor_network_params.get(("module", "weight"))
    g = _grads(out["loss_entropy"], loss.actor_network_params)[("module", "weight")]
    with torch.no_grad():
        w.sub_(0.1 * g)
    assert loss(td)["entropy"].item() > out["entropy"].item()
    with pytest.raises(ValueError, match="entropy_coef"):
        setup(entropy_coef=-0.1)


def test_l1_loss_function():
    loss = setup(loss_function="l1")
    td = batch([[[1.0, 2.0]]], [[2]], [[1.0]], [[[0.0, 0.0]]], [[False]])
    # Q' = 0 at s' = 0 -> y = 1; Q(s, 2) = 3
    assert loss(td)["loss_critic"].item() == pytest.approx(2.0)


def test_terminated_transitions_do_not_bootstrap():
    loss = setup()
    # Two worlds, one agent each, same transition; only world 0 is terminated (root flag expanded to agents).
    # s' = (ln 2, 1): E[Q'] = ln 2 / 2 + 1 (see above); s = (1, 0), a = 0 -> Q = 1.
    td = batch([[[1.0, 0.0]], [[1.0, 0.0]]], [[0], [0]], [[2.0], [2.0]], [[[LN2, 1.0]], [[LN2, 1.0]]],
               [[True], [False]])
    y = [2.0, 2.0 + 0.5 * (LN2 / 2 + 1.0)]
    out = loss(td)
    assert out["loss_critic"].item() == pytest.approx(((y[0] - 1.0) ** 2 + (y[1] - 1.0) ** 2) / 2)
    assert loss(td[:1])["loss_critic"].item() == pytest.approx((2.0 - 1.0) ** 2)


def test_dead_agents_contribute_no_loss_and_dying_is_terminal():
    loss = setup(group="prey")
    td = batch([[[1.0, 0.0], [100.0, -100.0], [0.0, 1.0]]], [[0, 1, 1]], [[0.0, 7.0, -10.0]],
               [[[LN2, 1.0], [100.0, 100.0], [9.0, 9.0]]], [[False]], group="prey",
               alive=[[True, False, True]], next_alive=[[True, False, False]])
    out = loss(td)
    # Agent 0 lives: y = 0 + 0.5 (ln 2 / 2 + 1), Q(s, 0) = 1. Agent 1 is dead: no loss.
    # Agent 2 dies at t+1: y = r = -10, Q(s, 1) = 1.
    y0, y2 = 0.5 * (LN2 / 2 + 1.0), -10.0
    assert out["loss_critic"].item() == pytest.approx(((y0 - 1.0) ** 2 + (y2 - 1.0) ** 2) / 2)
    _, b0, h0 = actor_terms([1.0, 0.0, 0.0], [1.0, 0.0, 1.0])
    _, b2, h2 = actor_terms([0.0, 1.0, 0.0], [0.0, 1.0, 1.0])
    assert out["entropy"].item() == pytest.approx((h0 + h2) / 2)
    assert out["policy_gap"].item() == pytest.approx(((1.0 - b0) + (1.0 - b2)) / 2)
    grad = _grads(out["loss_actor"], loss.actor_network_params)[("module", "weight")]
    torch.testing.assert_close(grad, hand_actor_gradient([[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                                                         [[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]], 2))
    assert out["q_value"].item() == pytest.approx(1.0)
    # The dead agent's inputs do not change anything.
    td["prey", "state"][0, 1] = torch.tensor([-5.0, 3.0])
    td["next", "prey", "reward"][0, 1] = -1000.0
    again = loss(td)
    for key in loss.out_keys:
        assert again[key].item() == pytest.approx(out[key].item())
    # All agents dead: zero losses, not NaN.
    td["prey", "alive"][:] = False
    assert all(v.item() == 0.0 for v in loss(td).values())


def _grads(value, params):
    names = list(params.keys(True, True))
    grads = torch.autograd.grad(value, [params.get(k) for k in names], retain_graph=True, allow_unused=True)
    return dict(zip(names, grads))


def test_actor_loss_reaches_only_the_actor_and_critic_loss_only_the_critic():
    loss = setup()
    td = batch(torch.randn(4, 3, 2), torch.randint(0, 3, (4, 3)), torch.randn(4, 3), torch.randn(4, 3, 2),
               torch.zeros(4, 1, dtype=torch.bool))
    out = loss(td)
    for name, online, other in (("loss_actor", loss.actor_network_params, loss.critic_network_params),
                                ("loss_critic", loss.critic_network_params, loss.actor_network_params)):
        assert all(g is not None and g.abs().sum() > 0 for g in _grads(out[name], online).values()), name
        assert all(g is None or (g == 0).all() for g in _grads(out[name], other).values()), name
    for target in (loss.target_actor_network_params, loss.target_critic_network_params):
        assert not any(p.requires_grad for p in target.values(True, True))
    # The actor gradient is -E_{a~pi}[grad log pi(a) (Q(a) - b)] with Q and b constants (eq. 16): check it
    # against autograd on the score-function form summed over every action, weighted by pi.
    W = torch.tensor(ACTOR_W, requires_grad=True)
    s = td["uav", "state"]
    with torch.no_grad():
        q = s @ torch.tensor(CRITIC_W).T
        pi = torch.softmax(s @ torch.tensor(ACTOR_W).T, -1)
        adv = q - (pi * q).sum(-1, keepdim=True)
    (-(pi * torch.log_softmax(s @ W.T, -1) * adv).sum(-1).mean()).backward()
    torch.testing.assert_close(_grads(out["loss_actor"], loss.actor_network_params)[("module", "weight")], W.grad)


def test_soft_update_moves_both_targets_by_tau():
    loss = setup(distinct_targets=False)
    updater = SoftUpdate(loss, tau=0.01)  # copies online -> target at init
    names = (("actor_network_params", "target_actor_network_params"),
             ("critic_network_params", "target_critic_network_params"))
    with torch.no_grad():  # move the online networks away from the targets
        for source, _ in names:
            for p in getattr(loss, source).values(True, True):
                p.add_(torch.arange(p.numel(), dtype=p.dtype).reshape(p.shape) + 1.0)
    before = {t: getattr(loss, t).clone() for _, t in names}
    updater.step()
    for source, target in names:
        for key, online in getattr(loss, source).items(True, True):
            old, new = before[target].get(key), getattr(loss, target).get(key)
            assert not torch.equal(old, new)
            torch.testing.assert_close(new, old + 0.01 * (online.data - old), rtol=1e-6, atol=1e-7)


def test_set_keys_and_bad_arguments():
    loss = setup(group="prey")
    td = batch([[[1.0, 0.0]]], [[0]], [[2.0]], [[[LN2, 1.0]]], [[True]], group="prey")
    loss.set_keys(reward=("prey", "shaped_reward"), action=("prey", "my_action"))
    assert ("next", "prey", "shaped_reward") in [unravel_key(k) for k in loss.in_keys]
    td["next", "prey", "shaped_reward"] = torch.full((1, 1, 1), 5.0)
    td["prey", "my_action"] = torch.tensor([[1]])
    # Terminated: y = 5, Q(s, 1) = 0.
    assert loss(td)["loss_critic"].item() == pytest.approx(25.0)
    actor, critic = Linear("logits", ACTOR_W), Linear("action_value", CRITIC_W)
    with pytest.raises(ValueError, match="loss_function"):
        HGATActorCriticLoss(actor, critic, loss_function="huber")
    with pytest.raises(ValueError, match="gamma"):
        HGATActorCriticLoss(actor, critic, gamma=1.5)
    with pytest.raises(ValueError, match="gamma"):
        HGATActorCriticLoss(actor, critic, gamma=-0.1)
    with pytest.raises(ValueError, match="group"):
        HGATActorCriticLoss(actor, Linear("action_value", CRITIC_W, group="prey"))


def test_real_hgat_actor_and_critic_on_a_predator_prey_rollout():
    torch.manual_seed(0)
    env = PredatorPreyEnv(num_envs=2, seed=0)
    actor = HGATActor.from_env(env, group="prey", hidden=32, hidden_key="actor_hidden")
    critic = HGATCritic.from_env(env, group="prey", hidden=32, hidden_key="critic_hidden")
    tenv = TransformedEnv(env, make_recurrent_transform(env, actor, critic))
    prey_policy = eps_categorical_policy(actor, eps_init=0.3)
    predator_action = env.full_action_spec["predator", "action"]

    def policy(td):
        td = critic(prey_policy(td))  # the critic's GRU state advances with the transition too
        td.set(("predator", "action"), predator_action.rand())
        return td

    with torch.no_grad():
        data = tenv.rollout(4, policy, auto_cast_to_device=False)
    loss = HGATActorCriticLoss(actor, critic, gamma=0.95)
    for key in (("prey", "actor_hidden"), ("prey", "critic_hidden"),
                ("next", "prey", "actor_hidden"), ("next", "prey", "critic_hidden")):
        assert key in [unravel_key(k) for k in loss.in_keys]
    out = loss(data)
    assert all(torch.isfinite(v) for v in out.values())
    assert all(g is None for g in _grads(out["loss_actor"], loss.critic_network_params).values())
    (out["loss_actor"] + out["loss_critic"]).backward()
    for params in (loss.actor_network_params, loss.critic_network_params):
        for key, p in params.items(True, True):
            assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, key
