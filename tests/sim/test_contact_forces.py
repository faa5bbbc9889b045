"""foot_contact_forces on a small MJCF scene: boxes resting on a floor carry their weight."""

import mujoco
import numpy as np

from cfmpc.sim.state import foot_contact_forces

# two "feet" (boxes) of 2 kg and 3 kg on a floor, and a 1 kg box on top of the second
_XML = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="a" pos="0 0 0.05"><freejoint/>
      <geom name="foot_a" type="box" size="0.1 0.05 0.05" mass="2"/></body>
    <body name="b" pos="1 0 0.05"><freejoint/>
      <geom name="foot_b" type="box" size="0.1 0.05 0.05" mass="3"/></body>
    <body name="c" pos="1 0 0.16"><freejoint/>
      <geom name="top" type="box" size="0.05 0.05 0.05" mass="1"/></body>
  </worldbody>
</mujoco>
"""


def test_resting_feet_carry_their_weight():
    model = mujoco.MjModel.from_xml_string(_XML)
    data = mujoco.MjData(model)
    for _ in range(1500):  # settle
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    floor, foot_a, foot_b, top = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
                                  for n in ("floor", "foot_a", "foot_b", "top"))
    pairs = set(zip(data.contact.geom1[: data.ncon].tolist(),
                    data.contact.geom2[: data.ncon].tolist(), strict=True))
    assert pairs == {(floor, foot_a), (floor, foot_b), (foot_b, top)}
    g = -model.opt.gravity[2]
    # the force ON each foot from the floor (geom1 of its contacts): up, what it carries
    f = foot_contact_forces(model, data, floor, [foot_a, foot_b])
    np.testing.assert_allclose(f[:, 2], [2.0 * g, 4.0 * g], rtol=1e-3)
    np.testing.assert_allclose(f[:, :2], 0.0, atol=1e-6)
    # a "ground" that is geom2 of the contact: the top box presses foot_b down by its weight
    f_top = foot_contact_forces(model, data, top, [foot_b])
    np.testing.assert_allclose(f_top, [[0.0, 0.0, -1.0 * g]], rtol=1e-3, atol=1e-6)
    # several ground geoms add up, in contact order; a geom in no contact gives nothing
    both = foot_contact_forces(model, data, [floor, top], [foot_a, foot_b])
    np.testing.assert_allclose(both, [f[0], f[1] + f_top[0]], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(foot_contact_forces(model, data, foot_a, [top]),
                                  np.zeros((1, 3)))
