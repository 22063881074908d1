"""Whether the optional `gnn` extra (PyTorch, PyTorch Geometric) is installed: the
training modules need it, the dataset and the rest of the planner do not. Imports no
framework itself (find_spec only looks)."""
from __future__ import annotations

import importlib.util

INSTALL = "pip install -e '.[gnn]'"
PACKAGES = {"torch": "torch", "torch_geometric": "torch-geometric"}


class MissingExtra(ImportError):
    """A command needs the optional `gnn` extra; the message says how to install it."""


def missing() -> list[str]:
    """The distributions of the extra that are not importable here."""
    return [dist for module, dist in PACKAGES.items() if importlib.util.find_spec(module) is None]


def available() -> bool:
    return not missing()


def require_extra() -> None:
    """MissingExtra naming `pip install -e .[gnn]` unless torch and torch_geometric import."""
    absent = missing()
    if absent:
        raise MissingExtra(f"GNN training needs the optional 'gnn' extra ({', '.join(absent)} not installed): "
                           f"{INSTALL}")
