"""Live input in the loop: velocity commands reach the controller, pushes, reset; observers."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import short

from cfmpc.sim import LiveCommand, Push, StandController, TickInfo, load_log, simulate


class Commanded(StandController):
    """Stand controller that records set_command calls and resets."""

    def __init__(self, robot) -> None:
        super().__init__(robot)
        self.commands: list[tuple[float, float, float]] = []
        self.resets: list[float] = []

    def set_command(self, vx: float, vy: float, wz: float) -> None:
        self.commands.append((vx, vy, wz))

    def reset(self, t, q, v) -> None:
        self.resets.append(t)


class Script:
    """A live input that issues fixed commands at given ticks."""

    def __init__(self, plan: dict[int, LiveCommand]) -> None:
        self.plan, self.i, self.times = plan, 0, []

    def poll(self, t: float) -> LiveCommand:
        self.times.append(t)
        cmd = self.plan.get(self.i, LiveCommand())
        self.i += 1
        return cmd


def test_live_velocity_push_and_reset(robot, base_cfg, tmp_path):
    cfg = short(base_cfg, 0.2)
    push = Push(0.05, 0.03, (40.0, 0.0, 0.0))
    live = Script({
        2: LiveCommand(velocity=(0.2, 0.1, -0.3)),
        3: LiveCommand(velocity=(0.2, 0.1, -0.3)),  # unchanged: not forwarded again
        5: LiveCommand(pushes=(push,)),
        12: LiveCommand(reset=True),
    })  # fmt: skip
    ctl = Commanded(robot)
    seen: list[TickInfo] = []
    log = simulate(robot, ctl, cfg, live=live, observers=[seen.append], out_dir=tmp_path)
    assert log.outcome == "completed" and log.n_ticks == 20
    np.testing.assert_allclose(live.times, 0.01 * np.arange(20), atol=1e-12)
    assert ctl.commands == [(0.2, 0.1, -0.3)]
    np.testing.assert_array_equal(log.command[:2], np.tile([0.3, 0.0, 0.0], (2, 1)))
    np.testing.assert_array_equal(log.command[2:], np.tile([0.2, 0.1, -0.3], (18, 1)))
    # the push acts from 0.05 s for 0.03 s: ticks 5, 6, 7
    pushed = np.flatnonzero(log.push_force[:, 0])
    assert pushed.tolist() == [5, 6, 7] and log.push_force[5, 0] == 40.0
    assert log.meta["pushes"] == [push.to_dict()]
    # reset at tick 12: the controller is reset and the robot is back at the initial state
    assert ctl.resets == [0.0, pytest.approx(0.12)]
    np.testing.assert_allclose(log.qpos[12], log.qpos[0], atol=1e-12)
    assert not np.allclose(log.qpos[11], log.qpos[0], atol=1e-6)
    kinds = [(e["kind"], round(e["t"], 3)) for e in log.meta["live_events"]]
    assert kinds == [("velocity", 0.02), ("push", 0.05), ("reset", 0.12)]
    # observers see every tick with its result and command
    assert len(seen) == 20 and seen[3].command == (0.2, 0.1, -0.3)
    assert seen[4].t == pytest.approx(0.04) and seen[4].t_now == pytest.approx(0.05)
    np.testing.assert_array_equal(seen[7].result.tau, log.tau_cmd[7])
    # the command survives the file
    np.testing.assert_array_equal(load_log(tmp_path).command, log.command)


def test_velocity_command_needs_set_command(robot, base_cfg):
    live = Script({1: LiveCommand(velocity=(0.1, 0.0, 0.0))})
    log = simulate(robot, StandController(robot), short(base_cfg, 0.05), live=live)
    assert log.outcome == "error" and "set_command" in log.reason


def test_old_logs_without_command_use_the_target(robot, base_cfg, tmp_path):
    log = simulate(robot, StandController(robot), short(base_cfg, 0.03), out_dir=tmp_path)
    npz = tmp_path / "log.npz"
    with np.load(npz) as z:
        data = {k: z[k] for k in z.files if k != "command"}
    np.savez(npz, **data)
    loaded = load_log(tmp_path)
    np.testing.assert_array_equal(loaded.command, np.tile([0.3, 0.0, 0.0], (log.n_ticks, 1)))
