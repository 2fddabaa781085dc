"""The search spaces of ``facl-nav tune``: one sampler per agent.

The Stable-Baselines3 spaces follow rl-baselines3-zoo's ``rl_zoo3/hyperparams_opt.py``
(DLR-RM/rl-baselines3-zoo, ``sample_ppo_params``, ``sample_a2c_params``,
``sample_dqn_params``, ``sample_sac_params``, ``sample_td3_params``): the same parameter
names and ranges, written here again (rl-zoo3 is not a dependency). What differs:

* ``n_envs`` and the observation rescaling stay those of the project's table
  (:mod:`facl_nav.agents.baselines`), so that the budget accounting (a multiple of
  ``n_envs``) is the same in every trial;
* PPO's ``batch_size`` is capped at ``n_steps * n_envs`` (the zoo leaves that cap open);
* TD3's action noise is the project's ``noise_type`` / ``noise_std`` keys
  (:func:`facl_nav.agents.baselines.make_baseline` builds SB3's noise object);
* SAC is tuned without gSDE, so the zoo's ``log_std_init`` is kept in ``policy_kwargs``
  (it sets the initial std of SAC's Gaussian policy either way).

FACL's space is its own (:class:`facl_nav.agents.facl.FACLParams`), ranges around the
presets (theta 20 and 50, s_p 0.1 to 0.9, gamma, lambda and lambda' 0.9, rho 0.5, the
Delta-Bar-Delta constants of ``params.py``); the greedy readout and the commitment
distance stay the preset's.

Each sampler returns the hyperparameters in plain, JSON-friendly form (a network is a list
of widths, an activation its name), which is what ``best.json`` and the rl-zoo YAML hold;
:func:`to_kwargs` turns them into the constructor's keyword arguments.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: The agents ``facl-nav tune`` can tune.
TUNABLE_AGENTS = ("facl", "ppo", "a2c", "dqn", "sac", "td3")

#: gamma's choices in the zoo's DQN, SAC and TD3 samplers.
_ZOO_GAMMAS = [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]
_OFF_POLICY_ARCH = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}


def _on_policy_common(trial: Any, hp: dict[str, Any]) -> None:
    """The part of the zoo's PPO and A2C samplers they share (after ``n_steps``)."""
    hp["gamma"] = 1.0 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True)
    hp["gae_lambda"] = 1.0 - trial.suggest_float("one_minus_gae_lambda", 1e-4, 0.1, log=True)
    hp["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True)
    hp["ent_coef"] = trial.suggest_float("ent_coef", 1e-8, 0.1, log=True)
    hp["max_grad_norm"] = trial.suggest_float("max_grad_norm", 0.3, 2.0)


def _policy_kwargs(trial: Any, archs: list[str]) -> dict[str, Any]:
    """``net_arch`` (pi and vf of the same widths, the zoo's) and ``activation_fn`` names."""
    width = {"tiny": [64], "small": [64, 64], "medium": [256, 256]}
    name = trial.suggest_categorical("net_arch", archs)
    activation = trial.suggest_categorical("activation_fn", ["tanh", "relu"])
    return {"net_arch": {"pi": width[name], "vf": width[name]}, "activation_fn": activation}


def sample_ppo(trial: Any, n_envs: int) -> dict[str, Any]:
    """The zoo's ``sample_ppo_params``."""
    hp: dict[str, Any] = {}
    batch_size = trial.suggest_categorical("batch_size", [32, 64, 128, 256, 512])
    hp["n_steps"] = trial.suggest_categorical("n_steps", [32, 64, 128, 256, 512, 1024, 2048])
    hp["batch_size"] = min(batch_size, hp["n_steps"] * n_envs)
    _on_policy_common(trial, hp)
    hp["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3, 0.4])
    hp["n_epochs"] = trial.suggest_categorical("n_epochs", [1, 5, 10, 20])
    hp["policy_kwargs"] = _policy_kwargs(trial, ["tiny", "small", "medium"])
    return hp


def sample_a2c(trial: Any, n_envs: int) -> dict[str, Any]:
    """The zoo's ``sample_a2c_params``."""
    hp: dict[str, Any] = {}
    hp["n_steps"] = trial.suggest_categorical("n_steps", [32, 64, 128, 256, 512, 1024, 2048])
    _on_policy_common(trial, hp)
    hp["policy_kwargs"] = _policy_kwargs(trial, ["small", "medium"])
    return hp


def sample_dqn(trial: Any, n_envs: int) -> dict[str, Any]:
    """The zoo's ``sample_dqn_params``."""
    hp: dict[str, Any] = {
        "gamma": trial.suggest_categorical("gamma", _ZOO_GAMMAS),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1.0, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [16, 32, 64, 100, 128, 256, 512]),
        "buffer_size": trial.suggest_categorical(
            "buffer_size", [10_000, 50_000, 100_000, 1_000_000]
        ),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.0, 0.5),
        "target_update_interval": trial.suggest_categorical(
            "target_update_interval", [1, 1000, 5000, 10000, 15000, 20000]
        ),
        "learning_starts": trial.suggest_categorical(
            "learning_starts", [0, 1000, 5000, 10000, 20000]
        ),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4, 8, 16, 128, 256, 1000]),
    }
    subsample = trial.suggest_categorical("subsample_steps", [1, 2, 4, 8])
    hp["gradient_steps"] = max(hp["train_freq"] // subsample, 1)
    arch = trial.suggest_categorical("net_arch", ["tiny", "small", "medium"])
    hp["policy_kwargs"] = {
        "net_arch": {"tiny": [64], "small": [64, 64], "medium": [256, 256]}[arch]
    }
    return hp


def _off_policy_common(trial: Any, batch_sizes: list[int]) -> dict[str, Any]:
    hp: dict[str, Any] = {
        "gamma": trial.suggest_categorical("gamma", _ZOO_GAMMAS),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1.0, log=True),
        "batch_size": trial.suggest_categorical("batch_size", batch_sizes),
        "buffer_size": trial.suggest_categorical("buffer_size", [10_000, 100_000, 1_000_000]),
    }
    return hp


def sample_sac(trial: Any, n_envs: int) -> dict[str, Any]:
    """The zoo's ``sample_sac_params`` (``ent_coef`` and ``target_entropy`` ``"auto"``)."""
    hp = _off_policy_common(trial, [16, 32, 64, 128, 256, 512, 1024, 2048])
    hp["learning_starts"] = trial.suggest_categorical("learning_starts", [0, 1000, 10000, 20000])
    hp["train_freq"] = trial.suggest_categorical("train_freq", [1, 4, 8, 16, 32, 64, 128, 256, 512])
    hp["gradient_steps"] = hp["train_freq"]
    hp["tau"] = trial.suggest_categorical("tau", [0.001, 0.005, 0.01, 0.02, 0.05, 0.08])
    hp["ent_coef"] = "auto"
    hp["target_entropy"] = "auto"
    log_std_init = trial.suggest_float("log_std_init", -4.0, 1.0)
    arch = trial.suggest_categorical("net_arch", list(_OFF_POLICY_ARCH))
    hp["policy_kwargs"] = {"log_std_init": log_std_init, "net_arch": _OFF_POLICY_ARCH[arch]}
    return hp


def sample_td3(trial: Any, n_envs: int) -> dict[str, Any]:
    """The zoo's ``sample_td3_params``."""
    hp = _off_policy_common(trial, [16, 32, 64, 100, 128, 256, 512, 1024, 2048])
    hp["tau"] = trial.suggest_categorical("tau", [0.001, 0.005, 0.01, 0.02, 0.05, 0.08])
    hp["train_freq"] = trial.suggest_categorical("train_freq", [1, 4, 8, 16, 32, 64, 128, 256, 512])
    hp["gradient_steps"] = hp["train_freq"]
    hp["noise_type"] = trial.suggest_categorical(
        "noise_type", ["ornstein-uhlenbeck", "normal", None]
    )
    hp["noise_std"] = trial.suggest_float("noise_std", 0.0, 1.0)
    arch = trial.suggest_categorical("net_arch", list(_OFF_POLICY_ARCH))
    hp["policy_kwargs"] = {"net_arch": _OFF_POLICY_ARCH[arch]}
    return hp


def sample_facl(trial: Any, n_envs: int) -> dict[str, Any]:
    """FACL's own space, around the presets (module docstring). The critic's rate starts at
    ``beta0`` and Delta-Bar-Delta keeps it in [``beta_min``, ``beta0 * beta_max_ratio``]."""
    beta0 = trial.suggest_float("beta0", 1e-3, 0.05, log=True)
    return {
        "theta": trial.suggest_float("theta", 5.0, 200.0, log=True),
        "s_p": trial.suggest_float("s_p", 0.01, 1.0, log=True),
        "gamma": trial.suggest_float("gamma", 0.8, 0.99),
        "lam": trial.suggest_float("lam", 0.5, 0.99),
        "lam_actor": trial.suggest_float("lam_actor", 0.5, 0.99),
        "rho": trial.suggest_float("rho", 0.0, 1.0),
        "beta0": beta0,
        "beta_min": 1e-3,
        "beta_max": beta0 * trial.suggest_float("beta_max_ratio", 1.0, 10.0, log=True),
        "dbd_kappa": trial.suggest_float("dbd_kappa", 1e-4, 0.05, log=True),
        "dbd_decrease": trial.suggest_float("dbd_decrease", 0.05, 0.5),
        "dbd_average": trial.suggest_float("dbd_average", 0.3, 0.95),
        "actor_lr": trial.suggest_float("actor_lr", 0.1, 3.0, log=True),
    }


SAMPLERS: dict[str, Callable[[Any, int], dict[str, Any]]] = {
    "facl": sample_facl,
    "ppo": sample_ppo,
    "a2c": sample_a2c,
    "dqn": sample_dqn,
    "sac": sample_sac,
    "td3": sample_td3,
}


def sample(trial: Any, agent: str, n_envs: int = 1) -> dict[str, Any]:
    """The hyperparameters of one trial of ``agent`` (plain data; :func:`to_kwargs`)."""
    if agent not in SAMPLERS:
        raise ValueError(f"unknown agent {agent!r}; allowed: {', '.join(TUNABLE_AGENTS)}")
    return SAMPLERS[agent](trial, n_envs)


def to_kwargs(agent: str, hp: dict[str, Any]) -> dict[str, Any]:
    """The constructor keyword arguments of :func:`sample`'s hyperparameters: an SB3
    activation's name becomes its torch class; everything else passes as it is."""
    kwargs = dict(hp)
    policy = dict(kwargs.get("policy_kwargs") or {})
    if isinstance(policy.get("activation_fn"), str):
        from torch import nn

        policy["activation_fn"] = {"tanh": nn.Tanh, "relu": nn.ReLU}[policy["activation_fn"]]
        kwargs["policy_kwargs"] = policy
    return kwargs
