"""FACL's greedy readouts: the paper's weighted sum (4) and the consensus, worked by hand."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents.facl import (
    DIRECTED_HORIZON,
    FACL,
    FACLParams,
    consensus_action,
    nb_act,
    nb_consensus,
)
from facl_nav.agents.fis import GridFIS, Partition

TWO_RULES = GridFIS([Partition("x", (0.0, 1.0), ("low", "high"))])
ACTIONS = np.array([[-20.0, 0.0], [0.0, 0.0], [20.0, 0.0]])  # three rotations (deg/s)
# Rule 0 prefers -20 (a turn one way), rule 1 prefers +20 (the other way); both value
# going straight on least.
Q = np.array([[10.0, -5.0, 8.0], [7.0, -5.0, 9.0]])


def _weighted(x: float) -> float:
    f = TWO_RULES
    rules, phi = np.zeros(f.n_slots, np.int64), np.zeros(f.n_slots)
    elected, out = np.zeros(f.n_slots, np.int64), np.zeros(2)
    nb_act(np.array([x]), f.peaks_flat, f.offsets, f.strides, Q, np.zeros(Q.shape, np.int64),
           rules, phi, elected, out, np.ones((f.n_slots, 3)), 0.0, np.zeros(1), ACTIONS,
           True)  # fmt: skip
    return float(out[0])


def _consensus(x: float) -> float:
    f = TWO_RULES
    rules, phi, out = np.zeros(f.n_slots, np.int64), np.zeros(f.n_slots), np.zeros(2)
    nb_consensus(np.array([x]), f.peaks_flat, f.offsets, f.strides, Q, rules, phi, ACTIONS, out)
    return float(out[0])


def test_the_weighted_sum_cancels_opposite_turns_and_the_consensus_does_not() -> None:
    # x = 0.5: phi = (0.5, 0.5). (4): 0.5 * -20 + 0.5 * +20 = 0, no turn at all.
    assert _weighted(0.5) == pytest.approx(0.0)
    # Consensus: sum_i phi_i q_i(u) = (8.5, -5, 8.5): a tie, the first (-20) wins.
    assert _consensus(0.5) == -20.0
    # x = 0.6: phi = (0.4, 0.6): -20 scores 0.4 * 10 + 0.6 * 7 = 8.2, +20 0.4 * 8 + 0.6 * 9 = 8.6
    assert _consensus(0.6) == 20.0
    assert _weighted(0.6) == pytest.approx(0.4 * -20 + 0.6 * 20)  # 4 deg/s
    # x = 0.3: phi = (0.7, 0.3): -20 scores 9.1, +20 8.3 -> -20
    assert _consensus(0.3) == -20.0
    for x in (0.0, 0.3, 0.5, 0.6, 1.0):  # the numpy reference agrees
        k = consensus_action(TWO_RULES, Q, ACTIONS, np.array([x]))
        assert ACTIONS[k, 0] == _consensus(x)


def test_greedy_readout_is_a_parameter_that_predict_follows_and_a_model_keeps(tmp_path) -> None:
    env_id = "facl_nav/FusedNavigation-v1"
    agent = FACL(gym.make(env_id), seed=1, greedy_readout="consensus").learn(2000)
    env = gym.make(env_id)
    task = env.unwrapped.task
    obs, _ = env.reset(seed=3)
    batch = [obs]
    for _ in range(50):
        obs, *_ = env.step(agent.predict(obs, deterministic=True)[0])
        batch.append(obs)
    got = agent.predict(np.stack(batch), deterministic=True)[0]
    want = [
        task.command_to_action(*agent.actions[consensus_action(agent.fis, agent.arrays.q,
                                                               agent.actions, o)])
        for o in batch
    ]  # fmt: skip
    np.testing.assert_allclose(got, np.stack(want))
    path = tmp_path / "m.npz"
    agent.save(path)
    assert FACL.load(path).params.greedy_readout == "consensus"
    # exploration (deterministic=False) is the paper's election either way, not consensus
    # (worked by hand in test_exploration_is_the_papers_election_under_the_consensus_readout)
    assert agent.predict(batch[0], deterministic=False)[0].shape == (1,)
    with pytest.raises(ValueError, match="greedy_readout must be one of weighted, consensus"):
        FACLParams(greedy_readout="vote")


class _FixedPsi:
    """A stand-in for ``FACL.predict_rng`` whose Exp(1) draws are given."""

    def __init__(self, psi: np.ndarray) -> None:
        self.psi = psi

    def standard_exponential(self, size: tuple[int, ...]) -> np.ndarray:
        assert tuple(size) == self.psi.shape
        return self.psi.copy()


def _two_rule_agent(**params: float | bool) -> FACL:
    """A consensus-readout FACL of two rules (min_d30_d10 near 0 m / far 1 m) and five
    rotations. Rule 0 prefers -20, rule 1 +20; both value the other turns least. Rule 1
    never elected -20 (its count is 0); every other count is past the directed horizon.
    Its exploration draws psi = (1, 1, 1, 1, 4) for rule 0 and all ones for rule 1."""
    fis = GridFIS([Partition("min_d30_d10", (0.0, 1.0), ("near", "far"), "m")])
    agent = FACL(
        gym.make("facl_nav/ObstacleAvoidance-v0"), seed=0, fis=fis,
        greedy_readout="consensus", **params,
    )  # fmt: skip
    assert agent.actions[:, 0].tolist() == [-20.0, -10.0, 0.0, 10.0, 20.0]
    a = agent.arrays
    a.q[:] = [[10.0, -5.0, -5.0, -5.0, 8.0], [7.0, -5.0, -5.0, -5.0, 9.0]]
    a.counts[:] = DIRECTED_HORIZON
    a.counts[1, 0] = 0
    agent.predict_rng = _FixedPsi(np.array([[1.0, 1, 1, 1, 4], [1.0, 1, 1, 1, 1]]))
    return agent


def test_exploration_is_the_papers_election_under_the_consensus_readout() -> None:
    """predict(deterministic=False) elects one action per rule by (20) (quality + random
    term (21)-(22) + directed term (24)) and sums the elected actions by (4), whatever the
    greedy readout; worked by hand."""
    obs = np.array([5.0, 0.6, 5.0, 5.0])  # x = 0.6: phi = (0.4, 0.6)
    agent = _two_rule_agent(s_p=0.4, theta=3.0)
    counts = agent.arrays.counts.copy()
    # Greedy, consensus: -20 scores 0.4 * 10 + 0.6 * 7 = 8.2, +20 0.4 * 8 + 0.6 * 9 = 8.6.
    assert agent.predict(obs, deterministic=True)[0][0] == pytest.approx(20.0 / 20)
    # Exploring. Rule 0: s_f = 0.4 * (10 - -5) / 4 = 1.5 (21); -20 scores 10 + 1.5 = 11.5,
    # +20 8 + 1.5 * 4 = 14: elects +20. Rule 1: s_f = 0.4 * (9 - -5) / 1 = 5.6; -20 scores
    # 7 + 5.6 + theta / e^0 = 15.6, +20 9 + 5.6 = 14.6: elects -20.
    # (4): 0.4 * 20 + 0.6 * -20 = -4 deg/s.
    assert agent.predict(obs, deterministic=False)[0][0] == pytest.approx(-4.0 / 20)
    np.testing.assert_array_equal(agent.arrays.counts, counts)  # read, not changed
    # Without the random and directed terms each rule elects its best, and (4) gives
    # 0.4 * -20 + 0.6 * 20 = 4 deg/s: the paper's greedy readout, still not the consensus.
    agent = _two_rule_agent(s_p=0.0, directed=False)
    assert agent.predict(obs, deterministic=False)[0][0] == pytest.approx(4.0 / 20)


def test_each_preset_reads_the_greedy_policy_its_own_way() -> None:
    """v0 and goal seeking: the paper's (4); avoidance v1: the commitment under 0.45 m;
    fusion v1: the escape (each measured, benchmarks/RESULTS.md)."""
    assert FACL(gym.make("facl_nav/ObstacleAvoidance-v1")).params.commit_front_m == 0.45
    for env_id, readout in (
        ("facl_nav/FusedNavigation-v1", "escape"),
        ("facl_nav/FusedNavigation-v0", "weighted"),
        ("facl_nav/GoalSeeking-v1", "weighted"),
        ("facl_nav/ObstacleAvoidance-v1", "committed"),
        ("facl_nav/ObstacleAvoidance-v0", "weighted"),
    ):
        assert FACL(gym.make(env_id)).params.greedy_readout == readout, env_id


def test_a_benchmark_run_identity_leaves_out_the_readout_at_the_papers_value() -> None:
    """Runs recorded before the parameter existed keep their ids (their readout was (4))."""
    from facl_nav.bench.agents import get_agent

    describe = get_agent("facl").describe
    params = describe("facl_nav/FusedNavigation-v0")["params"]
    assert "greedy_readout" not in params and "commit_front_m" not in params
    assert params["s_p"] == 0.9
    # the fused v1 preset's escape readout makes new runs
    assert describe("facl_nav/FusedNavigation-v1")["params"]["greedy_readout"] == "escape"
