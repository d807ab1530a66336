"""Shared fixtures: the test plugin folder on sys.path, and small budgets."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

PLUGINS = Path(__file__).parent / "plugins"


@pytest.fixture(scope="session")
def tiny_plugin():
    """Import the out-of-tree test plugin (as ``--plugin tiny_plugin`` would)."""
    if str(PLUGINS) not in sys.path:
        sys.path.insert(0, str(PLUGINS))
    from study import registry

    registry.load_plugins(["tiny_plugin"])
    return "tiny_plugin"
