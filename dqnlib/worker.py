"""Step an env in a worker process, so the learner's update runs while the env works.

Training alternates ``step_async(action)`` -> gradient update -> ``step_wait()``: the env
renders and simulates on one core while the update runs on the other. :class:`EnvWorker` is
that pipe, and :class:`InProcessEnv` has the same four calls without a process (overlap off),
so the training loop has one code path.

Why our own pipe and not Gymnasium's ``AsyncVectorEnv`` with one env: a vector env autoresets
(the next ``step`` after an episode end is a reset, and its observations come stacked with a
batch axis), so the loop's explicit, seeded reset per episode would need translating both
ways. The pipe is 100 lines and keeps the single-env API exactly.

The worker is started with ``fork``: it inherits the env the caller built, in the state it is
in, so nothing has to be picklable (Box2D envs are not) and the child steps the very same
object. Where ``fork`` is missing (Windows, macOS default) use :class:`InProcessEnv`.

>>> import gymnasium as gym
>>> env = EnvWorker(gym.make("CartPole-v1"))
>>> obs, info = env.reset(seed=0)
>>> env.step_async(1)
>>> obs, reward, terminated, truncated, info = env.step_wait()
>>> reward
1.0
>>> env.close(); env.close()  # idempotent
"""

from __future__ import annotations

import enum
import multiprocessing as mp
import signal
import time
import traceback
from typing import Any

import gymnasium as gym

__all__ = ["EnvWorker", "EnvWorkerError", "InProcessEnv", "fork_available", "make_stepper"]


class EnvWorkerError(RuntimeError):
    """The env worker failed: the env raised (its traceback is in the message), the worker
    died, or it did not answer in time. The training run's last checkpoint is intact."""


class _State(enum.Enum):
    IDLE = "idle"
    STEPPING = "stepping"  # a step_async is in flight
    CLOSED = "closed"
    BROKEN = "broken"  # a reply may be missing or late: never read the pipe again


def fork_available() -> bool:
    return "fork" in mp.get_all_start_methods()


def _run_worker(conn, parent_end, env: gym.Env) -> None:
    # The parent owns Ctrl-C and kill: it checkpoints, then closes us. A worker that also took
    # SIGINT would print its own traceback and leave the parent waiting on a dead pipe.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent_end.close()
    while True:
        try:
            cmd, data = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        try:
            if cmd == "step":
                result = env.step(data)
            elif cmd == "reset":
                result = env.reset(**data)
            elif cmd == "close":
                env.close()
                conn.send(("ok", None))
                break
            else:
                raise ValueError(f"unknown command {cmd!r}")
            conn.send(("ok", result))
        except Exception:  # sent back as data: the parent raises it with the traceback
            try:
                conn.send(("error", traceback.format_exc()))
            except (BrokenPipeError, OSError):
                break
    conn.close()


class EnvWorker:
    """A Gymnasium env stepped in a forked child process.

    Args:
        env: the env, built in this process; the child takes it over (do not use it here
            afterwards, except its spaces).
        timeout: seconds to wait for any reply; a timeout is fatal (a late reply left in the
            pipe would be read as the next result), the worker is terminated.
    """

    def __init__(self, env: gym.Env, timeout: float = 120.0):
        if not fork_available():
            raise EnvWorkerError("EnvWorker needs the 'fork' start method; use InProcessEnv")
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self.timeout = float(timeout)
        # OpenCV (the resize wrapper) keeps a thread pool whose threads a forked child does not
        # inherit: a child that resizes, or that even resets the pool, can deadlock on its
        # copied locks. One OpenCV thread, set here before the fork, means no pool at all.
        try:
            import cv2

            cv2.setNumThreads(1)
        except ImportError:  # pragma: no cover - opencv is a dependency
            pass
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_run_worker, args=(child, self._conn, env), daemon=True, name="env-worker"
        )
        self._proc.start()
        child.close()
        self._state = _State.IDLE

    def _fail(self, why: str) -> EnvWorkerError:
        self._state = _State.BROKEN
        self._kill()
        return EnvWorkerError(why)

    def _request(self, cmd: str, data: Any) -> None:
        try:
            self._conn.send((cmd, data))
        except (BrokenPipeError, OSError) as e:
            raise self._fail(f"env worker is gone (exit code {self._proc.exitcode}): {e}") from e

    def _wait(self) -> bool:
        """Poll in slices of at most 1 s, so a dead worker is noticed within a second, and a
        pause of the whole process (SIGSTOP, a suspended laptop) counts as one slice, not as
        its wall time: only ``timeout`` seconds of actual waiting make a timeout."""
        waited = 0.0
        while waited < self.timeout:
            t = time.monotonic()
            if self._conn.poll(min(1.0, self.timeout - waited)):
                return True
            waited += min(time.monotonic() - t, 1.0)
            if not self._proc.is_alive():
                return self._conn.poll(0)  # it may have answered just before exiting
        return False

    def _reply(self) -> Any:
        try:
            ready = self._wait()
        except (EOFError, OSError) as e:
            raise self._fail(f"env worker died (exit code {self._proc.exitcode}): {e}") from e
        if not ready:
            if not self._proc.is_alive():
                raise self._fail(f"env worker died (exit code {self._proc.exitcode})")
            raise self._fail(f"env worker did not answer within {self.timeout:.0f} s")
        try:
            status, result = self._conn.recv()
        except (EOFError, OSError) as e:
            self._proc.join(1.0)
            raise self._fail(f"env worker died (exit code {self._proc.exitcode})") from e
        if status == "error":
            self._state = _State.IDLE  # the env raised, but the pipe is in step
            raise EnvWorkerError(f"the env raised in the worker process:\n{result}")
        return result

    def _check(self, expected: _State, call: str) -> None:
        if self._state is not expected:
            raise EnvWorkerError(f"{call}() while the worker is {self._state.value}")

    def reset(self, **kwargs: Any):
        self._check(_State.IDLE, "reset")
        self._request("reset", kwargs)
        return self._reply()

    def step_async(self, action: Any) -> None:
        self._check(_State.IDLE, "step_async")
        self._request("step", action)
        self._state = _State.STEPPING

    def step_wait(self):
        self._check(_State.STEPPING, "step_wait")
        result = self._reply()
        self._state = _State.IDLE
        return result

    def step(self, action: Any):
        self.step_async(action)
        return self.step_wait()

    def _kill(self) -> None:
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(5.0)
        self._conn.close()

    def close(self) -> None:
        """Close the env in the worker and join it; idempotent, safe after any failure."""
        if self._state is _State.CLOSED:
            return
        if self._state is _State.STEPPING:  # e.g. Ctrl-C between step_async and step_wait
            try:
                self._reply()
            except EnvWorkerError:
                pass
        if self._state is not _State.BROKEN:
            try:
                self._conn.send(("close", None))
                if self._conn.poll(10.0):
                    self._conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
            self._proc.join(5.0)
        self._kill()
        self._state = _State.CLOSED

    def __del__(self):  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass


class InProcessEnv:
    """The same four calls as :class:`EnvWorker`, stepping ``env`` in this process."""

    def __init__(self, env: gym.Env):
        self.env = env
        self.observation_space = env.observation_space
        self.action_space = env.action_space
        self._action: Any = None
        self._pending = False

    def reset(self, **kwargs: Any):
        return self.env.reset(**kwargs)

    def step_async(self, action: Any) -> None:
        if self._pending:
            raise EnvWorkerError("step_async() while a step is in flight")
        self._action, self._pending = action, True

    def step_wait(self):
        if not self._pending:
            raise EnvWorkerError("step_wait() without step_async()")
        self._pending = False
        return self.env.step(self._action)

    def step(self, action: Any):
        return self.env.step(action)

    def close(self) -> None:
        """The caller owns ``env`` and closes it."""


def make_stepper(env: gym.Env, overlap: bool) -> EnvWorker | InProcessEnv:
    """An :class:`EnvWorker` when ``overlap`` (and ``fork`` exists), else in-process."""
    if overlap and fork_available():
        return EnvWorker(env)
    return InProcessEnv(env)
