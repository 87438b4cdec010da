# SPDX-License-Identifier: Apache-2.0
"""Run management shared by the navigation and locomotion trainers.

A run lives in ``<runs_root>/<run_name>/``::

    config.json            resolved config (config_to_dict), written when the run is created
    metrics.jsonl          one JSON object per logged step, flushed on every write (survives a crash)
    tb/                    TensorBoard event files (SummaryWriter)
    checkpoints/latest.pt  newest checkpoint, rewritten atomically every time one is saved
    checkpoints/step_0000500.pt  periodic checkpoints

Checkpoints hold the step, the state dicts of the given models, optimizers, schedulers and other stateful objects
(anything with ``state_dict``/``load_state_dict``, e.g. :class:`warpswarm.gait.TrotGait`), and every RNG state
(python ``random``, numpy's global RNG, torch CPU and CUDA, plus named ``torch.Generator`` / ``numpy.random.Generator``
objects), so that resuming on the CPU continues bit-for-bit. They are written to a temporary file in the same
folder, fsynced, then ``os.replace``-d into place: a crash mid-write leaves the previous checkpoint intact.
They load with ``torch.load(weights_only=True)``. Warp kernels take explicit seeds and hold no global RNG state.

Errors a user can cause (existing run, nothing to resume, config mismatch) raise :class:`RunError` subclasses;
:func:`run_cli` turns them into a one-line message and exit status 2.

Trainer skeleton::

    parser = argparse.ArgumentParser(allow_abbrev=False)
    add_dataclass_args(parser, NavTrainConfig); add_run_args(parser)
    args = parser.parse_args(argv); cfg = config_from_namespace(NavTrainConfig, args)
    run = RunDir.create(args.runs_root, cfg.run_name, cfg, resume=args.resume, force=args.force)
    seed_everything(cfg.seed)
    ... build policy, optimizer, scheduler ...
    start = run.load_latest(models={"nav": policy}, optimizers={"nav": opt}, schedulers={"nav": sched}).step \\
        if args.resume else 0
    guard = NanGuard()
    with run.metrics(start_step=start) as log:
        for step in run.progress(cfg.opt_steps, initial=start):
            ...; loss.backward()
            result = guard.step(opt, loss, per_robot=[per_robot_loss])
            sched.step(); log.log(step + 1, {**terms, **guard.metrics()})
            run.save_checkpoint(step + 1, models=..., periodic=(step + 1) % cfg.checkpoint_every == 0)
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import logging
import os
import random
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from warpswarm.config import config_from_dict, config_to_dict

__all__ = [
    "RunError",
    "RunExistsError",
    "CheckpointNotFoundError",
    "CheckpointMismatchError",
    "ConfigMismatchError",
    "RunDir",
    "MetricsLogger",
    "RateMeter",
    "Checkpoint",
    "NanGuard",
    "NanGuardResult",
    "save_checkpoint",
    "torch_save_atomic",
    "load_checkpoint",
    "read_checkpoint",
    "capture_rng_state",
    "restore_rng_state",
    "seed_everything",
    "read_metrics",
    "add_run_args",
    "run_cli",
    "progress_bar",
]

log = logging.getLogger("warpswarm.runs")

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
TENSORBOARD_DIR = "tb"
CHECKPOINT_DIR = "checkpoints"
LATEST = "latest.pt"
CHECKPOINT_FORMAT = 1


class RunError(Exception):
    """A user-facing run problem; :func:`run_cli` prints it and exits with status 2."""


class RunExistsError(RunError):
    """The run folder already holds a run and neither resume nor force was given."""


class CheckpointNotFoundError(RunError):
    """The checkpoint (or the run to resume) does not exist."""


class CheckpointMismatchError(RunError):
    """A checkpoint lacks an object the caller asked to restore, or has an unknown format."""


class ConfigMismatchError(RunError):
    """Resuming with a config that differs from the run's stored config."""


# ---------------------------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------------------------


def _fsync_dir(path: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def torch_save_atomic(obj: Any, path: str | Path) -> Path:
    """``torch.save`` to ``path`` atomically (serialised in memory, then :func:`_atomic_write_bytes`); returns it."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    path = Path(path)
    _atomic_write_bytes(path, buf.getvalue())
    return path


def _flat_items(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flat_items(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# ---------------------------------------------------------------------------------------------------------------
# RNG
# ---------------------------------------------------------------------------------------------------------------


def seed_everything(seed: int) -> None:
    """Seed python ``random``, numpy's global RNG and torch (CPU and CUDA).

    Args:
        seed: Seed [-].
    """
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _numpy_generator_state(gen: np.random.Generator) -> dict[str, Any]:
    # PCG64 state words exceed 64 bits; strings keep them exact and loadable with weights_only.
    return {"json": json.dumps(gen.bit_generator.state)}


def capture_rng_state(generators: Mapping[str, torch.Generator | np.random.Generator] | None = None) -> dict:
    """Snapshot every RNG that training draws from.

    Args:
        generators: Named explicit generators (torch or numpy) to include.

    Returns:
        A dict of tensors, ints and strings (loadable with ``weights_only=True``).
    """
    version, internal, gauss = random.getstate()
    np_state = np.random.get_state(legacy=False)
    state: dict[str, Any] = {
        "python": {"version": version, "state": torch.tensor(internal, dtype=torch.int64), "gauss": gauss},
        "numpy": {"bit_generator": np_state["bit_generator"],
                  "key": torch.from_numpy(np_state["state"]["key"].astype(np.int64)),
                  "pos": int(np_state["state"]["pos"]), "has_gauss": int(np_state["has_gauss"]),
                  "gauss": float(np_state["gauss"])},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "generators": {},
    }
    for name, gen in (generators or {}).items():
        if isinstance(gen, torch.Generator):
            state["generators"][name] = {"torch": gen.get_state()}
        elif isinstance(gen, np.random.Generator):
            state["generators"][name] = {"numpy": _numpy_generator_state(gen)}
        else:
            raise TypeError(f"generator {name!r}: expected torch.Generator or numpy Generator, got {type(gen)}")
    return state


def restore_rng_state(state: Mapping[str, Any],
                      generators: Mapping[str, torch.Generator | np.random.Generator] | None = None) -> None:
    """Restore :func:`capture_rng_state` output.

    Args:
        state: Snapshot.
        generators: The same named generators that were captured; restored in place.

    Raises:
        CheckpointMismatchError: A named generator is missing from the snapshot.
    """
    py = state["python"]
    random.setstate((py["version"], tuple(int(x) for x in py["state"].tolist()), py["gauss"]))
    npst = state["numpy"]
    np.random.set_state({"bit_generator": npst["bit_generator"],
                         "state": {"key": npst["key"].numpy().astype(np.uint32), "pos": npst["pos"]},
                         "has_gauss": npst["has_gauss"], "gauss": npst["gauss"]})
    torch.set_rng_state(state["torch"])
    cuda = state.get("cuda", [])
    if cuda:
        if torch.cuda.is_available() and torch.cuda.device_count() == len(cuda):
            torch.cuda.set_rng_state_all(cuda)
        else:
            log.warning("checkpoint has CUDA RNG states for %d devices; not restored on this machine", len(cuda))
    for name, gen in (generators or {}).items():
        saved = state["generators"].get(name)
        if saved is None:
            raise CheckpointMismatchError(f"checkpoint has no RNG state for generator {name!r}")
        if isinstance(gen, torch.Generator):
            gen.set_state(saved["torch"])
        else:
            gen.bit_generator.state = json.loads(saved["numpy"]["json"])


# ---------------------------------------------------------------------------------------------------------------
# Checkpoints
# ---------------------------------------------------------------------------------------------------------------


class Checkpoint(NamedTuple):
    """What :func:`load_checkpoint` returns besides restoring objects in place."""

    step: int
    """Optimisation steps completed when the checkpoint was written."""
    extra: dict
    """The ``extra`` dict given to :func:`save_checkpoint`."""
    config: dict | None
    """The config dict stored with the checkpoint, if any."""
    path: Path
    """File loaded."""


def _checkpoint_payload(step: int, *, models: Mapping[str, torch.nn.Module], optimizers: Mapping[str, Any],
                        schedulers: Mapping[str, Any], stateful: Mapping[str, Any],
                        generators: Mapping[str, Any], extra: Mapping[str, Any] | None, config: Any) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "step": int(step),
        "models": {k: m.state_dict() for k, m in models.items()},
        "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
        "schedulers": {k: s.state_dict() for k, s in schedulers.items()},
        "stateful": {k: s.state_dict() for k, s in stateful.items()},
        "rng": capture_rng_state(generators),
        "extra": dict(extra or {}),
        "config": None if config is None else (config if isinstance(config, dict) else config_to_dict(config)),
    }


def save_checkpoint(paths: Path | str | Sequence[Path | str], step: int, *,
                    models: Mapping[str, torch.nn.Module], optimizers: Mapping[str, Any] | None = None,
                    schedulers: Mapping[str, Any] | None = None, stateful: Mapping[str, Any] | None = None,
                    generators: Mapping[str, Any] | None = None, extra: Mapping[str, Any] | None = None,
                    config: Any = None) -> None:
    """Atomically write one checkpoint to one or more paths.

    Args:
        paths: Destination file(s); the payload is serialised once and written to each.
        step: Optimisation steps completed.
        models: Named modules.
        optimizers: Named optimizers.
        schedulers: Named LR schedulers.
        stateful: Other named objects with ``state_dict()`` / ``load_state_dict()``.
        generators: Named explicit RNGs (torch or numpy) whose state must be restored on resume.
        extra: Small picklable extras (numbers, strings, tensors) returned by :func:`load_checkpoint`.
        config: Config dataclass (or its dict) stored alongside.
    """
    payload = _checkpoint_payload(step, models=models, optimizers=optimizers or {}, schedulers=schedulers or {},
                                  stateful=stateful or {}, generators=generators or {}, extra=extra, config=config)
    buf = io.BytesIO()
    torch.save(payload, buf)
    data = buf.getvalue()
    for p in [paths] if isinstance(paths, (str, Path)) else paths:
        _atomic_write_bytes(Path(p), data)


def read_checkpoint(path: Path | str, map_location: str | torch.device = "cpu") -> dict:
    """Load a checkpoint file as a dict (``weights_only=True``) without restoring anything.

    Raises:
        CheckpointNotFoundError: No such file.
        CheckpointMismatchError: Not a warpswarm checkpoint of a known format.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointNotFoundError(f"checkpoint not found: {path}")
    payload = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointMismatchError(f"{path} is not a warpswarm checkpoint (format {CHECKPOINT_FORMAT})")
    return payload


def _restore_group(payload: dict, group: str, objects: Mapping[str, Any], path: Path) -> None:
    saved = payload[group]
    for name, obj in objects.items():
        if name not in saved:
            raise CheckpointMismatchError(f"{path}: no {group[:-1]} named {name!r} (has {sorted(saved)})")
        obj.load_state_dict(saved[name])


def load_checkpoint(path: Path | str, *, models: Mapping[str, torch.nn.Module] | None = None,
                    optimizers: Mapping[str, Any] | None = None, schedulers: Mapping[str, Any] | None = None,
                    stateful: Mapping[str, Any] | None = None, generators: Mapping[str, Any] | None = None,
                    restore_rng: bool = True, map_location: str | torch.device = "cpu") -> Checkpoint:
    """Restore objects (in place) and RNG states from a checkpoint.

    Args:
        path: Checkpoint file.
        models: Named modules to load (strict ``load_state_dict``).
        optimizers: Named optimizers to load.
        schedulers: Named schedulers to load.
        stateful: Other named objects to load.
        generators: Named explicit RNGs to restore (only when ``restore_rng``).
        restore_rng: Also restore python/numpy/torch global RNGs (needed for a bit-for-bit resume; off when only
            reusing weights, e.g. a frozen locomotion policy inside navigation training).
        map_location: Device for loaded tensors.

    Returns:
        :class:`Checkpoint` with the step, extras and stored config.

    Raises:
        CheckpointNotFoundError: No such file.
        CheckpointMismatchError: An object asked for is not in the checkpoint.
    """
    path = Path(path)
    payload = read_checkpoint(path, map_location=map_location)
    _restore_group(payload, "models", models or {}, path)
    _restore_group(payload, "optimizers", optimizers or {}, path)
    _restore_group(payload, "schedulers", schedulers or {}, path)
    _restore_group(payload, "stateful", stateful or {}, path)
    if restore_rng:
        restore_rng_state(payload["rng"], generators)
    return Checkpoint(step=payload["step"], extra=payload["extra"], config=payload["config"], path=path)


# ---------------------------------------------------------------------------------------------------------------
# Metrics and progress
# ---------------------------------------------------------------------------------------------------------------


def _to_float(value: Any) -> float:
    if isinstance(value, torch.Tensor):
        return float(value.detach().reshape(()).item())
    return float(value)


def read_metrics_text(path: Path | str) -> str:
    """The text of a metrics file; a name ending in ``.gz`` (how the repository stores large logs) is gunzipped."""
    path = Path(path)
    if path.suffix == ".gz":
        with gzip.open(path, "rt") as f:
            return f.read()
    return path.read_text()


def read_metrics(path: Path | str) -> list[dict]:
    """All records of a ``metrics.jsonl`` or ``metrics.jsonl.gz`` (a torn last line from a crash is ignored)."""
    records = []
    for line in read_metrics_text(path).splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


class MetricsLogger:
    """Scalars to ``metrics.jsonl`` (flushed per write) and TensorBoard.

    On resume (``start_step > 0``), records with ``step > start_step`` left by the interrupted process are dropped
    from the JSONL and purged from TensorBoard, so the curves continue without duplicates.

    Args:
        run_path: Run folder.
        start_step: Step the run resumes from (0 for a fresh run).
        tensorboard: Also write TensorBoard events.
    """

    def __init__(self, run_path: Path | str, *, start_step: int = 0, tensorboard: bool = True) -> None:
        self.path = Path(run_path) / METRICS_FILE
        if start_step > 0 and self.path.exists():
            kept = [r for r in read_metrics(self.path) if r.get("step", 0) <= start_step]
            _atomic_write_bytes(self.path, "".join(json.dumps(r) + "\n" for r in kept).encode())
        self._file = open(self.path, "a", encoding="utf-8")
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(log_dir=str(Path(run_path) / TENSORBOARD_DIR), flush_secs=10,
                                         purge_step=start_step + 1 if start_step > 0 else None)

    def log(self, step: int, scalars: Mapping[str, Any]) -> None:
        """Record scalars for one step.

        Args:
            step: Optimisation step (x axis).
            scalars: ``{name: number or 0-d tensor}``; nested mappings are flattened with dots. Non-finite values
                are written as NaN/Infinity (Python's JSON reads them back).
        """
        flat = {k: _to_float(v) for k, v in _flat_items(scalars).items()}
        self._file.write(json.dumps({"step": int(step), "time": time.time(), **flat}) + "\n")
        self._file.flush()
        if self._writer is not None:
            for k, v in flat.items():
                self._writer.add_scalar(k, v, int(step))

    def close(self) -> None:
        """Flush and close both sinks."""
        if not self._file.closed:
            self._file.close()
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> MetricsLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RateMeter:
    """Throughput between successive :meth:`tick` calls (e.g. robot-steps/s).

    Args:
        units_per_tick: Work done per tick, e.g. ``robots * sim_steps_per_opt_step``.
    """

    def __init__(self, units_per_tick: float) -> None:
        self.units_per_tick = float(units_per_tick)
        self._last = time.perf_counter()

    def tick(self) -> float:
        """Units per second since the previous tick (or construction)."""
        now = time.perf_counter()
        rate = self.units_per_tick / max(now - self._last, 1e-9)
        self._last = now
        return rate


def progress_bar(total: int, *, initial: int = 0, desc: str | None = None, disable: bool | None = None):
    """A tqdm bar over ``range(initial, total)`` with rate and ETA.

    Args:
        total: Total steps.
        initial: First step (resumed runs start part-way).
        desc: Label.
        disable: ``None`` disables it when stderr is not a terminal.

    Returns:
        An iterable tqdm object yielding the step indices; ``set_postfix`` it with losses.
    """
    from tqdm import tqdm

    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(range(initial, total), total=total, initial=initial, desc=desc, disable=disable,
                dynamic_ncols=True, smoothing=0.1)


# ---------------------------------------------------------------------------------------------------------------
# Run folder
# ---------------------------------------------------------------------------------------------------------------


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k, "<missing>"), b.get(k, "<missing>"), f"{prefix}{k}.")
        return out
    return [] if a == b else [f"{prefix.rstrip('.')}: {a!r} -> {b!r}"]


class RunDir:
    """One training run's folder (layout in the module docstring).

    Construct with :meth:`create` (new or resumed run) or :meth:`open` (existing run, read-only use).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    @classmethod
    def create(cls, root: Path | str, name: str, config: Any, *, resume: bool = False, force: bool = False,
               allow_changes: Iterable[str] = ()) -> RunDir:
        """Create ``root/name`` for a new run, or reopen it to resume.

        Args:
            root: Runs root folder.
            name: Run name.
            config: Resolved config dataclass; written to ``config.json`` for a new run, compared with the stored
                one on resume.
            resume: Continue an existing run.
            force: Delete an existing run of the same name and start afresh (ignored with ``resume``).
            allow_changes: Dotted config keys allowed to differ on resume (e.g. ``"opt_steps"``).

        Returns:
            The run folder.

        Raises:
            RunExistsError: The run exists and neither ``resume`` nor ``force`` was given.
            CheckpointNotFoundError: ``resume`` but no such run.
            ConfigMismatchError: ``resume`` with a config that differs from the stored one.
        """
        if not name or "/" in name or name in (".", ".."):
            raise RunError(f"invalid run name {name!r}")
        run = cls(Path(root) / name)
        new = config_to_dict(config)
        if resume:
            if not run.config_path.is_file():
                raise CheckpointNotFoundError(f"cannot resume: no run at {run.path} (missing {CONFIG_FILE})")
            stored = json.loads(run.config_path.read_text())
            try:  # options added since the run was written take their defaults (config_from_dict, as read_config)
                effective = config_to_dict(config_from_dict(type(config), stored))
            except ValueError:  # an option this version no longer has: the diff names it
                effective = stored
            allowed = set(allow_changes)
            diffs = [d for d in _diff(effective, new) if d.split(":")[0] not in allowed]
            if diffs:
                raise ConfigMismatchError(f"config differs from the run being resumed ({run.path}): "
                                          + "; ".join(diffs))
            if stored != new:  # allowed changes, or options added since the run was written, at their defaults
                _atomic_write_bytes(run.config_path, (json.dumps(new, indent=2) + "\n").encode())
            return run
        if run.path.exists() and any(run.path.iterdir()):
            if not force:
                raise RunExistsError(f"run {run.path} already exists; pass --resume to continue it or --force to "
                                     "overwrite it")
            shutil.rmtree(run.path)
        run.path.mkdir(parents=True, exist_ok=True)
        run.checkpoint_dir.mkdir(exist_ok=True)
        _atomic_write_bytes(run.config_path, (json.dumps(new, indent=2) + "\n").encode())
        return run

    @classmethod
    def open(cls, path: Path | str) -> RunDir:
        """An existing run folder.

        Raises:
            CheckpointNotFoundError: ``path`` holds no run.
        """
        run = cls(path)
        if not run.config_path.is_file():
            raise CheckpointNotFoundError(f"no run at {run.path} (missing {CONFIG_FILE})")
        return run

    @property
    def config_path(self) -> Path:
        """``config.json``."""
        return self.path / CONFIG_FILE

    @property
    def checkpoint_dir(self) -> Path:
        """``checkpoints/``."""
        return self.path / CHECKPOINT_DIR

    @property
    def latest_path(self) -> Path:
        """``checkpoints/latest.pt``."""
        return self.checkpoint_dir / LATEST

    def checkpoint_path(self, step: int) -> Path:
        """Periodic checkpoint file of a step."""
        return self.checkpoint_dir / f"step_{step:07d}.pt"

    def list_checkpoints(self) -> list[Path]:
        """Periodic checkpoints, oldest first."""
        return sorted(self.checkpoint_dir.glob("step_*.pt"))

    def read_config(self, cls: type) -> Any:
        """The stored config as an instance of ``cls``."""
        return config_from_dict(cls, json.loads(self.config_path.read_text()))

    def save_checkpoint(self, step: int, *, periodic: bool = False, **objects: Any) -> Path:
        """Write ``latest.pt`` (and ``step_<step>.pt`` if ``periodic``); arguments as :func:`save_checkpoint`.

        Returns:
            The path of ``latest.pt``.
        """
        paths = [self.latest_path] + ([self.checkpoint_path(step)] if periodic else [])
        save_checkpoint(paths, step, **objects)
        return self.latest_path

    def load_latest(self, **objects: Any) -> Checkpoint:
        """Restore from ``latest.pt``; arguments as :func:`load_checkpoint`.

        Raises:
            CheckpointNotFoundError: The run has no checkpoint yet.
        """
        if not self.latest_path.is_file():
            raise CheckpointNotFoundError(f"cannot resume {self.path}: no checkpoint at {self.latest_path}")
        return load_checkpoint(self.latest_path, **objects)

    def metrics(self, *, start_step: int = 0, tensorboard: bool = True) -> MetricsLogger:
        """A :class:`MetricsLogger` on this run."""
        return MetricsLogger(self.path, start_step=start_step, tensorboard=tensorboard)

    def progress(self, total: int, *, initial: int = 0, desc: str | None = None, disable: bool | None = None):
        """:func:`progress_bar` labelled with the run name."""
        return progress_bar(total, initial=initial, desc=desc or self.path.name, disable=disable)


# ---------------------------------------------------------------------------------------------------------------
# NaN guard
# ---------------------------------------------------------------------------------------------------------------


class NanGuardResult(NamedTuple):
    """Outcome of one :meth:`NanGuard.check` / :meth:`NanGuard.step`."""

    updated: bool
    """The optimizer update is (was) safe to apply: loss and every gradient finite."""
    bad_robots: torch.Tensor
    """[k] long indices of robots with non-finite per-robot values, to be reset."""
    reset_all: bool
    """The update was refused and no robot could be singled out: reset every robot."""
    reason: str
    """Empty when all is finite; otherwise what was non-finite."""


class NanGuard:
    """Refuses optimizer updates on non-finite losses or gradients and names the robots to reset.

    Never trains on NaN: :meth:`step` calls ``optimizer.step()`` only when the loss and all parameter gradients are
    finite, and otherwise zeroes the gradients. Robots whose per-robot tensors (per-robot loss, gradients w.r.t.
    per-robot actions or states, ...) hold a non-finite value are returned for reset even when the update itself
    is fine (e.g. a masked-out robot whose state blew up). Counts are kept for the metrics log.

    Args:
        logger: Where warnings go; defaults to the ``warpswarm.runs`` logger.
    """

    def __init__(self, logger: logging.Logger | None = None) -> None:
        self.logger = logger or log
        self.skipped_updates = 0
        self.robots_reset = 0
        self.last_bad = 0

    def check(self, loss: torch.Tensor, *, per_robot: Sequence[torch.Tensor] = (),
              parameters: Iterable[torch.Tensor] = ()) -> NanGuardResult:
        """Inspect without stepping (counts are updated).

        Args:
            loss: Scalar loss.
            per_robot: Tensors with robots on dim 0 ([n, ...]); all must share n.
            parameters: Parameters whose ``.grad`` must be finite for the update to go ahead.

        Returns:
            :class:`NanGuardResult`.
        """
        reasons = []
        loss_ok = bool(torch.isfinite(loss.detach()).all())
        if not loss_ok:
            reasons.append("loss")
        grads = [p.grad for p in parameters if p.grad is not None]
        grads_ok = all(bool(torch.isfinite(g).all()) for g in grads)
        if not grads_ok:
            reasons.append("gradients")
        bad = None
        for t in per_robot:
            t = t.detach()
            row_bad = ~torch.isfinite(t.reshape(t.shape[0], -1)).all(dim=1) if t.dim() else ~torch.isfinite(t)
            bad = row_bad if bad is None else bad | row_bad.to(bad.device)
        device = loss.device
        bad_robots = (bad.nonzero().squeeze(-1) if bad is not None
                      else torch.zeros(0, dtype=torch.long, device=device))
        if bad_robots.numel():
            reasons.append(f"{bad_robots.numel()} robots")
        updated = loss_ok and grads_ok
        reset_all = not updated and bad_robots.numel() == 0
        self.last_bad = int(bad_robots.numel())
        self.robots_reset += self.last_bad
        if not updated:
            self.skipped_updates += 1
        if reasons:
            self.logger.warning("non-finite %s: %s%s", ", ".join(reasons),
                                "optimizer update skipped" if not updated else "update applied",
                                "; resetting all robots" if reset_all else "")
        return NanGuardResult(updated, bad_robots, reset_all, ", ".join(reasons))

    def step(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor, *, per_robot: Sequence[torch.Tensor] = (),
             parameters: Iterable[torch.Tensor] | None = None) -> NanGuardResult:
        """Check, then ``optimizer.step()`` if safe, else drop the gradients.

        Args:
            optimizer: Optimizer whose gradients are already computed (``loss.backward()`` done).
            loss: Scalar loss.
            per_robot: As :meth:`check`.
            parameters: Parameters to check; defaults to the optimizer's.

        Returns:
            :class:`NanGuardResult`.
        """
        if parameters is None:
            parameters = [p for g in optimizer.param_groups for p in g["params"]]
        result = self.check(loss, per_robot=per_robot, parameters=parameters)
        if result.updated:
            optimizer.step()
        else:
            optimizer.zero_grad(set_to_none=True)
        return result

    def metrics(self) -> dict[str, float]:
        """Counters for the metrics log."""
        return {"nan/skipped_updates": float(self.skipped_updates), "nan/robots_reset": float(self.robots_reset),
                "nan/bad_robots_last": float(self.last_bad)}


# ---------------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------------


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """Add ``--runs-root``, ``--resume`` and ``--force`` (not part of the resolved config)."""
    group = parser.add_argument_group("run")
    group.add_argument("--runs-root", default="runs", help="folder holding run folders (default: %(default)s)")
    group.add_argument("--resume", action="store_true", help="continue the run from its latest checkpoint")
    group.add_argument("--force", action="store_true", help="delete an existing run of the same name first")


def setup_or_discard(run: RunDir | None, resume: bool, setup: Callable[[], Any],
                     errors: tuple[type[BaseException], ...]) -> Any:
    """Return ``setup()`` (a trainer building its world); on one of ``errors`` leave nothing half-written.

    A run folder created for this run (not ``resume``) is removed, so the same command can be run again without
    ``--force``, and the error is raised again as :class:`RunError` (``run_cli`` prints it and exits with 2).
    """
    try:
        return setup()
    except errors as err:
        if run is not None and not resume:
            shutil.rmtree(run.path, ignore_errors=True)
        raise RunError(str(err)) from err


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Call ``main(argv)``, turning :class:`RunError` into ``error: <message>`` on stderr and status 2.

    Use as ``sys.exit(run_cli(main))`` in ``train/*.py``.

    Returns:
        ``main``'s return value (0 when it returns None), or 2 on a :class:`RunError`.
    """
    try:
        return int(main(argv) or 0)
    except RunError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
