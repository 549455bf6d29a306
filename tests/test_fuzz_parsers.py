"""Fuzzing the readers: whatever bytes a user's file holds, a reader returns
its result or raises RelnavError — never another exception — and what it
accepts, the engine takes without a panic.

Inputs are random bytes, and random mutations of the valid files of
tests/corpus (byte flips, insertions, deletions, cut-off files, repeated or
swapped lines, a field replaced by a troublesome token: empty, nan, inf,
-1, 1e999, text, a quote, a NUL, ...). Readers: the log format
(``read_log``, then ``run_batch`` on what it accepts), the rig file and the
``--config`` override (``engine_config``), estimate files
(``read_estimate``), the icra2018 importer (``import_log``) and its
manifest. Beyond the parsers: any override the configuration check passes
(every engine key, values drawn up to their documented limits) runs in the
engine without a panic.

A short run is part of the suite. A longer one (docs/robustness.md):

    RELNAV_FUZZ_EXAMPLES=20000 python -m pytest -q tests/test_fuzz_parsers.py
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.importers import icra2018
from relnav.logio import read_estimate, read_log

CORPUS = Path(__file__).parent / "corpus"
BASE = CORPUS / "base"
EXAMPLES = int(os.environ.get("RELNAV_FUZZ_EXAMPLES", "200"))

FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    # The suite's short run is the same every time (a chance find must not
    # fail CI); a longer RELNAV_FUZZ_EXAMPLES run explores at random.
    derandomize="RELNAV_FUZZ_EXAMPLES" not in os.environ,
    database=None,  # nothing written into the work tree
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)

TOKENS = [
    "",
    " ",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "-1",
    "-0",
    "0",
    "1e999",
    "1e-400",
    "2.5",
    "7",
    "1000000",
    "abc",
    "0x1F",
    "1_000",
    "１",
    '"',
    '"1"',
    "'",
    "\x00",
    "\t",
    "1,2",
    "\r",
    "\n",
    "true",
    "null",
    "~",
    "[",
    "]",
    "{",
    "- ",
    ": ",
    "&a",
    "*a",
    "!!python/object:os.system",
    "9" * 400,
]
"""Field replacements that have broken parsers before."""


@st.composite
def mutated(draw: st.DrawFn, original: bytes) -> bytes:
    """``original`` after 1-4 random edits."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(
            st.sampled_from(["flip", "insert", "delete", "cut", "line", "swap", "token", "bom"])
        )
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "flip" and data:
            data[at] = draw(st.integers(0, 255))
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif kind == "delete":
            del data[at : at + draw(st.integers(1, 16))]
        elif kind == "cut":
            del data[at:]
        elif kind in ("line", "swap"):
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if kind == "line":
                lines.insert(j, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = bytearray(b"\n".join(lines))
        elif kind == "token":
            # replace one comma-separated field (or one YAML scalar) with a token
            text = bytes(data)
            start = max(text.rfind(b",", 0, at), text.rfind(b"\n", 0, at), text.rfind(b" ", 0, at))
            end_candidates = [i for i in (text.find(b",", at), text.find(b"\n", at)) if i >= 0]
            end = min(end_candidates) if end_candidates else len(text)
            token = draw(st.sampled_from(TOKENS)).encode("utf-8")
            data[start + 1 : end] = token
        elif kind == "bom":
            data[0:0] = b"\xef\xbb\xbf"
    return bytes(data)


def _contents(path: Path) -> st.SearchStrategy[bytes]:
    """Random bytes, or a mutation of the file at ``path``."""
    original = path.read_bytes()
    return st.one_of(st.binary(max_size=512), mutated(original))


def _copy_base(into: Path) -> Path:
    log = into / "log"
    shutil.copytree(BASE, log)
    return log


def _engine():
    core = pytest.importorskip("relnav._core", reason="the native engine is not built")
    return core


LOG_FILES = sorted(path.name for path in BASE.iterdir())


@FUZZ
@given(data=st.data(), name=st.sampled_from(LOG_FILES))
def test_read_log_returns_a_log_or_a_relnav_error(data: st.DataObject, name: str) -> None:
    content = data.draw(_contents(BASE / name), label=name)
    with tempfile.TemporaryDirectory() as work:
        log_dir = _copy_base(Path(work))
        (log_dir / name).write_bytes(content)
        try:
            log = read_log(log_dir)
        except RelnavError as error:
            assert "\n" not in str(error)
            return
        # What the reader accepts, the engine runs: a result or a ValueError
        # (a configuration it refuses), never a panic (PanicException is a
        # BaseException and would escape this test).
        try:
            config = _config.engine_config(log_dir / "rig.yaml", None, has_imu="imu" in log.streams)
        except RelnavError:
            return
        try:
            _engine().run_batch(_config.to_json(config), log.streams)
        except ValueError:
            pass


@FUZZ
@given(data=st.data())
def test_uwb_rows_of_any_numbers_never_panic_the_engine(data: st.DataObject) -> None:
    # Well-formed CSV whose numbers are anything finite the reader takes.
    numbers = st.floats(allow_nan=False, allow_infinity=False, width=64)
    rows = data.draw(
        st.lists(
            st.tuples(
                st.floats(-1e9, 1e9),
                st.integers(-1, 3),
                st.integers(-1, 3),
                st.one_of(numbers, st.floats(0, 1000)),
            ),
            min_size=1,
            max_size=40,
        )
    )
    rows.sort(key=lambda row: row[0])
    text = "t,requester,responder,range\n" + "".join(
        f"{t!r},{i},{j},{d!r}\n" for t, i, j, d in rows
    )
    with tempfile.TemporaryDirectory() as work:
        log_dir = _copy_base(Path(work))
        (log_dir / "uwb.csv").write_text(text, encoding="utf-8")
        try:
            log = read_log(log_dir)
        except RelnavError:
            return
        config = _config.engine_config(log_dir / "rig.yaml", None, has_imu=False)
        try:
            _engine().run_batch(_config.to_json(config), log.streams)
        except ValueError:
            pass


@FUZZ
@given(data=st.data())
def test_a_rig_or_override_is_valid_or_a_relnav_error(data: st.DataObject) -> None:
    rig = data.draw(_contents(BASE / "rig.yaml"), label="rig.yaml")
    override = data.draw(
        st.one_of(st.none(), _contents(CORPUS / "config" / "unknown-key.yaml")), label="override"
    )
    with tempfile.TemporaryDirectory() as work:
        rig_path = Path(work) / "rig.yaml"
        rig_path.write_bytes(rig)
        override_path = None
        if override is not None:
            override_path = Path(work) / "override.yaml"
            override_path.write_bytes(override)
        try:
            _config.load_rig(rig_path)
            config = _config.engine_config(rig_path, override_path, has_imu=False)
        except RelnavError as error:
            assert "\n" not in str(error)
            return
        _config.to_json(config)


@FUZZ
@given(content=_contents(CORPUS / "estimate" / "good.csv"))
def test_an_estimate_file_reads_or_is_a_relnav_error(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "est.csv"
        path.write_bytes(content)
        try:
            read_estimate(path)
        except RelnavError as error:
            assert "\n" not in str(error)


@FUZZ
@given(content=_contents(CORPUS / "icra2018" / "good.csv"))
def test_the_icra2018_importer_imports_or_is_a_relnav_error(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "good.csv"  # the manifest's entry
        path.write_bytes(content)
        try:
            icra2018.import_log(
                path, Path(work) / "log", CORPUS / "icra2018" / "MANIFEST.yaml", settings={}
            )
        except RelnavError as error:
            assert "\n" not in str(error)
            return
        read_log(Path(work) / "log")  # what the importer writes, the reader takes


@FUZZ
@given(content=_contents(CORPUS / "icra2018" / "MANIFEST.yaml"))
def test_an_icra2018_manifest_loads_or_is_a_relnav_error(content: bytes) -> None:
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "MANIFEST.yaml"
        path.write_bytes(content)
        try:
            icra2018.load_manifest(path)
        except RelnavError as error:
            assert "\n" not in str(error)


# --------------------------------------------------------------------------
# Configurations the check passes, into the engine
# --------------------------------------------------------------------------

# The engine starts from multilateration with position and yaw no less
# uncertain than floors of its own (init.rs START_*_SIGMA_FLOOR); a
# configured start sigma below them once panicked (test below). Every value
# the check passes is drawn now; this map can pin keys to a lower bound.
START_FLOORS: dict = {}


def _leaf_strategy(key: dict) -> st.SearchStrategy | None:
    """Values of one schema key (relnav.config.schema()) the check passes."""
    at = tuple(key["key"].split("."))
    if key["type"] == "bool":
        return st.booleans()
    if key["type"] == "choice":
        return st.sampled_from(key["choices"])
    if key["type"] == "count":
        return st.integers(int(key["min"]), int(key["max"]))
    if key["type"] != "number":
        return None  # antenna lists and matrices: the log's rig keeps its own
    low_open = key["min_exclusive"] and at not in START_FLOORS
    low = START_FLOORS.get(at, key["min"] if key["min"] is not None else -1e9)
    high = key["max"] if key["max"] is not None else 1e9
    extremes = [value for value in (low, high, 1e-300, 1e-9, 1e300) if low <= value <= high]
    if low_open and low in extremes:
        extremes.remove(low)
    return st.one_of(st.sampled_from(extremes), st.floats(low, high, exclude_min=low_open))


LEAVES = [
    (tuple(key["key"].split(".")), strategy)
    for key in _config.schema()
    if (strategy := _leaf_strategy(key)) is not None
]


@st.composite
def overrides(draw: st.DrawFn) -> dict:
    override: dict = {}
    for at, strategy in draw(st.lists(st.sampled_from(LEAVES), min_size=1, max_size=6)):
        node = override
        for key in at[:-1]:
            node = node.setdefault(key, {})
        node[at[-1]] = draw(strategy)
    return override


@FUZZ
@given(override=overrides())
def test_any_configuration_the_check_passes_runs_without_a_panic(override: dict) -> None:
    core = _engine()
    log = read_log(BASE)
    with tempfile.TemporaryDirectory() as work:
        path = Path(work) / "override.yaml"
        path.write_text(yaml.safe_dump(override), encoding="utf-8")
        try:
            config = _config.engine_config(BASE / "rig.yaml", path, has_imu=False)
        except RelnavError:
            return  # e.g. motion_model: inertial without imu.csv
    try:
        core.run_batch(_config.to_json(config), log.streams)
    except ValueError:
        pass  # refused with a reason: fine; a PanicException is not


@pytest.mark.parametrize("key, sigma", [("position_sigma", 0.05), ("yaw_sigma", 0.01)])
def test_a_start_sigma_below_the_floor_does_not_panic(key: str, sigma: float) -> None:
    core = _engine()
    log = read_log(BASE)
    config = _config.validate({**log.rig, "motion_model": "kinematic", "initial": {key: sigma}})
    core.run_batch(_config.to_json(config), log.streams)


# --------------------------------------------------------------------------
# The YAML loader and the command-line arguments
# --------------------------------------------------------------------------

YAML_PIECES = [
    "a: 1\n",
    "noise: {uwb_range: 3e-2}\n",
    "x: &a [1, 2]\n",
    "y: *a\n",
    "z: [*a, *a, *a]\n",
    "[",
    "]",
    "{",
    "}",
    "- ",
    "  ",
    "\t",
    ": ",
    "!!python/object:os.system 'echo'\n",
    "!!binary aGk=\n",
    "? ",
    "'",
    '"',
    "1e999",
    "0x1F",
    "~",
    "\n",
    "---\n",
    "...\n",
    "\x00",
    "&b ",
    "*b",
    "<<: *a\n",
]


@FUZZ
@given(pieces=st.lists(st.sampled_from(YAML_PIECES), max_size=40), raw=st.binary(max_size=64))
def test_the_yaml_loader_returns_a_mapping_or_a_relnav_error(pieces: list[str], raw: bytes) -> None:
    for content in ("".join(pieces).encode(), raw, "".join(pieces).encode() + raw):
        try:
            loaded = _config.parse_yaml(content, "fuzz.yaml")
        except RelnavError as exc:
            assert "\n" not in str(exc)
        else:
            assert isinstance(loaded.data, dict)


WORDS = [
    "run",
    "eval",
    "calibrate",
    "import",
    "icra2018",
    "flow",
    "simulate",
    "sweep",
    "--out",
    "--config",
    "--truth",
    "--window",
    "--json",
    "--seed",
    "--duration",
    "--workers",
    "--manifest",
    "--smooth",
    "--stream",
    "--focal",
    "no-such-scenario",
    "-1",
    "0",
    "1e999",
    "nan",
    "99999999999999999999999",
    "",
    "\x00",
    str(BASE),
    str(BASE / "uwb.csv"),
    str(BASE / "rig.yaml"),
    str(CORPUS / "estimate" / "good.csv"),
    str(CORPUS / "rig" / "billion-laughs.yaml"),
    "/dev/zero",
    "/nonexistent/x",
]


# Each example is a whole command (some run the engine on the small base log):
# fewer of them keep the suite fast.
# capsys is read (and so emptied) in every example.
@settings(
    FUZZ,
    max_examples=max(20, EXAMPLES // 4),
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
)
@given(words=st.lists(st.sampled_from(WORDS), min_size=1, max_size=8))
def test_any_command_line_is_a_result_or_one_line_of_error(words: list[str], capsys) -> None:
    from relnav import cli

    # Outputs go to a scratch folder; an input is never replaced.
    with tempfile.TemporaryDirectory() as scratch:
        argv = [w if w != "/nonexistent/x" else str(Path(scratch) / "x") for w in words]
        if "simulate" in argv and "no-such-scenario" not in argv:
            argv = [w for w in argv if w != "simulate"] or ["simulate"]
        before = (BASE / "uwb.csv").read_bytes()
        try:
            status = cli.main(argv)
        except SystemExit as exc:  # argparse's --help / usage errors
            status = exc.code
        out = capsys.readouterr()
        assert status in (0, 2), (argv, status, out.err)
        assert "Traceback" not in out.err, argv
        if status == 2:
            assert out.err.count("\n") == 1, (argv, out.err)
        assert (BASE / "uwb.csv").read_bytes() == before
