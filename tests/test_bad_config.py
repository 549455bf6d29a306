"""Configuration input that was accepted although it is wrong: a list where a
section of settings belongs (serde would read it field by field, in order),
a position beyond any physical bound, an empty setpoint file. Each is one
line ``relnav: FILE[:LINE]: KEY: problem`` and exit status 2, naming the
file the user wrote, never one the command derived from it."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import refused

from relnav.config import engine_config, load_rig, sections, validate
from relnav.errors import RelnavError
from relnav.importers import crazyflie, icra2018
from relnav.logio import MAX_POSITION_M, write_log
from relnav.scenarios import load_setpoints, simulate

RIG = {
    "requesters_b": [[0.2, 0.3, 0.0], [0.2, -0.3, 0.0]],
    "responders_t": [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]],
}


def _log(folder: Path, rig: dict[str, Any] | None = None) -> Path:
    """A still drone ranging to the target's two responders at 40 Hz, with
    truth; ``rig`` replaces rig.yaml's keys after the log is written."""
    n = 400
    t = 100.0 + 0.025 * np.arange(n)
    truth = np.column_stack([t, np.zeros((n, 6)), np.tile([1.0, 0, 0, 0], (n, 1))])
    uwb = np.column_stack([t, np.arange(n) % 2, np.arange(n) // 2 % 2, np.full(n, 3.8)])
    write_log(folder, RIG, {"uwb": uwb}, truth)
    if rig is not None:
        text = yaml.safe_dump({**RIG, **rig}, default_flow_style=None, sort_keys=False)
        (folder / "rig.yaml").write_text(text)
    return folder


def _nested(path: str, value: Any) -> dict[str, Any]:
    """``{"filter": {"gate": value}}`` for ``"filter.gate"``."""
    out: Any = value
    for part in reversed(path.split(".")):
        out = {part: out}
    return out


# --------------------------------------------------------------------------
# A list (or any value) where a section of settings belongs
# --------------------------------------------------------------------------


def test_the_sections_come_from_the_schema() -> None:
    assert {"noise", "filter", "filter.gate", "initial"} <= sections()
    assert not {"requesters_b", "filter.lag", "noise.uwb_range"} & sections()


@pytest.mark.parametrize("section", sorted(sections()))
@pytest.mark.parametrize(("value", "got"), [([1, 2], "a list of 2"), ([], "a list of 0")])
def test_every_section_refuses_a_list(section: str, value: list, got: str) -> None:
    with pytest.raises(RelnavError) as error:
        validate({**RIG, **_nested(section, value)})
    assert f"{section}: expected a mapping of keys, got {got}" in str(error.value)


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("filter: [1, 2]\n", 1, "filter: expected a mapping of keys, got a list of 2"),
        ("filter: []\n", 1, "filter: expected a mapping of keys, got a list of 0"),
        ("noise: []\n", 1, "noise: expected a mapping of keys, got a list of 0"),
        ("initial: [1, 2]\n", 1, "initial: expected a mapping of keys, got a list of 2"),
        (
            "filter:\n  lag: 0.1\n  gate: [0.9, 0.9]\n",
            3,
            "filter.gate: expected a mapping of keys, got a list of 2",
        ),
    ],
)
def test_an_override_with_a_list_for_a_section_is_refused_at_its_line(
    tmp_path: Path, text: str, line: int, message: str
) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text(yaml.safe_dump(RIG))
    override = tmp_path / "override.yaml"
    override.write_text(text)
    with pytest.raises(RelnavError) as error:
        engine_config(rig, override, has_imu=False)
    assert str(error.value) == f"{override}:{line}: {message}"


def test_a_rig_with_a_list_for_a_section_is_refused_at_its_line(tmp_path: Path) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text(
        "requesters_b: [[0.2, 0.3, 0], [0.2, -0.3, 0]]\n"
        "responders_t: [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]]\n"
        "filter: [1, 2]\n"
    )
    with pytest.raises(RelnavError, match=r"rig.yaml:3: filter: expected a mapping of keys"):
        load_rig(rig)


def test_run_calibrate_and_live_refuse_a_list_for_a_section(tmp_path: Path, capsys) -> None:
    log = _log(tmp_path / "log", {"noise": [0.1, 0.2]})
    parts = (f"{log / 'rig.yaml'}:", "noise: expected a mapping of keys, got a list of 2")
    refused(capsys, "run", log, "--out", tmp_path / "est.csv", parts=parts)
    refused(capsys, "calibrate", log, "--out", tmp_path / "cal.yaml", parts=parts)
    refused(capsys, "live", log, "--write-config", tmp_path / "live.json", parts=parts)

    good = _log(tmp_path / "good")
    override = tmp_path / "override.yaml"
    override.write_text("filter: [1, 2]\n")
    parts = (f"{override}:1: filter: expected a mapping of keys, got a list of 2",)
    refused(capsys, "run", good, "--config", override, "--out", tmp_path / "est.csv", parts=parts)
    refused(
        capsys,
        "live",
        good,
        "--config",
        override,
        "--write-config",
        tmp_path / "live.json",
        parts=parts,
    )
    assert not (tmp_path / "est.csv").exists() and not (tmp_path / "live.json").exists()


def _refused_reproduce(
    capsys, data: Path, out: Path, *argv: object, parts: tuple[str, ...]
) -> None:
    """``relnav reproduce`` of the dataset ``data`` (no scenarios, no
    figures) is refused with ``parts`` in its one line."""
    refused(
        capsys,
        "reproduce",
        "--no-scenarios",
        "--no-figures",
        "--data",
        data,
        *argv,
        "--out",
        out,
        parts=parts,
    )


def _icra_dataset(folder: Path, responder_z: float = 1.7) -> Path:
    """A dataset folder with a MANIFEST.yaml of the ICRA 2018 layout (its
    one log need not exist: everything here is refused before it is read)."""
    folder.mkdir()
    manifest = {
        "rig": {
            "requesters_b": RIG["requesters_b"],
            "responder_sets": {"far_static_w": [[0.4, 3.5, responder_z], [-0.6, 3.5, 1.8]]},
        },
        "logs": {"a": {"file": "a.csv", "responders": "far_static_w", "columns": 28}},
    }
    (folder / "MANIFEST.yaml").write_text(yaml.safe_dump(manifest, default_flow_style=None))
    return folder


def test_reproduce_names_its_config_file_not_the_imported_rig(tmp_path: Path, capsys) -> None:
    data = _icra_dataset(tmp_path / "data")
    override = tmp_path / "override.yaml"
    override.write_text("noise:\n  uwb_range: 0.1\nfilter: [1, 2]\n")
    _refused_reproduce(
        capsys,
        data,
        tmp_path / "out",
        "--config",
        override,
        parts=(f"{override}:3: filter: expected a mapping of keys, got a list of 2",),
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("texture: [1, 2]\n", "cam.yaml:1: camera.texture: expected a mapping of keys, got a list"),
        ("texture: []\n", "cam.yaml:1: camera.texture: expected a mapping of keys, got a list"),
        ("correlator: [64]\n", "cam.yaml:1: camera.correlator: expected a mapping of keys"),
        ("texture: 3\n", "cam.yaml:1: camera.texture: expected a mapping of keys, got 3"),
    ],
)
def test_simulate_refuses_a_list_for_a_camera_section(
    tmp_path: Path, capsys, text: str, message: str
) -> None:
    camera = tmp_path / "cam.yaml"
    camera.write_text(text)
    out = tmp_path / "log"
    refused(
        capsys,
        "simulate",
        "static-square-0.9",
        "--out",
        out,
        "--duration",
        "1",
        "--camera",
        camera,
        parts=(message,),
    )
    assert not out.exists()


def test_camera_values_that_are_lists_are_not_sections() -> None:
    from relnav.scenarios import _camera_section, _check_camera_sections

    assert _camera_section("texture") and _camera_section("correlator")
    for key in ("q_bc", "width", "quantize", "texture.seed", "correlator.crop"):
        assert not _camera_section(key), key
    _check_camera_sections(
        {"q_bc": [0.5, 0.5, 0.5, 0.5], "texture": {"seed": 2}, "correlator": {"crop": [64, 64]}}
    )
    with pytest.raises(RelnavError, match="camera: texture: expected a mapping"):
        simulate("static-square-0.9", 1, duration=1.0, camera={"texture": [1, 2]})


# --------------------------------------------------------------------------
# Positions beyond the physical bound of the log's CSV positions
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("keys", "where", "shown"),
    [
        ({"requesters_b": [[1e308, 0, 0], [0.2, -0.3, 0]]}, "requesters_b[0][0]", "1e+308 m"),
        ({"responders_t": [[0.4, 3.5, 1.7], [0, 0, -2e5]]}, "responders_t[1][2]", "-200000 m"),
        ({"target_height": 1e308}, "target_height", "1e+308 m"),
        ({"range_offsets": [[0, 0], [0, 5000]]}, "range_offsets[1][1]", "5000 m"),
        ({"mag_field_w": [1e308, 0, 0]}, "mag_field_w[0]", "1e+308"),
    ],
)
def test_a_rig_value_beyond_its_physical_bound_isrefused(
    tmp_path: Path, keys: dict[str, Any], where: str, shown: str
) -> None:
    rig = tmp_path / "rig.yaml"
    rig.write_text(yaml.safe_dump({**RIG, **keys}, default_flow_style=None, sort_keys=False))
    with pytest.raises(RelnavError) as error:
        load_rig(rig)
    text = str(error.value)
    assert text.startswith(f"{rig}:") and f"{where}: {shown} is beyond the physical bound" in text


def test_the_rig_bound_is_the_csv_position_bound() -> None:
    edge = {"requesters_b": [[MAX_POSITION_M, 0, 0], [0.2, -0.3, 0]], "target_height": -1e5}
    validate({**RIG, **edge})
    with pytest.raises(RelnavError, match=r"beyond the physical bound of \+-100000 m"):
        validate({**RIG, "requesters_b": [[MAX_POSITION_M * 1.01, 0, 0], [0.2, -0.3, 0]]})


def test_run_and_calibrate_refuse_an_antenna_1e308_m_away(tmp_path: Path, capsys) -> None:
    log = _log(tmp_path / "log", {"requesters_b": [[1e308, 0, 0], [0.2, -0.3, 0.0]]})
    parts = (f"{log / 'rig.yaml'}:2: requesters_b[0][0]: 1e+308 m is beyond the physical bound",)
    refused(capsys, "run", log, "--out", tmp_path / "est.csv", parts=parts)
    refused(capsys, "calibrate", log, "--out", tmp_path / "cal.yaml", parts=parts)


def test_a_manifest_position_beyond_the_bound_is_refused_naming_the_manifest(
    tmp_path: Path, capsys
) -> None:
    data = _icra_dataset(tmp_path / "data", responder_z=1e308)
    message = "rig.responder_sets.far_static_w[0][2]: 1e+308 m is beyond the physical bound"
    with pytest.raises(RelnavError, match=r"MANIFEST.yaml: " + re.escape(message)):
        icra2018.load_manifest(data / "MANIFEST.yaml")
    _refused_reproduce(
        capsys, data, tmp_path / "out", parts=(f"{data / 'MANIFEST.yaml'}: {message}",)
    )


def test_a_crazyflie_anchor_beyond_the_bound_isrefused(tmp_path: Path) -> None:
    anchors = [[0.0, 0.0, 0.2], [3.0, 0.0, 1e308]]
    manifest = tmp_path / "MANIFEST.yaml"
    manifest.write_text(
        yaml.safe_dump(
            {
                "rig": {"anchor_sets": {"s": {"anchors_w": anchors}}},
                "logs": {"log00": {"file": "log00", "anchor_set": "s"}},
            }
        )
    )
    with pytest.raises(RelnavError, match=r"rig.anchor_sets.s.anchors_w\[1\]\[2\]: 1e\+308 m"):
        crazyflie.rig_from_manifest(manifest, tmp_path / "log00")
    path = tmp_path / "anchors.yaml"
    path.write_text(yaml.safe_dump({"anchors_w": anchors[:1] * 2, "tag_b": [0, -2e5, 0]}))
    with pytest.raises(RelnavError, match=r"anchors.yaml: tag_b\[1\]: -200000 m is beyond"):
        crazyflie.rig_from_anchors(path)


@pytest.mark.parametrize(
    ("edit", "key", "near"),
    [
        (lambda m: m["logs"]["a"].update(windw=[60, 142]), "logs.a.windw", "window"),
        (lambda m: m["rig"].update(responders_t=[[0, 0, 1]]), "rig.responders_t", "responder_sets"),
    ],
)
def test_a_misspelt_manifest_key_is_refused_naming_it_and_the_manifest(
    tmp_path: Path, capsys, edit, key: str, near: str
) -> None:
    """A misspelt manifest key was ignored: the log ran without it."""
    data = _icra_dataset(tmp_path / "data")
    manifest = yaml.safe_load((data / "MANIFEST.yaml").read_text())
    edit(manifest)
    (data / "MANIFEST.yaml").write_text(yaml.safe_dump(manifest, default_flow_style=None))
    problem = f"{key}: unknown key (did you mean '{near}'?)"
    with pytest.raises(RelnavError, match=re.escape(problem)):
        icra2018.load_manifest(data / "MANIFEST.yaml")
    _refused_reproduce(
        capsys, data, tmp_path / "out", parts=(f"{data / 'MANIFEST.yaml'}:", f": {problem}")
    )


def test_an_unknown_manifest_key_unlike_any_known_is_description_with_a_warning(
    tmp_path: Path, capsys
) -> None:
    """A dataset's manifest may say more than the layout reads; refusing it
    would refuse the dataset."""
    data = _icra_dataset(tmp_path / "data")
    manifest = yaml.safe_load((data / "MANIFEST.yaml").read_text())
    manifest["recorded_by"] = "someone"
    manifest["logs"]["a"]["weather"] = "calm"
    (data / "MANIFEST.yaml").write_text(yaml.safe_dump(manifest, default_flow_style=None))
    assert icra2018.load_manifest(data / "MANIFEST.yaml").logs
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "taken as description: " in err
    assert "recorded_by" in err and "logs.a.weather" in err


@pytest.mark.parametrize("calibrate", [True, False])
def test_reproduce_warns_of_config_keys_the_calibration_replaces(
    tmp_path: Path, calibrate: bool
) -> None:
    """The leave-one-out calibration sets its keys over --config's, which
    would otherwise be lost without a word."""
    from relnav import reproduce

    data = _icra_dataset(tmp_path / "data")
    manifest = icra2018.load_manifest(data / "MANIFEST.yaml")
    settings = tmp_path / "settings.yaml"
    settings.write_text(
        "noise: {uwb_range: 0.03, flow: 0.2}\ntarget_height: 0.1\nfilter: {lag: 0.1}\n"
    )
    said: list[str] = []
    reproduce._check_settings(settings, manifest, calibrate, warn=said.append)
    if calibrate:
        expected = (
            f"{settings}: target_height, noise.uwb_range replaced in each log by its "
            "leave-one-out calibration where it fits them (--no-calibration keeps the file's)"
        )
        assert said == [expected]
    else:
        assert said == []


@pytest.mark.parametrize(
    ("where", "key"),
    [("logs", "logs.log00.anchorset"), ("set", "rig.anchor_sets.s.anchor_w"), ("rig", "rig.tag")],
)
def test_a_misspelt_crazyflie_manifest_key_is_refused(tmp_path: Path, where: str, key: str) -> None:
    manifest: dict[str, Any] = {
        "rig": {"anchor_sets": {"s": {"anchors_w": [[0.0, 0.0, 0.2], [3.0, 0.0, 1.0]]}}},
        "logs": {"log00": {"file": "log00", "anchor_set": "s"}},
    }
    target = {
        "logs": manifest["logs"]["log00"],
        "set": manifest["rig"]["anchor_sets"]["s"],
        "rig": manifest["rig"],
    }[where]
    target[key.rsplit(".", 1)[1]] = 1
    path = tmp_path / "MANIFEST.yaml"
    path.write_text(yaml.safe_dump(manifest))
    with pytest.raises(
        RelnavError,
        match=re.escape(f"{path}:") + r"\d+: " + re.escape(f"{key}: unknown key (did you mean '"),
    ):
        crazyflie.rig_from_manifest(path, tmp_path / "log00")


@pytest.mark.parametrize("dataset", ["icra2018", "util"])
def test_the_shipped_manifests_hold_only_known_keys(dataset: str) -> None:
    import os

    path = Path(os.environ.get("RELNAV_DATA", Path(__file__).parents[2] / "shared" / "data"))
    manifest = path / dataset / "MANIFEST.yaml"
    if not manifest.is_file():
        pytest.skip(f"no {manifest} (set RELNAV_DATA)")
    if dataset == "icra2018":
        assert icra2018.load_manifest(manifest).logs
    else:
        assert crazyflie.load_manifest(manifest)["logs"]


# --------------------------------------------------------------------------
# Setpoint files
# --------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["", "# only a comment\n\n", "   \n"])
def test_an_empty_setpoint_file_is_one_line_without_a_warning(
    tmp_path: Path, capsys, text: str
) -> None:
    path = tmp_path / "setpoints.csv"
    path.write_text(text)
    refused(
        capsys,
        "simulate",
        "far-T",
        "--out",
        tmp_path / "log",
        "--setpoints",
        path,
        parts=(f"{path}: no setpoints (x, y, z per line): the file is empty or only comments",),
    )


def test_a_setpoint_beyond_the_position_bound_is_refused_at_its_line(tmp_path: Path) -> None:
    path = tmp_path / "setpoints.csv"
    path.write_text("# x, y, z\n0, 0, 1\n\n1, 1e308, 1\n")
    with pytest.raises(RelnavError, match=r"setpoints.csv:4: y: 1e\+308 m is beyond"):
        load_setpoints(path)
    path.write_text("# x, y, z\n0, 0, 1\n\n1, 1, 1\n")
    np.testing.assert_allclose(load_setpoints(path), [[0, 0, 1], [1, 1, 1]])


# --------------------------------------------------------------------------
# A noise setting beyond any physical bound
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("accel", 1e308, "noise.accel: must be <= 10000, got 1e+308"),
        ("uwb_range", 5e3, "noise.uwb_range: must be <= 1000, got 5000"),
        ("gyro", 1e9, "noise.gyro: must be <= 1000, got 1e+09"),
        ("tdoa_link_correlation_time", 1e12, "must be <= 1e+10, got 1e+12"),
    ],
)
def test_a_noise_setting_beyond_its_physical_bound_is_refused_by_name(
    tmp_path: Path, capsys, key: str, value: float, problem: str
) -> None:
    """A σ of 1e308 squares to infinity in the covariance: the run wrote
    rows of nothing without a word."""
    log = _log(tmp_path / "log")
    override = tmp_path / "override.yaml"
    override.write_text(f"noise: {{{key}: {value!r}}}\n")
    parts = (f"{override}:1: ", problem)
    refused(capsys, "run", log, "--config", override, "--out", tmp_path / "est.csv", parts=parts)
    assert not (tmp_path / "est.csv").exists()


def test_every_noise_setting_has_a_physical_bound() -> None:
    from relnav.config import schema

    noise = [key for key in schema() if key["section"] == "noise" and key["type"] == "number"]
    assert noise and all(key["max"] is not None for key in noise)
