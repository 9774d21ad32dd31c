"""A dropped link mid-move: the board stops by itself within the watchdog, the host reports
the loss, reconnects, reads the position back and carries on from there.

The watchdog runs at its default, 150 ms.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hardware.errors import BoardFaultError, LinkLostError

from hw_helpers import CLOCK_HZ, circle_trajectory, config_for

WATCHDOG_S = 0.15


def test_disconnect_stops_the_board_and_the_host_resynchronises(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", watchdog_s=WATCHDOG_S)
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]
    emu = emulator_factory(initial_positions=x0)
    board = board_factory(emu.port, cfg, robot=robot, lost_timeout_s=0.5)
    job = board.stream(traj)
    t_start = job.t0_tick / CLOCK_HZ
    while emu.now_tick() / CLOCK_HZ < t_start + 0.3:          # well into the circle
        time.sleep(0.005)
    cut = emu.now_tick()
    emu.disconnect(1.2)
    with pytest.raises(LinkLostError):
        job.wait(5.0)
    # the board stopped on its own: last pulse within watchdog + its deceleration ramp
    log = [emu.step_log(j)[0] for j in range(3)]
    last = max(int(t[-1]) for t in log)
    ramp_s = 35_000 / cfg.axes[0].max_accel_steps_s2        # from the circle's peak rate
    assert (last - cut) / CLOCK_HZ <= WATCHDOG_S + ramp_s + 0.01, (last - cut) / CLOCK_HZ
    assert emu.core.fault_log and emu.core.fault_log[0][1] == "WATCHDOG"
    assert all(a.enabled for a in emu.core.axes)              # drivers still hold the arms
    assert not emu.core.moving
    # the cable comes back: reconnect, the fault and the true position are read back
    time.sleep(max(0.0, 1.25 - (emu.now_tick() - cut) / CLOCK_HZ))
    st = board.reconnect(timeout_s=5.0)
    assert st.fault == "WATCHDOG"
    assert st.positions_steps == emu.positions_steps
    assert st.steps_executed == tuple(t.size for t in log)
    with pytest.raises(BoardFaultError):
        board.run(traj)                                        # latched until cleared
    st = board.clear_fault()
    assert st.fault == "NONE"
    # carry on from where the board really is: back to the circle's start, exactly
    rep = board.move_to(traj.q[0], 1.0)
    assert rep.steps_executed == rep.steps_commanded
    assert emu.positions_steps == tuple(x0) == board.status().positions_steps
    net = np.array(x0) - np.array(st.positions_steps)
    assert tuple(net) == rep.net_steps
