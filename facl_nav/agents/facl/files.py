"""The FACL model file: an ``.npz`` archive of the learner's arrays and a JSON header, no
pickle (:meth:`FACL.save <facl_nav.agents.facl.model.FACL.save>` writes it,
:meth:`FACL.load <facl_nav.agents.facl.model.FACL.load>` reads it). Here: the format's
version, the checks of a file read whole (keys, JSON types, arrays), the task settings of
its header, the check that an env is of the model's task, and :class:`FACLFileError`."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from facl_nav.agents.facl.reference import LearnerArrays

#: Version of the saved-model format: 2 adds the task's settings (``task_config``) and the
#: env id's version to the header; format 1 files are still read (see :meth:`FACL.load`).
FORMAT_VERSION = 2
#: The model formats :meth:`FACL.load` reads.
READABLE_FORMATS = (1, 2)


class FACLFileError(ValueError):
    """A file that is not a FACL model, is corrupt, or was made for another env."""


def _check_compatible(spec: dict[str, Any], config: Any, names: Any, what: str) -> None:
    """FACLFileError unless the env's task config (and observation) is the model's."""
    env_config = spec["task_config"]
    differ = config.differences(env_config)
    if differ or tuple(spec["observation_names"]) != tuple(names):
        parts = [f"{'task' if k == 'name' else k} (model {a!r}, env {b!r})" for k, (a, b) in
                 differ.items()]  # fmt: skip
        if tuple(spec["observation_names"]) != tuple(names):
            parts.append(f"observation (model {tuple(names)}, env"
                         f" {tuple(spec['observation_names'])})")  # fmt: skip
        raise FACLFileError(
            f"{what} was made for the task {config.label}; the env's task is"
            f" {env_config.label}: they differ in {', '.join(parts)}. Make the env with"
            " task_config=<the model's task_config>"
        )


#: The header keys every model file has (format 2 adds ``task_config`` and ``env_id``), with
#: the JSON types they must have.
_HEADER_KEYS: dict[str, tuple[type, ...]] = {
    "task": (str,),
    "observation_names": (list,),
    "rotations": (list,),
    "translations": (list, type(None)),
    "fis": (dict,),
    "params": (dict,),
    "seed": (int, type(None)),
    "num_timesteps": (int,),
    "rng_state": (dict,),
    "psi_index": (int,),
}
_HEADER_KEYS_V2: dict[str, tuple[type, ...]] = {
    "task_config": (dict,),
    "env_id": (str, type(None)),
}
_ARRAY_KEYS = (*LearnerArrays.SAVED, "psi_buffer")
#: The first bytes of a zip archive (an ``.npz`` file is one).
_ZIP_MAGIC = b"PK\x03\x04"


def _read_model_file(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays and the JSON header of a model file, checked whole (keys, JSON types,
    format); :class:`FACLFileError` says what is missing or wrong."""
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except FileNotFoundError:
        raise FACLFileError(f"no FACL model at {path}") from None
    except OSError as exc:
        raise FACLFileError(f"cannot read {path}: {exc.strerror or exc}") from exc
    if magic != _ZIP_MAGIC:
        raise FACLFileError(
            f"{path} is not a FACL model file (a FACL model is an .npz archive written by"
            " FACL.save)"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            content = {k: data[k] for k in data.files}
        meta = json.loads(str(content.pop("meta")))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        reason = "it has no header" if isinstance(exc, KeyError) else type(exc).__name__
        raise FACLFileError(f"{path} is not a readable FACL model ({reason})") from exc
    if not isinstance(meta, dict) or meta.get("format") != "facl-nav FACL model":
        raise FACLFileError(f"{path} is not a FACL model file")
    if meta.get("format_version") not in READABLE_FORMATS:
        raise FACLFileError(
            f"{path} has model format {meta.get('format_version')!r};"
            f" this version reads {READABLE_FORMATS}"
        )
    wanted = {**_HEADER_KEYS, **(_HEADER_KEYS_V2 if meta["format_version"] >= 2 else {})}
    missing = [k for k in wanted if k not in meta]
    if missing:
        raise FACLFileError(f"{path} is a damaged FACL model: its header lacks {missing}")
    wrong = [
        f"{k} ({type(meta[k]).__name__})"
        for k, types in wanted.items()
        if not isinstance(meta[k], types) or isinstance(meta[k], bool)
    ]
    if wrong:
        raise FACLFileError(
            f"{path} is a damaged FACL model: header fields of the wrong type: {wrong}"
        )
    absent = [k for k in _ARRAY_KEYS if k not in content]
    if absent:
        raise FACLFileError(f"{path} is a damaged FACL model: it lacks the arrays {absent}")
    return content, meta


def _saved_task_config(meta: dict[str, Any], path: Path) -> Any:
    """The task config of a model header (format 1: its v0 task, see :meth:`FACL.load`)."""
    from facl_nav.envs.task_config import TaskConfig, TaskConfigError

    names = meta.get("observation_names", [])
    try:
        if meta["format_version"] == 1:
            return TaskConfig.make(meta["task"], 0, include_raw_sonar="sonar0" in names)
        config = TaskConfig.from_dict(meta["task_config"], missing="paper")
    except (KeyError, TypeError, TaskConfigError) as exc:
        raise FACLFileError(f"{path} has no valid task settings: {exc}") from exc
    if config.name != meta.get("task"):
        raise FACLFileError(
            f"{path}: its task config is {config.name!r} but its task is {meta.get('task')!r}"
        )
    return config
