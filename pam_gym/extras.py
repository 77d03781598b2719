"""Optional dependencies ("extras") and the one hint that installs them.

The core install (``pip install pam-gym``) runs the simulator, the classical controllers
and ``pam-eval`` without torch. Three extras add the rest:

=========  ==============================  ===============================================
extra      packages                        needed by
=========  ==============================  ===============================================
``rl``     stable-baselines3, torch        the policy controllers (``ppo``, ``sac``,
                                           ``td3``), ``pam-train``
``ray``    ray                             ``pam-eval ... --executor ray``
``tune``   optuna                          ``pam-calibrate``, ``pam-tune``
=========  ==============================  ===============================================

Every path that needs an extra calls :func:`require_extra` before it does anything else,
so a missing package is one line naming the install command
(``pip install "pam-gym[rl]"``), an :class:`MissingExtraError` (an ``ImportError``) in
Python and exit status 2 on the command line, never a traceback halfway through a run.
The wording lives only here.
"""

from __future__ import annotations

import importlib
import importlib.util

__all__ = ["EXTRAS", "MissingExtraError", "install_command", "is_installed",
           "missing_extra_error", "missing_packages", "require_extra"]

#: extra -> the modules it provides (their pip names in ``_PIP_NAMES`` where they differ).
EXTRAS: dict[str, tuple[str, ...]] = {
    "rl": ("stable_baselines3", "torch"),
    "ray": ("ray",),
    "tune": ("optuna",),
}
_PIP_NAMES = {"stable_baselines3": "stable-baselines3"}


class MissingExtraError(ImportError, ValueError):
    """A feature needs an optional dependency that is not installed (the message holds the
    ``pip install`` command).

    An ``ImportError`` (a package is missing) and a ``ValueError`` (the option that asked
    for it cannot be served), so code that turns bad options into one-line errors
    handles it too.
    """


def install_command(extra: str) -> str:
    """The command that installs ``extra``, e.g. ``pip install "pam-gym[rl]"``.

    :raises ValueError: an unknown extra.
    """
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; valid: {', '.join(EXTRAS)}")
    return f'pip install "pam-gym[{extra}]"'


def is_installed(extra: str) -> bool:
    """Whether every package of ``extra`` can be found, without importing any (for
    listings; :func:`require_extra` is the check before use)."""
    install_command(extra)  # validates the name
    return all(importlib.util.find_spec(module) is not None for module in EXTRAS[extra])


def missing_packages(extra: str) -> list[str]:
    """The pip names of the packages of ``extra`` that cannot be imported (empty: all there).

    A package counts as missing when importing it raises ``ImportError`` (not installed,
    or installed but broken); the import is real, so a present package is imported.
    """
    install_command(extra)  # validates the name
    missing = []
    for module in EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(_PIP_NAMES.get(module, module))
    return missing


def require_extra(extra: str, feature: str) -> None:
    """Make sure the packages of ``extra`` import, else say how to install them.

    :param extra: ``"rl"``, ``"ray"`` or ``"tune"`` (see the module table).
    :param feature: what needs them, for the message, e.g. ``"controller 'sac'"``.
    :raises MissingExtraError: a package is missing; the message is one line, e.g.
        ``controller 'sac' needs stable-baselines3 and torch, which are not installed:
        pip install "pam-gym[rl]"``.
    """
    missing = missing_packages(extra)
    if missing:
        raise missing_extra_error(extra, feature, missing)


def missing_extra_error(extra: str, feature: str,
                        missing: list[str] | None = None) -> MissingExtraError:
    """The error :func:`require_extra` raises, for callers that test for the packages in
    their own way (e.g. ``pam_gym.eval.executors.ray_available``).

    :param missing: the pip names that are missing (default: all of the extra's).
    """
    missing = list(missing or [_PIP_NAMES.get(m, m) for m in EXTRAS[extra]])
    names = " and ".join(missing)
    verb = "is" if len(missing) == 1 else "are"
    return MissingExtraError(f"{feature} needs {names}, which {verb} not installed: "
                             f"{install_command(extra)}", name=missing[0])
