"""2D heave–pitch rigid multibody model of the vehicle, assembled from a topology file.

Paper section III: rigid car bodies, levitation chassis and magnets, each with heave ``z`` and
pitch ``θ``; primary (magnet <-> chassis) and secondary (chassis <-> car body) suspensions as
linear spring-dampers; one concentrated magnet force per half magnet at its FAP.

Kinematics (docs/architecture.md): z positive down, θ positive nose-up, small angles,
``z_p = z_b − (x_p − x_b) θ``. Generalised coordinates ``q`` (n_dof = 2 n_bodies, ordered
``[z_0, θ_0, z_1, θ_1, …]`` in body order) are deviations from the levitated equilibrium: all
magnets at the nominal gap ``s_des`` below the undeformed guideway, every body level. With
gravity and spring preloads balanced by the equilibrium magnet forces ``F0`` at q = 0
(:mod:`maglev_vehicle.equilibrium`), the equations of motion are linear:
    M q̈ + D q̇ + K q = C_fapᵀ (F0 − F)

with ``F`` (n_hm,) the magnet forces (>= 0, upward on the magnets). Magnet pole-face positions
are ``z_fap = s_des + C_fap q`` and ``z_gmu = s_des + C_gmu q``.

Body order: section by section (front to rear); within a section: car body, chassis front to
rear, magnets front to rear (the bow magnet of the front end section is its first magnet, of
the rear end section its last). Half magnets are ordered front to rear of the train.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.linalg import eigh

from maglev_params.ros_params import (
    DEFAULT,
    NodeParams,
    ParamError,
    layer_params,
)
from maglev_vehicle.equilibrium import StaticLoads, body_force_residuals, static_loads
from maglev_vehicle.topology import VehicleTopology, load_topology

NODE_NAME = "vehicle_node"
CONFIG_DIR = Path(__file__).resolve().parent / "config"
PARAMS_FILE = CONFIG_DIR / "vehicle_node.yaml"
#: the magnet model's packaged parameters (``magnet.*`` of vehicle_node)
MAGNET_PARAMS_FILE = CONFIG_DIR / "magnet.yaml"
#: the packaged vehicle_node parameters, in the order they apply
DEFAULT_PARAMS_FILES = (PARAMS_FILE, MAGNET_PARAMS_FILE)
#: parameters of ``vehicle_node.yaml`` that the mechanics reads (others belong to the node)
MECH_PARAMS = ("vehicle_file", "payload_factor", "nominal_gap_m", "hold_stiffness_n_per_m")
#: parameters of vehicle_node that the node reads (the chopper's current limit)
NODE_PARAMS = ("chopper_current_max_a",)
#: the magnet model's parameters are the group ``magnet.*`` (:mod:`maglev_vehicle.magnet_params`)
MAGNET_GROUP = "magnet."
DEFAULT_HOLD_STIFFNESS_N_PER_M = 1.0e9


class CSRMatrix(NamedTuple):
    """A sparse matrix in compressed sparse row form (scipy's layout).

    Attributes
    ----------
    indptr : ndarray of int64, shape (n_rows + 1,)
        Row ``i`` holds the entries ``indptr[i]:indptr[i + 1]``.
    indices : ndarray of int64, shape (nnz,)
        Column of each entry.
    data : ndarray of float64, shape (nnz,)
        Value of each entry.
    """

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray

    @classmethod
    def from_dense(cls, A: np.ndarray) -> "CSRMatrix":
        """The nonzeros of the dense matrix ``A`` (explicit zeros dropped)."""
        m = sp.csr_matrix(np.asarray(A, float))
        return cls(m.indptr.astype(np.int64), m.indices.astype(np.int64), m.data.astype(float))


class MechanicsCSR(NamedTuple):
    """The mechanics as the compiled vehicle step reads it (``kernels.py``), see
    :meth:`VehicleMechanics.kernel_matrices`.

    The matrices are sparse (a FAP sees the 2-3 DOFs of its magnet body), so the compiled loops
    touch only the nonzeros of ``q̈ = M⁻¹ (C_fapᵀ (F0 − F) − D q̇ − K q)``.

    Attributes
    ----------
    C_fap : CSRMatrix, (n_hm, n_dof)
        FAP heave per unit q [m/m, m/rad]: z_fap = s_des + C_fap q.
    force_to_acc : CSRMatrix, (n_dof, n_hm)
        M⁻¹ C_fapᵀ [1/kg, 1/(kg m)]: accelerations per N of magnet force.
    stiffness_damping : CSRMatrix, (n_dof, 2 n_dof)
        M⁻¹ [K | D] acting on [q; q̇] [1/s², 1/s].
    F0_n : ndarray, shape (n_hm,)
        Magnet forces of the levitated equilibrium [N].
    s_des_m : float
        Nominal air gap [m].
    """

    C_fap: CSRMatrix
    force_to_acc: CSRMatrix
    stiffness_damping: CSRMatrix
    F0_n: np.ndarray
    s_des_m: float


def read_node_params(
    paths: str | Path | Sequence[str | Path] | None = None,
    overrides: Mapping[str, Any] | None = None,
    overrides_label: str | Mapping[str, str] = "override",
) -> NodeParams:
    """``vehicle_node``'s effective parameters: the packaged ``vehicle_node.yaml`` and
    ``magnet.yaml``, then each of ``paths`` in order (any subset of the mechanics', the node's
    and the magnet model's ``magnet.*`` parameters; a later file wins), then ``overrides``
    (``None`` skipped).

    Names outside ``MECH_PARAMS``, ``NODE_PARAMS`` and ``magnet.*`` are refused here; the
    ``magnet.*`` names and values are checked by
    :class:`maglev_vehicle.magnet_params.MagnetParams`, the mechanics' values by
    :class:`VehicleMechanics`, ``chopper_current_max_a`` here.
    """
    params = layer_params(
        paths,
        NODE_NAME,
        DEFAULT_PARAMS_FILES,
        MECH_PARAMS + NODE_PARAMS,
        prefixes=(MAGNET_GROUP,),
        what="vehicle parameter",
        overrides=overrides,
        overrides_label=overrides_label,
    )
    i_max = params.values.get("chopper_current_max_a")
    if i_max is not None and (
        isinstance(i_max, bool)
        or not isinstance(i_max, (int, float))
        or not (math.isfinite(i_max) and i_max > 0)
    ):
        raise params.error(
            ParamError(
                "chopper_current_max_a", i_max, "is out of range; allowed (0, inf) A, or null"
            )
        )
    return params


def _row(body_index: int, x_point: float, x_body: float, n_dof: int) -> np.ndarray:
    """Kinematic row: z at ``x_point`` of body ``body_index`` = row @ q."""
    r = np.zeros(n_dof)
    r[2 * body_index] = 1.0
    r[2 * body_index + 1] = -(x_point - x_body)
    return r


def _check_number(name: str, value: Any, ok: Callable[[float], bool], rng: str) -> None:
    """ParamError unless ``value`` is a finite number (not a bool) with ``ok(value)``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamError(name, value, f"is not a number; allowed {rng}")
    if not (math.isfinite(value) and ok(float(value))):
        raise ParamError(name, value, f"is out of range; allowed {rng}")


def _check_params(pf: float, s_des_m: float, hold_stiffness_n_per_m: float) -> None:
    """Ranges of the mechanics' parameters (payload factor, nominal gap [m], hold spring [N/m])."""
    _check_number("payload_factor", pf, lambda v: 0.0 <= v <= 2.0, "[0, 2]")
    _check_number("nominal_gap_m", s_des_m, lambda v: 0.001 <= v <= 0.05, "[0.001, 0.05] m")
    _check_number(
        "hold_stiffness_n_per_m", hold_stiffness_n_per_m, lambda v: v > 0, "(0, inf) N/m"
    )


def _load_topology(params: NodeParams, vf: str) -> VehicleTopology:
    """The topology ``vf``: relative to the file that set ``vehicle_file`` if it is there (the
    packaged config for the default), else a path or a name in ``config/vehicles/``. Its errors
    are prefixed with the file and the parameter that named it.
    """
    src = params.sources.get("vehicle_file", DEFAULT)
    base = PARAMS_FILE.parent if src == DEFAULT else Path(src).resolve().parent
    if src in params.files or src == DEFAULT:
        if not Path(vf).is_absolute() and (base / vf).is_file():
            vf = str(base / vf)
    try:
        return load_topology(vf)
    except (ValueError, OSError) as exc:
        msg = str(exc)
        head = "" if msg.startswith("vehicle_file = ") else f"vehicle_file = {vf!r}: "
        raise ValueError(f"{params.label('vehicle_file')}: {NODE_NAME}.{head}{msg}") from None


class VehicleMechanics:
    """Linear multibody model ``M q̈ + D q̇ + K q = C_fapᵀ (F0 − F)`` (see module docstring).

    Parameters
    ----------
    topology : validated topology (:func:`maglev_vehicle.topology.load_topology`)
    payload_factor : payload mass as a fraction of the empty vehicle mass [-], carried by the
        car bodies in proportion to their empty masses (inertias scale alike); ``None`` takes the
        topology's ``default_payload_factor``
    s_des_m : nominal air gap [m]
    hold_stiffness_n_per_m : default FAP spring for :meth:`suspension_frequencies_hz` [N/m]
    """

    def __init__(
        self,
        topology: VehicleTopology,
        payload_factor: float | None = None,
        s_des_m: float = 0.010,
        hold_stiffness_n_per_m: float = DEFAULT_HOLD_STIFFNESS_N_PER_M,
    ) -> None:
        pf = topology.default_payload_factor if payload_factor is None else payload_factor
        _check_params(pf, s_des_m, hold_stiffness_n_per_m)
        pf = float(pf)
        self.topology = topology
        self.payload_factor = pf
        self.s_des_m = float(s_des_m)
        self.hold_stiffness_n_per_m = float(hold_stiffness_n_per_m)
        self.gravity_m_s2 = topology.gravity_m_s2
        self._init_bodies(topology)
        self._init_masses(topology, pf)
        self._init_springs(topology)
        self._init_half_magnets(topology)
        self._init_static(topology)

    def _init_bodies(self, topology: VehicleTopology) -> None:
        """Sizes, names, kinds, sections and reference x [m] of the bodies."""
        bodies = topology.bodies
        self.n_bodies = len(bodies)
        self.n_dof = 2 * self.n_bodies
        self.n_hm = topology.n_hm
        self.n_sections = topology.n_sections
        self.body_names = [b.name for b in bodies]
        self.body_kind = [b.kind for b in bodies]
        self.body_section = np.array([b.section for b in bodies], dtype=int)
        self.body_x_m = np.array([b.x_m for b in bodies])
        self.dof_names = [f"{b.name}.{c}" for b in bodies for c in ("z", "theta")]
        self.length_m = topology.length_m

    def _init_masses(self, topology: VehicleTopology, pf: float) -> None:
        """Body masses [kg] and pitch inertias [kg m²] with the payload, and M (n_dof, n_dof).

        The payload ``pf`` x empty mass rides on the car bodies in proportion to their empty
        masses; their inertias scale alike.
        """
        bodies = topology.bodies
        m0 = np.array([b.mass_kg for b in bodies])
        i0 = np.array([b.pitch_inertia_kg_m2 for b in bodies])
        is_cb = np.array([k == "carbody" for k in self.body_kind])
        scale = np.ones(self.n_bodies)
        scale[is_cb] = 1.0 + pf * topology.empty_mass_kg / m0[is_cb].sum()
        self.body_mass_kg = m0 * scale
        self.body_inertia_kg_m2 = i0 * scale
        self.empty_mass_kg = topology.empty_mass_kg
        self.total_mass_kg = float(self.body_mass_kg.sum())
        self.payload_mass_kg = self.total_mass_kg - self.empty_mass_kg
        self.M = np.diag(np.column_stack([self.body_mass_kg, self.body_inertia_kg_m2]).ravel())

    def _init_springs(self, topology: VehicleTopology) -> None:
        """Spring data and K [N/m, N/rad, N m/rad], D [N s/m, ...], both (n_dof, n_dof).

        Each spring's compression is ``c = G_spring[i] @ q`` with
        G_spring (n_springs, n_dof) = row(carried) − row(carrier).
        """
        bodies, n = topology.bodies, self.n_dof
        G = np.array(
            [
                _row(s.carried, s.carried_x_m, bodies[s.carried].x_m, n)
                - _row(s.carrier, s.carrier_x_m, bodies[s.carrier].x_m, n)
                for s in topology.springs
            ]
        )
        self.spring_names = [s.name for s in topology.springs]
        self.spring_role = [s.role for s in topology.springs]
        self.spring_k = np.array([s.stiffness_n_per_m for s in topology.springs])
        self.spring_d = np.array([s.damping_n_s_per_m for s in topology.springs])
        self.G_spring = G
        # symmetrised: the products are symmetric up to round-off only
        K = (G.T * self.spring_k) @ G
        D = (G.T * self.spring_d) @ G
        self.K = 0.5 * (K + K.T)
        self.D = 0.5 * (D + D.T)

    def _init_half_magnets(self, topology: VehicleTopology) -> None:
        """Half-magnet data, FAP/GMU x [m] (n_hm,) and the kinematic rows C_fap, C_gmu
        (n_hm, n_dof) [m/m, m/rad].
        """
        bodies, n = topology.bodies, self.n_dof
        hms = topology.half_magnets
        self.half_magnet_names = [h.name for h in hms]
        self.half_magnet_section = np.array([h.section for h in hms], dtype=int)
        self.half_magnet_kind = [h.kind for h in hms]
        self.half_magnet_magnet = np.array([h.magnet for h in hms], dtype=int)
        self.fap_x_m = np.array([h.fap_x_m for h in hms])
        self.gmu_x_m = np.array([h.gmu_x_m for h in hms])
        self.C_fap = np.array([_row(h.magnet, h.fap_x_m, bodies[h.magnet].x_m, n) for h in hms])
        self.C_gmu = np.array([_row(h.magnet, h.gmu_x_m, bodies[h.magnet].x_m, n) for h in hms])

    def _init_static(self, topology: VehicleTopology) -> None:
        """Equilibrium forces F0 [N] (n_hm,), spring preloads [N], and M⁻¹ K, M⁻¹ D, M⁻¹ C_fapᵀ
        for :meth:`accelerations`.
        """
        self.static: StaticLoads = static_loads(topology, self.body_mass_kg)
        self.F0 = self.static.F0_n
        self.spring_preload_n = self.static.spring_preload_n

        # M is diagonal (body reference point = centre of mass): the exact inverse is elementwise
        self._m_inv = 1.0 / np.diag(self.M)
        self._A_K = self._m_inv[:, None] * self.K
        self._A_D = self._m_inv[:, None] * self.D
        self._B = self._m_inv[:, None] * self.C_fap.T

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_params(
        cls, path: str | Path | Sequence[str | Path] | None = None, **overrides: Any
    ) -> "VehicleMechanics":
        """Build from vehicle_node parameter files (:func:`read_node_params`: the packaged
        defaults, then ``path``, one file or several in order, each naming any subset), keys
        overridable (``None`` overrides are skipped).

        Keys used: ``vehicle_file`` (name in ``config/vehicles/`` or a path, relative to the
        file that sets it), ``payload_factor``, ``nominal_gap_m``, ``hold_stiffness_n_per_m``.
        Other keys belong to the node and the magnet model.
        """
        unknown = sorted(set(overrides) - set(MECH_PARAMS))
        if unknown:
            raise ValueError(
                f"override: {NODE_NAME}.{unknown[0]} = {overrides[unknown[0]]!r}: unknown vehicle "
                f"parameter; allowed: {list(MECH_PARAMS)}"
            )
        return cls.from_node_params(read_node_params(path, overrides))

    @classmethod
    def from_node_params(cls, params: NodeParams) -> "VehicleMechanics":
        """Build from the effective vehicle_node parameters (:func:`read_node_params`).

        Raises
        ------
        ValueError
            ``<file>: vehicle_node.<name> = <value> ...; allowed <range>``, naming the file (or
            override) that set the value; a bad topology file is named after that.
        """
        p = params.values
        vf = p["vehicle_file"]
        try:
            if not isinstance(vf, (str, Path)) or not str(vf).strip():
                raise ParamError(
                    "vehicle_file",
                    vf,
                    "is not a file name; allowed a name in config/vehicles/ or a path",
                )
            topology = _load_topology(params, str(vf))
            return cls(
                topology,
                payload_factor=p["payload_factor"],
                s_des_m=p["nominal_gap_m"],
                hold_stiffness_n_per_m=p["hold_stiffness_n_per_m"],
            )
        except ParamError as exc:
            raise params.error(exc) from None

    # ------------------------------------------------------------------ dynamics
    def accelerations(self, q: np.ndarray, qd: np.ndarray, F: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹ (C_fapᵀ (F0 − F) − D q̇ − K q) [m/s², rad/s²], shape (n_dof,)."""
        return self._B @ (self.F0 - F) - self._A_D @ qd - self._A_K @ q

    def kernel_matrices(
        self, C_points: np.ndarray | None = None, F0_points: np.ndarray | None = None
    ) -> MechanicsCSR:
        """The matrices of :meth:`accelerations` in CSR form for the compiled step.

        ``C_points`` (n_f, n_dof) and ``F0_points`` (n_f,) put the magnet forces at other force
        application points than the FAPs (the fine model's poles, :meth:`point_rows`); their
        equilibrium forces must have the FAPs' resultants.
        """
        C = self.C_fap if C_points is None else np.asarray(C_points, float)
        F0 = self.F0 if F0_points is None else np.asarray(F0_points, float)
        B = self._B if C_points is None else self._m_inv[:, None] * C.T
        return MechanicsCSR(
            CSRMatrix.from_dense(C),
            CSRMatrix.from_dense(B),
            CSRMatrix.from_dense(np.hstack([self._A_K, self._A_D])),
            np.ascontiguousarray(F0, dtype=float),
            float(self.s_des_m),
        )

    def point_rows(self, half_magnet: np.ndarray, offset_m: np.ndarray) -> np.ndarray:
        """Kinematic rows (n_points, n_dof) of points ``offset_m`` [m] ahead of the FAP of
        ``half_magnet`` on its magnet body: z = s_des + rows @ q.

        Raises ValueError for a point off its magnet body (beyond half its length).
        """
        hm = np.asarray(half_magnet, dtype=int)
        x = self.fap_x_m[hm] + np.asarray(offset_m, float)
        bodies = self.topology.bodies
        rows = np.empty((len(hm), self.n_dof))
        for i, (j, xi) in enumerate(zip(hm, x)):
            body = bodies[self.half_magnet_magnet[j]]
            if abs(xi - body.x_m) > 0.5 * body.length_m + 1e-9:
                raise ValueError(
                    f"half magnet {self.half_magnet_names[j]}: a pole at {xi - body.x_m:+.3f} m "
                    f"from its magnet's centre lies off the magnet ({body.length_m} m long); "
                    "allowed: poles x pole_pitch_m within the half magnet "
                    "(vehicle_node magnet.<kind>.pole_pitch_m)"
                )
            rows[i] = _row(self.half_magnet_magnet[j], xi, body.x_m, self.n_dof)
        return rows

    def solve_mass(self, f: np.ndarray) -> np.ndarray:
        """M⁻¹ f for a generalised force f (n_dof,) [N, N m]."""
        return self._m_inv * f

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Mechanical energy of the deviation, ½ q̇ᵀM q̇ + ½ qᵀK q [J] (gravity balanced by F0)."""
        return 0.5 * float(qd @ (self.M @ qd) + q @ (self.K @ q))

    def state_matrix(self, D: bool = True) -> np.ndarray:
        """A (2 n_dof, 2 n_dof) of ẋ = A x, x = [q, q̇], with the magnet forces held at F0."""
        n = self.n_dof
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self._A_K
        A[n:, n:] = -self._A_D if D else 0.0
        return A

    # ------------------------------------------------------------------ equilibrium
    def body_force_residuals(self) -> np.ndarray:
        """(n_bodies, 2) static balance at q = 0: [ΣF_z [N], ΣM_θ [N m]] per body (≈ 0)."""
        return body_force_residuals(self.topology, self.body_mass_kg, self.static)

    @property
    def total_weight_n(self) -> float:
        return self.total_mass_kg * self.gravity_m_s2

    # ------------------------------------------------------------------ guideway interface
    def fap_positions(self, x_front_m: float) -> np.ndarray:
        """X of the FAPs [m] (n_hm,) when the train's nose is at ``x_front_m``."""
        return x_front_m + self.fap_x_m

    def gmu_positions(self, x_front_m: float) -> np.ndarray:
        """X of the GMUs [m] (n_hm,) when the train's nose is at ``x_front_m``."""
        return x_front_m + self.gmu_x_m

    # ------------------------------------------------------------------ index helpers
    def body_indices(self, kind: str) -> np.ndarray:
        return np.array([i for i, k in enumerate(self.body_kind) if k == kind], dtype=int)

    def carbody_heave_dof(self, section: int) -> int:
        """DOF index of the car-body heave of ``section``."""
        for i, (k, s) in enumerate(zip(self.body_kind, self.body_section)):
            if k == "carbody" and s == section:
                return 2 * i
        raise ValueError(
            f"section = {section!r}: out of range, allowed [0, {self.n_sections - 1}]"
        )

    def carbody_heave_dofs(self) -> np.ndarray:
        return 2 * self.body_indices("carbody")

    def section_mass_kg(self, section: int) -> float:
        """Mass of all bodies of ``section`` incl. payload [kg]."""
        if not 0 <= section < self.n_sections:
            raise ValueError(
                f"section = {section!r}: out of range, allowed [0, {self.n_sections - 1}]"
            )
        return float(self.body_mass_kg[self.body_section == section].sum())

    def body_counts(self) -> dict:
        return {
            k: int(sum(1 for b in self.body_kind if b == k))
            for k in ("carbody", "chassis", "magnet")
        }

    # ------------------------------------------------------------------ modal analysis
    def held_stiffness(self, k_hold_N_per_m: float | None = None) -> np.ndarray:
        """K + C_fapᵀ k_hold C_fap: every FAP held at its nominal gap by a spring [N/m]."""
        k = self.hold_stiffness_n_per_m if k_hold_N_per_m is None else float(k_hold_N_per_m)
        return self.K + k * (self.C_fap.T @ self.C_fap)

    def suspension_modes(self, k_hold_N_per_m: float | None = None):
        """Undamped modes with the FAPs held by springs of ``k_hold`` each.

        Returns
        -------
        freq_hz : (n_dof,) ascending eigenfrequencies [Hz]
        shapes : (n_dof, n_dof) mass-normalised mode shapes (columns)
        kinetic_share : (n_dof, 3) share of each mode's kinetic energy in car bodies, chassis,
            magnets (rows sum to 1)
        """
        lam, V = eigh(self.held_stiffness(k_hold_N_per_m), self.M)
        freq = np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)
        ke = V * (self.M @ V)  # (n_dof, n_modes): per-DOF kinetic energy share (columns sum 1)
        kinds = np.repeat(np.array(self.body_kind), 2)
        share = np.column_stack(
            [ke[kinds == k].sum(axis=0) for k in ("carbody", "chassis", "magnet")]
        )
        return freq, V, share

    def suspension_frequencies_hz(self, k_hold_N_per_m: float | None = None) -> np.ndarray:
        """Eigenfrequencies [Hz] (n_dof,) with every FAP held by a spring of ``k_hold`` [N/m]."""
        return self.suspension_modes(k_hold_N_per_m)[0]

    def classify_modes(self, k_hold_N_per_m: float | None = None) -> list[dict]:
        """Modes with a label: dominant body kind (kinetic energy) and heave/pitch character."""
        freq, V, share = self.suspension_modes(k_hold_N_per_m)
        names = ("carbody", "chassis", "magnet")
        out = []
        for j in range(self.n_dof):
            dom = int(np.argmax(share[j]))
            idx = np.array([i for i, k in enumerate(self.body_kind) if k == names[dom]])
            kz = float(np.sum(V[2 * idx, j] ** 2 * np.diag(self.M)[2 * idx]))
            kt = float(np.sum(V[2 * idx + 1, j] ** 2 * np.diag(self.M)[2 * idx + 1]))
            out.append(
                dict(
                    freq_hz=float(freq[j]),
                    body=names[dom],
                    motion="heave" if kz >= kt else "pitch",
                    energy_share={n: float(s) for n, s in zip(names, share[j])},
                )
            )
        return out
