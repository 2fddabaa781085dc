"""Reward screens of the FusedNavigation-v1 design (issue 12), kept to reproduce RESULTS.md.

A wrapper recomputes a candidate fused reward from ``info`` and the previous observation on
``FusedNavigation-v0``; FACL trains on it, and its greedy policy is evaluated on held-out
maps (``reset(seed=100000 + k)``). The config keys map to the task options that were kept:
``avoid="gate"`` with ``hf``/``hs`` = ``avoidance_range`` (front m, side m; default 0.8,
0.45), ``goal_first``, ``min_rot`` = ``min_turn_deg_s``, ``goal="rot"`` =
``goal_reward_mode="rotation"``, ``succ``/``coll`` = ``success_reward``/``collision_reward``.
The others were screened and dropped: ``goal="progress"`` (pays a shrinking goal distance),
``tol`` (the alignment band, deg), ``gate_goal`` (near an obstacle only the avoidance term),
``a_far`` (the silent avoidance term's value), ``cost`` (a per-step cost), ``tie`` (both
turns pay when the sides differ by less than this, m), ``escape`` (avoidance v1's escape
rule). ``params``/``fis`` override FACL's parameters and peaks.

Usage (one line of RESULTS.md's screen table)::

    python benchmarks/screens/fused_reward_screen.py \\
        '{"avoid":"gate","goal":"rot","succ":10,"coll":-10,"goal_first":true}' --seeds 4 --eps 50
"""

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np


class Rew(gym.Wrapper):
    def __init__(self, env, cfg):
        super().__init__(env)
        self.cfg = cfg

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.prev = obs.copy()
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        c = self.cfg
        p = self.prev
        rot, trans = info["command"]
        g = p[:4]  # groups of the state the action was chosen in
        right, left = min(g[0], g[1]), min(g[2], g[3])
        front = min(g[1], g[2])
        side = min(g[0], g[3])
        near = front < c.get("hf", 0.8) or side < c.get("hs", 0.45)
        if c.get("goal_first") and abs(p[4]) < math.pi / 2 and p[5] < min(front, side) - 0.1:
            near = False
        if c.get("avoid", "gate") == "gate":
            if near:
                mr = c.get("min_rot", 0.0)
                a = 1.0 if (right < left and rot > mr) or (right > left and rot < -mr) else -1.0
                if abs(right - left) < c.get("tie", -1.0):
                    a = 1.0 if abs(rot) >= c.get("tie_rot", 10.0) else -1.0
            else:
                a = c.get("a_far", 0.0)
        else:
            a = info["reward_terms"]["avoidance"]
        if c.get("escape") and trans <= 35.0 and near:
            f0, f1 = min(p[1], p[2]), min(obs[1], obs[2])
            a = 1.0 if (abs(rot) >= c.get("min_rot", 0.0) and rot != 0 and f1 > f0) else -1.0
        th0, th1 = float(p[4]), float(obs[4])
        gm = c.get("goal", "rot")
        tol = math.radians(c.get("tol", 1.0))
        if gm == "rot":
            dth = abs(th1) - abs(th0)
            gr = 1.0 if (dth < -1e-7 or abs(th1) < tol) else -1.0
        elif gm == "paper":
            gr = info["reward_terms"]["goal"]
        elif gm == "progress":
            gr = 1.0 if obs[5] < p[5] - 1e-6 else -1.0
        wa, wg = c.get("w", (0.7, 0.3))
        rew = wa * a + wg * gr
        if c.get("gate_goal", False) and near:
            rew = a
        rew -= c.get("cost", 0.0)
        if info["is_success"] and term:
            rew += c.get("succ", 0.0)
        if info["collision"]:
            rew += c.get("coll", 0.0)
        self.prev = obs.copy()
        return obs, rew, term, trunc, info


def run_one(job):
    import facl_nav  # noqa: F401  (registers the ids)
    from facl_nav.agents.commands import evaluate_agent
    from facl_nav.agents.facl import FACL
    from facl_nav.evaluation import batch_policy, eval_seeds

    cfg, seed, steps, eps = job["cfg"], job["seed"], job["steps"], job["eps"]
    env = Rew(gym.make("facl_nav/FusedNavigation-v0"), cfg)
    t0 = time.perf_counter()
    ag = FACL(env, seed=seed, fis=cfg.get("fis"), **cfg.get("params", {}))
    ag.learn(steps)
    tt = time.perf_counter() - t0
    out = {"seed": seed, "train_s": tt}
    m, _ = evaluate_agent(ag, gym.make("facl_nav/FusedNavigation-v0"), eval_seeds(eps))
    out.update(succ=m["success_rate"], coll=m["collision_rate"], tout=m["timeout_rate"])
    if job.get("u"):
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from common import evaluate_u

        m = evaluate_u(batch_policy(ag), "facl_nav/FusedNavigation-v0", 50)
        out["u"] = m["success_rate"]
    if job.get("noise"):
        from pathlib import Path

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from common import NOISE

        m, _ = evaluate_agent(ag, gym.make("facl_nav/FusedNavigation-v0", **NOISE), eval_seeds(eps))
        out["noisy"] = m["success_rate"]
    if job.get("save"):
        ag.save(job["save"] + f"_s{seed}.npz")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("cfg")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=300000)
    ap.add_argument("--eps", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--u", action="store_true")
    ap.add_argument("--noise", action="store_true")
    ap.add_argument("--save", default=None)
    ap.add_argument("--seed0", type=int, default=0)
    a = ap.parse_args()
    cfg = json.loads(a.cfg)
    jobs = [
        dict(cfg=cfg, seed=s, steps=a.steps, eps=a.eps, u=a.u, noise=a.noise, save=a.save)
        for s in range(a.seed0, a.seed0 + a.seeds)
    ]
    t = time.time()
    with ProcessPoolExecutor(a.workers) as p:
        res = list(p.map(run_one, jobs))
    su = [r["succ"] for r in res]
    print(a.cfg, f"steps={a.steps}")
    print(
        "  succ",
        [round(x, 2) for x in su],
        "median",
        np.median(su),
        "coll",
        [r["coll"] for r in res],
        "u",
        [r.get("u") for r in res],
        "noisy",
        [r.get("noisy") for r in res],
        "train_s",
        round(np.median([r["train_s"] for r in res]), 1),
        f"wall {time.time() - t:.0f}s",
        flush=True,
    )
