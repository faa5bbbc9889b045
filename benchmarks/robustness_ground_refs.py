"""Walking onto a slope or a step with ground-relative references (a script, not a test).

An experiment for the controller's owner, not a change to it: (mode "clip") the support height
a standing foot holds is no longer clipped to [-1 cm, 0] and need not be within 0.5 mm of z = 0
(``controller.support_depth_max`` and ``controller.touch_height`` set to 10 cm), and (mode
"relative", in this process only: ``References.tick`` monkeypatched) in addition the
base-height, touchdown-height and future-contact-height references are offset by the height of
the highest standing sole instead of z = 0. Prints the outcome per terrain and mode ("as_is":
the defaults).

    .venv/bin/python benchmarks/robustness_ground_refs.py as_is clip relative
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pinocchio as pin

import cfmpc.controller.references as refs
from cfmpc.config import load_config
from cfmpc.experiments.robustness import scenario_walk

TERRAINS = ("step:1,0.3", "step:2,0.3", "step:-2,0.3", "slope:2.5,0.3", "slope:-2.5,0.3")


def _relative_tick(orig):
    def tick(self, t, q0, v0, jc, sole_rot):
        model = self.robot.pin_model
        data = model.createData()
        pin.forwardKinematics(model, data, q0)
        z = np.array([pin.updateFramePlacement(model, data, self.robot.sole_frame_ids[s])
                      .translation[2] for s in ("left", "right")])
        standing = self.sampler.schedule.contact(t)
        g = float(np.max(z[standing])) if standing.any() else 0.0
        sample = self.sampler.sample
        self.sampler.sample = lambda t0: dataclasses.replace(
            sample(t0), base_height=sample(t0).base_height + g)
        try:
            tk = orig(self, t, q0, v0, jc, sole_rot)
        finally:
            self.sampler.sample = sample
        c = tk.contact
        n1 = c.shape[0]
        first_swing = np.where((~c).any(axis=0), np.argmax(~c, axis=0), n1)
        held = c[0] & (np.arange(n1)[:, None] < first_swing)
        tk.foot_height_ref = tk.foot_height_ref + np.where(held, 0.0, g)
        tk.held_vals = tk.held_vals.copy()
        tk.held_vals[:, [0, 3]] += np.where(held, 0.0, g)  # (n+1, 6): h, roll, pitch per foot
        return tk

    return tick


def main(modes: list[str]) -> None:
    """Run every terrain in every mode (each mode in a fresh patch state)."""
    original = refs.References.tick
    base = {"sim.duration": 6.0, "controller.realtime": False}
    for mode in modes:
        refs.References.tick = original
        overrides = dict(base)
        if mode in ("clip", "relative"):
            overrides.update({"controller.support_depth_max": 0.10,
                              "controller.touch_height": 0.10})
        if mode == "relative":
            refs.References.tick = _relative_tick(original)
        cfg = load_config(None, overrides)
        for terrain in TERRAINS:
            s = scenario_walk(cfg, {"perturbation": {"terrain": [terrain]}})
            stop = s["extra"]["stop_time_s"]
            print(f"{mode}: {terrain}: {s['outcome']}"
                  + (f" at {stop:.2f} s" if stop is not None else ""), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or ["as_is", "clip", "relative"])
