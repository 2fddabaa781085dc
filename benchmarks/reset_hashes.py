"""Fingerprints of the episodes drawn at reset: a check that a change to the map generator,
the grids or the world leaves every seed's map, start and goal bit-identical.

Run:  python benchmarks/reset_hashes.py OUT.json            (write the fingerprints)
      python benchmarks/reset_hashes.py OUT.json --check    (compare with a written file)

For each id in :data:`IDS` and each seed s in 0..299 and 100000..100299 (the held-out maps
of the recorded results), one env per id is ``reset(seed=s)`` and the SHA-256 of the
observation, ``info["pose"]``, the goal and every obstacle vertex is recorded (its first
16 hex digits); so is each
of :data:`SEQUENCE` unseeded resets after ``reset(seed=0)``, and each of :data:`ROLLOUTS`
episodes driven by seeded random actions (its poses, rewards and observations).
``--check`` exits 1 and names the first differing seeds if any fingerprint changed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import facl_nav  # noqa: F401  (registers the ids)

IDS = ("facl_nav/FusedNavigation-v1", "facl_nav/ObstacleAvoidance-v1", "facl_nav/GoalSeeking-v1")
SEEDS = (*range(300), *range(100_000, 100_300))


#: Unseeded resets fingerprinted after ``reset(seed=0)`` (the stream training draws from).
SEQUENCE = 200
#: Episodes driven with seeded random actions after ``reset(seed=100000 + k)``, each
#: fingerprinted by its poses and rewards (the physics of the world, not only the draws).
ROLLOUTS, ROLLOUT_STEPS = 30, 300


def _digest(env: gym.Env, obs: np.ndarray, info: dict) -> str:
    u = env.unwrapped
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(obs).tobytes())
    h.update(np.ascontiguousarray(info["pose"], dtype=np.float64).tobytes())
    h.update(repr(u.scenario.goal).encode())
    for poly in u.scenario.obstacles:
        h.update(np.ascontiguousarray(poly, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def fingerprints(env_id: str, seeds: tuple[int, ...] = SEEDS) -> dict[str, str]:
    """seed -> SHA-256 hex of what ``reset(seed=seed)`` draws on ``env_id``, and
    ``"then k"`` -> that of the k-th unseeded reset after ``reset(seed=0)``."""
    out = {}
    env = gym.make(env_id)
    for seed in seeds:
        out[str(seed)] = _digest(env, *env.reset(seed=seed))
    env.reset(seed=0)
    for k in range(SEQUENCE):
        out[f"then {k}"] = _digest(env, *env.reset())
    actions = np.random.default_rng(0)
    for k in range(ROLLOUTS):
        env.reset(seed=100_000 + k)
        h = hashlib.sha256()
        for _ in range(ROLLOUT_STEPS):
            action = actions.uniform(-1.0, 1.0, size=env.action_space.shape)
            obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
            h.update(np.ascontiguousarray(info["pose"], dtype=np.float64).tobytes())
            h.update(np.float64(reward).tobytes() + obs.tobytes())
            if terminated or truncated:
                break
        out[f"rollout {k}"] = h.hexdigest()[:16]
    env.close()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "out",
        type=Path,
        nargs="?",
        default=Path(__file__).parent / "results" / "reset_hashes.json",
        help="JSON file of the fingerprints (default: %(default)s)",
    )
    parser.add_argument("--check", action="store_true", help="compare with OUT instead")
    args = parser.parse_args()
    now = {env_id: fingerprints(env_id) for env_id in IDS}
    if not args.check:
        args.out.write_text(json.dumps(now, indent=1) + "\n")
        print(f"wrote {sum(map(len, now.values()))} fingerprints to {args.out}")
        return 0
    before = json.loads(args.out.read_text())
    bad = [(i, s) for i in IDS for s in now[i] if before[i][s] != now[i][s]]
    if bad:
        print(f"{len(bad)} resets differ, first: {bad[:5]}")
        return 1
    print(f"all {sum(map(len, now.values()))} resets identical to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
