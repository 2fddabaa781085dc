"""FACL: one step worked by hand, the exploration, TD(lambda), the two paths, the API."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents.facl import (
    FACL,
    FACLFileError,
    FACLParams,
    LearnerArrays,
    directed_table,
    nb_begin,
    nb_step,
    random_exploration,
    ref_begin,
    ref_step,
)
from facl_nav.agents.fis import GridFIS, Partition

GOAL = "facl_nav/GoalSeeking-v0"
AVOID = "facl_nav/ObstacleAvoidance-v0"
FUSED = "facl_nav/FusedNavigation-v0"


# --- a 2-rule system worked by hand ---------------------------------------------------------

TWO_RULES = GridFIS([Partition("x", (0.0, 1.0), ("low", "high"))])
ACTIONS = np.array([[-10.0, 0.0], [10.0, 0.0]])  # two rotations (deg/s)
HAND = FACLParams(
    gamma=0.9, lam=0.5, lam_actor=0.5, rho=0.5, s_p=0.1, theta=0.0, beta0=0.1,
    beta_min=0.01, beta_max=1.0, dbd_kappa=0.01, dbd_decrease=0.2, dbd_average=0.7,
    directed=False, trace_floor=0.0,
)  # fmt: skip


def _fresh() -> LearnerArrays:
    return LearnerArrays.zeros(2, 2, 2, HAND.beta0)


def _begin(fast: bool, a: LearnerArrays, x: float, psi: np.ndarray) -> None:
    P, tab, f = HAND.kernel_vector(), directed_table(0.0, False), TWO_RULES
    if fast:
        nb_begin(np.array([x]), f.peaks_flat, f.offsets, f.strides, a.v, a.q, a.counts, a.zc,
                 a.ze, a.rules, a.phi, a.elected, a.scal, a.out, psi, P, tab, ACTIONS)  # fmt: skip
    else:
        ref_begin(f, a, np.array([x]), psi, P, tab, ACTIONS)


def _step(fast: bool, a: LearnerArrays, x: float, r: float, psi: np.ndarray, term=False, end=False):
    P, tab, f = HAND.kernel_vector(), directed_table(0.0, False), TWO_RULES
    if fast:
        nb_step(np.array([x]), r, term, end, f.peaks_flat, f.offsets, f.strides, a.v, a.q,
                a.beta, a.dbar, a.counts, a.zc, a.ze, a.rules, a.phi, a.elected, a.rules2,
                a.phi2, a.zc_tmp, a.scal, a.out, psi, P, tab, ACTIONS)  # fmt: skip
    else:
        ref_step(f, a, np.array([x]), r, term, end, psi, P, tab, ACTIONS)


@pytest.mark.parametrize("fast", [False, True])
def test_one_step_on_a_two_rule_system_worked_by_hand(fast: bool) -> None:
    a = _fresh()
    # S_0: x = 0.25 -> phi = (0.75, 0.25). All qualities 0, so s_f = 1 and eta = psi:
    # rule 0 elects action 1 (+10 deg/s), rule 1 elects action 0 (-10 deg/s).
    _begin(fast, a, 0.25, np.array([[1.0, 2.0], [3.0, 1.0]]))
    assert a.elected.tolist() == [1, 0]
    assert a.out[0] == pytest.approx(0.75 * 10 - 0.25 * 10)  # (4): 5 deg/s
    np.testing.assert_allclose(a.zc, [0.75, 0.25])  # (18) from an empty trace
    np.testing.assert_allclose(a.ze, [[0, 0.75], [0.25, 0]])  # (19)
    assert a.scal[0] == 0.0  # (1) with v = 0

    # S_1: x = 0.5 -> phi' = (0.5, 0.5), reward 1.
    _step(fast, a, 0.5, 1.0, np.ones((2, 2)))
    # (10) V_t(S_1) = 0; (12) eps = 1 + 0.9 * 0 - 0 = 1
    assert a.scal[1] == pytest.approx(1.0)
    # (11) phibar - gamma rho phi' = (0.75 - 0.225, 0.25 - 0.225) = (0.525, 0.025)
    # (13) deltabar was 0: rates unchanged; deltabar = 0.3 * delta
    np.testing.assert_allclose(a.beta, [0.1, 0.1])
    np.testing.assert_allclose(a.dbar, [0.3 * 0.525, 0.3 * 0.025])
    # (14) v = 0.1 * 1 * (0.525, 0.025); (15) q = e
    np.testing.assert_allclose(a.v, [0.0525, 0.0025])
    np.testing.assert_allclose(a.q, [[0, 0.75], [0.25, 0]])
    # (16) V_{t+1}(S_1) = 0.5 * 0.0525 + 0.5 * 0.0025
    assert a.scal[0] == pytest.approx(0.0275)
    # (20)-(22) with psi = 1: rule 0 scores (0.075, 0.825) -> 1; rule 1 (0.275, 0.025) -> 0
    assert a.elected.tolist() == [1, 0]
    # (18)/(19): decay by gamma lambda = 0.45 from the *uncorrected* trace, add phi'
    np.testing.assert_allclose(a.zc, [0.45 * 0.75 + 0.5, 0.45 * 0.25 + 0.5])
    np.testing.assert_allclose(a.ze, [[0, 0.45 * 0.75 + 0.5], [0.45 * 0.25 + 0.5, 0]])
    assert a.out[0] == pytest.approx(0.0)

    # S_2: x = 0.5 again, reward -1: the rates' sign test (13) flips to a decrease.
    zc, dbar, v = a.zc.copy(), a.dbar.copy(), a.v.copy()
    _step(fast, a, 0.5, -1.0, np.ones((2, 2)))
    eps = -1.0 + 0.9 * 0.0275 - 0.0275
    assert a.scal[1] == pytest.approx(eps)
    corrected = zc - 0.45 * 0.5
    delta = eps * corrected
    assert np.all(dbar * delta < 0)
    np.testing.assert_allclose(a.beta, [0.08, 0.08])  # beta (1 - 0.2)
    np.testing.assert_allclose(a.dbar, 0.3 * delta + 0.7 * dbar)
    np.testing.assert_allclose(a.v, v + eps * 0.08 * corrected)


@pytest.mark.parametrize("fast", [False, True])
def test_terminal_cuts_the_bootstrap_and_truncation_does_not(fast: bool) -> None:
    for terminal, expected_bootstrap in ((True, 0.0), (False, 1.0)):
        a = _fresh()
        a.v[:] = [2.0, 2.0]  # V = 2 everywhere
        _begin(fast, a, 0.25, np.ones((2, 2)))
        _step(fast, a, 0.75, 0.5, np.ones((2, 2)), term=terminal, end=True)
        assert a.scal[1] == pytest.approx(0.5 + 0.9 * 2.0 * expected_bootstrap - 2.0)


def test_increasing_rate_and_bounds() -> None:
    a = _fresh()
    _begin(False, a, 0.25, np.ones((2, 2)))
    for _ in range(200):  # the same positive surprise again and again: rates climb
        _step(False, a, 0.25, 5.0, np.ones((2, 2)))
    assert np.all(a.beta <= HAND.beta_max) and a.beta.max() == pytest.approx(HAND.beta_max)


# --- exploration --------------------------------------------------------------------------


def test_largest_noise_is_s_p_times_the_spread_of_the_qualities() -> None:
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.normal(size=7) * rng.uniform(0.1, 10)
        psi = rng.standard_exponential(7)
        s_p = rng.uniform(0.05, 1.0)
        eta = random_exploration(q, psi, s_p)
        assert eta.max() == pytest.approx(s_p * (q.max() - q.min()), rel=1e-12)
        assert np.argmax(eta) == np.argmax(psi)
    psi = rng.standard_exponential(5)
    np.testing.assert_array_equal(random_exploration(np.zeros(5), psi, 0.3), psi)


def test_directed_term_prefers_untried_actions() -> None:
    env = gym.make(AVOID)
    agent = FACL(env, seed=0, s_p=0.0)  # directed exploration only
    obs, _ = env.reset(seed=0)
    for _ in range(5):  # the same state five times: each of the 5 actions once
        agent.begin(obs)
    rules = agent.arrays.rules[agent.arrays.phi > 0]
    assert np.all(agent.arrays.counts[rules] == 1)
    np.testing.assert_allclose(directed_table(50.0)[:3], 50.0 / np.exp([0, 1, 2]))


# --- TD(lambda), the executed action ----------------------------------------------------


def test_rho_zero_is_plain_td_lambda() -> None:
    fis = GridFIS([Partition("a", (0, 1, 2), "lmh"), Partition("b", (0, 3), "nf")])
    rng = np.random.default_rng(3)
    xs = rng.uniform(-0.5, 3.5, size=(300, 2))
    rewards = rng.normal(size=300)

    def run(rho: float) -> np.ndarray:
        p = FACLParams(gamma=0.9, lam=0.8, rho=rho, beta0=0.05, delta_bar_delta=False,
                       trace_floor=0.0)  # fmt: skip
        P, tab = p.kernel_vector(), directed_table(p.theta, p.directed)
        a = LearnerArrays.zeros(fis.n_rules, 2, fis.n_slots, p.beta0)
        psi = np.ones((fis.n_slots, 2))
        ref_begin(fis, a, xs[0], psi, P, tab, ACTIONS)
        for x, r in zip(xs[1:], rewards[1:]):
            ref_step(fis, a, x, r, False, False, psi, P, tab, ACTIONS)
        return a.v

    # textbook TD(lambda) with accumulating traces on the normalised truth values
    w, z = np.zeros(fis.n_rules), np.zeros(fis.n_rules)
    feats = [fis.truth_values(x) for x in xs]
    z = feats[0].copy()
    for t in range(1, len(xs)):
        td = rewards[t] + 0.9 * w @ feats[t] - w @ feats[t - 1]
        w = w + 0.05 * td * z
        z = 0.9 * 0.8 * z + feats[t]
    np.testing.assert_allclose(run(0.0), w, rtol=1e-10, atol=1e-12)
    assert not np.allclose(run(0.5), w, atol=1e-3)  # the residual term does change it


@pytest.mark.parametrize("env_id", [GOAL, FUSED])
def test_the_executed_action_is_the_one_whose_qualities_are_updated(env_id: str) -> None:
    env = gym.make(env_id)
    agent = FACL(env, seed=4, lam_actor=0.0)
    obs, _ = env.reset(seed=4)
    action = agent.begin(obs)
    a = agent.arrays
    firing = a.phi > 0
    rules, phi, elected = a.rules[firing], a.phi[firing], a.elected[firing]
    rot = float(np.sum(phi * agent.actions[elected, 0]))
    trans = float(np.sum(phi * agent.actions[elected, 1]))
    task = env.unwrapped.task
    np.testing.assert_allclose(action, task.command_to_action(rot, trans), atol=1e-6)
    q_before = a.q.copy()
    obs, reward, term, trunc, _ = env.step(action)
    agent.step(reward, obs, term, trunc)
    changed = np.argwhere(a.q != q_before)
    assert sorted(map(tuple, changed.tolist())) == sorted(zip(rules.tolist(), elected.tolist()))
    eps = agent.last_td_error
    np.testing.assert_allclose(a.q[rules, elected] - q_before[rules, elected], eps * phi)


# --- the two paths, determinism, persistence -------------------------------------------


@pytest.mark.parametrize("env_id", [GOAL, FUSED])
def test_numba_and_numpy_paths_give_identical_runs(env_id: str) -> None:
    runs = []
    for fast in (False, True):
        agent = FACL(gym.make(env_id), seed=7, fast=fast).learn(1500)
        runs.append(agent)
    ref, fast = runs
    for name in LearnerArrays.SAVED:
        assert np.array_equal(getattr(ref.arrays, name), getattr(fast.arrays, name)), name
    assert ref.episodes == fast.episodes


def test_same_seed_same_run_and_other_seed_other_run() -> None:
    a = FACL(gym.make(FUSED), seed=11).learn(1200)
    b = FACL(gym.make(FUSED), seed=11).learn(1200)
    c = FACL(gym.make(FUSED), seed=12).learn(1200)
    assert np.array_equal(a.arrays.q, b.arrays.q) and np.array_equal(a.arrays.v, b.arrays.v)
    assert not np.array_equal(a.arrays.v, c.arrays.v)


def test_save_load_round_trip_is_exact(tmp_path) -> None:
    agent = FACL(gym.make(GOAL), seed=5).learn(800)
    path = agent.save(tmp_path / "model")
    assert path.suffix == ".npz"
    again = FACL.load(path, env=gym.make(GOAL))
    for name in LearnerArrays.SAVED:
        assert np.array_equal(getattr(agent.arrays, name), getattr(again.arrays, name)), name
    assert again.params == agent.params and again.num_timesteps == 800
    obs = np.array([[0.3, 2.0], [-1.0, 5.0], [3.0, 0.2]], dtype=np.float32)
    np.testing.assert_array_equal(
        agent.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0]
    )
    # the exploration stream is restored too: continuing gives the same run
    env1, env2 = gym.make(GOAL), gym.make(GOAL)
    agent.set_env(env1)
    agent.learn(300)
    again.set_env(env2)
    again.learn(300)
    assert np.array_equal(agent.arrays.q, again.arrays.q)
    # without an env it still predicts
    alone = FACL.load(tmp_path / "model")
    assert alone.env is None and alone.predict(obs[0], deterministic=True)[0].shape == (2,)
    with np.load(path, allow_pickle=False) as data:  # no pickle needed anywhere
        assert json.loads(str(data["meta"]))["task"] == "goal_seeking"


def test_load_refuses_foreign_corrupt_and_mismatched_files(tmp_path) -> None:
    path = FACL(gym.make(GOAL), seed=0).save(tmp_path / "goal.npz")
    with pytest.raises(FACLFileError, match="goal_seeking"):
        FACL.load(path, env=gym.make(FUSED))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(FACLFileError):
        FACL.load(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(FACLFileError):
        FACL.load(other)
    with pytest.raises(FACLFileError, match="no FACL model"):
        FACL.load(tmp_path / "missing.npz")
    # a model whose arrays do not fit its header
    with np.load(path, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files}
    content["q"] = np.zeros((3, 3))
    broken = tmp_path / "broken.npz"
    np.savez(broken, **content)
    with pytest.raises(FACLFileError, match="'q'"):
        FACL.load(broken)


def _rewrite(path, out, meta_change=None, **arrays):
    """A copy of the model at ``path`` with header keys changed (None: removed) and arrays
    replaced."""
    with np.load(path, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files}
    meta = json.loads(str(content["meta"]))
    for key, value in (meta_change or {}).items():
        if value is None:
            meta.pop(key)
        else:
            meta[key] = value
    content["meta"] = np.array(json.dumps(meta))
    content.update(arrays)
    np.savez(out, **content)
    return out


@pytest.mark.parametrize("key", ["task", "observation_names", "params", "task_config"])
def test_load_names_a_missing_header_key(tmp_path, key) -> None:
    path = FACL(gym.make(FUSED), seed=0).save(tmp_path / "m.npz")
    damaged = _rewrite(path, tmp_path / "d.npz", {key: None})
    with pytest.raises(FACLFileError, match=f"lacks \\['{key}'\\]"):
        FACL.load(damaged)


def test_load_refuses_wrong_header_types_and_missing_arrays(tmp_path) -> None:
    path = FACL(gym.make(FUSED), seed=0).save(tmp_path / "m.npz")
    with pytest.raises(FACLFileError, match="wrong type.*num_timesteps"):
        FACL.load(_rewrite(path, tmp_path / "a.npz", {"num_timesteps": "many"}))
    with np.load(path, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files if k != "ze"}
    np.savez(tmp_path / "b.npz", **content)
    with pytest.raises(FACLFileError, match="lacks the arrays \\['ze'\\]"):
        FACL.load(tmp_path / "b.npz")


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_load_refuses_a_non_finite_model(tmp_path, value) -> None:
    agent = FACL(gym.make(FUSED), seed=0)
    path = agent.save(tmp_path / "m.npz")
    q = np.full_like(agent.arrays.q, value)
    with pytest.raises(FACLFileError, match="'q' has 1080 non-finite"):
        FACL.load(_rewrite(path, tmp_path / "nan.npz", q=q))
    v = agent.arrays.v.copy()
    v[7] = value
    with pytest.raises(FACLFileError, match="'v' has 1 non-finite"):
        FACL.load(_rewrite(path, tmp_path / "v.npz", v=v))


def test_load_of_random_bytes_says_what_a_model_is(tmp_path) -> None:
    junk = tmp_path / "junk.npz"
    junk.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(FACLFileError, match="not a FACL model file") as info:
        FACL.load(junk)
    assert "pickle" not in str(info.value)
    pickled = tmp_path / "objects.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FACLFileError) as info:
        FACL.load(pickled)
    assert "pickle" not in str(info.value)


# --- presets, errors, predict ----------------------------------------------------------


def test_the_kernels_read_named_parameter_slots() -> None:
    import importlib
    import inspect
    import pkgutil
    import re

    from facl_nav.agents import facl as module
    from facl_nav.agents.facl import kernels as slots

    p = FACLParams(
        gamma=0.8, lam=0.7, lam_actor=0.6, rho=0.5, s_p=0.4, dbd_kappa=0.03, dbd_decrease=0.2,
        dbd_average=0.7, beta_min=0.001, beta0=0.01, beta_max=0.05, trace_floor=1e-9,
        actor_lr=0.9,
    )  # fmt: skip
    expected = {
        "_P_GAMMA": 0.8, "_P_GL": 0.8 * 0.7, "_P_GLA": 0.8 * 0.6, "_P_GRHO": 0.8 * 0.5,
        "_P_SP": 0.4, "_P_KAPPA": 0.03, "_P_DEC": 0.8, "_P_AVG": 0.7, "_P_1MAVG": 1.0 - 0.7,
        "_P_BMIN": 0.001, "_P_BMAX": 0.05, "_P_FLOOR": 1e-9, "_P_ALR": 0.9, "_P_DBD": 1.0,
    }  # fmt: skip
    vector = p.kernel_vector()
    assert len(vector) == slots._P_SIZE == len(expected)
    assert sorted(getattr(slots, name) for name in expected) == list(range(len(expected)))
    for name, value in expected.items():
        assert vector[getattr(slots, name)] == value, name
    assert FACLParams(residual=False).kernel_vector()[slots._P_GRHO] == 0.0
    assert FACLParams(delta_bar_delta=False).kernel_vector()[slots._P_DBD] == 0.0
    # every module of the package (the kernels, the reference step, the parameters)
    for info in pkgutil.iter_modules(module.__path__):
        source = inspect.getsource(importlib.import_module(f"{module.__name__}.{info.name}"))
        assert not re.search(r"\bP\[\d", source), f"a bare index into P in {info.name}"


def test_presets_and_overrides() -> None:
    goal = FACL(gym.make(GOAL))
    assert (goal.params.theta, goal.params.lam, goal.params.lam_actor) == (50.0, 0.9, 0.9)
    assert (goal.params.rho, goal.params.s_p, goal.params.gamma) == (0.5, 0.1, 0.9)
    fused = FACL(gym.make(FUSED))
    assert (fused.params.theta, fused.params.s_p, fused.params.rho) == (20.0, 0.9, 0.5)
    assert fused.n_rules == 216 and fused.n_actions == 5 and goal.n_actions == 21
    assert FACL(gym.make(FUSED), gamma=0.8, residual=False).params.gamma == 0.8
    with pytest.raises(TypeError, match="unknown FACL parameter"):
        FACL(gym.make(GOAL), lamda=0.5)
    with pytest.raises(ValueError, match="gamma"):
        FACL(gym.make(GOAL), gamma=1.5)


def test_wrong_envs_are_refused() -> None:
    with pytest.raises(TypeError, match="facl-nav envs"):
        FACL(gym.make("CartPole-v1"))
    with pytest.raises(TypeError, match="continuous"):
        FACL(gym.make(GOAL, action_type="discrete"))


def test_predict_single_batch_and_bad_shapes() -> None:
    env = gym.make(FUSED)
    agent = FACL(env, seed=0).learn(300)
    obs, _ = env.reset(seed=1)
    action, state = agent.predict(obs, deterministic=True)
    assert action.shape == (1,) and action.dtype == np.float32 and state is None
    batch = np.stack([obs, obs, obs])
    actions, _ = agent.predict(batch, deterministic=True)
    assert actions.shape == (3, 1) and np.all(actions == action)
    assert env.action_space.contains(action)
    with pytest.raises(ValueError, match="shape"):
        agent.predict(obs[:3])
    with pytest.raises(ValueError, match="NaN"):
        agent.predict(np.full(6, np.nan))
    before = {name: getattr(agent.arrays, name).copy() for name in LearnerArrays.SAVED}
    rng_state = agent.rng.bit_generator.state
    stochastic, _ = agent.predict(np.repeat(batch, 30, axis=0))  # predicting learns nothing
    assert len(np.unique(stochastic)) > 1, "the stochastic election should explore"
    for name, array in before.items():
        assert np.array_equal(getattr(agent.arrays, name), array), name
    assert agent.rng.bit_generator.state == rng_state


def test_evaluating_during_training_does_not_change_what_is_learned() -> None:
    plain = FACL(gym.make(FUSED), seed=3).learn(200).learn(200)
    probed = FACL(gym.make(FUSED), seed=3).learn(200)
    obs, _ = gym.make(FUSED).reset(seed=9)
    probed.predict(np.stack([obs] * 50), deterministic=False)
    probed.predict(obs, deterministic=True)
    probed.learn(200)
    assert probed.num_timesteps == plain.num_timesteps == 400
    assert np.array_equal(probed.arrays.q, plain.arrays.q)
    assert np.array_equal(probed.arrays.v, plain.arrays.v)


def test_sb3_evaluate_policy_runs_on_facl() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make(GOAL)
    agent = FACL(env, seed=0).learn(500)
    mean, std = evaluate_policy(agent, gym.make(GOAL), n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and np.isfinite(std)


def test_learn_callback_can_stop_and_progress_bar_runs(capsys) -> None:
    seen = []

    def cb(locals_, globals_):
        seen.append(locals_["reward"])
        return len(seen) < 50

    agent = FACL(gym.make(GOAL), seed=0).learn(1000, callback=cb, progress_bar=True)
    assert len(seen) == 50 and agent.num_timesteps == 50
    err = capsys.readouterr().err  # tqdm draws on stderr
    assert f"FACL {GOAL}:" in err and " 50/1000 [" in err, err  # the steps it took
    # a run to its end shows the bar full
    FACL(gym.make(GOAL), seed=0).learn(1200, progress_bar=True)
    err = capsys.readouterr().err
    assert "100%" in err and "1200/1200 [" in err, err
    FACL(gym.make(GOAL), seed=0).learn(10)  # no bar unless asked
    assert capsys.readouterr().err == ""


def _goal_success(agent: FACL, episodes: int) -> float:
    """Greedy success rate on held-out goal-seeking episodes (reset seeds 100000 + k)."""
    env = gym.make(GOAL)
    wins = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=100_000 + k)
        for _ in range(1000):
            obs, _, terminated, truncated, info = env.step(agent.predict(obs, True)[0])
            if terminated or truncated:
                break
        wins += bool(info["is_success"])
    return wins / episodes


def test_goal_seeking_learns_with_the_defaults() -> None:
    # The defaults (slow critic rates, rho_b peaks around the goal radius) learn goal
    # seeking in 20,000 steps; the earlier ones (beta from 0.05 up to 0.5, rho_b at 0.5 /
    # 3 m) let rules lock into standing still or creeping short of the goal (RESULTS.md).
    agent = FACL(gym.make(GOAL), seed=0)
    agent.learn(20_000)
    assert _goal_success(agent, 10) >= 0.9
