"""Experience replay buffers for DQN.

Three buffers share one interface, the :class:`Replay` protocol (``add`` / ``sample`` /
``len`` / ``set_step`` / ``after_update`` / ``state_dict`` / ``load_state_dict`` / ``nbytes``):

* :class:`ReplayBuffer` (``vector.py``) stores vector observations (CartPole, the robot env)
  as-is.
* :class:`FrameReplayBuffer` (``frames.py``) stores stacked image observations (as produced by
  ``gymnasium.wrappers.FrameStackObservation``) one frame at a time and rebuilds the
  stacks at sample time, so an ``(4, 84, 84)`` observation costs about one ``84 x 84``
  frame instead of eight.

Both are preallocated numpy ring buffers (``pos`` = next slot to write, ``full`` = the
ring has wrapped). ``sample`` draws uniformly with replacement from the sampleable
transitions, builds the batch with numpy fancy indexing and moves every field to the
buffer's device with one ``torch.as_tensor(...).to(device, non_blocking=True)``.

Only true termination stops bootstrapping: the buffers store ``terminated`` and keep
``truncated`` separately (a time-limit truncation is still bootstrapped). ``Batch``
therefore carries ``terminated``, never ``done``.

:class:`PrioritizedReplay` (``prioritized.py``, an extra beyond the brief) wraps either
buffer and samples in proportion to TD-error priorities (Schaul et al., 2016, proportional
variant) through a :class:`SumTree`; its batches carry importance-sampling ``weights`` and
the slots drawn, and its ``after_update`` turns the update's TD errors into new priorities
(a uniform buffer's does nothing).

:class:`PerEnvReplay` (``per_env.py``) holds one uniform buffer per env for a training that
steps several envs side by side (``train``'s ``n_envs``), each env's transitions chained in
its own buffer, and samples from their union.
"""

from .base import Batch, Replay
from .frames import FrameReplayBuffer
from .per_env import PerEnvReplay
from .prioritized import PrioritizedReplay, SumTree
from .vector import ReplayBuffer

__all__ = [
    "Batch",
    "Replay",
    "ReplayBuffer",
    "FrameReplayBuffer",
    "SumTree",
    "PrioritizedReplay",
    "PerEnvReplay",
]
