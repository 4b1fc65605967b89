"""The local connection A(w): body velocity xi = A(w) w_dot in reduced shape space (paper Eq. 2).

Viscous (exact) and dry friction (the paper's per-column linearisation): docs/geometric-mechanics.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from oal_description.chain import FRAME_HELP, Chain, ChainError, FrameSpec, parse_frame
from oal_description.modes import ShapeModeError, identity_basis, joint_angles, serpenoid_basis
from oal_gait.mechanics.balance import BalanceSolution, check_fixed, solve_body_velocity
from oal_gait.mechanics.min_perturbation import (
    BASE_FRAME,
    DEFAULT_GRID,
    MIN_PERTURBATION,
    FrameError,
    OffsetField,
    default_range,
    min_perturbation_offset,
)
from oal_gait.mechanics.rft import GroundModel, ground_from_name


class ConnectionInputError(ValueError):
    """Bad model or shape input for the connection (message says what is allowed)."""


#: Every body frame a model accepts (the chain's frames and minimum perturbation coordinates).
MODEL_FRAMES_HELP = FRAME_HELP.replace(" (K", f" | {MIN_PERTURBATION} (K")


@dataclass(frozen=True, eq=False)
class Model:
    """Everything the connection depends on: chain, shape basis, ground and body frame.

    ``frame`` "min-perturbation": Hatton & Choset's minimum perturbation coordinates, built on
    first use from this model's com-mean connection on an ``mp_grid`` x ``mp_grid`` grid over
    [-mp_range, mp_range]^2 (default range: the smallest yaw joint limit, pi/2 for equal links).
    """

    chain: Chain
    basis: np.ndarray  # (n_joints, 2)
    ground: GroundModel
    frame: str = "com-mean"
    mp_grid: int = DEFAULT_GRID
    mp_range: float | None = None
    _spec: list[FrameSpec] = field(default_factory=list, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        basis = np.array(self.basis, dtype=float)
        if basis.shape != (self.chain.n_joints, 2):
            raise ConnectionInputError(
                f"shape basis must be (n_joints, 2) = ({self.chain.n_joints}, 2) for this chain, got "
                f"{basis.shape}"
            )
        if not np.all(np.isfinite(basis)):
            raise ConnectionInputError("shape basis contains NaN or infinite values")
        basis.setflags(write=False)
        object.__setattr__(self, "basis", basis)
        if not isinstance(self.frame, str):
            raise ConnectionInputError(f"frame must be a string ({MODEL_FRAMES_HELP}), got {self.frame!r}")
        if self.frame.strip().lower() == MIN_PERTURBATION:
            object.__setattr__(self, "frame", MIN_PERTURBATION)
            g = self.mp_grid
            if not isinstance(g, int | np.integer) or isinstance(g, bool) or g < 4:
                raise ConnectionInputError(
                    f"min-perturbation grid: need an integer >= 4 points per axis, got {g!r}"
                )
            r = self.mp_range
            if r is not None and not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
                raise ConnectionInputError(
                    f"min-perturbation range must be a finite number > 0 (rad), got {r!r}"
                )
        else:
            try:  # validate now, with a clear message
                parse_frame(self.frame, self.chain.n_links)
            except ChainError as exc:
                raise ChainError(
                    str(exc).replace(f"allowed: {FRAME_HELP}", f"allowed: {MODEL_FRAMES_HELP}")
                ) from None

    @classmethod
    def default(
        cls,
        fs: float = 0.5,
        ground: str | GroundModel = "coulomb",
        frame: str = "com-mean",
        drag_ratio: float = 1.0,
        elements_per_link: int = 10,
        mp_grid: int = DEFAULT_GRID,
        mp_range: float | None = None,
    ) -> Model:
        """The robot of config/robot.yaml with the serpenoid basis over its yaw joints."""
        chain = Chain.from_robot(None, elements_per_link)
        gm = ground_from_name(ground, drag_ratio) if isinstance(ground, str) else ground
        return cls(chain, serpenoid_basis(chain.n_joints, fs), gm, frame, mp_grid, mp_range)

    @classmethod
    def build(
        cls,
        links: int | None = None,
        modes: str = "serpenoid",
        fs: float = 0.5,
        ground: str = "coulomb",
        drag_ratio: float = 1.0,
        frame: str = "com-mean",
        elements_per_link: int = 10,
        mp_grid: int = DEFAULT_GRID,
        mp_range: float | None = None,
    ) -> Model:
        """A model from CLI-style options: equal links of total length 1 or the default robot."""
        chain = (
            Chain.from_robot(None, elements_per_link)
            if links is None
            else Chain.equal(links, 1.0, elements_per_link)
        )
        if modes == "serpenoid":
            basis = serpenoid_basis(chain.n_joints, fs)
        elif modes == "identity":
            if chain.n_joints != 2:
                raise ShapeModeError(
                    f"identity modes need a two-joint (three-link) chain, this chain has {chain.n_joints} "
                    "joints"
                )
            basis = identity_basis()
        else:
            raise ShapeModeError(f"unknown modes {modes!r}; allowed: identity, serpenoid")
        return cls(chain, basis, ground_from_name(ground, drag_ratio), frame, mp_grid, mp_range)

    def with_frame(self, frame: str) -> Model:
        return replace(self, frame=frame)

    @property
    def frame_spec(self) -> FrameSpec:
        """The parsed frame; for min-perturbation the offset field, built once per model."""
        if self.frame != MIN_PERTURBATION:
            return parse_frame(self.frame, self.chain.n_links)
        if not self._spec:
            self._spec.append(FrameSpec(MIN_PERTURBATION, None, min_perturbation_field(self)))
        return self._spec[0]


@dataclass(frozen=True)
class ConnectionResult:
    """A (..., 3, 2): rows (x, y, theta), columns (w_dot = e1, e2); reaction (..., k, 2)."""

    A: np.ndarray
    reaction: np.ndarray
    fixed: tuple[str, ...] = ()


def _check_shape(w: np.ndarray, name: str = "shape w") -> np.ndarray:
    w = np.asarray(w, dtype=float)
    if w.ndim == 0 or w.shape[-1] != 2:
        raise ConnectionInputError(f"{name} must be (..., 2) = (w1, w2), got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ConnectionInputError(f"{name} contains NaN or infinite values")
    return w


def connection(
    model: Model, w: np.ndarray, fixed: Iterable[str] | str = (), *, initial: np.ndarray | None = None
) -> ConnectionResult:
    """Local connection at shapes w (..., 2), with the components in ``fixed`` held at zero.

    ``initial`` (broadcastable to (..., 3, 2)): optional Newton start for dry friction, e.g.
    the connection at a nearby shape (the answer does not depend on it, only the speed).
    """
    w = _check_shape(w)
    fixed_t = check_fixed(fixed)
    r = joint_angles(model.basis, w)[..., None, :]  # (..., 1, N)
    rdot = model.basis.T  # (2, N): the two unit shape velocities
    xi0 = None if initial is None else np.swapaxes(np.asarray(initial, dtype=float), -1, -2)
    sol = solve_body_velocity(model.chain, model.ground, r, rdot, model.frame_spec, fixed_t, xi0=xi0)
    return ConnectionResult(np.swapaxes(sol.xi, -1, -2), np.swapaxes(sol.reaction, -1, -2), fixed_t)


def body_velocity(
    model: Model,
    w: np.ndarray,
    w_dot: np.ndarray,
    fixed: Iterable[str] | str = (),
    *,
    xi0: np.ndarray | None = None,
    offset: np.ndarray | None = None,
) -> BalanceSolution:
    """Direct balance solve for arbitrary shape velocities w_dot (..., 2) at shapes w (..., 2).

    ``xi0`` (broadcastable to (..., 3)): optional Newton start for dry friction (warm start);
    the answer does not depend on it, only the number of iterations. ``offset``: the frame's
    origin moved along its x axis (see :func:`balance.solve_body_velocity`).
    """
    w = _check_shape(w)
    w_dot = _check_shape(w_dot, "shape velocity w_dot")
    batch = np.broadcast_shapes(
        w.shape[:-1], w_dot.shape[:-1], np.shape(offset) if offset is not None else ()
    )
    w, w_dot = np.broadcast_to(w, batch + (2,)), np.broadcast_to(w_dot, batch + (2,))
    return solve_body_velocity(
        model.chain,
        model.ground,
        joint_angles(model.basis, w),
        w_dot @ model.basis.T,
        model.frame_spec,
        check_fixed(fixed),
        xi0=xi0,
        offset=offset,
    )


def step_velocity(
    model: Model, w: np.ndarray, dw: np.ndarray, fixed: Iterable[str] | str = ()
) -> BalanceSolution:
    """Body displacement per shape step dw (..., 2) at shapes w: the direct balance solved at unit
    shape speed (|w_dot| = 1 rad/s, where the connection is computed too) and scaled by |dw|
    (rate independence: a path without timing has a motion). Zero steps give zero; reactions
    are per unit shape speed."""
    w = _check_shape(w)
    dw = _check_shape(dw, "shape step dw")
    speed = np.linalg.norm(dw, axis=-1)
    unit = np.where(
        speed[..., None] > 0, dw / np.where(speed > 0, speed, 1.0)[..., None], np.array([1.0, 0.0])
    )
    sol = body_velocity(model, w, unit, fixed)
    return replace(sol, xi=sol.xi * speed[..., None])


def grid_axis(values: Iterable[float] | np.ndarray, name: str = "grid") -> np.ndarray:
    """Validated 1-D grid axis: >= 2 finite, strictly increasing values."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size < 2:
        raise ConnectionInputError(f"{name}: a grid axis needs at least 2 values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ConnectionInputError(f"{name}: contains NaN or infinite values")
    if np.any(np.diff(v) <= 0):
        raise ConnectionInputError(f"{name}: values must be strictly increasing")
    return v


def symmetric_axis(half_range: float, n: int, name: str = "grid") -> np.ndarray:
    """n points on [-half_range, half_range] (n >= 2, half_range > 0)."""
    if not isinstance(n, int | np.integer) or n < 2:
        raise ConnectionInputError(f"{name}: need at least 2 points per axis, got {n!r}")
    if not (math.isfinite(half_range) and half_range > 0):
        raise ConnectionInputError(f"{name}: half range must be finite and > 0, got {half_range!r}")
    return np.linspace(-half_range, half_range, int(n))


@dataclass(frozen=True)
class ConnectionGrid:
    """Connection on a tensor grid: A (n1, n2, 3, 2) at (w1_values[i], w2_values[j])."""

    w1: np.ndarray
    w2: np.ndarray
    A: np.ndarray
    reaction: np.ndarray
    fixed: tuple[str, ...] = ()

    @property
    def points(self) -> np.ndarray:
        return np.stack(np.meshgrid(self.w1, self.w2, indexing="ij"), axis=-1)


def connection_grid(
    model: Model,
    w1_values: Iterable[float] | np.ndarray,
    w2_values: Iterable[float] | np.ndarray,
    fixed: Iterable[str] | str = (),
) -> ConnectionGrid:
    """Connection on the grid w1_values x w2_values (indexing "ij": A[i, j] at (w1[i], w2[j]))."""
    w1 = grid_axis(w1_values, "w1 grid")
    w2 = grid_axis(w2_values, "w2 grid")
    pts = np.stack(np.meshgrid(w1, w2, indexing="ij"), axis=-1)
    res = connection(model, pts, fixed)
    return ConnectionGrid(w1, w2, res.A, res.reaction, res.fixed)


def min_perturbation_field(model: Model) -> OffsetField:
    """The minimum-perturbation offset of a model from its com-mean frame: the com-mean connection
    on the model's mp grid, then :func:`min_perturbation.min_perturbation_offset`
    (docs/min-perturbation.md). A min-perturbation model builds it once (``frame_spec``)."""
    half = default_range(model.chain) if model.mp_range is None else float(model.mp_range)
    axis = symmetric_axis(half, int(model.mp_grid), "min-perturbation grid")
    grid = connection_grid(replace(model, frame=BASE_FRAME), axis, axis)
    return OffsetField(axis, axis, min_perturbation_offset(axis, axis, grid.A), model.basis)


def offset_field(model: Model) -> OffsetField:
    """The offset field of a min-perturbation model (built once per model)."""
    off = model.frame_spec.offset
    if not isinstance(off, OffsetField):
        raise FrameError(f"model frame {model.frame!r} is not {MIN_PERTURBATION!r}")
    return off
