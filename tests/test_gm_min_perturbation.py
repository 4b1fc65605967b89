"""Minimum perturbation coordinates: the construction against closed forms, the frame change against
its formula, and the net motion of closed gaits the same physics in both frames (docs/min-perturbation.md)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from oal_description.chain import ChainError
from oal_gait.mechanics.connection import (
    ConnectionInputError,
    Model,
    connection,
    connection_grid,
    offset_field,
)
from oal_gait.mechanics.height import height_at
from oal_gait.mechanics.min_perturbation import (
    FrameError,
    min_perturbation_offset,
    rotation_potential,
    se2_inverse,
    transform_connection,
    translation_offset,
)
from oal_gait.mechanics.reconstruction import GaitPath, exact_displacement, se2_compose


def _grid(n: int, half: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ax = np.linspace(-half, half, n)
    w1, w2 = np.meshgrid(ax, ax, indexing="ij")
    return ax, w1, w2


# ----------------------------------------------------------------------------- closed forms


def test_gradient_rotation_row_is_removed_exactly() -> None:
    """A_theta = grad f: beta_theta = -f (zero at the origin) and the new row vanishes. f quadratic:
    the bilinear-element solution of the Neumann problem is nodally exact on a uniform grid."""
    ax, w1, w2 = _grid(9)
    f = 0.5 * w1**2 + 0.4 * w1 * w2 - 0.35 * w2**2 + 0.3 * w1 - 0.2 * w2
    grad = np.stack([w1 + 0.4 * w2 + 0.3, 0.4 * w1 - 0.7 * w2 - 0.2], axis=-1)
    beta = rotation_potential(ax, ax, grad)
    assert np.abs(beta + f).max() < 1e-10


def test_rotational_field_on_a_square_matches_its_series_solution() -> None:
    """A_theta = (-w2, w1) (curl 2, divergence 0) on [-1, 1]^2: the Neumann potential is harmonic
    with d beta/dn = -n . A_theta; by separation of variables
    beta = sum_k c_k sinh(k pi w2 / 2) sin(k pi w1 / 2) - (w1 <-> w2), odd k."""
    ax, w1, w2 = _grid(33)
    beta = rotation_potential(ax, ax, np.stack([-w2, w1], axis=-1))

    def series(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        # d/dy at y = 1 must equal -x (for n = +y, n . A = x): expand -x = sum b_k sin(k pi x / 2),
        # b_k = -8 (-1)^((k-1)/2) / (k pi)^2 for odd k (x on [-1, 1]), even k vanish by symmetry
        out = np.zeros_like(x)
        for k in range(1, 200, 2):
            kp = k * math.pi / 2
            b = -8.0 * (-1.0) ** ((k - 1) // 2) / (k * math.pi) ** 2
            out += b / (kp * math.cosh(kp)) * np.sinh(kp * y) * np.sin(kp * x)
        return out

    exact = series(w1, w2) - series(w2, w1)
    assert np.abs(beta - exact).max() < 2e-3 * np.abs(exact).max()


def test_translation_offset_recovers_a_moved_origin() -> None:
    """Rows made by moving the origin of a frame with zero translation rows by p0(w): the
    construction moves it back (beta = -p0). Constant rotation row, bilinear p0: exact."""
    ax, w1, w2 = _grid(9)
    om = np.stack([np.full_like(w1, 0.3), np.full_like(w1, -0.5)], axis=-1)
    p0x, p0y = 0.1 + 0.2 * w1 - 0.3 * w1 * w2, -0.05 + 0.4 * w2 + 0.1 * w1 * w2
    dp0x = np.stack([0.2 - 0.3 * w2, -0.3 * w1], axis=-1)
    dp0y = np.stack([0.1 * w2, 0.4 + 0.1 * w1], axis=-1)
    a_x, a_y = dp0x - p0y[..., None] * om, dp0y + p0x[..., None] * om
    bx, by = translation_offset(ax, ax, a_x, a_y, om)
    assert np.abs(bx + p0x).max() < 1e-9 and np.abs(by + p0y).max() < 1e-9


def test_translation_offset_converges_for_a_varying_rotation_row() -> None:
    """Varying omega and a smooth p0: the error falls at second order with the grid spacing."""
    errs = []
    for n in (9, 17):
        ax, w1, w2 = _grid(n)
        om = np.stack([0.8 + 0.5 * w2**2, -0.4 * w1], axis=-1)
        p0x, p0y = 0.2 * np.sin(w1) * np.cos(w2), 0.15 * np.cos(w1 + 0.5 * w2)
        dp0x = np.stack([0.2 * np.cos(w1) * np.cos(w2), -0.2 * np.sin(w1) * np.sin(w2)], axis=-1)
        dp0y = np.stack([-0.15 * np.sin(w1 + 0.5 * w2), -0.075 * np.sin(w1 + 0.5 * w2)], axis=-1)
        a_x, a_y = dp0x - p0y[..., None] * om, dp0y + p0x[..., None] * om
        bx, by = translation_offset(ax, ax, a_x, a_y, om)
        errs.append(max(np.abs(bx + p0x).max(), np.abs(by + p0y).max()))
    assert errs[1] < 0.3 * errs[0] and errs[1] < 0.01  # ratio 1/4 at second order


def test_transform_is_a_frame_change() -> None:
    """Applying an offset and then its inverse (computed by composing poses) gives A back."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 3, 2))
    h, dh = rng.normal(size=(5, 3)) * 0.3, rng.normal(size=(5, 3, 2)) * 0.3
    a1 = transform_connection(a, h, dh)
    hi = se2_inverse(h)
    assert np.allclose(se2_compose(h, hi), 0.0, atol=1e-12)
    # d(h^-1) from a finite difference of the inverse along each shape direction
    eps = 1e-6
    dhi = np.stack([(se2_inverse(h + eps * dh[..., k]) - se2_inverse(h - eps * dh[..., k])) / (2 * eps)
                    for k in range(2)], axis=-1)
    assert np.allclose(transform_connection(a1, hi, dhi), a, atol=1e-8)


# ----------------------------------------------------------------------------- the physical model


@pytest.fixture(scope="module")
def models() -> tuple[Model, Model]:
    """The robot on dry ground in com-mean and in min-perturbation coordinates (coarse 9 x 9 grid)."""
    return Model.default(), Model.default(frame="min-perturbation", mp_grid=9)


def test_connection_changes_as_the_construction_says(models: tuple[Model, Model]) -> None:
    """The force balance solved in the new frame equals the transform of the com-mean connection,
    the rotation row's curl is unchanged, DA is covariant (DA' = Ad_{h^-1} DA)."""
    m0, mp = models
    w = np.array([[0.3, -0.2], [0.5, 0.6], [-1.0, 0.2]])
    h, dh = offset_field(mp).at(w)
    assert np.allclose(connection(mp, w).A, transform_connection(connection(m0, w).A, h, dh), atol=1e-10)
    p0, p1 = height_at(m0, w, step=1e-3), height_at(mp, w, step=1e-3)
    assert np.allclose(p1.curl[:, 2], p0.curl[:, 2], atol=1e-5)
    c, s = np.cos(h[:, 2]), np.sin(h[:, 2])
    da = p0.DA
    tx, ty = da[:, 0] - h[:, 1] * da[:, 2], da[:, 1] + h[:, 0] * da[:, 2]
    ad = np.stack([c * tx + s * ty, -s * tx + c * ty, da[:, 2]], axis=-1)
    assert np.allclose(p1.DA, ad, atol=1e-5)


def test_min_perturbation_connection_is_smaller(models: tuple[Model, Model]) -> None:
    """Each row's L2 norm over the construction grid is below com-mean's (the defining property)."""
    m0, mp = models
    ax = offset_field(mp).w1
    a0, a1 = connection_grid(m0, ax, ax).A, connection_grid(mp, ax, ax).A
    n0 = np.sqrt((a0[:, :, 2] ** 2).sum())
    n1 = np.sqrt((a1[:, :, 2] ** 2).sum())
    t0 = np.sqrt((a0[:, :, :2] ** 2).sum())
    t1 = np.sqrt((a1[:, :, :2] ** 2).sum())
    assert n1 < 0.5 * n0 and t1 < t0


def test_isotropic_viscous_keeps_zero_translation_rows() -> None:
    """Isotropic linear drag pins the centroid: com-mean's translation rows are zero, so the
    optimal offset moves nothing (only the orientation changes)."""
    m0 = Model.build(links=5, ground="viscous")
    ax = np.linspace(-1.0, 1.0, 7)
    beta = min_perturbation_offset(ax, ax, connection_grid(m0, ax, ax).A)
    assert np.abs(beta[..., :2]).max() < 1e-12 and np.abs(beta[..., 2]).max() > 0.05


def test_construction_does_not_depend_on_the_base_frame() -> None:
    """The least-norm frame is a property of the system: built from the head frame instead of
    com-mean (both straight at w = 0), the rotation row comes out identical (the two differ by a
    gradient) and the translation rows reach the same least norm up to discretisation (the head
    frame's offset is larger, so its bilinear elements are coarser for it)."""
    ax = np.linspace(-1.0, 1.0, 11)
    out, before = [], []
    for base in ("com-mean", "head"):
        m = Model.build(links=5, ground="viscous", drag_ratio=3.0, frame=base)
        a = connection_grid(m, ax, ax).A
        beta = min_perturbation_offset(ax, ax, a)
        dbeta = np.stack([np.gradient(beta, ax, axis=k, edge_order=2) for k in range(2)], axis=-1)
        out.append(transform_connection(a, beta, dbeta))
        before.append(np.sqrt((a[:, :, :2] ** 2).mean()))
    assert np.abs(out[0][:, :, 2] - out[1][:, :, 2]).max() < 1e-9
    norms = [np.sqrt((t[:, :, :2] ** 2).mean()) for t in out]
    assert before[1] > 3 * before[0]  # the head frame's translation rows start far larger
    assert abs(norms[1] - norms[0]) < 0.1 * norms[0]


def test_net_motion_is_the_same_up_to_conjugation(models: tuple[Model, Model]) -> None:
    """The frame is a choice of coordinates: for every closed gait the exact net motion in the new
    frame is h(w0)^-1 g h(w0), g the com-mean one and h(w0) the offset at the start shape."""
    m0, mp = models
    off = offset_field(mp)
    for path in (GaitPath.ellipse(0.7, math.pi / 2), GaitPath.ellipse(0.6, math.pi / 4, 1.2, (0.2, -0.1))):
        g0 = exact_displacement(m0, path, 96)
        g1 = exact_displacement(mp, path, 96)
        h0 = off.at(path.position(np.zeros(1)))[0][0]
        conj = se2_compose(se2_compose(se2_inverse(h0), g0), h0)
        # equal up to the 4th-order integration error of the two (different) velocity histories:
        # 3e-7 at 48 steps, 3e-8 at 96, 5e-10 at 192
        assert np.allclose(g1, conj, rtol=0.0, atol=2e-7)
        assert abs(g1[2] - g0[2]) < 2e-7  # the net rotation is frame independent
        assert np.abs(g1 - g0).max() > 1e-5  # while the coordinates do change


# ----------------------------------------------------------------------------- bad input


def test_unknown_frame_lists_the_allowed_values() -> None:
    with pytest.raises(ChainError, match=r"unknown frame 'min_perturbation'; allowed: .*com-mean"
                       r".*min-perturbation"):
        Model.default(frame="min_perturbation")
    with pytest.raises(ConnectionInputError, match="grid"):
        Model.default(frame="min-perturbation", mp_grid=2)


def test_shape_outside_the_grid_is_refused(models: tuple[Model, Model]) -> None:
    _, mp = models
    with pytest.raises(FrameError, match="outside the min-perturbation frame's grid"):
        connection(mp, np.array([3.0, 0.0]))


# ----------------------------------------------------------------------------- uses of the frame


def test_corrected_estimate_is_closer_in_min_perturbation_coordinates() -> None:
    """Hatton & Choset's promise on anisotropic viscous ground (exact = linearised there): the
    area integral of DA predicts the net motion better in minimum perturbation coordinates
    (coarse settings; `oal gm frame-compare` runs the whole library)."""
    from oal_gait.mechanics.frame_compare import compare_frames, library_gaits, summary

    rows = compare_frames(library_gaits(["travelling_wave", "head_contact_left_ellipse"]), ground="viscous",
                          drag_ratio=2.0, n_steps=48, n_t=24, n_s=4, mp_grid=9)
    assert len(rows) == 4
    err = {(r.gait, r.frame): r.as_dict()["DA_error_vs_exact"]["xy_bl"] for r in rows}
    for g in ("travelling_wave", "head_contact_left_ellipse"):
        assert err[(g, "min-perturbation")] < 0.8 * err[(g, "com-mean")]
    assert summary(rows)["closest_xy_vs_exact"]["min-perturbation"] == 2


def test_post_fields_in_the_contact_frame_are_unchanged(models: tuple[Model, Model]) -> None:
    """V1 moved into the contact link's own frame is V1 (the offset is the identity)."""
    from oal_gait.obstacles.cycle_frames import fields_in_frame
    from oal_gait.obstacles.post_model import single_post_fields

    m0, _ = models
    ax = np.linspace(-0.5, 0.5, 3)
    f = single_post_fields(m0, 2, "left", ax, ax)
    same = fields_in_frame(m0, f, m0.with_frame("link:2"))
    assert np.allclose(same.v1, f.v1, atol=1e-9) and np.allclose(same.v1_theta, f.v1_theta, atol=1e-9)
    moved = fields_in_frame(m0, f, m0)  # com-mean: another frame, another forward row
    assert not np.allclose(moved.v1, f.v1, atol=1e-6)
    # independently: move link 2 by its held velocity for a short time and read the com-mean
    # frame's pose off the kinematics (frame_pose), then its body velocity by a difference quotient
    from oal_description.chain import frame_pose
    from oal_description.modes import joint_angles
    from oal_gait.mechanics.reconstruction import se2_exp

    w, dt = np.array([ax[2], ax[0]]), 1e-6
    for k in range(2):
        wd = np.eye(2)[k]
        xi_c = np.array([f.v1[2, 0, k], 0.0, f.v1_theta[2, 0, k]])

        def pose(x: np.ndarray) -> np.ndarray:
            return np.array(frame_pose(m0.chain, joint_angles(m0.basis, x), "com-mean", "link:2"))

        g1 = se2_compose(se2_exp(xi_c * dt), pose(w + wd * dt))
        g0 = se2_compose(se2_exp(-xi_c * dt), pose(w - wd * dt))
        rel = se2_compose(se2_inverse(g0), g1)  # the com-mean frame's motion over 2 dt, in its axes
        assert abs(rel[0] / (2 * dt) - moved.v1[2, 0, k]) < 1e-6


def test_reproduce_frames_bad_input_is_one_clear_error() -> None:
    from oal_gait.obstacles.frame_claims import check_frames

    assert check_frames(["com-mean", " min-perturbation", "com-mean"]) == ["com-mean", "min-perturbation"]
    allowed = r"--frames: unknown frame.*head.*allowed: com-mean, min-perturbation$"
    with pytest.raises(ValueError, match=allowed):
        check_frames(["head"])


def test_cli_frame_option(capsys: pytest.CaptureFixture[str]) -> None:
    """--frame min-perturbation where --frame is accepted; an unknown one is one line listing the allowed."""
    from oal_bringup.cli import main

    assert main(["gm", "point", "--frame", "tailfin"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown frame 'tailfin'" in err[0] and "min-perturbation" in err[0]
    assert main(["reproduce", "--frames", "com-mean,tailfin"]) == 2
    assert "allowed: com-mean, min-perturbation" in capsys.readouterr().err
    argv = ["gm", "frame-compare", "--gaits", "travelling_wave", "--ground", "viscous", "--drag-ratio", "2",
            "--steps", "16", "--n-t", "16", "--n-s", "2", "--mp-grid", "5", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["frame"] for r in out["rows"]] == ["com-mean", "min-perturbation"]
    assert set(out["summary"]) >= {"DA_error_vs_exact", "closest_xy_vs_exact", "gaits"}
    assert main(["gm", "point", "--frame", "min-perturbation", "--mp-grid", "5", "--at", "0.2,0.1",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["model"]["frame"] == "min-perturbation"
    assert main(["optimize", "--i0", "1", "--grid", "6", "--frame", "min-perturbation", "--json"]) == 0
    opt = json.loads(capsys.readouterr().out)
    assert opt["frame"] == "min-perturbation" and math.isfinite(opt["exact_cycle"]["forward_bl"])


def test_every_library_gait_moves_the_same_up_to_conjugation() -> None:
    """Every closed gait of the library (f_s = 0.5, mirror images left out): the min-perturbation
    net motion equals the conjugated com-mean one to within the integration error (measured as the
    change of the com-mean result from 48 to 96 steps; a wrong frame change would be 1e-3 or more)."""
    from oal_gait.mechanics.frame_compare import library_gaits, library_path

    m0, mp = Model.default(), Model.default(frame="min-perturbation", mp_grid=7)
    off = offset_field(mp)
    gaits = [g for g in library_gaits() if g.fs == 0.5 and not g.name.endswith("_right")]
    assert len(gaits) >= 15
    for g in gaits:
        path = library_path(g)
        assert path is not None
        g0, g1 = exact_displacement(m0, path, 48), exact_displacement(mp, path, 48)
        h0 = off.at(path.position(np.zeros(1)))[0][0]
        conj = se2_compose(se2_compose(se2_inverse(h0), g0), h0)
        integration = np.abs(exact_displacement(m0, path, 96) - g0).max()
        assert np.abs(g1 - conj).max() <= 20 * integration + 1e-9, g.name
