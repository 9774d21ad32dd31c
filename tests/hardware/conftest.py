"""Fixtures of the hardware tests: emulators on real pseudo-terminals and Boards on them."""
from __future__ import annotations

import pytest

from hardware.board import Board
from hardware.emulator import Emulator


@pytest.fixture
def emulator_factory():
    made = []

    def make(**kw):
        emu = Emulator(**kw).start()
        made.append(emu)
        return emu

    yield make
    for e in made:
        e.stop()


@pytest.fixture
def board_factory():
    made = []

    def make(port, config, robot=None, activate=True, **kw):
        b = Board(port, config, robot=robot, **kw)
        b.open()
        made.append(b)
        if activate:
            b.configure()
            b.activate()
        return b

    yield make
    for b in made:
        b.close()


@pytest.fixture(params=("emulator", "firmware"))
def dut_factory(request):
    """Boards under test, both kinds: ``make(**BoardUnderTest options)`` (see boards.py)."""
    from boards import BoardUnderTest, skip_unless_available
    skip_unless_available(request.param, request)
    made = []

    def make(**kw):
        b = BoardUnderTest(request.param, **kw).start()
        made.append(b)
        return b

    yield make
    for b in made:
        b.close()
