"""Faster CPU kernels for the same maths: a strided conv's weight gradient, and fused Adam.

These change how the numbers are computed, not which numbers: results differ from the stock
kernels by floating-point rounding only (as they do between two CPU models or thread counts), so
they are a runtime setting like ``torch.set_num_threads``, not a hyperparameter: runs record it in
``config.json`` (``runtime``) and a run may resume with it changed.

- ``StridedConv2d``: oneDNN's weight gradient of a strided convolution with few input channels
  (the first layer of a frame-stack CNN: 4 channels, 8x8 kernel, stride 4) is slow on CPU,
  several times its forward pass. The same gradient is a stride-1, dilated convolution of the
  input with the output gradient, batch as the channel axis, which oneDNN runs much faster
  (``bench/learner_update.py`` times the whole update with and without these kernels). Used on
  CPU only (CUDA keeps cuDNN's own backward).
- ``adam``: ``torch.optim.Adam(fused=True)`` where the device and torch support it: one kernel per
  step instead of a loop of elementwise ops.
- Denormal floats flushed to zero on CPU (``torch.set_flush_denormal``; set when ``adam`` builds an
  optimiser on CPU). Adam's first moment of a weight whose gradient stays zero (an input unit that
  ReLU keeps at 0) decays by beta1 = 0.9 per step into the denormal range (< 1.2e-38) and stays
  there (0.9 x the smallest denormals rounds back to them), where x86 arithmetic is much slower;
  bench/denormal_update.py measures the share and the update with and without flushing
  (bench/results/denormal_update.json). A denormal moment moves its weight by at most
  lr * 1.2e-38 / eps, far below a float32 weight's last bit, so flushing it leaves the weights
  unchanged (tests/test_kernels_denormal.py checks that on such a state). It applies to the
  calling thread (the loop's; with 1 torch thread that is all of the update).

- Freed heap memory kept on CPU (glibc's ``mallopt``: blocks up to 32 MB come from the heap and
  the heap is never trimmed; set when ``adam`` builds an optimiser on CPU). Each update's large
  temporaries (a batch of stacked frames, oneDNN's reordered weights and outputs) are freed and
  allocated again every step; by default glibc hands such blocks back to the kernel, and each
  fresh page costs a minor page fault when it is next written: ~500 per agent step, about 13 % of
  a training's CPU time spent in the kernel (bench/results/recipe_mallopt.json measures the
  faults, the user/system split and the speed with and without). Process-wide, for what is
  allocated from then on; the memory a process holds stays near its peak. Off glibc, nothing.

``set_fast_kernels(False)`` (CLI: ``--stock-kernels``) turns them off for the next agents built
(all but the kept memory, which a process that set it keeps).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

FAST_KERNELS = True
"""Whether agents built from now on use the kernels of this module (see set_fast_kernels)."""


FLUSH_DENORMAL = False
"""Whether this process has turned denormal flushing on (by building an optimiser on CPU)."""

FLUSH_ON_CPU = True
"""Whether ``adam`` turns flushing on with the fast kernels (False: fast kernels without it,
for bench/recipe_throughput.py's A/B)."""

KEEP_FREED = False
"""Whether this process keeps freed heap memory (see keep_freed_memory)."""

KEEP_ON_CPU = True
"""Whether ``adam`` keeps freed memory with the fast kernels (False: for the benchmark's A/B)."""

MMAP_THRESHOLD = 32 * 1024 * 1024
"""Bytes: blocks up to this size come from the heap (glibc's upper limit on 64-bit)."""


def keep_freed_memory() -> bool:
    """Keep freed heap memory in this process (glibc ``mallopt``: M_MMAP_THRESHOLD to
    MMAP_THRESHOLD, M_TRIM_THRESHOLD to its maximum), so that large temporaries allocated again
    and again reuse their pages instead of faulting fresh ones in. True where it took effect
    (glibc); elsewhere nothing changes. It cannot be undone in a process (nor is it needed:
    the numbers computed do not change)."""
    global KEEP_FREED
    if KEEP_FREED:
        return True
    import ctypes
    import ctypes.util
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    ok = libc.mallopt(m_mmap_threshold, MMAP_THRESHOLD) == 1
    ok = libc.mallopt(m_trim_threshold, 2**31 - 1) == 1 and ok
    KEEP_FREED = ok
    return ok


def set_fast_kernels(on: bool) -> None:
    global FAST_KERNELS
    FAST_KERNELS = bool(on)
    if not FAST_KERNELS:
        set_flush_denormal(False)


def set_flush_denormal(on: bool) -> None:
    """Flush denormal floats to zero on CPU (this thread), where the CPU supports it."""
    global FLUSH_DENORMAL
    FLUSH_DENORMAL = bool(torch.set_flush_denormal(bool(on))) and bool(on)


def runtime() -> dict:
    """What config.json records under ``runtime``."""
    return {
        "fast_kernels": FAST_KERNELS,
        "flush_denormal": FLUSH_DENORMAL,
        "keep_freed_memory": KEEP_FREED,
        "torch_threads": torch.get_num_threads(),
    }


class _StridedConvFn(torch.autograd.Function):
    """conv2d (no padding, no dilation, one group) whose weight gradient is computed as a
    dilated convolution: dW[o, c, u, v] = sum_b sum_ij dY[b, o, i, j] X[b, c, s i + u, s j + v]
    = conv2d(X^T, dY^T, dilation=s)[c, o, u, v], cropped to the kernel (when (H - k) % s != 0
    the last input rows never meet the kernel and the raw result is larger)."""

    @staticmethod
    def forward(ctx, x, weight, bias, stride):
        ctx.save_for_backward(x, weight)
        ctx.stride = stride
        ctx.has_bias = bias is not None
        return F.conv2d(x, weight, bias, stride=stride)

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        s = ctx.stride
        kh, kw = weight.shape[-2:]
        gx = gw = gb = None
        if ctx.needs_input_grad[0]:
            gx = torch.nn.grad.conv2d_input(x.shape, weight, grad, stride=s)
        if ctx.needs_input_grad[1]:
            gw = F.conv2d(x.transpose(0, 1), grad.transpose(0, 1), dilation=s)
            gw = gw.transpose(0, 1)[..., :kh, :kw]
        if ctx.has_bias and ctx.needs_input_grad[2]:
            gb = grad.sum((0, 2, 3))
        return gx, gw, gb, None


class StridedConv2d(nn.Conv2d):
    """``nn.Conv2d`` (same parameters, same state dict) whose backward on CPU computes the
    weight gradient as a dilated convolution (see the module docstring). Square stride, no
    padding, dilation 1, one group; otherwise, on CUDA, without grad, under autocast, or with
    the fast kernels off, it is plain ``nn.Conv2d``.

    >>> conv = StridedConv2d(4, 16, 8, 4)
    >>> conv(torch.zeros(2, 4, 84, 84)).shape
    torch.Size([2, 16, 20, 20])
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.fast = FAST_KERNELS  # decided when built, like the optimizer's kernel
        sh, sw = self.stride
        plain = self.padding in ((0, 0), "valid") and self.dilation == (1, 1) and self.groups == 1
        self._ok = plain and sh == sw and self.padding_mode == "zeros"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if (
            self.fast
            and self._ok
            and x.device.type == "cpu"
            and torch.is_grad_enabled()
            and self.weight.requires_grad
            and not torch.is_autocast_enabled("cpu")  # bf16 autocast: torch's own conv
        ):
            return _StridedConvFn.apply(x, self.weight, self.bias, self.stride[0])
        return super().forward(x)


def adam(params, lr: float, device: torch.device) -> torch.optim.Adam:
    """Adam, fused where this torch supports it on ``device`` and the fast kernels are on."""
    params = list(params)
    if FAST_KERNELS and FLUSH_ON_CPU and device.type == "cpu":
        set_flush_denormal(True)
    if FAST_KERNELS and KEEP_ON_CPU and device.type == "cpu":
        keep_freed_memory()
    if FAST_KERNELS and device.type in ("cpu", "cuda"):
        try:
            return torch.optim.Adam(params, lr=lr, fused=True)
        except (RuntimeError, TypeError, ValueError):  # an older torch: no fused CPU Adam
            pass
    return torch.optim.Adam(params, lr=lr)
