"""A run on disk: atomic writes, the checkpoint, the shippable policy file, the episode log.

Run directory layout (every file written atomically: a temp file, then ``os.replace``)::

    config.json     every hyperparameter and env setting, package versions, the seed
    episodes.csv    one row per finished training episode (see EPISODE_FIELDS)
    checkpoint.pt   online + target weights, optimizer, counters, RNG states (to resume)
    replay-*.pt     the replay buffer, only when asked for: its counters and RNG state, and
                    for its large arrays the chunk files that hold them; checkpoint.pt names
                    the one that belongs to it, so a kill between the two writes is harmless
    replay_chunks/  those chunks (content-addressed: a checkpoint writes only the chunks that
                    changed since the last one, not the GBs of the whole ring)
    .lock           fcntl.flock-ed by a trainer or an evaluation (one at a time), its pid
    model.pt        float16 weights of the best and the final policy + what rebuilds the net
    eval.json       evaluation results, where an evaluation ran, and what it evaluated
                    (``evaluated``: model.pt's step and the sha256 of the policy's weights)

A run dir is a closed world: its files are its own, none a symbolic link (a link is refused,
naming it, never followed to write, remove or lock what it points to), and a resume checks that
episodes.csv holds every episode the checkpoint counts before anything on disk changes.

The modules, each importing only those above it:

- :mod:`~dqnlib.runs.rundir`: the lock (one trainer per dir), stale and own files, the kill-test
  hook;
- :mod:`~dqnlib.runs.files`: atomic writes, JSON, safe torch loading, the CSV logs;
- :mod:`~dqnlib.runs.replay_state`: the replay file and its content-addressed chunks;
- :mod:`~dqnlib.runs.policy`: model.pt, :class:`GreedyPolicy`, :func:`load_policy`;
- :mod:`~dqnlib.runs.resume`: what a run dir holds to resume from, read and checked;
- :mod:`~dqnlib.runs.training_run`: :class:`TrainingRun`, the bookkeeping of a training run.
- :mod:`~dqnlib.runs.actors`: the envs a run steps (:class:`EnvSlots`: seeds, the checkpoint
  barrier of several envs) and the process state a checkpoint keeps (RNGs, versions).

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> atomic_write_text(d / "x.txt", "hello")
>>> (d / "x.txt").read_text()
'hello'
"""

from .actors import (
    TRAIN_SEED_STRIDE,
    EnvSlots,
    episode_seed,
    rng_states,
    set_rng_states,
    versions,
)
from .files import (
    EPISODE_FIELDS,
    CheckpointError,
    append_episodes,
    append_rows,
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_text,
    from_torch_tree,
    json_text,
    load_into,
    load_json,
    read_episodes,
    read_rows,
    rolling_mean,
    safe_load,
    save_json,
    to_torch_tree,
    truncate_rows,
    write_rows,
)
from .policy import (
    EVAL_RECORD,
    MAX_PARAMS,
    MODEL_KEYS,
    GreedyPolicy,
    half_state,
    load_policy,
    net_shapes,
    policy_record,
    save_model,
    stale_evaluation,
    weights_digest,
)
from .replay_state import (
    CHUNK_BYTES,
    load_replay_state,
    remove_replays,
    replay_chunks_of,
    save_replay_state,
)
from .resume import (
    CHECKPOINT_KEYS,
    INEXACT,
    Checkpoint,
    CommittedRun,
    Logs,
    best_rolling_mean,
    best_validation,
    read_checkpoint,
    read_committed,
    read_logs,
    saved_config,
)
from .rundir import (
    LOCK_NAME,
    REPLAY_CHUNKS,
    TRAINER_FILES,
    LinkedFileError,
    RunLockedError,
    is_eval_file,
    is_replay_file,
    is_run_file,
    lend_lock,
    lock_run_dir,
    pause_for_tests,
    refuse_link,
    refuse_links,
    remove_run_files,
    remove_stale_temp_files,
    run_dir_contents,
    run_dir_is_locked,
    unlock_run_dir,
)
from .training_run import TrainingRun

__all__ = [
    "CHECKPOINT_KEYS",
    "CHUNK_BYTES",
    "EPISODE_FIELDS",
    "EVAL_RECORD",
    "INEXACT",
    "LOCK_NAME",
    "MAX_PARAMS",
    "MODEL_KEYS",
    "REPLAY_CHUNKS",
    "TRAINER_FILES",
    "TRAIN_SEED_STRIDE",
    "Checkpoint",
    "CheckpointError",
    "CommittedRun",
    "EnvSlots",
    "GreedyPolicy",
    "LinkedFileError",
    "Logs",
    "RunLockedError",
    "TrainingRun",
    "append_episodes",
    "append_rows",
    "atomic_torch_save",
    "atomic_write_bytes",
    "atomic_write_text",
    "best_rolling_mean",
    "best_validation",
    "episode_seed",
    "from_torch_tree",
    "half_state",
    "is_eval_file",
    "is_replay_file",
    "is_run_file",
    "json_text",
    "lend_lock",
    "load_into",
    "load_json",
    "load_policy",
    "load_replay_state",
    "lock_run_dir",
    "net_shapes",
    "pause_for_tests",
    "policy_record",
    "read_checkpoint",
    "read_committed",
    "read_episodes",
    "read_logs",
    "read_rows",
    "refuse_link",
    "refuse_links",
    "remove_replays",
    "remove_run_files",
    "remove_stale_temp_files",
    "replay_chunks_of",
    "rng_states",
    "rolling_mean",
    "run_dir_contents",
    "run_dir_is_locked",
    "safe_load",
    "save_json",
    "save_model",
    "save_replay_state",
    "saved_config",
    "set_rng_states",
    "stale_evaluation",
    "to_torch_tree",
    "truncate_rows",
    "unlock_run_dir",
    "versions",
    "weights_digest",
    "write_rows",
]
