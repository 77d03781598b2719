"""A griffe extension: find the subpackages that setuptools maps to other folders.

pam-gym installs the top-level folders ``controllers/``, ``baselines/`` and ``eval/`` as
``pam_gym.controllers``, ``pam_gym.baselines`` and ``pam_gym.eval`` (the
``[tool.setuptools.package-dir]`` table of ``pyproject.toml``). Griffe, which
mkdocstrings uses to read the sources, looks for ``pam_gym.controllers`` in
``pam_gym/controllers/`` and does not find it. When griffe has loaded ``pam_gym``, this
extension loads each mapped folder from the same table and attaches it under its
installed name, so ``::: pam_gym.controllers`` works in any checkout, editable install
or not, without importing the package.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import griffe

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["PackageDir"]


class PackageDir(griffe.Extension):
    """Attach ``package-dir`` subpackages to their parent package after it is loaded.

    :param pyproject: path of the ``pyproject.toml`` holding the mapping, relative to
        the directory mkdocs runs in.
    """

    def __init__(self, pyproject: str = "pyproject.toml") -> None:
        self.pyproject = Path(pyproject)
        table = tomllib.loads(self.pyproject.read_text(encoding="utf-8"))
        mapping = table["tool"]["setuptools"]["package-dir"]
        root = self.pyproject.resolve().parent
        #: installed dotted name -> source folder, for names below a top-level package
        self.mapped = {name: root / folder for name, folder in mapping.items()
                       if "." in name and (root / folder) != root / name.replace(".", "/")}

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader,
                   **kwargs: Any) -> None:
        """Load every mapped subpackage of ``pkg`` and attach it under its own name."""
        for name, folder in sorted(self.mapped.items()):
            parent_path, _, child = name.rpartition(".")
            if parent_path.split(".", 1)[0] != pkg.name:
                continue
            parent = pkg if parent_path == pkg.name else pkg[parent_path.split(".", 1)[1]]
            # Loaded as a top-level package from its folder, then moved under its parent:
            # an object's dotted path follows its parent chain, so its members become
            # pam_gym.controllers.pismc and so on.
            module = loader.load(folder, submodules=True)
            loader.modules_collection.del_member(module.name)
            parent.set_member(child, module)
