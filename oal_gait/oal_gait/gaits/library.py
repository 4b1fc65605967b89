"""Gait libraries: the YAML files of `config/gaits/`, validated, and gaits evaluated over a cycle.

File format, template families and tables: docs/gaits.md.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.interpolate import CubicSpline, PPoly

from oal_description import modes
from oal_description.configdir import config_dir
from oal_gait.gaits import paths as gaitpaths

NAME_RE = re.compile(r"^[a-z0-9_]+$")
SOURCE_KINDS = ("template", "optimizer", "table")
TABLE_SPACES = ("shape", "joints")
#: Allowed keys of each template family (besides ``family``) and which are required.
FAMILIES: dict[str, dict[str, bool]] = {
    "ellipse": {"amplitude": True, "phi": True, "theta": False},
    "travelling_wave": {"amplitude": True},
    "standing_wave": {"amplitude": True},
}
MIN_TABLE_SAMPLES = 4
#: A cyclic table "closes" when its last sample equals its first within this (rad).
CLOSE_TOL = 1e-9

_LIBRARY_KEYS = ("library", "gaits")
_GAIT_KEYS = ("name", "description", "source", "n_yaw_joints", "fs", "shape")
#: Optional design record of an optimizer gait: its predicted motion per cycle in the model it
#: was designed with (one fixed post met by link ``i0``'s midpoint at ``contact_phase``).
_PREDICTION_KEYS = (
    "method",
    "forward_bl",
    "lateral_bl",
    "turn_rad",
    "contact_phase",
    "contact_fraction",
    "i0",
    "side",
    "model",
)
_PREDICTION_REQUIRED = ("method", "forward_bl", "lateral_bl", "turn_rad", "model")
#: Optional test record of a gait designed in simulation (oal_sim/design.py): its displacement per
#: cycle on test seeds of an arena type, with the bootstrap interval and how it was made.
_EVALUATION_REQUIRED = ("method", "arena", "test_seeds", "mean_bl", "ci95")
_EVALUATION_KEYS = (*_EVALUATION_REQUIRED, "sd_bl", "jams", "resamples", "against", "beats_all", "design")
#: Optional measured validity of the quasi-static prediction (issue 22, `oal validity --write`): the
#: shortest period (s) at which MuJoCo agrees with the quasi-static engine (None: no tested period),
#: the table that decided it and the command that made the table.
_VALIDITY_KEYS = ("min_period_s", "table", "command")
_SOURCE_KEYS = ("kind", "detail")
_TABLE_KEYS = ("space", "samples")


class GaitLibraryError(ValueError):
    """A gait library, a gait or a gait request is invalid; the message says where and why."""


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class GaitSource:
    """Where a gait comes from: a template of the paper, the optimizer, or a measured table."""

    kind: str
    detail: str


@dataclass(frozen=True)
class TemplateShape:
    """A gait of the ellipse family; travelling and standing waves are its phi = pi/2 and 0."""

    family: str
    amplitude: float
    phi: float
    theta: float

    def shape(self, phase: np.ndarray) -> np.ndarray:
        return gaitpaths.ellipse(
            2.0 * math.pi * np.asarray(phase, dtype=float), self.amplitude, self.phi, self.theta
        )

    def shape_rate(self, phase: np.ndarray) -> np.ndarray:
        """d w / d phase (exact)."""
        t = 2.0 * math.pi * np.asarray(phase, dtype=float)
        return 2.0 * math.pi * gaitpaths.ellipse_velocity(t, self.amplitude, self.phi, self.theta)


@dataclass(frozen=True)
class TableShape:
    """One cycle sampled uniformly in phase (first sample == last), in shape or joint space."""

    space: str
    samples: np.ndarray = field(repr=False)  # (n_samples, 2 or n_joints); last row == first

    def spline(self) -> CubicSpline:
        phase = np.linspace(0.0, 1.0, len(self.samples))
        return CubicSpline(phase, self.samples, axis=0, bc_type="periodic")


@dataclass(frozen=True)
class Gait:
    """One validated gait of a library."""

    name: str
    description: str
    source: GaitSource
    n_yaw_joints: int
    fs: float
    shape: TemplateShape | TableShape
    library: str = ""
    file: Path | None = None
    prediction: dict[str, Any] | None = None
    evaluation: dict[str, Any] | None = None  # test-seed figures of a gait designed in simulation
    validity: dict[str, Any] | None = None

    @property
    def min_period_s(self) -> float | None:
        """The shortest period (s) at which the gait's quasi-static motion is measured to hold (None: not)."""
        return None if self.validity is None else self.validity["min_period_s"]

    def where(self) -> str:
        return f"{self.file or '<memory>'}: gait {self.name!r}"

    def evaluator(self) -> GaitEvaluator:
        return GaitEvaluator(self)


class GaitEvaluator:
    """Joint angles and their phase derivative of a gait at any phase (cycles; wrapped mod 1)."""

    def __init__(self, gait: Gait) -> None:
        self.gait = gait
        self.basis = modes.serpenoid_basis(gait.n_yaw_joints, gait.fs)
        self._spline: CubicSpline | None = None
        self._dspline: Any = None
        if isinstance(gait.shape, TableShape):
            self._spline = gait.shape.spline()
            self._dspline = self._spline.derivative()

    @property
    def n_joints(self) -> int:
        return self.gait.n_yaw_joints

    def _to_joints(self, values: np.ndarray, space: str) -> np.ndarray:
        return values if space == "joints" else values @ self.basis.T

    def joint_angles(self, phase: np.ndarray | float) -> np.ndarray:
        """Joint angles (..., n_joints), rad, at phases (...,) in cycles."""
        p = np.mod(np.asarray(phase, dtype=float), 1.0)
        shape = self.gait.shape
        if isinstance(shape, TemplateShape):
            return modes.joint_angles(self.basis, shape.shape(p))
        assert self._spline is not None
        return self._to_joints(np.asarray(self._spline(p)), shape.space)

    def joint_rates(self, phase: np.ndarray | float) -> np.ndarray:
        """d r / d phase (..., n_joints), rad per cycle."""
        p = np.mod(np.asarray(phase, dtype=float), 1.0)
        shape = self.gait.shape
        if isinstance(shape, TemplateShape):
            return np.asarray(shape.shape_rate(p) @ self.basis.T)
        return self._to_joints(np.asarray(self._dspline(p)), shape.space)

    def shape(self, phase: np.ndarray | float) -> np.ndarray | None:
        """Reduced shape (..., 2) at phases, or None for a joint-space table."""
        p = np.mod(np.asarray(phase, dtype=float), 1.0)
        shape = self.gait.shape
        if isinstance(shape, TemplateShape):
            return shape.shape(p)
        if shape.space == "shape":
            assert self._spline is not None
            return np.asarray(self._spline(p))
        return None

    def max_abs_joint_angles(self) -> np.ndarray:
        """Exact max over the cycle of |r_i| for each joint (n_joints,).

        Template: each r_i(t) = a_i sin t + b_i cos t, so the max is hypot(a_i, b_i).
        Table: the spline's extremes lie at the knots or at roots of its derivative.
        """
        if isinstance(self.gait.shape, TemplateShape):
            quarter = self.joint_angles(np.array([0.0, 0.25]))  # t = 0 and t = pi/2
            return np.asarray(np.hypot(quarter[0], quarter[1]))
        assert self._spline is not None
        spline = self._spline
        coeffs = (
            spline.c if self.gait.shape.space == "joints" else np.einsum("kmd,jd->kmj", spline.c, self.basis)
        )
        out = np.zeros(self.n_joints)
        x = spline.x
        for j in range(self.n_joints):
            piece = PPoly.construct_fast(coeffs[:, :, j], x)
            cand = np.concatenate([x, piece.derivative().roots(extrapolate=False)])
            cand = cand[np.isfinite(cand)]
            out[j] = float(np.max(np.abs(piece(cand))))
        return out


@dataclass(frozen=True)
class GaitLibrary:
    """The gaits of one library file, in file order."""

    name: str
    path: Path | None
    gaits: tuple[Gait, ...]

    def names(self) -> list[str]:
        return [g.name for g in self.gaits]

    def get(self, name: str) -> Gait:
        for g in self.gaits:
            if g.name == name:
                return g
        raise GaitLibraryError(f"{self.path}: unknown gait {name!r}; known gaits: {', '.join(self.names())}")


# --------------------------------------------------------------------------- parsing


def _keys(raw: Any, allowed: Iterable[str], required: Iterable[str], where: str) -> dict[str, Any]:
    allowed = tuple(allowed)
    if not isinstance(raw, Mapping):
        raise GaitLibraryError(f"{where}: expected a mapping with keys {list(allowed)}, got {raw!r}")
    unknown = [k for k in raw if k not in allowed]
    if unknown:
        raise GaitLibraryError(f"{where}: unknown key(s) {unknown}; allowed: {list(allowed)}")
    missing = [k for k in required if k not in raw]
    if missing:
        raise GaitLibraryError(f"{where}: missing key(s) {missing}")
    return dict(raw)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise GaitLibraryError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise GaitLibraryError(f"{where}: must be finite, got {value!r}")
    return x


def _string(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise GaitLibraryError(f"{where}: expected a string, got {value!r}")
    return value


def _parse_template(raw: Any, where: str) -> TemplateShape:
    if not isinstance(raw, Mapping) or "family" not in raw:
        raise GaitLibraryError(f"{where}: expected a mapping with 'family' (one of {list(FAMILIES)})")
    family = raw["family"]
    if family not in FAMILIES:
        raise GaitLibraryError(f"{where}.family: {family!r} is not one of {list(FAMILIES)}")
    spec = FAMILIES[family]
    d = _keys(raw, ("family", *spec), [k for k, req in spec.items() if req], where)
    amplitude = _number(d["amplitude"], f"{where}.amplitude")
    if amplitude <= 0:
        raise GaitLibraryError(f"{where}.amplitude: must be > 0 rad, got {amplitude!r}")
    if family == "ellipse":
        phi = _number(d["phi"], f"{where}.phi")
        theta = _number(d.get("theta", math.pi / 4), f"{where}.theta")
    else:
        phi = math.pi / 2 if family == "travelling_wave" else 0.0
        theta = math.pi / 4
    return TemplateShape(family=family, amplitude=amplitude, phi=phi, theta=theta)


def _parse_table(raw: Any, n_joints: int, where: str) -> TableShape:
    d = _keys(raw, _TABLE_KEYS, _TABLE_KEYS, where)
    space = d["space"]
    if space not in TABLE_SPACES:
        raise GaitLibraryError(f"{where}.space: {space!r} is not one of {list(TABLE_SPACES)}")
    width = 2 if space == "shape" else n_joints
    rows = d["samples"]
    if not isinstance(rows, list) or len(rows) < MIN_TABLE_SAMPLES:
        n = len(rows) if isinstance(rows, list) else rows
        raise GaitLibraryError(
            f"{where}.samples: need a list of >= {MIN_TABLE_SAMPLES} samples (one cycle, first repeated "
            f"last), got {n!r}"
        )
    data = np.empty((len(rows), width))
    for k, row in enumerate(rows):
        what = "[w1, w2]" if space == "shape" else f"{n_joints} joint angles (n_yaw_joints)"
        if not isinstance(row, list) or len(row) != width:
            got = len(row) if isinstance(row, list) else repr(row)
            raise GaitLibraryError(f"{where}.samples[{k}]: expected {what}, got {got} values")
        for j, v in enumerate(row):
            data[k, j] = _number(v, f"{where}.samples[{k}][{j}]")
    gap = np.abs(data[-1] - data[0])
    if np.max(gap) > CLOSE_TOL:
        raise GaitLibraryError(
            f"{where}.samples: the table does not close: first sample {data[0].tolist()} != last sample "
            f"{data[-1].tolist()} (a cyclic table repeats its first sample at the end)"
        )
    data[-1] = data[0]
    if np.all(np.ptp(data, axis=0) == 0):
        raise GaitLibraryError(f"{where}.samples: all samples are equal (no motion)")
    data.setflags(write=False)
    return TableShape(space=space, samples=data)


def parse_gait(raw: Any, where: str, library: str = "", file: Path | None = None) -> Gait:
    """Validate one gait mapping (as read from YAML)."""
    if isinstance(raw, Mapping) and isinstance(raw.get("name"), str):
        where = f"{where} ({raw['name']!r})"
    d = _keys(raw, (*_GAIT_KEYS, "prediction", "evaluation", "validity"), _GAIT_KEYS, where)
    name = _string(d["name"], f"{where}.name")
    if not NAME_RE.match(name):
        raise GaitLibraryError(f"{where}.name: {name!r} must match [a-z0-9_]+")
    where = f"{file or '<memory>'}: gait {name!r}"
    description = _string(d["description"], f"{where}: description")
    src = _keys(d["source"], _SOURCE_KEYS, _SOURCE_KEYS, f"{where}: source")
    if src["kind"] not in SOURCE_KINDS:
        raise GaitLibraryError(f"{where}: source.kind: {src['kind']!r} is not one of {list(SOURCE_KINDS)}")
    source = GaitSource(kind=src["kind"], detail=_string(src["detail"], f"{where}: source.detail"))
    n = d["n_yaw_joints"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise GaitLibraryError(f"{where}: n_yaw_joints: expected an integer >= 2, got {n!r}")
    fs = _number(d["fs"], f"{where}: fs")
    if fs <= 0:
        raise GaitLibraryError(f"{where}: fs: the spatial frequency must be > 0, got {fs!r}")
    shape_raw = d["shape"]
    if (
        not isinstance(shape_raw, Mapping)
        or len(shape_raw) != 1
        or next(iter(shape_raw)) not in ("template", "table")
    ):
        raise GaitLibraryError(
            f"{where}: shape: expected exactly one of 'template' or 'table', got {shape_raw!r}"
        )
    shape: TemplateShape | TableShape
    if "template" in shape_raw:
        shape = _parse_template(shape_raw["template"], f"{where}: shape.template")
    else:
        shape = _parse_table(shape_raw["table"], n, f"{where}: shape.table")
    prediction = None if "prediction" not in d else _parse_prediction(d["prediction"], f"{where}: prediction")
    evaluation = None if "evaluation" not in d else _parse_evaluation(d["evaluation"], f"{where}: evaluation")
    validity = None if "validity" not in d else _parse_validity(d["validity"], f"{where}: validity")
    return Gait(
        name=name,
        description=description,
        source=source,
        n_yaw_joints=n,
        fs=fs,
        shape=shape,
        library=library,
        file=file,
        prediction=prediction,
        evaluation=evaluation,
        validity=validity,
    )


def _parse_validity(raw: Any, where: str) -> dict[str, Any]:
    d = _keys(raw, _VALIDITY_KEYS, _VALIDITY_KEYS, where)
    mp = d["min_period_s"]
    if mp is not None:
        mp = _number(mp, f"{where}.min_period_s")
        if not mp > 0:
            raise GaitLibraryError(f"{where}.min_period_s: a period in s > 0 (or null), got {mp!r}")
    return {"min_period_s": mp, "table": _string(d["table"], f"{where}.table"),
            "command": _string(d["command"], f"{where}.command")}


def _parse_evaluation(raw: Any, where: str) -> dict[str, Any]:
    d = _keys(raw, _EVALUATION_KEYS, _EVALUATION_REQUIRED, where)
    _string(d["method"], f"{where}.method")
    _string(d["arena"], f"{where}.arena")
    seeds = d["test_seeds"]
    if not isinstance(seeds, list) or len(seeds) < 2 or not all(
        isinstance(k, int) and not isinstance(k, bool) for k in seeds
    ):
        raise GaitLibraryError(f"{where}.test_seeds: expected a list of >= 2 integer seeds, got {seeds!r}")
    mean = _number(d["mean_bl"], f"{where}.mean_bl")
    ci = d["ci95"]
    if not isinstance(ci, list) or len(ci) != 2:
        raise GaitLibraryError(f"{where}.ci95: expected [low, high], got {ci!r}")
    lo, hi = _number(ci[0], f"{where}.ci95[0]"), _number(ci[1], f"{where}.ci95[1]")
    if not lo <= mean <= hi:
        raise GaitLibraryError(f"{where}: mean_bl {mean} is not within ci95 [{lo}, {hi}]")
    return dict(d)


def _parse_prediction(raw: Any, where: str) -> dict[str, Any]:
    d = _keys(raw, _PREDICTION_KEYS, _PREDICTION_REQUIRED, where)
    out: dict[str, Any] = {"method": _string(d["method"], f"{where}.method")}
    for k in ("forward_bl", "lateral_bl", "turn_rad", "contact_phase", "contact_fraction"):
        if k in d:
            out[k] = _number(d[k], f"{where}.{k}")
    for k in ("contact_phase", "contact_fraction"):
        if k in out and not 0.0 <= out[k] <= 1.0:
            raise GaitLibraryError(f"{where}.{k}: a fraction of the cycle in [0, 1], got {out[k]!r}")
    if "i0" in d:
        if isinstance(d["i0"], bool) or not isinstance(d["i0"], int) or d["i0"] < 1:
            raise GaitLibraryError(f"{where}.i0: expected a link number >= 1 (1 = head), got {d['i0']!r}")
        out["i0"] = d["i0"]
    if "side" in d:
        if d["side"] not in ("left", "right"):
            raise GaitLibraryError(f"{where}.side: expected 'left' or 'right', got {d['side']!r}")
        out["side"] = d["side"]
    if not isinstance(d["model"], Mapping):
        raise GaitLibraryError(f"{where}.model: expected a mapping of model settings, got {d['model']!r}")
    out["model"] = dict(d["model"])
    return out


def parse_library(data: Any, path: Path | None = None) -> GaitLibrary:
    """Validate a whole library mapping; gait names must be unique within it."""
    where = str(path or "<memory>")
    d = _keys(data, _LIBRARY_KEYS, _LIBRARY_KEYS, where)
    name = _string(d["library"], f"{where}: library")
    raw_gaits = d["gaits"]
    if not isinstance(raw_gaits, list) or not raw_gaits:
        raise GaitLibraryError(f"{where}: gaits: expected a non-empty list of gaits")
    gaits = tuple(
        parse_gait(g, f"{where}: gaits[{i}]", library=name, file=path) for i, g in enumerate(raw_gaits)
    )
    names = [g.name for g in gaits]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise GaitLibraryError(f"{where}: duplicate gait name(s) {dup} (names are unique in a library)")
    return GaitLibrary(name=name, path=path, gaits=gaits)


_YamlLoader = getattr(
    yaml, "CSafeLoader", yaml.SafeLoader
)  # libyaml: ~10x faster than the pure-Python parser


def load_library(path: str | Path) -> GaitLibrary:
    """Read and validate one library file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise GaitLibraryError(f"cannot read gait library {p}: {exc.strerror or exc}") from None
    try:
        data = yaml.load(text, Loader=_YamlLoader)
    except yaml.YAMLError as exc:
        raise GaitLibraryError(f"{p}: not valid YAML: {exc}") from None
    return parse_library(data, p)


class GaitCatalog:
    """Loads libraries like :func:`load_gaits` / :func:`find_gait`, re-reading a file only when it changed.

    For a long-running process (the node validates every parameter change against the
    libraries and must not stall its sample stream re-parsing unchanged files).
    """

    def __init__(self) -> None:
        self._cache: dict[Path, tuple[tuple[int, int], GaitLibrary]] = {}

    def load_library(self, path: str | Path) -> GaitLibrary:
        p = Path(path)
        try:
            st = p.stat()
        except OSError:
            return load_library(p)  # raises the clear error
        key = (st.st_mtime_ns, st.st_size)
        hit = self._cache.get(p)
        if hit is not None and hit[0] == key:
            return hit[1]
        lib = load_library(p)
        self._cache[p] = (key, lib)
        return lib

    def load_gaits(self, gait_file: str | Path | None = None) -> dict[str, Gait]:
        return load_gaits(gait_file, loader=self.load_library)

    def find_gait(self, name: str, gait_file: str | Path | None = None) -> Gait:
        return find_gait(name, gait_file, loader=self.load_library)


# --------------------------------------------------------------------------- lookup


def gaits_dir() -> Path:
    return config_dir() / "gaits"


def library_files(directory: str | Path | None = None) -> list[Path]:
    """The library files searched by default: config/gaits/*.yaml, sorted."""
    d = Path(directory) if directory is not None else gaits_dir()
    return sorted(d.glob("*.yaml"))


def resolve_gait_file(gait_file: str | Path) -> Path:
    """A gait file as given, else relative to config/gaits/ or config/ (so 'paper.yaml' works)."""
    p = Path(gait_file)
    if p.is_file() or p.is_absolute():
        return p
    for base in (gaits_dir(), config_dir()):
        if (base / p).is_file():
            return base / p
    return p


def load_gaits(
    gait_file: str | Path | None = None, loader: Callable[[Path], GaitLibrary] = load_library
) -> dict[str, Gait]:
    """All gaits of one file, or of every library in config/gaits/ (names unique across files)."""
    files = [resolve_gait_file(gait_file)] if gait_file else library_files()
    if not files:
        raise GaitLibraryError(f"no gait library files (*.yaml) in {gaits_dir()}")
    found: dict[str, Gait] = {}
    for f in files:
        for g in loader(f).gaits:
            if g.name in found:
                raise GaitLibraryError(
                    f"gait {g.name!r} is defined twice: in {found[g.name].file} and in {f}; "
                    "rename one, or select a file with gait_file"
                )
            found[g.name] = g
    return found


def find_gait(
    name: str, gait_file: str | Path | None = None, loader: Callable[[Path], GaitLibrary] = load_library
) -> Gait:
    """The gait called name, from gait_file or from the default search; unknown names list the known."""
    gaits = load_gaits(gait_file, loader)
    if name not in gaits:
        where = str(resolve_gait_file(gait_file)) if gait_file else f"{gaits_dir()}/*.yaml"
        raise GaitLibraryError(f"unknown gait {name!r} in {where}; known gaits: {', '.join(sorted(gaits))}")
    return gaits[name]


# --------------------------------------------------------------------------- robot checks


def check_gait_for_robot(
    gait: Gait,
    joint_names: tuple[str, ...] | list[str],
    limits_rad: np.ndarray | float,
    amplitude_scale: float = 1.0,
    evaluator: GaitEvaluator | None = None,
) -> np.ndarray:
    """Check a gait against the robot's yaw joints and limits; return the peak |angle| per joint.

    The peak is exact (see :meth:`GaitEvaluator.max_abs_joint_angles`) and includes the
    amplitude scale, since that is what would be commanded.
    """
    names = tuple(joint_names)
    if gait.n_yaw_joints != len(names):
        raise GaitLibraryError(
            f"{gait.where()}: n_yaw_joints is {gait.n_yaw_joints}, but the robot has {len(names)} yaw joints "
            f"({', '.join(names)})"
        )
    scale = float(amplitude_scale)
    if not (math.isfinite(scale) and scale > 0):
        raise GaitLibraryError(f"amplitude_scale must be a finite number > 0, got {amplitude_scale!r}")
    limits = np.broadcast_to(np.asarray(limits_rad, dtype=float), (len(names),))
    peak = scale * (evaluator or gait.evaluator()).max_abs_joint_angles()
    over = np.flatnonzero(peak > limits + 1e-12)
    if over.size:
        j = int(over[np.argmax(peak[over] - limits[over])])
        raise GaitLibraryError(
            f"{gait.where()}: {names[j]} reaches {peak[j]:.4f} rad with amplitude_scale {scale:g}, beyond "
            "the "
            f"joint limit {limits[j]:.4f} rad (lower the amplitude or amplitude_scale)"
        )
    return peak
