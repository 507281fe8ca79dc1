"""Denormal flushing (dqnlib.kernels): on by default on CPU, and it leaves Adam's weights unchanged.

Why it matters is measured, not tested here (kernels.py's docstring: one Adam step on a real
checkpoint's state, ~16 ms with denormals, ~1.4 ms flushed).
"""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from dqnlib import kernels
from dqnlib.agent import DQNAgent
from dqnlib.config import DQNConfig

ROOT = Path(__file__).resolve().parents[1]

TINY = torch.finfo(torch.float32).tiny  # 1.18e-38, the smallest normal float32


@pytest.fixture
def restore_kernels():
    fast, flush = kernels.FAST_KERNELS, kernels.FLUSH_DENORMAL
    yield
    kernels.set_fast_kernels(fast)
    kernels.set_flush_denormal(flush)


def _denormal_product() -> float:
    # 1e-38 / 10 = 1e-39 is a denormal: kept as it is normally, 0 when flushed
    return float(torch.tensor([1e-38], dtype=torch.float32).div(10.0).item())


def test_cpu_agent_turns_flushing_on_and_stock_kernels_turn_it_off(restore_kernels):
    kernels.set_fast_kernels(False)
    assert _denormal_product() == pytest.approx(1e-39, rel=1e-3)
    kernels.set_fast_kernels(True)
    DQNAgent((4,), 2, DQNConfig(hidden=(8,)), device="cpu")
    assert kernels.runtime()["flush_denormal"] is True
    assert _denormal_product() == 0.0
    kernels.set_fast_kernels(False)
    assert kernels.runtime()["flush_denormal"] is False
    assert _denormal_product() != 0.0
    # fast kernels without flushing (bench/recipe_throughput.py's A/B)
    kernels.set_fast_kernels(True)
    kernels.FLUSH_ON_CPU = False
    try:
        DQNAgent((4,), 2, DQNConfig(hidden=(8,)), device="cpu")
        assert kernels.runtime() | {"torch_threads": 0, "keep_freed_memory": None} == {
            "fast_kernels": True,
            "flush_denormal": False,
            "keep_freed_memory": None,
            "torch_threads": 0,
        }
    finally:
        kernels.FLUSH_ON_CPU = True


@pytest.mark.parametrize("fused", [False, True])
def test_adam_with_denormal_moments_gives_the_same_weights_flushed_or_not(restore_kernels, fused):
    # A state like the one measured: half the entries had zero gradients for long enough that
    # their first moment decayed into the denormal range, and their second moment to ~0.
    # Adam moves such a weight by lr * m_hat / (sqrt(v_hat) + eps) <= 2e-4 * 1e-38 / 1e-8 /
    # (1 - 0.9**t) ~ 2e-34 at t = 1000: below the last bit of any weight of size >= 1e-27.
    kernels.set_flush_denormal(False)  # an agent built by an earlier test turned it on
    g = torch.Generator().manual_seed(0)
    w0 = torch.randn(64, 33, generator=g) * 0.05
    grad = torch.randn(64, 33, generator=g) * 1e-3
    dead = torch.zeros(64, 33, dtype=torch.bool)
    dead[::2] = True
    grad[dead] = 0.0
    exp_avg = torch.where(dead, torch.full_like(w0, 5e-39), grad * 0.3)
    exp_avg_sq = torch.where(dead, torch.zeros_like(w0), grad**2)
    assert bool(((exp_avg[dead] > 0) & (exp_avg[dead] < TINY)).all())  # truly denormal

    def step(flush: bool) -> tuple[torch.Tensor, torch.Tensor]:
        kernels.set_flush_denormal(flush)
        p = torch.nn.Parameter(w0.clone())
        opt = torch.optim.Adam([p], lr=2e-4, fused=fused)
        p.grad = grad.clone()
        opt.step()  # creates the state; overwrite it with the denormal one
        with torch.no_grad():
            p.copy_(w0)
        st = opt.state[p]
        st["step"].fill_(1000.0)
        st["exp_avg"].copy_(exp_avg)
        st["exp_avg_sq"].copy_(exp_avg_sq)
        for _ in range(3):
            opt.step()
        return p.detach().clone(), st["exp_avg"].clone()

    w_flush, m_flush = step(True)
    w_plain, m_plain = step(False)  # last: comparisons below must not treat denormals as 0
    assert torch.equal(w_plain, w_flush)  # bit for bit
    assert bool((m_flush[dead] == 0).all())  # the flushed moments are 0 ...
    assert bool((m_plain[dead] > 0).all())  # ... the stock ones still denormal
    assert torch.equal(m_plain[~dead], m_flush[~dead])
    assert not torch.equal(w_plain[~dead], w0[~dead])  # the live weights did move


FAULTS_SCRIPT = """
import ctypes, resource, sys
from dqnlib import kernels
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
if sys.argv[1] == "keep":
    assert kernels.keep_freed_memory() and kernels.runtime()["keep_freed_memory"]
size = 8 << 20  # 8 MiB: above glibc's default mmap threshold, like a batch of frames
p = libc.malloc(size); ctypes.memset(p, 1, size); libc.free(p)  # the first one faults anyway
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    p = libc.malloc(size); ctypes.memset(p, 1, size); libc.free(p)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")
def test_kept_freed_memory_is_reused_without_page_faults():
    """20 rounds of allocate / write / free of 8 MiB: by default each round maps fresh pages
    (8 MiB / 4 KiB = 2048 faults, fewer where the kernel uses huge pages); with the freed
    memory kept, the rounds reuse the first one's pages (a handful of faults in all)."""

    def faults(mode):
        out = subprocess.run([sys.executable, "-c", FAULTS_SCRIPT, mode], capture_output=True,
                             text=True, check=True, cwd=ROOT).stdout  # fmt: skip
        return int(out.split()[-1])

    stock, kept = faults("stock"), faults("keep")
    assert stock >= 20 * 8  # at least one fault per 2 MiB huge page per round
    assert kept <= 20
