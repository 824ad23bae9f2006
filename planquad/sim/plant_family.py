"""Plants that differ from one compiled plant only in the vehicle's mass and inertia, without
compiling each (a sweep over plant.mass and plant.inertia builds hundreds: ~0.7 ms of MjSpec
compile each quiet, most of a sample's set-up; a copied model ~0.3 ms).

A variant is the first plant's MjModel copied, the body's mass and inertia set as build_plant's
MjSpec edit sets them, `mj_setConst` (the quantities derived from them: subtree masses, the
inverse weights, the actuators' acc0) and the two statistics MuJoCo's compiler sets and
`mj_setConst` leaves (stat.meanmass: the mean body mass; stat.meaninertia: the mean of the
joint-space inertia's diagonal at qpos0). Whether that is the compiled model bit for bit is
asked of MuJoCo, not assumed: the first variant of a family is compiled too and the two MJBs
(every field of the model) compared; on any difference every plant of the family is compiled.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Callable

import mujoco
import numpy as np

from planquad.sim.plant import Plant
from planquad.vehicle.params import Vehicle


def plant_family(vehicles: list[Vehicle], build: Callable[[int], Plant], alike: list[bool]) -> list[Plant]:
    """build(i) for each vehicle i, or its plant derived from plant 0's model where alike[i] (it
    differs from vehicle 0 in mass and inertia only, and its plant is otherwise built as plant
    0 is: the same actuator, timestep, integrator, model file, ground and controller states),
    once the first such derivation's MJB equals its compiled model's. Plants built without
    artefacts (xml, mjb empty), as a sweep's are."""
    first = build(0)
    plants, verified, scratch = [first], None, None
    for i in range(1, len(vehicles)):
        if not alike[i] or verified is False:
            plants.append(build(i))
            continue
        scratch = mujoco.MjData(first.model) if scratch is None else scratch    # ~1 ms: one a family
        derived = _derived(first, vehicles[i], scratch)
        if verified is None:        # MuJoCo says whether the derivation is its compiler's
            compiled = build(i)
            verified = _mjb(derived.model) == _mjb(compiled.model)
            plants.append(compiled)
            continue
        plants.append(derived)
    return plants


def alike_but_mass(vehicle: Vehicle, first: Vehicle) -> bool:
    """Whether `vehicle` is `first` but for its mass and inertia."""
    return dataclasses.replace(vehicle, mass=first.mass, inertia=first.inertia) == first


def _derived(first: Plant, vehicle: Vehicle, scratch: mujoco.MjData) -> Plant:
    """Plant `first` with the vehicle's mass and inertia (scratch: an MjData of first's model,
    mj_setConst's workspace, shared by the family: the same sizes)."""
    model = copy.copy(first.model)
    body = model.body("vehicle").id
    model.body_mass[body] = vehicle.mass
    model.body_inertia[body] = [vehicle.inertia] * 3       # as build_plant's MjSpec edit
    mujoco.mj_setConst(model, scratch)
    model.stat.meanmass = float(np.mean(model.body_mass[1:]))
    model.stat.meaninertia = float(np.sum(model.dof_M0) / model.nv)
    return dataclasses.replace(first, model=model)


def _mjb(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()
