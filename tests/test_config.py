"""The engine configuration: the rig file merged with an override, checked
key by key, errors naming the file, the line and the key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from relnav.config import engine_config, load_rig, merge, to_json, validate
from relnav.errors import RelnavError

RIG_TEXT = """\
requesters_b:
  - [0.172, 0.283, 0.004]
  - [0.182, -0.280, -0.006]
responders_t:
  - [0.369, 3.474, 1.733]
  - [-0.625, 3.461, 1]
noise:
  uwb_range: 0.05
  flow: 0.15
filter:
  gate: {uwb: 0.9999}
"""


@pytest.fixture
def rig_path(tmp_path: Path) -> Path:
    path = tmp_path / "rig.yaml"
    path.write_text(RIG_TEXT)
    return path


def test_merge_is_deep_for_mappings_and_replaces_everything_else() -> None:
    base = {"noise": {"uwb_range": 0.05, "flow": 0.15}, "requesters_b": [[0, 0, 0], [1, 0, 0]]}
    override = {"noise": {"flow": 0.3}, "requesters_b": [[2, 0, 0]], "flow_scale": 0.5}
    merged = merge(base, override)
    assert merged == {
        "noise": {"uwb_range": 0.05, "flow": 0.3},
        "requesters_b": [[2, 0, 0]],
        "flow_scale": 0.5,
    }
    assert base["noise"] == {"uwb_range": 0.05, "flow": 0.15}  # inputs untouched


def test_engine_config_merges_the_override_and_serialises_floats(
    rig_path: Path, tmp_path: Path
) -> None:
    override = tmp_path / "override.yaml"
    override.write_text("noise:\n  flow: 0.3\nfilter:\n  gate: {flow: 0.99}\n  lag: 1\n")
    config = engine_config(rig_path, override, has_imu=True)
    assert config["noise"] == {"uwb_range": 0.05, "flow": 0.3}
    assert config["filter"] == {"gate": {"uwb": 0.9999, "flow": 0.99}, "lag": 1.0}
    assert config["motion_model"] == "inertial"

    decoded = json.loads(to_json(config))
    assert decoded == config
    assert isinstance(decoded["responders_t"][1][2], float)  # YAML's 1 becomes 1.0
    assert isinstance(decoded["filter"]["lag"], float)
    assert set(decoded) <= {"requesters_b", "responders_t", "noise", "filter", "motion_model"}


def test_motion_model_follows_the_log_when_absent(rig_path: Path, tmp_path: Path) -> None:
    assert engine_config(rig_path, has_imu=False)["motion_model"] == "kinematic"
    assert engine_config(rig_path, has_imu=True)["motion_model"] == "inertial"

    override = tmp_path / "override.yaml"
    override.write_text("filter: {lag: 0.1}\nmotion_model: kinematic\n")
    assert engine_config(rig_path, override, has_imu=True)["motion_model"] == "kinematic"

    override.write_text("filter: {lag: 0.1}\nmotion_model: inertial\n")
    with pytest.raises(RelnavError) as caught:
        engine_config(rig_path, override, has_imu=False)
    assert str(caught.value).startswith(f"{override}:2: motion_model: inertial needs raw IMU")


# (rig text, line, message part): each error names the key path and its line.
BAD_RIGS = {
    "vector of 2": (
        "requesters_b:\n  - [0, 0, 0]\n  - [0, 0]\nresponders_t: [[0, 0, 0]]\n",
        3,
        "requesters_b[1]: expected a 3-vector [x, y, z], got a list of 2",
    ),
    "text in a vector": (
        "requesters_b: [[0, 0, 0]]\nresponders_t:\n  - [0, 0, abc]\n",
        3,
        "responders_t[0][2]: expected a number, got 'abc' (text)",
    ),
    "empty antenna list": (
        "requesters_b: []\nresponders_t: [[0, 0, 0]]\n",
        1,
        "requesters_b: expected a non-empty list",
    ),
    "number as text": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\ntarget_height: high\n",
        3,
        "target_height: expected a number, got 'high' (text)",
    ),
    "boolean as number": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nnoise:\n  baro: 0.5\n  uwb_range: yes\n",
        5,
        "noise.uwb_range: expected a number, got true (a boolean)",
    ),
    "negative noise": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nnoise: {gyro: -1}\n",
        3,
        "noise.gyro: must be > 0, got -1",
    ),
    "unknown top-level key": (
        "requesters_b: [[0, 0, 0]]\nlog: flight1\nresponders_t: [[0, 0, 0]]\n",
        2,
        "log: unknown key",
    ),
    "unknown noise key": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nnoise:\n  uwb: 0.1\n",
        4,
        "noise.uwb: unknown key",
    ),
    "unknown initial key": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\ninitial: {height_sigma: 1}\n",
        3,
        "initial.height_sigma: unknown key",
    ),
    "gate above one": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nfilter:\n  gate:\n    uwb: 1.5\n",
        5,
        "filter.gate.uwb: must be <= 1, got 1.5",
    ),
    "filter is not a mapping": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nfilter: 3\n",
        3,
        "filter: expected a mapping of keys, got 3",
    ),
    "bad choice": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nmotion_model: fast\n",
        3,
        "motion_model: expected inertial or kinematic, got 'fast' (text)",
    ),
    "bad boolean": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nfilter:\n  estimate_range_bias: 1\n",
        4,
        "filter.estimate_range_bias: expected true or false, got 1",
    ),
    "zero magnetic field": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nmag_field_w: [0, 0, 0]\n",
        3,
        "mag_field_w: must not be the zero vector",
    ),
    "range offsets of the wrong shape": (
        "requesters_b: [[0, 0, 0], [1, 0, 0]]\nresponders_t: [[0, 0, 0]]\nrange_offsets: [[0.1]]\n",
        3,
        "range_offsets: expected 2 rows (requesters_b) of 1 numbers (responders_t), got 1 rows of 1",
    ),
    "repeated key": (
        "requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0, 0]]\nrequesters_b: [[1, 0, 0]]\n",
        3,
        "requesters_b: key repeated (first on line 1)",
    ),
    "invalid YAML": (
        "requesters_b: [[0, 0, 0]\nresponders_t: [[0, 0, 0]]\n",
        2,
        "invalid YAML",
    ),
    "not a mapping": ("- 1\n- 2\n", 1, "expected a mapping of keys at the top level"),
}


@pytest.mark.parametrize("case", list(BAD_RIGS), ids=list(BAD_RIGS))
def test_bad_rig_names_file_line_and_key(tmp_path: Path, case: str) -> None:
    text, line, problem = BAD_RIGS[case]
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    with pytest.raises(RelnavError) as caught:
        load_rig(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert problem in message, message
    assert "\n" not in message


def test_missing_antennas_name_the_rig_file(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text("requesters_b: [[0, 0, 0]]\n")
    with pytest.raises(RelnavError, match=r"rig\.yaml: responders_t: missing"):
        load_rig(path)
    path.write_text("")
    with pytest.raises(RelnavError, match=r"rig\.yaml: requesters_b: missing"):
        load_rig(path)


def test_errors_in_the_override_name_the_override(rig_path: Path, tmp_path: Path) -> None:
    override = tmp_path / "override.yaml"
    override.write_text("noise:\n  flow: 0.3\n  baro: loud\n")
    with pytest.raises(RelnavError) as caught:
        engine_config(rig_path, override, has_imu=True)
    assert str(caught.value).startswith(f"{override}:3: noise.baro: expected a number")

    # a list replaced by the override is located in the override, not the rig
    override.write_text("flow_scale: 0.5\nresponders_t:\n  - [0, 0, 0]\n  - [1, 1]\n")
    with pytest.raises(RelnavError) as caught:
        engine_config(rig_path, override, has_imu=True)
    assert str(caught.value).startswith(f"{override}:4: responders_t[1]: expected a 3-vector")

    # ... and a value kept from the rig is located in the rig
    rig_path.write_text(RIG_TEXT.replace("flow: 0.15", "flow: fast"))
    override.write_text("noise:\n  uwb_range: 0.1\n")
    with pytest.raises(RelnavError) as caught:
        engine_config(rig_path, override, has_imu=True)
    assert str(caught.value).startswith(f"{rig_path}:9: noise.flow: expected a number")

    with pytest.raises(RelnavError, match=r"nothing\.yaml: file not found"):
        engine_config(rig_path, tmp_path / "nothing.yaml", has_imu=True)


def test_empty_range_offsets_mean_all_zero() -> None:
    rig = {"requesters_b": [[0, 0, 0]], "responders_t": [[1, 2, 3]], "range_offsets": []}
    assert validate(rig)["range_offsets"] == []


def test_validate_a_plain_dict() -> None:
    config = validate({"requesters_b": [[0, 0, 0]], "responders_t": [[1, 2, 3]]})
    assert config == {"requesters_b": [[0.0, 0.0, 0.0]], "responders_t": [[1.0, 2.0, 3.0]]}
    with pytest.raises(RelnavError, match=r"^<config>: flow_scale: expected a number"):
        validate({"requesters_b": [[0, 0, 0]], "responders_t": [[1, 2, 3]], "flow_scale": "x"})


def test_front_end_keys_stay_out_of_the_engine_configuration():
    """A rig's ``camera:`` keys (relnav flow) pass the check, never reach the engine."""
    from relnav import config as _config

    rig = {
        "requesters_b": [[0.2, 0.2, 0.0]],
        "responders_t": [[0.5, 0.0, 1.75]],
        "camera": {"focal_px": 300.0, "q_bc": [0.0, 1.0, 0.0, 0.0]},
    }
    checked = _config.validate(rig)
    assert "camera" not in checked and "camera" not in _config.to_json(checked)


def test_unknown_keys_list_the_schema_keys_of_their_section() -> None:
    """The engine's check names the keys its schema allows where the
    misspelt one stands, and the front end locates it; no key list of its
    own."""
    from relnav.config import schema

    base = {"requesters_b": [[0, 0, 0]], "responders_t": [[1, 2, 3]]}
    sections = {key["section"] for key in schema()}
    assert sections == {"", "noise", "filter", "filter.gate", "initial"}
    for section in sorted(sections):
        config: dict = dict(base)
        node = config
        for part in filter(None, section.split(".")):
            node = node.setdefault(part, {})
        node["bogus"] = 1
        with pytest.raises(RelnavError) as caught:
            validate(config)
        message = str(caught.value)
        where = f"{section}.bogus" if section else "bogus"
        assert message.startswith(f"<config>: {where}: unknown key (known here: "), message
        for key in schema():
            if key["section"] == section:
                assert key["name"] in message, (key["key"], message)


def test_the_schema_defaults_are_what_the_engine_runs_with() -> None:
    """A configuration stating every schema default runs exactly as one
    stating none."""
    core = pytest.importorskip("relnav._core")
    from relnav.config import schema

    streams, config_json = core.simulate_flight(json.dumps({"duration": 8.0}), 2)
    streams.pop("truth")
    given = json.loads(config_json)
    rig = {"requesters_b": given["requesters_b"], "responders_t": given["responders_t"]}
    full = dict(rig)
    for key in schema():
        if key["required"]:
            continue
        node = full
        for part in filter(None, key["section"].split(".")):
            node = node.setdefault(part, {})
        node[key["name"]] = key["default"]
    plain, _ = core.run_batch(to_json(validate(rig)), streams)
    stated, _ = core.run_batch(to_json(validate(full)), streams)
    np.testing.assert_array_equal(plain, stated)
