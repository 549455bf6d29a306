"""``relnav flow FRAMES --out FLOW.csv`` as a user runs it: frames rendered
by the simulated camera along a flight of known motion, written as PNG and
JPEG files (grey and colour), matched by the correlation flow, and the flow
compared with the truth; and bad input reported in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PIL")
core = pytest.importorskip("relnav._core")
from conftest import paper_noise
from PIL import Image

from relnav.errors import RelnavError
from relnav.flow import camera_from_rig, load_frame

# A 3 s flight of the paper's square, at full speed from the start, seen by
# a 160 x 120 camera with the default 60 degree field of view.
SIM = {"duration": 3.0, "trajectory": {"hover": 0.0, "ramp": 0.0}}
CAMERA = {"width": 160, "height": 120, "focal_px": 138.5}
SEED = 4
COLUMNS = ["t", "shift_x", "shift_y", "psr", "flow_x", "flow_y", "quality"]


def _quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """R_wb of w-first unit quaternions (n, 4) as (n, 3, 3)."""
    w, x, y, z = q.T
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)


def _true_flow(truth: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Paper eq. (8) from the truth rows, interpolated to times t: R_wbᵀ v / h."""

    def column(k: int) -> np.ndarray:
        return np.interp(t, truth[:, 0], truth[:, k])

    v_w = np.stack([column(k) for k in (4, 5, 6)], axis=1)
    q = np.stack([column(k) for k in (7, 8, 9, 10)], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v_b = np.einsum("nji,nj->ni", _quaternion_matrices(q), v_w)
    return v_b[:, :2] / column(3)[:, None]


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> dict:
    """Rendered frames on disk, the flight's imu.csv, rig.yaml and truth."""
    folder = tmp_path_factory.mktemp("flight")
    times, frames = core.render_camera_frames(
        json.dumps({**SIM, "noise": paper_noise()}), json.dumps(CAMERA), SEED
    )
    frames_dir = folder / "frames"
    frames_dir.mkdir()
    lines = ["t,file"]
    for k, (t, frame) in enumerate(zip(times, frames)):
        image = Image.fromarray(np.round(frame * 255).astype(np.uint8))
        name = f"frame{k:03d}.{'png' if k % 2 == 0 else 'jpg'}"
        if k % 3 == 0:
            image = image.convert("RGB")
        image.save(frames_dir / name, quality=95)
        lines.append(f"{t:.6f},{name}")
    (frames_dir / "frames.csv").write_text("\n".join(lines) + "\n")
    streams, _ = core.simulate_flight(json.dumps({**SIM, "noise": paper_noise()}), SEED)
    imu = folder / "imu.csv"
    header = "t,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z"
    np.savetxt(imu, streams["imu"], delimiter=",", header=header, comments="", fmt="%.9g")
    rig = folder / "rig.yaml"
    rig.write_text(
        "requesters_b: [[0.0, 0.0, 0.0]]\n"
        "responders_t: [[0.0, 0.0, 0.0]]\n"
        "camera:\n"
        f"  focal_px: {CAMERA['focal_px']}\n"
        "  q_bc: [0.0, 0.70710678, -0.70710678, 0.0]\n"
    )
    return {
        "folder": folder,
        "frames": frames_dir,
        "imu": imu,
        "rig": rig,
        "truth": streams["truth"],
    }


def _read(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as stream:
        header = stream.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_flow_of_rendered_frames_matches_the_true_motion(flight, run_relnav):
    out = flight["folder"] / "out" / "flow.csv"
    log_flow = flight["folder"] / "log" / "flow.csv"
    result = run_relnav(
        "flow",
        flight["frames"],
        "--out",
        out,
        "--rig",
        flight["rig"],
        "--imu",
        flight["imu"],
        "--log-out",
        log_flow,
    )
    assert result.returncode == 0, result.stderr
    # The log format's flow.csv reads back as the log stream it is.
    from relnav.logio import read_log

    log_dir = log_flow.parent
    (log_dir / "rig.yaml").write_text("requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\n")
    (log_dir / "uwb.csv").write_text("t,requester,responder,range\n0.0,0,0,1.0\n")
    flow_stream = read_log(log_dir).streams["flow"]
    assert flow_stream.shape == (89, 4)
    assert "90 frames" in result.stdout and "89 of 89 rows valid" in result.stdout
    header, rows = _read(out)
    assert header == COLUMNS
    assert len(rows) == 89  # one row per frame after the first
    # t is the middle of each frame interval.
    assert np.allclose(rows[:, 0], (np.arange(89) + 0.5) / 30.0, atol=1e-5)
    assert np.all(rows[:, 3] > core.PSR_VALID) and np.array_equal(rows[:, 3], rows[:, 6])
    assert np.array_equal(flow_stream, rows[:, [0, 4, 5, 6]])
    error = rows[:, 4:6] - _true_flow(flight["truth"], rows[:, 0])
    rms = np.sqrt(np.mean(error**2))
    # Flying 0.5-0.9 m/s at 0.9 m: flow up to 1 1/s; the error is the gyro's
    # noise left after de-rotation, about 0.01 1/s.
    assert rms < 0.03, rms
    # The shift and the flow agree on the sign: forward flight (flow_x > 0)
    # moves the floor down the image (shift_y > 0) with the default mount.
    moving = np.abs(rows[:, 4]) > 0.2
    assert np.all(np.sign(rows[moving, 2]) == np.sign(rows[moving, 4]))


def test_without_the_gyro_the_flow_keeps_the_rotation(flight, run_relnav):
    out = flight["folder"] / "raw.csv"
    result = run_relnav("flow", flight["frames"], "--out", out, "--focal", "138.5")
    assert result.returncode == 0, result.stderr
    assert "not de-rotated" in result.stdout
    _, raw = _read(out)
    derotated_path = flight["folder"] / "derotated.csv"
    run_relnav(
        "flow",
        flight["frames"],
        "--out",
        derotated_path,
        "--focal",
        "138.5",
        "--imu",
        flight["imu"],
    )
    _, derotated = _read(derotated_path)
    truth = _true_flow(flight["truth"], raw[:, 0])

    def rms(rows: np.ndarray) -> float:
        return float(np.sqrt(np.mean((rows[:, 4:6] - truth) ** 2)))

    assert rms(derotated) < rms(raw)


def test_rotation_and_scale_columns_follow_when_asked(flight, run_relnav):
    out = flight["folder"] / "rs.csv"
    result = run_relnav(
        "flow",
        flight["frames"],
        "--out",
        out,
        "--rig",
        flight["rig"],
        "--rotation-scale",
        "--crop",
        "128",
        "96",
    )
    assert result.returncode == 0, result.stderr
    assert "crop 128 x 96 at (16, 12)" in result.stdout
    header, rows = _read(out)
    assert header == [*COLUMNS, "rotation", "scale", "rs_psr", "yaw_rate", "vz_over_h"]
    # The flight yaws slowly (at most 0.06 rad/s) at near-constant height.
    assert np.all(np.abs(rows[:, 10]) < 0.2)
    assert np.all(np.abs(rows[:, 8] - 1.0) < 0.01)


def test_load_frame_scales_8_and_16_bit_and_colour_to_unit_range(tmp_path):
    grey = np.array([[0, 128, 255]], dtype=np.uint8)
    Image.fromarray(grey).save(tmp_path / "grey.png")
    Image.fromarray(np.stack([grey] * 3, axis=-1)).save(tmp_path / "colour.png")
    Image.fromarray(np.array([[0, 32768, 65535]], dtype=np.uint16)).save(tmp_path / "deep.png")
    for name in ("grey.png", "colour.png", "deep.png"):
        pixels = load_frame(tmp_path / name)
        assert pixels.dtype == np.float32 and pixels.flags.c_contiguous
        assert np.allclose(pixels, [[0.0, 0.5, 1.0]], atol=0.003), (name, pixels)


def _one_line_error(result, *parts: str) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("relnav: "), result.stderr
    assert "Traceback" not in result.stderr
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


def test_bad_input_is_one_line_naming_the_file(flight, tmp_path, run_relnav):
    frames = flight["frames"]
    out = tmp_path / "flow.csv"
    _one_line_error(run_relnav("flow", frames, "--out", out), "no focal length")
    _one_line_error(
        run_relnav("flow", tmp_path / "none", "--out", out, "--focal", "100"), "not a folder"
    )

    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("frame000.png", "frame001.jpg"):
        (broken / name).write_bytes((frames / name).read_bytes())
    (broken / "frames.csv").write_text("t,file\n0.1,frame000.png\n0.1,frame001.jpg\n")
    _one_line_error(
        run_relnav("flow", broken, "--out", out, "--focal", "100"),
        "frames.csv:3",
        "strictly increase",
    )
    (broken / "frames.csv").write_text("t,file\n0.0,frame000.png\n0.1,missing.png\n")
    _one_line_error(
        run_relnav("flow", broken, "--out", out, "--focal", "100"), "frames.csv:3", "missing.png"
    )
    Image.new("L", (80, 60)).save(broken / "small.png")
    (broken / "frames.csv").write_text("t,file\n0.0,frame000.png\n0.1,small.png\n")
    _one_line_error(
        run_relnav("flow", broken, "--out", out, "--focal", "100"), "small.png", "80 x 60"
    )

    rig = tmp_path / "rig.yaml"
    rig.write_text("camera:\n  focal_px: 100\n  focal_length: 3\n")
    _one_line_error(
        run_relnav("flow", frames, "--out", out, "--rig", rig), "rig.yaml:3", "camera.focal_length"
    )
    _one_line_error(
        run_relnav("flow", frames, "--out", out, "--focal", "100", "--sigma", "-1"), "sigma"
    )


def test_camera_keys_are_checked_at_their_line(tmp_path):
    rig = tmp_path / "rig.yaml"
    rig.write_text("requesters_b: []\ncamera:\n  q_bc: [0, 0, 0, 0]\n  focal_px: 300\n")
    with pytest.raises(RelnavError, match=r"rig.yaml:3: camera.q_bc"):
        camera_from_rig(rig)
    rig.write_text("camera:\n  focal_px: 300.5\n")
    assert camera_from_rig(rig) == {"focal_px": 300.5}


def test_simulate_writes_frames_that_flow_reads(tmp_path: Path, run_relnav) -> None:
    """simulate --camera --frames DIR, then relnav flow on DIR: the flow of
    the written frames matches the truth's body velocity over height."""
    log, frames, flow = tmp_path / "log", tmp_path / "frames", tmp_path / "flow.csv"
    result = run_relnav(
        "simulate", "static-square-0.9", "--duration", "6", "--camera", "--frames", frames,
        "--out", log,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    listed = (frames / "frames.csv").read_text().splitlines()
    assert listed[0] == "t,file" and len(listed) > 150
    first = load_frame(frames / listed[1].split(",")[1])
    assert first.shape == (240, 320) and 0.0 < float(first.mean()) < 1.0
    result = run_relnav(
        "flow", frames, "--rig", log / "rig.yaml", "--out", flow, "--log-out", tmp_path / "f.csv"
    )
    assert result.returncode == 0, result.stderr
    ours = np.loadtxt(tmp_path / "f.csv", delimiter=",", skiprows=1)
    simulated = np.loadtxt(log / "flow.csv", delimiter=",", skiprows=1)
    assert len(ours) > 0.8 * len(simulated)
    # the same camera along the same flight: the same flow, to its noise
    common = np.intersect1d(np.round(ours[:, 0], 4), np.round(simulated[:, 0], 4))
    assert len(common) > 0.5 * len(ours)
    a = ours[np.isin(np.round(ours[:, 0], 4), common)]
    b = simulated[np.isin(np.round(simulated[:, 0], 4), common)]
    assert np.median(np.abs(a[:, 1:3] - b[:, 1:3])) < 0.05


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--lambda", "nan", "flow: --lambda must be finite and in (0, 1e+06], got nan"),
        ("--lambda", "0", "flow: --lambda must be finite and in (0, 1e+06], got 0"),
        ("--sigma", "inf", "flow: --sigma must be finite and in (0, 1e+06], got inf"),
        ("--sigma", "1e30", "flow: --sigma must be finite and in (0, 1e+06], got 1e+30"),
        ("--label-sigma", "-1", "flow: --label-sigma must be finite and in [0, 1e+06], got -1"),
        ("--label-sigma", "nan", "flow: --label-sigma must be finite and in [0, 1e+06], got nan"),
    ],
)
def test_float_options_are_checked_up_front_by_name(tmp_path, capsys, option, value, message):
    # refused before the frames are read (there are none here), not in the
    # engine's options JSON
    from relnav.cli import main

    out = tmp_path / "flow.csv"
    argv = ["flow", str(tmp_path / "frames"), "--out", str(out), "--focal", "100", option, value]
    assert main(argv) == 2
    assert capsys.readouterr().err.splitlines() == [f"relnav: {message}"]
    assert not out.exists()
