"""Does torch.compile pay for the learner on CPU? One Double Dueling update (small CNN, batch
32, 1 thread), eager vs compiled, after warm-up; prints the compile time and ms per update.

    python bench/torch_compile.py > bench/results/torch_compile.json
"""

import argparse
import json
import time

import torch

from dqnlib.agent import DQNAgent
from dqnlib.config import SMALL_CONV, DQNConfig
from dqnlib.replay import Batch


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description="torch.compile against eager for one Double Dueling update on CPU: the "
        "compile time and ms per update, as JSON on stdout"
    )
    p.add_argument("--updates", type=int, default=20, help="timed updates each (default 20)")
    a = p.parse_args(argv)
    if a.updates < 1:
        p.error(f"--updates {a.updates}: must be >= 1")
    torch.set_num_threads(1)
    B = 32
    o = torch.randint(0, 255, (B, 4, 84, 84), dtype=torch.uint8)
    b = Batch(o, torch.randint(0, 5, (B,)), torch.randn(B), o.clone(), torch.zeros(B))
    out = {}
    for comp in (False, True):
        agent = DQNAgent((4, 84, 84), 5, DQNConfig(conv=SMALL_CONV, hidden=(256,), double=True,
                                                dueling=True))  # fmt: skip
        if comp:
            t = time.perf_counter()
            agent.online = torch.compile(agent.online)
            agent.target = torch.compile(agent.target)
            for _ in range(3):
                agent.update(b)
            out["compile_s"] = round(time.perf_counter() - t, 1)
        else:
            for _ in range(3):
                agent.update(b)
        t = time.perf_counter()
        for _ in range(a.updates):
            agent.update(b)
        out[f"update_ms_compiled={comp}"] = round((time.perf_counter() - t) / a.updates * 1000, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
