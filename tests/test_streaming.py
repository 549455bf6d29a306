"""``relnav run --stream``: the chunked, event-at-a-time run gives the batch
run's accuracy and counters on a simulated log, and bad files stop it with
one line naming the file and line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from relnav import _core
from relnav import config as _config
from relnav.cli import main
from relnav.evaluate import evaluate
from relnav.logio import read_estimate, read_log, read_truth, write_log


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory):
    streams, config_json = _core.simulate_flight(json.dumps({"duration": 20.0}), 3)
    truth = streams.pop("truth")
    return write_log(
        tmp_path_factory.mktemp("stream") / "log", json.loads(config_json), streams, truth
    )


def test_stream_matches_the_batch_run(log_dir, tmp_path, capsys):
    batch, stream = tmp_path / "batch.csv", tmp_path / "stream.csv"
    assert main(["run", str(log_dir), "--out", str(batch)]) == 0
    batch_out = capsys.readouterr().out
    # Small chunks, so that the merge across chunk boundaries is exercised.
    from relnav.streaming import stream_run

    result = stream_run(log_dir, stream, chunk_bytes=997)
    written, counters = result["rows"], result["counters"]
    assert written > 1500
    # The same events fused, gated and skipped as the batch run.
    log = read_log(log_dir)
    engine_config = _config.engine_config(log_dir / "rig.yaml", None, has_imu=True)
    _, batch_counters = _core.run_batch(_config.to_json(engine_config), log.streams)
    assert counters == dict(batch_counters)
    assert "fused" in batch_out
    truth = read_truth(log_dir)
    scores = []
    for path in (batch, stream):
        est, columns = read_estimate(path)
        assert np.all(np.diff(est[:, 0]) > 0)
        scores.append(evaluate(est, columns, truth, [5.0, 19.0])["rmse"])
    np.testing.assert_allclose(scores[0], scores[1], rtol=0.05)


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
