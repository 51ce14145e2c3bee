"""Bring-up of a run: the physics cores built, and every input validated, from a scenario.

Every mode calls these functions (the direct scheduler, each node, the launcher), so that all
construct identical objects from identical inputs.  :func:`validate` is the one check of every
parameter source before anything starts; :func:`shape` the one place where the step, the number
of steps and the number of controller groups of a run are computed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from maglev_control.closed_loop import ClosedLoop, closed_loop
from maglev_control.design import control_every, design_mpc_group
from maglev_control.groups import make_groups
from maglev_control.mpc import MPCGroup
from maglev_control.params import MPCParams
from maglev_control.params import read_params as read_controller_params
from maglev_control.subsystem import delay_samples
from maglev_cosim.scenario import Scenario
from maglev_guideway.beam import Beam
from maglev_guideway.guideway import Guideway
from maglev_guideway.irregularity import RailGeometry
from maglev_guideway.params import RAW_KEYS, GuidewayParams
from maglev_guideway.params import read_params as read_guideway_params
from maglev_interfaces.lockstep import h_ns_of
from maglev_interfaces.topics import (
    CONTROLLER_NODE,
    GUIDEWAY_NODE,
    VEHICLE_NODE,
    controller_node_name,
)
from maglev_params.ros_params import DEFAULT, WILDCARD_NODE, NodeParams
from maglev_vehicle.magnet import MagnetModel
from maglev_vehicle.magnet_fine import magnet_model
from maglev_vehicle.magnet_params import MagnetParams
from maglev_vehicle.magnet_params import param_names as magnet_param_names
from maglev_vehicle.mechanics import (
    MECH_PARAMS,
    NODE_PARAMS,
    VehicleMechanics,
    read_node_params,
)
from maglev_vehicle.sensors import GmuSensor


@dataclass(frozen=True)
class RunShape:
    """Step, length and layout of a run."""

    h_s: float
    h_ns: int
    n_steps: int
    n_groups: int
    #: the scenario's magnet model (it decides the force topics: maglev_interfaces.topics)
    magnet_model: str = "coarse"

    @property
    def node_names(self) -> list[str]:
        """The nodes every run of this shape needs (the sim clock waits for them)."""
        return [GUIDEWAY_NODE, VEHICLE_NODE] + [
            controller_node_name(g) for g in range(self.n_groups)
        ]


@dataclass
class RunModels:
    """The physics cores of a run, built once (:func:`build_models`)."""

    scenario: Scenario
    shape: RunShape
    beam: Beam
    guideway: Guideway
    mech: VehicleMechanics
    magnets: MagnetModel
    mpc_params: MPCParams
    groups: list[np.ndarray]
    #: the rail's built shape (the scenario's irregularity), None: plane beams
    rail_geometry: RailGeometry | None = None

    @property
    def h_s(self) -> float:
        return self.shape.h_s

    @property
    def n_steps(self) -> int:
        return self.shape.n_steps


# ----------------------------------------------------------------------------- cores
def vehicle_param_files(sc: Scenario) -> tuple[str, ...]:
    """The scenario's ``vehicle_node`` parameter files, in the order they apply.

    The rule: every file of ``vehicle_params`` is a ``vehicle_node`` ROS 2 parameter file
    (``vehicle_node:`` or ``/**:`` sections) and may set any subset of the node's parameters:
    the mechanics' (``vehicle_file``, ``payload_factor``, ``nominal_gap_m``,
    ``hold_stiffness_n_per_m``), the node's (``chopper_current_max_a``) and the magnet model's
    (``magnet.*``, nested or dotted). Mechanics and magnets may so be one file or two, partial or
    full: the packaged ``vehicle_node.yaml`` and ``magnet.yaml`` apply first, then these files
    in order (a later file wins, as with several ROS 2 ``--params-file``). No file is classified
    by its content.
    """
    return tuple(sc.vehicle_params)


def vehicle_node_params(sc: Scenario) -> NodeParams:
    """``vehicle_node``'s effective parameters (:func:`vehicle_param_files`), then the
    scenario's ``vehicle_file`` and ``payload_factor`` when set.
    """
    over = {"vehicle_file": sc.vehicle_file, "payload_factor": sc.payload_factor}
    return read_node_params(vehicle_param_files(sc), over, overrides_label=sc.source)


def build_vehicle(sc: Scenario) -> tuple[VehicleMechanics, MagnetModel]:
    """The vehicle mechanics and the magnet model of every half magnet."""
    params = vehicle_node_params(sc)
    mech = VehicleMechanics.from_node_params(params)
    magnets = magnet_model(
        sc.magnet_model, MagnetParams.from_node_params(params), list(mech.half_magnet_kind)
    )
    if magnets.model == "fine":  # the poles must lie on their magnets
        mech.point_rows(magnets.pole_owner, magnets.pole_offset_m)
    return mech, magnets


def chopper_current_max_a(sc: Scenario) -> float | None:
    """The chopper's current limit [A] from the vehicle_node parameters (None: no limit)."""
    v = vehicle_node_params(sc).values.get("chopper_current_max_a")  # range: read_node_params
    return None if v is None else float(v)


def guideway_node_params(sc: Scenario) -> NodeParams:
    """``guideway_node``'s effective parameters: the packaged defaults, the scenario's
    ``guideway_params`` file(s), then the scenario's ``E_factor`` and, when set, ``n_modes`` and
    ``damping_ratio``.

    A file's ``E_factor`` that differs from the scenario's is refused (the scenario always has
    one, default 1, and a run uses it: the file's value would be ignored without a word).
    """
    files = list(sc.guideway_params)
    own = read_guideway_params(files)
    ef = own.values["E_factor"]
    if own.sources["E_factor"] != DEFAULT and ef != sc.E_factor:
        raise ValueError(
            f"{own.label('E_factor')}: {GUIDEWAY_NODE}.E_factor = {ef!r} differs from the "
            f"scenario's E_factor = {sc.E_factor!r} ({sc.source}), which the run uses; allowed "
            f"{sc.E_factor!r} (or set E_factor in the scenario, --E-factor)"
        )
    over = {"E_factor": sc.E_factor, "n_modes": sc.n_modes, "damping_ratio": sc.damping_ratio}
    return read_guideway_params(files, overrides=over, overrides_label=sc.source)


def build_guideway(sc: Scenario, train_length_m: float) -> tuple[Beam, Guideway]:
    """The beam model and the ring of beams under a train of ``train_length_m`` (eq. 6-7)."""
    params = GuidewayParams.from_params(guideway_node_params(sc))
    beam = Beam(params)
    x_rear = sc.x_front_start_m - train_length_m
    if sc.approach == "rigid":
        x_rear = max(x_rear, 0.0)
    first = int(np.floor(x_rear / params.span_m)) - sc.extra_beams_behind
    gw = Guideway.for_train(
        beam, train_length_m, extra_behind=sc.extra_beams_behind, first_beam=first
    )
    return beam, gw


def controller_node_params(sc: Scenario) -> NodeParams:
    """``controller_node``'s effective parameters: the packaged defaults, then the scenario's
    ``controller_params`` file(s). Every controller group reads the section ``controller_node``.
    """
    return read_controller_params(list(sc.controller_params))


def build_controller_params(sc: Scenario) -> MPCParams:
    """The controller parameters (the scenario's ``controller_node`` files over the defaults)."""
    return MPCParams.from_node_params(controller_node_params(sc))


def step_size(sc: Scenario, mpc_params: MPCParams) -> float:
    """The co-simulation step [s]: the scenario's ``step_s``, else the controller's sample time."""
    return float(sc.step_s if sc.step_s is not None else mpc_params.Ts_s)


def build_groups(sc: Scenario, mech: VehicleMechanics) -> list[np.ndarray]:
    """Half-magnet indices of every controller group."""
    spec = sc.groups
    if isinstance(spec, str) and spec.isdigit():
        spec = int(spec)
    return make_groups(spec, mech.n_hm, np.asarray(mech.half_magnet_section))


def shape_of(sc: Scenario, mpc_params: MPCParams, n_groups: int) -> RunShape:
    h = step_size(sc, mpc_params)
    return RunShape(h, h_ns_of(h), int(round(sc.duration_s / h)), n_groups, sc.magnet_model)


def control_delay_samples(models: RunModels) -> int:
    """The scenario's computation delay ``control_delay_steps`` in controller samples.

    ValueError (naming the scenario's source and the field) unless it is a multiple of the
    controller's steps per sample (``maglev_control.design.control_every``).
    """
    sc = models.scenario
    every = control_every(models.mpc_params, models.h_s)
    return _labelled(sc.source, delay_samples, sc.control_delay_steps, every)


def gmu_sensor(sc: Scenario) -> GmuSensor:
    """The GMUs as sensors, from the scenario's ``*_sensor_*`` fields and ``sensor_seed``."""
    return GmuSensor(
        gap_noise_m=sc.gap_sensor_noise_m,
        gap_quantum_m=sc.gap_sensor_quantum_m,
        acc_noise_m_s2=sc.acc_sensor_noise_m_s2,
        acc_quantum_m_s2=sc.acc_sensor_quantum_m_s2,
        seed=sc.sensor_seed,
    )


def design_controller(models: RunModels, group: int) -> MPCGroup:
    """The MPC of controller group ``group`` (``maglev_control.mpc.MPCGroup``), reset.

    Designed for the scenario's computation delay (:func:`control_delay_samples`) if
    ``control_delay_aware``, else the delay-free design.
    """
    if not 0 <= group < len(models.groups):
        raise ValueError(
            f"controller group {group} is out of range [0, {len(models.groups) - 1}] "
            f"for groups={models.scenario.groups!r}"
        )
    mpc = design_mpc_group(
        models.mech,
        models.magnets,
        models.mpc_params,
        models.groups[group],
        delay=control_delay_samples(models),
        aware=models.scenario.control_delay_aware,
    )
    mpc.reset()
    return mpc


def scenario_closed_loop(sc: Scenario, load_factor: float = 1.0) -> ClosedLoop:
    """The linearised closed loop (rigid guideway) of the scenario's vehicle and controllers,
    with the scenario's computation delay and the controllers designed for it or not
    (``control_delay_steps``, ``control_delay_aware``).
    """
    m = build_models(sc)
    mpcs = [design_controller(m, g) for g in range(len(m.groups))]
    return closed_loop(
        m.mech, m.magnets, mpcs, m.groups, m.h_s, load_factor, delay=control_delay_samples(m)
    )


# ----------------------------------------------------------------------------- checks
def _labelled(label, fn, *a, **kw):
    """Call ``fn``; an error it raises on bad input becomes a ValueError starting with ``label``
    (the file), so that the message names the file as well as the field, value and range.
    """
    try:
        return fn(*a, **kw)
    except FileNotFoundError as exc:
        raise ValueError(f"{label}: file not found ({exc.filename})") from None
    except ValueError as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith(str(label)) else f"{label}: {msg}") from None
    except (TypeError, KeyError, AttributeError, IndexError) as exc:
        # a value of the wrong shape (a list where a mapping belongs, ...) reached a constructor
        raise ValueError(f"{label}: invalid content ({type(exc).__name__}: {exc})") from None


def _validate_vehicle_files(sc: Scenario) -> NodeParams:
    """Every ``vehicle_params`` file: readable, a ``vehicle_node`` (or ``/**``) section, every
    name declared, the magnet model's and the chopper's values in range (the mechanics' values
    are checked with the topology, :func:`build_vehicle`).
    """
    params = _checked(vehicle_node_params, sc)
    _checked(MagnetParams.from_node_params, params)
    return params


def declaring_nodes(name: str) -> list[str]:
    """The nodes of a run that declare the parameter ``name``."""
    nodes = []
    if name in RAW_KEYS:
        nodes.append(GUIDEWAY_NODE)
    if name in MECH_PARAMS + NODE_PARAMS or name in magnet_param_names():
        nodes.append(VEHICLE_NODE)
    if name in {f.name for f in dataclasses.fields(MPCParams)}:
        nodes.append(CONTROLLER_NODE)
    return nodes


def check_wildcard_names(*params: NodeParams) -> None:
    """Refuse a name of a ``/**`` section that no node of a run declares.

    A node ignores the ``/**`` names it does not declare (as ROS 2 does: they may be another
    node's), so a misspelt one would otherwise go unnoticed.
    """
    for p in params:
        for name, (f, v) in p.wildcard_unused.items():
            if not declaring_nodes(name):
                raise ValueError(
                    f"{f}: {WILDCARD_NODE}.{name} = {v!r}: not a parameter of any node; allowed: "
                    f"a parameter of {GUIDEWAY_NODE}, {VEHICLE_NODE} or {CONTROLLER_NODE}"
                )


def _checked(fn, *a):
    """Call a parameter-file reader: its ValueErrors already name the file, the node, the
    parameter, the value and the range; an error of another type (a value of a shape no check
    expected) becomes a ValueError naming the scenario's parameter files.
    """
    try:
        return fn(*a)
    except ValueError:
        raise
    except (TypeError, KeyError, AttributeError, IndexError) as exc:
        sc = next((x for x in a if isinstance(x, Scenario)), None)
        files = [*sc.guideway_params, *sc.vehicle_params, *sc.controller_params] if sc else []
        label = ", ".join(str(f) for f in files if f) or "parameters"
        raise ValueError(f"{label}: invalid content ({type(exc).__name__}: {exc})") from None


def build_models(sc: Scenario) -> RunModels:
    """Every core of the run except the controllers (:func:`design_controller`), every input
    checked.

    Builds the vehicle topology and mechanics, the magnet model, the guideway, the controller
    parameters, the step and the groups, and reads every parameter file the scenario names.
    Raises ValueError naming the file (or scenario field), the field, the value and the allowed
    range: the one check of a run's inputs, before anything starts.
    """
    src = sc.source
    # every parameter file first: the messages name file, node, parameter, value and range
    veh = _validate_vehicle_files(sc)
    gw = _checked(guideway_node_params, sc)
    _checked(GuidewayParams.from_params, gw)
    ctl = _checked(controller_node_params, sc)
    mpc = _checked(MPCParams.from_node_params, ctl)
    check_wildcard_names(veh, gw, ctl)
    mech, magnets = _checked(build_vehicle, sc)
    beam, gw = _checked(build_guideway, sc, mech.length_m)
    h = _labelled(src, step_size, sc, mpc)
    _labelled(src, h_ns_of, h)
    _labelled(src, control_every, mpc, h)
    groups = _labelled(src, build_groups, sc, mech)
    for ld in sc.section_loads:
        if ld.section >= mech.n_sections:
            raise ValueError(
                f"{src}: field 'section_loads[].section' = {ld.section} is out of range "
                f"[0, {mech.n_sections - 1}]"
            )
    geometry = RailGeometry.of(sc.irregularity, beam.params.span_m)
    models = RunModels(
        sc, shape_of(sc, mpc, len(groups)), beam, gw, mech, magnets, mpc, groups, geometry
    )
    control_delay_samples(models)  # a whole number of controller samples
    return models


def validate(sc: Scenario) -> RunShape:
    """Check every parameter source of a run (:func:`build_models`); the run's shape."""
    return build_models(sc).shape


def resolved(sc: Scenario) -> Scenario:
    """The scenario with its step filled in (what the node processes of a run read)."""
    if sc.step_s is not None:
        return sc
    return sc.replace(step_s=step_size(sc, build_controller_params(sc)))
