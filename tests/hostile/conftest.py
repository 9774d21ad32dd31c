"""Fixtures of the hostile-input suite."""
from __future__ import annotations

import pytest

from hostile_files import make_all


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """Every hostile file (see hostile_files.py): case name -> path."""
    return make_all(tmp_path_factory.mktemp("hostile"))
