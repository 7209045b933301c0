import numpy as np
import pytest

from uotcs_core import Params
from uotcs_core.model.kinematics import BODIES, DH_TABLE, FRAME_NAMES, frames

P = Params()


def test_table_has_the_papers_seven_rows_and_bodies_use_frames():
    assert [r.name for r in DH_TABLE] == ["O1", "O2", "O3", "O4", "O5", "O6", "O7"]
    assert {b.frame for b in BODIES} <= set(FRAME_NAMES)


def test_layout_at_zero_matches_spec():
    F = frames(P, [0, 0, 0])
    pos = {k: F[k][:3, 3] for k in F}
    np.testing.assert_allclose(pos["O7"], [-P.Lw, 0, 0], atol=1e-15)
    np.testing.assert_allclose(pos["O3"], [P.Lc, 0, 0], atol=1e-15)
    np.testing.assert_allclose(pos["O4"], [P.Laf, 0, -P.h], atol=1e-15)
    np.testing.assert_allclose(pos["O5"], [P.Laf, -P.Lh, -P.h], atol=1e-15)
    np.testing.assert_allclose(pos["O6"], [P.Laf, P.Lh, -P.h], atol=1e-15)
    # thrust axes z5, z6 point up; the beam axis z2 points to the rotors; x2 is up
    np.testing.assert_allclose(F["O5"][:3, 2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(F["O6"][:3, 2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(F["O2"][:3, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(F["O2"][:3, 0], [0, 0, 1], atol=1e-15)


def test_counterweight_transform_is_paper_eq1():
    rng = np.random.default_rng(1)
    for _ in range(5):
        lam, eps, th = rng.uniform(-1.5, 1.5, 3)
        T = frames(P, [lam, eps, th])["O7"]
        C, S = np.cos, np.sin
        Lw = P.Lw
        expected = np.array(
            [
                [-C(lam) * C(eps), -S(lam), -C(lam) * S(eps), -Lw * C(lam) * C(eps)],
                [-S(lam) * C(eps), -C(lam), -S(lam) * C(eps), -Lw * S(lam) * C(eps)],
                [-S(eps), 0, 0, -Lw * S(eps)],
                [0, 0, 0, 1],
            ]
        )
        # The paper prints eq. (1) with sign slips in the rotation part; its translation
        # column (the counterweight's position) and first column are the DH product.
        np.testing.assert_allclose(T[:, 3], expected[:, 3], atol=1e-14)
        np.testing.assert_allclose(T[:3, 0], expected[:3, 0], atol=1e-14)


def test_elevation_raises_rotor_end_and_rotations_are_orthonormal():
    F = frames(P, [0.3, 0.2, -0.4])
    assert F["O4"][2, 3] > frames(P, [0.3, 0.0, -0.4])["O4"][2, 3]
    for T in F.values():
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.isclose(np.linalg.det(R), 1.0)


def test_bad_q():
    with pytest.raises(ValueError, match="shape"):
        frames(P, [0, 0])
    with pytest.raises(ValueError, match="finite"):
        frames(P, [0, np.nan, 0])
