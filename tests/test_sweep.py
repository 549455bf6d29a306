"""``relnav sweep``: a small spec on a local Dask cluster gives one row per
run, the same numbers whatever the scheduling, accuracy that responds to the
parameters as physics says it must, and one-line errors on a bad spec."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("dask.distributed")

from relnav.cli import main
from relnav.errors import RelnavError
from relnav.sweep import SweepSpec, load_spec, run_sweep, runs_of

SMALL = """\
duration: 12
seeds: 2
settle: 4
bound: true
parameters:
  uwb_range: [0.01, 0.1]
  flow: [true, false]
"""


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client, LocalCluster

    # Threads, not processes: starting worker processes would take longer
    # than the runs; the engine releases the GIL, so two threads run in
    # parallel all the same.
    cluster = LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    )
    with Client(cluster) as c:
        yield c
    cluster.close()


def _spec(tmp_path: Path, text: str = SMALL) -> SweepSpec:
    path = tmp_path / "spec.yaml"
    path.write_text(text, encoding="utf-8")
    return load_spec(path)


def test_small_sweep_on_a_local_cluster(tmp_path, client):
    spec = _spec(tmp_path)
    frame = run_sweep(spec, tmp_path / "out", client=client, chunk=1, progress=False)
    assert len(frame) == 2 * 2 * 2
    assert list(frame["run"]) == list(range(8))
    assert (frame["error"] == "").all()
    for name in ("results.csv", "summary.csv", "spec.json"):
        assert (tmp_path / "out" / name).is_file()
    for name in ("uwb_range", "flow"):
        assert (tmp_path / "out" / "figures" / f"{name}.png").stat().st_size > 0

    # Ten times the range noise: the horizontal error grows, and so does
    # the bound; no run beats its bound by more than seed scatter.
    means = frame.groupby("uwb_range")[["rmse_x", "rmse_y", "bound_x"]].mean()
    assert means.loc[0.1, "rmse_x"] > 2 * means.loc[0.01, "rmse_x"]
    assert means.loc[0.1, "bound_x"] > 2 * means.loc[0.01, "bound_x"]
    assert (frame["rmse_x"] > 0.5 * frame["bound_x"]).all()
    # Without flow, the velocity over ground is unobserved but by the IMU:
    # the error cannot be smaller on average.
    by_flow = frame.groupby("flow")["rmse_3d"].mean()
    assert by_flow.loc[False] >= by_flow.loc[True]


def test_runs_are_deterministic_whatever_the_chunking(tmp_path, client):
    spec = _spec(tmp_path)
    one = run_sweep(spec, tmp_path / "a", client=client, chunk=1, figures=False, progress=False)
    many = run_sweep(spec, tmp_path / "b", client=client, chunk=3, figures=False, progress=False)
    columns = ["run", "seed", "uwb_range", "flow", "rmse_x", "rmse_y", "rmse_z", "nees_mean"]
    assert one[columns].equals(many[columns])


def test_one_at_a_time_design_holds_the_other_parameters():
    spec = SweepSpec(
        {
            "seeds": [7],
            "design": "one_at_a_time",
            "parameters": {"antenna_square": [0.3, 0.55], "uwb_rate": [35, 140]},
        }
    )
    runs = runs_of(spec)
    # baseline (0.55, 69 Hz) appears once, not once per parameter
    assert len(runs) == 4
    assert {r["seed"] for r in runs} == {7}
    assert sum(r["antenna_square"] == 0.55 for r in runs) == 3


def test_cli_sweep_runs_and_reports(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "duration: 8\nseeds: 1\nsettle: 4\nparameters:\n  antenna_square: [0.4, 0.8]\n",
        encoding="utf-8",
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 runs in" in out and "0 failed" in out
    assert (tmp_path / "out" / "results.csv").is_file()


@pytest.mark.parametrize(
    "text, needle",
    [
        ("parameters: {antenna_size: [1]}\n", "parameters.antenna_size: unknown"),
        ("parameters: {uwb_range: [-0.1]}\n", "parameters.uwb_range: must be > 0"),
        ("parameters: {uwb_noise: [0.1]}\n", "parameters.uwb_noise: renamed uwb_range"),
        ("seeds: 0\nparameters: {flow: [true]}\n", "seeds: must be in .1, 100000."),
        ("design: random\nparameters: {flow: [true]}\n", "design: expected grid"),
        ("parameters: {flow: [1]}\n", "parameters.flow: expected true or false"),
        ("bogus: 1\nparameters: {flow: [true]}\n", "bogus: unknown key"),
        # the simulator's keys are checked up front, not in every run
        ("simulation: {bogus: 1}\nparameters: {flow: [true]}\n", "simulation: bogus: unknown"),
        ("simulation: [1, 2]\nparameters: {flow: [true]}\n", "simulation: expected a mapping"),
        ("simulation: {noise: [1]}\nparameters: {flow: [true]}\n", "simulation.noise: expected"),
        # a list where a mapping belongs would be read field by field, in order
        (
            (
                "simulation: {rig: [[[0.3, 0.3, 0]], [[0.5, 0, 1.75], [-0.5, 0, 1.75]]]}\n"
                "parameters: {flow: [true]}\n"
            ),
            "simulation.rig: expected a mapping of keys, got a list of 2",
        ),
        (
            "simulation: {trajectory: [square, [1, 1]]}\nparameters: {flow: [true]}\n",
            "simulation: trajectory: expected a mapping of keys, got a list of 2",
        ),
        # a key the parameters set would be overwritten in every run
        (
            "simulation: {uwb_schedule: {cycle: 0.2}}\nparameters: {flow: [true]}\n",
            "simulation.uwb_schedule: set by the sweep's uwb_rate parameter",
        ),
        (
            "simulation: {rig: {responders_t: [[0, 0, 1]]}}\nparameters: {flow: [true]}\n",
            "simulation.rig.responders_t: set by the sweep's responder_baseline parameter",
        ),
        (
            "simulation: {noise: {uwb_range: 0.2}}\nparameters: {flow: [true]}\n",
            "simulation.noise.uwb_range: set by the sweep's uwb_range parameter",
        ),
        (
            "simulation: {noise: {uwb_range_correlated: -1}}\nparameters: {flow: [true]}\n",
            "simulation: config: noise.uwb_range_correlated: must be finite and >= 0",
        ),
        (
            "simulation: {trajectory: {side: .nan}}\nparameters: {flow: [true]}\n",
            "simulation: every number must be finite",
        ),
        (
            "duration: 8\nsimulation: {rates: {imu: 1e9}}\nparameters: {flow: [true]}\n",
            "simulation.rates.imu: 1e[+]09 Hz over 8 s",
        ),
        (
            "simulation: {duration: 1e9}\nparameters: {flow: [true]}\n",
            "simulation.duration: the flights' length is the spec's own duration key",
        ),
        ("settle: abc\nparameters: {flow: [true]}\n", "settle: expected a number"),
        # non-physical parameter values
        ("parameters: {antenna_square: [1e308]}\n", "antenna_square: must be in .0.01, 100. m"),
        ("parameters: {responder_baseline: [1e-9]}\n", "responder_baseline: must be in"),
        ("parameters: {target_speed: [1e9]}\n", "target_speed: must be in .0, 100. m/s"),
        ("duration: 8\nparameters: {uwb_rate: [1e7]}\n", "uwb_rate: must be in .0, 10000. Hz"),
        ("duration: 86400\nparameters: {uwb_rate: [9000]}\n", "uwb_rate: 9000 Hz over 86400 s"),
    ],
)
def test_bad_specs_name_the_key(tmp_path, text, needle):
    with pytest.raises(RelnavError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        _spec(tmp_path, text)


def test_cli_bad_spec_is_one_line_exit_2(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("parameters: {uwb_range: []}\n", encoding="utf-8")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("relnav: ") and err.count("\n") == 1


FAILING = """\
duration: 8
seeds: 1
parameters:
  uwb_rate: [0.01, 69]
"""
"""A spec whose first point cannot run (a range every 800 s: the estimator
never starts in 8 s), the second can."""


def test_failed_runs_are_recorded_and_summarized(tmp_path, client):
    spec = _spec(tmp_path, FAILING)
    frame = run_sweep(spec, tmp_path / "out", client=client, chunk=1, progress=False)
    assert list(frame["error"] != "") == [True, False]
    assert "never started" in frame["error"][0]
    summary = (tmp_path / "out" / "summary.csv").read_text()
    assert summary.splitlines()[1].startswith("uwb_rate,69,1,")
    assert (tmp_path / "out" / "figures" / "uwb_rate.png").stat().st_size > 0


def test_cli_sweep_of_runs_that_all_fail_is_one_line(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(FAILING.replace(", 69", ""), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-figures"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("relnav: "), lines
    assert "every run failed; run 0 (seed 1): nothing to score" in lines[0]
    # what ran is kept: the rows say why
    assert "never started" in (out / "results.csv").read_text()
    assert (out / "summary.csv").is_file()
