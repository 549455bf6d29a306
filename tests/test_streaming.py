"""``relnav run --stream``: the chunked, event-at-a-time run gives the batch
run's accuracy and counters on a simulated log, and bad files stop it with
one line naming the file and line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import paper_noise

from relnav import _core
from relnav import config as _config
from relnav.cli import main
from relnav.evaluate import evaluate
from relnav.logio import read_estimate, read_log, read_truth, write_log


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory):
    streams, config_json = _core.simulate_flight(
        json.dumps({"duration": 20.0, "noise": paper_noise()}), 3
    )
    truth = streams.pop("truth")
    return write_log(
        tmp_path_factory.mktemp("stream") / "log", json.loads(config_json), streams, truth
    )


def test_stream_matches_the_batch_run(log_dir, tmp_path, capsys):
    """The block-at-a-time run gives the whole-log engine call's rows and
    counters exactly, also with tiny blocks (the merge across block
    boundaries exercised), on the regular output grid."""
    batch, stream = tmp_path / "batch.csv", tmp_path / "stream.csv"
    assert main(["run", str(log_dir), "--out", str(batch)]) == 0
    batch_out = capsys.readouterr().out
    from relnav.streaming import stream_run

    result = stream_run(log_dir, stream, chunk_bytes=997)
    written, counters = result["rows"], result["counters"]
    assert written > 1500
    log = read_log(log_dir)
    engine_config = _config.engine_config(log_dir / "rig.yaml", None, has_imu=True)
    rows, batch_counters = _core.run_batch(_config.to_json(engine_config), log.streams)
    assert counters == dict(batch_counters)
    assert "fused" in batch_out
    for path in (batch, stream):
        est, columns = read_estimate(path)
        assert columns == list(_core.ESTIMATE_COLUMNS)
        np.testing.assert_allclose(est, rows, rtol=1e-8, atol=1e-6)
        period = 1.0 / engine_config.get("filter", {}).get("output_rate", 100.0)
        np.testing.assert_allclose(np.diff(est[:, 0]), period, atol=2e-6)
    truth = read_truth(log_dir)
    est, columns = read_estimate(stream)
    assert evaluate(est, columns, truth, [5.0, 19.0])["rmse_3d"] < 0.1


def test_stream_from_the_command_line(log_dir, tmp_path, capsys):
    assert main(["run", str(log_dir), "--out", str(tmp_path / "e.csv"), "--stream"]) == 0
    out = capsys.readouterr().out
    assert "uwb" in out and "wrote" in out


def test_stream_names_file_and_line_of_a_bad_row(log_dir, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in log_dir.iterdir():
        if f.is_file():
            (bad / f.name).write_bytes(f.read_bytes())
    lines = (bad / "uwb.csv").read_text().splitlines()
    fields = lines[9].split(",")
    fields[1] = "7"  # no requester 7
    lines[9] = ",".join(fields)
    (bad / "uwb.csv").write_text("\n".join(lines) + "\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "e.csv"), "--stream"]) == 2
    err = capsys.readouterr().err
    assert "uwb.csv:10" in err and "unknown requester 7" in err and err.count("\n") == 1


def test_the_engine_writes_values_as_percent_9g() -> None:
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [
            rng.normal(size=2000) * 10.0 ** rng.integers(-12, 14, size=2000),
            [0.0, -0.0, 1.0, 1e-5, 1e9, 999999999.5, 9.9999999995, 0.1, 123456789.0],
        ]
    )
    rows = np.column_stack([np.abs(values) % 1e9, values, -values])
    expected = "".join(f"{row[0]:.6f},{row[1]:.9g},{row[2]:.9g}\n" for row in rows)
    assert _core.format_csv_rows(rows, 6, 9).decode() == expected


def test_smoothed_rows_are_on_the_same_regular_grid(log_dir, tmp_path):
    """``run --smooth`` writes one row every ``1 / output_rate`` from its
    first estimate on, as the filter's runs do, and its rows start where
    the filter's do."""
    out = tmp_path / "smooth.csv"
    assert main(["run", str(log_dir), "--out", str(out), "--smooth"]) == 0
    est, columns = read_estimate(out)
    assert columns == list(_core.ESTIMATE_COLUMNS)
    engine_config = _config.engine_config(log_dir / "rig.yaml", None, has_imu=True)
    period = 1.0 / engine_config.get("filter", {}).get("output_rate", 100.0)
    assert len(est) > 1500
    np.testing.assert_allclose(np.diff(est[:, 0]), period, atol=2e-6)
    filtered, _ = _core.run_batch(_config.to_json(engine_config), read_log(log_dir).streams)
    assert abs(est[0, 0] - filtered[0, 0]) < period
