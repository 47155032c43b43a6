"""The plant's run-time physical parameters (``sim.plant.RUNTIME_PARAMETERS``: the object's mass, the contact
law's stiffness, damping and friction, the object's mount): one plant and one compiled mission for every
value of them (a campaign over them builds once), and each value reaching the physics it names, shown by
laws (the object's equilibrium on its clip, the wall's Hunt-Crossley force, Coulomb's sliding limit, the
sphere's angular momentum), not by the formulas."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flyinghand_sym.campaign import engine
from flyinghand_sym.campaign.spec import parse_campaign
from flyinghand_sym.sim import frame, run
from flyinghand_sym.sim.integrators import choose_step, initial_state
from flyinghand_sym.sim.mission import load_mission
from flyinghand_sym.sim.plant import N_INPUT, STATE, build_plant, plant_structure, tick_par
from flyinghand_sym.sim.timing import controller_timing


def _vary(params, mass=0.08, k=3.0e5, lam=0.3, mu=0.4, shift=(0.0, 0.0, 0.0)):
    c = dataclasses.replace(params.contact, stiffness=k, damping=lam, friction=mu)
    o = dataclasses.replace(params.object, position_i=tuple(np.add(params.object.position_i, shift)))
    return dataclasses.replace(params, contact=c, object=o,
                               payload=dataclasses.replace(params.payload, object_mass=mass))


@pytest.fixture(scope="module")
def mission():
    return load_mission()


def test_every_runtime_value_shares_one_plant_and_a_compiled_parameter_does_not(params):
    """The run-time keys leave the plant's structure alone; a frictionless contact (another law), the UAV's
    mass (compiled in) do not."""
    other = _vary(params, shift=(0.0, 0.05, -0.1))
    assert plant_structure(other) == plant_structure(params)
    assert build_plant(other) is build_plant(params)
    assert build_plant(_vary(params, mu=0.0)) is not build_plant(params)
    heavier = dataclasses.replace(params, quadrotor=dataclasses.replace(params.quadrotor, mass=1.8))
    assert plant_structure(heavier) != plant_structure(params)


def _object_away(params, mission, pen=0.0, v=(0.0, 0.0, 0.0), z_w=(0.0, 0.0)):
    """The plant's x' with the object pressed ``pen`` (m) into the wall at its mount, moving at v (m/s, F_i),
    its wall bristle at z_w (m), the clip open, the hand far from it."""
    x = initial_state(params, mission)
    n_w = np.array(params.object.wall_normal_i)
    x[STATE["p_o_i"]] = np.array(params.object.position_i) - pen * n_w
    x[STATE["v_o_i"]] = v
    x[STATE["omega_o_i"]] = 0.0
    x[STATE["z_w"]] = z_w
    u = np.zeros(N_INPUT)
    return np.asarray(build_plant(params).rhs(x, u, tick_par(params, attached=0.0))[0]).ravel()


def test_the_wall_pushes_with_the_runs_stiffness_and_damping_on_the_runs_mass(params, mission):
    """Pressed 0.1 mm into the wall at 0.05 m/s: m a_n = k d^n (1 + lambda d') with this run's k, lambda and
    m (the wall's normal force on the sphere, Newton's second law), at two sets of values."""
    for p in (_vary(params), _vary(params, mass=0.03, k=1.2e5, lam=0.9, shift=(0.0, 0.03, 0.02))):
        d, v_in = 1e-4, 0.05
        n_w = np.array(p.object.wall_normal_i)
        xd = _object_away(p, mission, pen=d, v=-v_in * n_w)
        a = xd[STATE["v_o_i"]] - np.array([0.0, 0.0, p.environment.gravity])
        c = p.contact
        f_n = c.stiffness * d ** c.exponent * (1 + c.damping * v_in)
        assert p.payload.object_mass * a @ n_w == pytest.approx(f_n, rel=1e-9)
        assert np.linalg.norm(a - (a @ n_w) * n_w) < 1e-9 * np.linalg.norm(a)


def test_a_sliding_contact_takes_the_runs_coulomb_limit_and_turns_the_sphere(params, mission):
    """Sliding along the wall with the bristle at its sliding deflection mu f_n / sigma_0: the friction is
    mu f_n against the sliding (Coulomb's limit with this run's mu), and its moment R mu f_n about the centre
    turns the sphere at R mu f_n / (2/5 m R^2) (its angular momentum balance, with this run's m)."""
    p = _vary(params, mass=0.06, mu=0.45)
    c, d = p.contact, 2e-4
    n_w = np.array(p.object.wall_normal_i)
    t1 = np.cross([0.0, 0.0, 1.0], n_w)
    t1 /= np.linalg.norm(t1)
    f_n = c.stiffness * d ** c.exponent
    xd = _object_away(p, mission, pen=d, v=0.1 * t1, z_w=(c.friction * f_n / c.bristle_stiffness, 0.0))
    m, R = p.payload.object_mass, p.object.radius
    a = xd[STATE["v_o_i"]] - np.array([0.0, 0.0, p.environment.gravity])
    assert m * a @ n_w == pytest.approx(f_n, rel=1e-9)
    assert m * a @ t1 == pytest.approx(-c.friction * f_n, rel=1e-6)
    spin = xd[STATE["omega_o_i"]]
    assert np.linalg.norm(spin) == pytest.approx(R * c.friction * f_n / (0.4 * m * R ** 2), rel=1e-6)


@pytest.mark.slow
def test_one_compiled_mission_flies_every_runtime_value_and_each_reaches_the_plant(params, mission):
    """Two runs with other masses, contact laws and mounts share the first's compiled frame (the same
    integration step given); in each the object rests on its clip at its own mount, sagged by its own
    weight: a plant that took the defaults' mass or mount would move it (by 1.5e-5 m, or 3 cm)."""
    step = choose_step(_vary(params, k=4.0e5), mission, controller_timing(params)[0])[:2]
    before = frame.build_frame.cache_info().misses
    for p in (_vary(params, mass=0.08, k=4.0e5, shift=(0.0, 0.03, 0.0)),
              _vary(params, mass=0.03, k=1.5e5, lam=0.9, mu=0.8, shift=(0.0, -0.02, -0.05))):
        res = run.simulate(p, mission, duration=0.3, step_floor=step)
        assert (res.timing.method, res.timing.substeps) == step
        p_o = res.x("p_o_i")
        rest = initial_state(p, mission)[STATE["p_o_i"]]
        assert np.max(np.abs(p_o - rest[:, None])) < 1e-9
    assert frame.build_frame.cache_info().misses - before <= 1


CAMPAIGN = """runs = 3
seed = 11
mission = "short"
[[vary]]
key = "payload.object_mass"
dist = "uniform"
low = 0.03
high = 0.08
[[vary]]
key = "contact.stiffness"
dist = "log-uniform"
low = 1.0e5
high = 4.0e5
[[vary]]
key = "contact.friction"
dist = "normal"
mean = 0.6
std = 0.1
[[vary]]
key = "firmware.link_delay"
dist = "grid"
values = [0.008, 0.02]
"""


@pytest.mark.slow
def test_a_campaign_over_the_physics_and_the_delay_builds_its_mission_once(params, tmp_path):
    """Three runs of different masses, contact laws and link delays (2 and 5 firmware samples) on one
    worker: one frame built; the campaign's step is at least as fine as every run's own need, and every run
    grasps and carries the object."""
    c = parse_campaign(CAMPAIGN, str(tmp_path / "c.toml"), tmp_path)
    step = engine.common_step(c, params)
    assert step is not None
    before = frame.build_frame.cache_info().misses
    rows = engine.run_batch(c.text, c.source, params.to_dict(), [0, 1, 2], step)
    assert frame.build_frame.cache_info().misses - before <= 1
    mission = engine._mission(c, {})
    for r in rows:
        assert r["status"] == "ok" and r["goal_reached"], r
        p = engine.run_params(c, r["run_id"], {k[2:]: v for k, v in r.items() if k.startswith("v:")}, params)
        own = choose_step(p, mission, controller_timing(p)[0])
        assert own[0] == step[0] and own[1] <= step[1]
    assert len({r["v:firmware.link_delay"] for r in rows}) == 2


def test_the_runtime_table_is_the_one_source_of_the_plants_inputs_the_frames_slots_and_the_campaign_keys():
    """``sim.plant.RUNTIME`` is the only list of the run-time physical parameters: the plant's par from its
    first slot on, the frame's ``physical`` constants, ``physical_values`` and ``plant_structure`` all
    follow it, each key is a key of the parameter files, the contact law's entries are the model's own
    ``RUNTIME_COEFFICIENTS``, and ``plant_structure`` resets exactly those keys (a run-time parameter added
    to one of these places and not the others fails here)."""
    import dataclasses

    from flyinghand_sym.control.impedance import parameter_value
    from flyinghand_sym.models import contact
    from flyinghand_sym.params import load_params, scalar_keys
    from flyinghand_sym.sim import layout, plant

    params = load_params()
    sizes = sum(r.size for r in plant.RUNTIME)
    assert plant.N_RUNTIME == sizes == len(plant.physical_values(params))
    assert plant.RUNTIME_SLICE.stop - plant.RUNTIME_SLICE.start == sizes and plant.RUNTIME_SLICE.stop == plant.N_PARAM
    assert layout.CONST["physical"].stop - layout.CONST["physical"].start == sizes
    slots = [name for name, _ in plant.PARAMS[plant.PARAMS.index((plant.RUNTIME[0].slot,
                                                                  sum(r.size for r in plant.RUNTIME
                                                                      if r.slot == plant.RUNTIME[0].slot))):]]
    assert slots == list(dict.fromkeys(r.slot for r in plant.RUNTIME))
    assert [r.key.split(".")[1] for r in plant.RUNTIME if r.key.startswith("contact.")] == \
        list(contact.RUNTIME_COEFFICIENTS)
    keys = set(scalar_keys())
    for r in plant.RUNTIME:
        assert r.key in keys or all(f"{r.key}[{i}]" in keys or r.size > 1 for i in range(r.size)), r.key
    # physical_values reads each key where the table says
    par = plant.tick_par(params)
    at = plant.RUNTIME_SLICE.start
    for r in plant.RUNTIME:
        v = np.atleast_1d(getattr(getattr(params, r.key.split(".")[0]), r.key.split(".")[1]))
        assert np.array_equal(par[at:at + r.size], np.asarray(v, float)), r.key
        at += r.size
    # plant_structure: every run-time key back at the defaults', nothing else of the plant's
    changed = dataclasses.replace(
        params, payload=dataclasses.replace(params.payload, object_mass=0.2),
        contact=dataclasses.replace(params.contact, stiffness=3e5, damping=0.4, friction=0.3),
        object=dataclasses.replace(params.object, position_i=(0.1, 0.2, -1.1)))
    assert plant.plant_structure(changed) == plant.plant_structure(params)
    assert parameter_value(changed, "payload.object_mass") == 0.2
    heavier = dataclasses.replace(params, quadrotor=dataclasses.replace(params.quadrotor, mass=2.0))
    assert plant.plant_structure(heavier) != plant.plant_structure(params)
