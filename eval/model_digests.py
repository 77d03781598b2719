"""The content of the trained models a study's controllers load, as SHA-256 digests.

A study folder is one study (:mod:`pam_gym.eval.study_folder`), and a policy's numbers
depend on its weights and observation statistics, not on where they are: a model
retrained at the same path must not reuse the old model's cases. So the study's
settings (:meth:`pam_gym.eval.studies.Study.settings`) carry, for each controller that
loads a model, the digest of every file it loads; a changed file is a different study.

=============================  ==========================================================
controller                     what is hashed
=============================  ==========================================================
a policy family (``ppo``,       the files :func:`pam_gym.baselines.files.find_policy_files`
``ppo_rig``, ...; a seed's     resolves, as the controller loads them: the model zip and
label ``ppo_rig@3``)           its ``VecNormalize`` statistics (or none), with the rate
                               the policy acts at; without a ``model_path``, the shipped
                               model the name loads (a seed label: that seed's folder)
any other with a               the file; a folder: every file under it (names and
``model_path`` or              content), since what the controller reads from it is its
``vecnormalize`` path          own business
=============================  ==========================================================
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["MODEL_KEYS", "model_digests", "sha256_of"]

#: Controller overrides that name a file (or folder) the controller loads.
MODEL_KEYS: tuple[str, ...] = ("model_path", "vecnormalize")

_CHUNK = 1 << 20  # bytes read at a time


def sha256_of(path: str | os.PathLike[str]) -> str:
    """The SHA-256 (64 hex digits) of a file's bytes, or of a folder: every file under it,
    in sorted order, each as its relative path, a NUL and its bytes.

    :raises OSError: it cannot be read
    """
    path = Path(path)
    h = hashlib.sha256()
    if path.is_dir():
        for f in sorted(p for p in path.rglob("*") if p.is_file()):
            h.update(f.relative_to(path).as_posix().encode() + b"\0")
            _feed(h, f)
    else:
        _feed(h, path)
    return h.hexdigest()


def _feed(h: Any, path: Path) -> None:
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)


def model_digests(controllers: Sequence[str],
                  overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """``{controller: {"model": sha256, ...}}`` for each controller that loads a model
    (module table); controllers without a model are left out.

    A policy controller's entry is ``{"model": ..., "vecnormalize": sha256 or None,
    "policy_hz": Hz}``; another controller's has a digest per path override.

    :raises ValueError: a model file that cannot be found or read (the message names it)
    """
    from pam_gym.baselines.families import FAMILIES
    from pam_gym.eval.cases import registered_name

    out: dict[str, dict[str, Any]] = {}
    for name in controllers:
        ov = dict(overrides.get(name, {}))
        family = registered_name(name)
        try:
            if family in FAMILIES:
                out[name] = _policy_digests(name, family, ov)
            else:
                paths = {k: ov[k] for k in MODEL_KEYS
                         if isinstance(ov.get(k), (str, os.PathLike))}
                if paths:
                    out[name] = {("model" if k == "model_path" else k): sha256_of(v)
                                 for k, v in sorted(paths.items())}
        except OSError as err:
            raise ValueError(f"controller {name!r}: cannot read its model "
                             f"({type(err).__name__}: {err})") from None
    return out


def _policy_digests(label: str, family: str, ov: Mapping[str, Any]) -> dict[str, Any]:
    """A policy's digests: from its ``model_path``, else the folder ``label`` loads (a seed
    label ``family@s``: that shipped seed's; the family itself: its shipped model)."""
    from pam_gym.baselines.files import (
        find_policy_files,
        shipped_model_folder,
        shipped_seed_folder,
    )

    path = ov.get("model_path")
    if path is None:
        path = (shipped_model_folder(family) if label == family
                else shipped_seed_folder(family, int(label.partition("@")[2])))
    files = find_policy_files(path, ov.get("policy_hz"), ov.get("vecnormalize"))
    return {"model": sha256_of(files.model),
            "vecnormalize": sha256_of(files.vecnormalize) if files.vecnormalize else None,
            "policy_hz": float(files.policy_hz)}
