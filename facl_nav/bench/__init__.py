"""The benchmark harness behind ``facl-nav bench``: FACL against Stable-Baselines3 baselines.

Modules, in the order data flows (the episodes and their metrics are
:mod:`facl_nav.evaluation`'s, shared with ``facl-nav train`` and ``eval``):

* :mod:`~facl_nav.bench.agents`: the agents the harness knows (FACL, PPO, DQN, A2C, SAC, TD3)
  and how each is built, trained for an exact budget and evaluated.
* :mod:`~facl_nav.bench.runner`: one run (env, agent, seed): training with periodic
  evaluation on held-out seeds; returns a JSON-friendly record, an error record on a crash.
* :mod:`~facl_nav.bench.backends`: in-process, process-pool and Ray execution.
* :mod:`~facl_nav.bench.sweep`: the runs of a command, atomic per-run files, resuming.
* :mod:`~facl_nav.bench.stats`: IQM, stratified bootstrap intervals, probability of
  improvement (numpy and scipy only).
* :mod:`~facl_nav.bench.report` and :mod:`~facl_nav.bench.plots`: summary.json, report.md
  and the PNG plots.
* :mod:`~facl_nav.bench.benchmark`: all of it as one Python call, :func:`run_benchmark`;
  :mod:`~facl_nav.bench.commands`: the ``bench`` subcommand.
"""
