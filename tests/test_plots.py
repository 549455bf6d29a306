"""Figures: the Euler angles are those of R_wb = Rz(yaw) Ry(pitch) Rx(roll)
for a w-first Hamilton q_wb, and plot_flight writes its four figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from relnav.plots import euler_zyx_from_quaternion, plot_flight


def _rotation_from_quaternion(q: np.ndarray) -> np.ndarray:
    """R for a unit Hamilton quaternion (w, x, y, z): v_w = R v_b."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (np.cos, np.sin))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _quaternion_from_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    def about(axis: int, angle: float) -> np.ndarray:
        q = np.zeros(4)
        q[0], q[1 + axis] = np.cos(angle / 2), np.sin(angle / 2)
        return q

    def product(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # Hamilton a ⊗ b
        aw, av, bw, bv = a[0], a[1:], b[0], b[1:]
        return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])

    return product(product(about(2, yaw), about(1, pitch)), about(0, roll))


@pytest.mark.parametrize(
    "angles", [(0.1, -0.2, 0.3), (-1.0, 0.5, 2.9), (0.0, 0.0, -3.0), (3.0, -1.2, 0.0)]
)
def test_euler_angles_are_zyx_of_a_w_first_hamilton_quaternion(angles) -> None:
    q_wb = _quaternion_from_zyx(*angles)
    np.testing.assert_allclose(_rotation_from_quaternion(q_wb), _zyx(*angles), atol=1e-12)
    np.testing.assert_allclose(euler_zyx_from_quaternion(q_wb[None, :])[0], angles, atol=1e-12)
    # -q is the same rotation; an unnormalised q too
    np.testing.assert_allclose(euler_zyx_from_quaternion(-3 * q_wb[None, :])[0], angles, atol=1e-12)


def _flight(n: int = 300) -> tuple[np.ndarray, list[str], np.ndarray]:
    t = 50.0 + 0.05 * np.arange(n)
    p = np.column_stack([np.cos(0.3 * t), np.sin(0.3 * t), 1 + 0 * t])
    v = np.gradient(p, t, axis=0)
    q = np.array([_quaternion_from_zyx(0.05, -0.02, 0.3 * ti) for ti in t])
    truth = np.column_stack([t, p, v, q])
    est = np.column_stack([truth + 0.01, np.full((n, 6), 1e-3)])
    columns = [
        "t",
        "px",
        "py",
        "pz",
        "vx",
        "vy",
        "vz",
        "qw",
        "qx",
        "qy",
        "qz",
        "var_px",
        "var_py",
        "var_pz",
        "var_vx",
        "var_vy",
        "var_vz",
    ]
    return est, columns, truth


def test_plot_flight_writes_four_figures(tmp_path: Path) -> None:
    est, columns, truth = _flight()
    paths = plot_flight(est, columns, truth, tmp_path / "figures")
    assert [path.name for path in paths] == [
        "path_3d.png",
        "position.png",
        "velocity.png",
        "euler.png",
    ]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_flight_without_truth_or_variances(tmp_path: Path) -> None:
    est, columns, _ = _flight()
    paths = plot_flight(est[:, :11], columns[:11], None, tmp_path)
    assert all(path.stat().st_size > 0 for path in paths)
