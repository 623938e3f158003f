"""Train a stable-baselines3 agent (PPO, SAC, TD3 or sb3-contrib's RecurrentPPO) on a pantogym
environment, reproducibly: the program of ``pantogym.benchmark.training`` (its docstring lists the
arguments and what is written).

    python agents/train.py --config ppo --task default --seed 0
    python agents/train.py --algo sac --env-id pantogym/Pantograph-v1 --total-timesteps 50000 --out agents/runs/sac-try
"""

from __future__ import annotations

import json
import sys

from pantogym.benchmark.training import parse_args, train

if __name__ == "__main__":
    summary = train(parse_args())
    print(json.dumps(summary, indent=2))
    sys.exit(0)
