"""The batch engine's model (`qcar_mj.sim.replicas.replica_model`): a copied group of
replicas with each replica's parameters written after attaching compiles to the model of
the plain construction (each child written, then attached one by one), array for array."""

import mujoco
import numpy as np
import pytest

from qcar_mj.scenarios import load_scenario
from qcar_mj.sim import replicas
from qcar_mj.vehicle.model import apply_to_spec, resolve_model_path


def _plain(model: str, params) -> mujoco.MjModel:
    """The plain construction: every child written before it is attached."""
    path = resolve_model_path(model)
    source = mujoco.MjSpec.from_file(str(path))
    replicas._strip(source)
    root = mujoco.MjSpec()
    replicas._copy_options(root, source)
    root.option.disableflags |= replicas._DISABLED_STAGES
    size = replicas.ATTACH_GROUP_SIZE
    for start in range(0, len(params), size):
        group = mujoco.MjSpec()
        replicas._copy_options(group, root)
        for k, p in enumerate(params[start : start + size]):
            child = source.copy()
            apply_to_spec(child, path, p)
            group.attach(child, prefix=f"r{k}_", frame=group.worldbody.add_frame())
        root.attach(group, prefix=f"g{start // size}_", frame=root.worldbody.add_frame())
    return root.compile()


def _arrays(model: mujoco.MjModel) -> dict[str, bytes]:
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:  # a binding property that cannot be read here
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.tobytes() + str(value.shape).encode()
    return out


@pytest.mark.parametrize("scenario", ["paper-2", "full-bump"])
def test_copied_groups_written_afterwards_compile_to_the_plain_model(scenario):
    base = load_scenario(scenario).plant().params
    n = replicas.ATTACH_GROUP_SIZE + 5  # one full group, copied, and a partial one
    params = [base.replace(m_s=base.m_s * (0.9 + 0.01 * i)) for i in range(n)]
    model, index = replicas.replica_model(load_scenario(scenario).model, params)
    plain = _plain(load_scenario(scenario).model, params)
    ours, theirs = _arrays(model), _arrays(plain)
    assert ours.keys() == theirs.keys() and len(ours) > 100
    assert [k for k in ours if ours[k] != theirs[k]] == []
    assert len(index) == n and index[-1].prefix == "g1_r4_"


def test_each_replica_holds_its_own_masses():
    base = load_scenario("paper-2").plant().params
    params = [base.replace(m_s=500.0 + i) for i in range(replicas.ATTACH_GROUP_SIZE + 2)]
    model, index = replicas.replica_model("quarter_car", params)
    for rep, p in zip(index, params, strict=True):
        chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, rep.prefix + "chassis")
        assert model.body_mass[chassis] == p.m_s
