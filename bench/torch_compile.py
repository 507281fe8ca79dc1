"""Does torch.compile pay for the learner on CPU? One Double Dueling update (small CNN, batch
32, 1 thread), eager vs compiled, after warm-up; prints the compile time and ms per update.

    python bench/torch_compile.py > bench/results/torch_compile.json
"""

import json
import time

import torch

from dqnlib.agent import DQNAgent
from dqnlib.config import SMALL_CONV, DQNConfig
from dqnlib.replay import Batch

torch.set_num_threads(1)
B = 32
o = torch.randint(0, 255, (B, 4, 84, 84), dtype=torch.uint8)
b = Batch(o, torch.randint(0, 5, (B,)), torch.randn(B), o.clone(), torch.zeros(B))
out = {}
for comp in (False, True):
    a = DQNAgent((4, 84, 84), 5, DQNConfig(conv=SMALL_CONV, hidden=(256,), double=True,
                                           dueling=True))  # fmt: skip
    if comp:
        t = time.perf_counter()
        a.online = torch.compile(a.online)
        a.target = torch.compile(a.target)
        for _ in range(3):
            a.update(b)
        out["compile_s"] = round(time.perf_counter() - t, 1)
    else:
        for _ in range(3):
            a.update(b)
    t = time.perf_counter()
    for _ in range(20):
        a.update(b)
    out[f"update_ms_compiled={comp}"] = round((time.perf_counter() - t) / 20 * 1000, 1)
print(json.dumps(out))
