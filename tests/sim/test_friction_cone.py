"""The simulator's friction holds a loaded tripod of spheres below the Coulomb angle.

MuJoCo's pyramidal cones creep at force ratios well below μ (measured: 4.6 mm/s on a 30°
slope with μ = 0.8, noslip on); the elliptic cones pronghorn uses hold, as Coulomb says.
"""

import mujoco
import numpy as np
import pytest


def _creep(cone: str, slope_deg: float, mu: float = 0.8) -> float:
    spheres = "".join(
        f'<geom type="sphere" size="0.03" pos="{x} {y} 0" mass="4" friction="{mu} 0.005 0.0001"/>'
        for x, y in ((0.1, 0.0), (-0.05, 0.087), (-0.05, -0.087))
    )
    xml = f"""<mujoco><option timestep="0.0005" noslip_iterations="10" cone="{cone}"/>
    <worldbody><geom type="box" size="1 1 0.05" euler="0 {-slope_deg} 0" friction="{mu} 0.005 0.0001"/>
    <body euler="0 {-slope_deg} 0"><freejoint/>{spheres}</body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    a = np.radians(slope_deg)
    d.qpos[0:3] = np.array([-np.sin(a), 0.0, np.cos(a)]) * (0.05 + 0.03 - 0.0005)
    mujoco.mj_step(m, d, nstep=4000)
    x0 = d.qpos[0:3].copy()
    mujoco.mj_step(m, d, nstep=2000)  # 1 s
    return float(np.linalg.norm(d.qpos[0:3] - x0))


@pytest.mark.parametrize("slope_deg", [20.0, 30.0, 35.0])
def test_elliptic_cones_hold_below_the_friction_angle(slope_deg):
    # tan 35° = 0.70 < μ = 0.8: Coulomb friction holds; allow 0.2 mm/s of solver softness
    assert _creep("elliptic", slope_deg) < 2e-4


def test_pyramidal_cones_creep_where_coulomb_holds():
    # the reason for the elliptic default: this fails the moment MuJoCo fixes it
    assert _creep("pyramidal", 30.0) > 1e-3


def test_beyond_the_friction_angle_it_slides():
    assert _creep("elliptic", 45.0) > 0.05  # tan 45° = 1 > μ
