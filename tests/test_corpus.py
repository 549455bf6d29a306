"""The malformed-file corpus (tests/corpus/cases.yaml) through the command line.

Every reader a user reaches from the command line — the log format, the
log's rig.yaml, the ``--config`` override, estimate files for ``relnav
eval``, the icra2018 importer — gets each of its bad files as a user would
give it (``python -m relnav ...`` in a fresh interpreter). Each must end
with exit status 2 and exactly one stderr line ``relnav: FILE:LINE:
problem`` naming the file, the line and the expected problem; never a
traceback, never a Rust panic, and no output file left behind. The two
valid inputs the cases are made from (``base/``, ``estimate/good.csv``,
``icra2018/good.csv``) must go through, so that each case fails for its own defect.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import _run_relnav

CORPUS = Path(__file__).parent / "corpus"
CASES: list[dict[str, Any]] = yaml.safe_load((CORPUS / "cases.yaml").read_text(encoding="utf-8"))
READERS = ("log", "config", "estimate", "icra2018")
ENGINE_FACING = ("log", "config")  # inputs that reach the Rust engine when accepted
PANIC_SIGNS = ("panicked", "RUST_BACKTRACE", "PanicException")
CONTROL_FILES = {"estimate/good.csv", "icra2018/good.csv", "icra2018/MANIFEST.yaml"}


def _where(case: dict[str, Any]) -> str:
    if "where" in case:
        return case["where"]
    return f"log/{case['as']}" if case["reader"] == "log" else case["file"]


def _feed(case: dict[str, Any], work: Path) -> tuple[Any, Path]:
    """Run one case's command; returns (the completed process, the output it must not write)."""
    reader = case["reader"]
    if reader == "log":
        log = work / "log"
        shutil.copytree(CORPUS / "base", log)
        if case.get("remove"):
            (log / case["remove"]).unlink()
        else:
            shutil.copyfile(CORPUS / case["file"], log / case["as"])
        out = work / "est.csv"
        return _run_relnav("run", "log", "--out", out, cwd=work), out
    if reader == "config":
        out = work / "est.csv"
        return _run_relnav("run", "base", "--config", case["file"], "--out", out, cwd=CORPUS), out
    if reader == "estimate":
        out = work / "eval.json"
        return _run_relnav("eval", case["file"], "--truth", "base", "--json", out, cwd=CORPUS), out
    if reader == "icra2018":
        out = work / "imported"
        manifest = "icra2018/MANIFEST.yaml"
        return _run_relnav(
            "import", "icra2018", case["file"], "--out", out, "--manifest", manifest, cwd=CORPUS
        ), out
    raise AssertionError(f"case {case['name']}: unknown reader {reader!r}")


@pytest.fixture(scope="module")
def results() -> dict[str, tuple[Any, bool]]:
    """Every case run once, in parallel (each is a fresh interpreter)."""

    def one(case: dict[str, Any]) -> tuple[Any, bool]:
        with tempfile.TemporaryDirectory(prefix=f"corpus-{case['name']}-") as work:
            result, out = _feed(case, Path(work))
            return result, out.exists()

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        outcomes = pool.map(one, CASES)
        return {case["name"]: outcome for case, outcome in zip(CASES, outcomes)}


def test_the_cases_are_well_formed() -> None:
    names = [case["name"] for case in CASES]
    assert len(names) == len(set(names)), "case names repeat"
    for case in CASES:
        assert case["reader"] in READERS, case
        assert isinstance(case["error"], str) and case["error"], case
        assert case["line"] is None or isinstance(case["line"], int), case
        if case["reader"] == "log":
            assert case.get("remove") or case.get("as"), case
        if case["file"] is not None and case["name"] != "config-missing":
            assert (CORPUS / case["file"]).is_file(), f"{case['name']}: no {case['file']}"
    # every reader the issue names is covered
    assert {case["reader"] for case in CASES} == set(READERS)


def test_every_corpus_file_belongs_to_a_case() -> None:
    used = {case["file"] for case in CASES if case["file"]} | CONTROL_FILES
    files = {
        path.relative_to(CORPUS).as_posix()
        for path in CORPUS.rglob("*")
        if path.is_file() and path.parent != CORPUS and "base" not in path.parts
    }
    assert files - used == set(), "files in tests/corpus that no case uses"


@pytest.mark.parametrize("case", CASES, ids=[case["name"] for case in CASES])
def test_a_bad_file_gives_one_line_naming_file_line_and_problem(
    case: dict[str, Any], results: dict[str, tuple[Any, bool]]
) -> None:
    result, wrote_output = results[case["name"]]
    everything = result.stdout + result.stderr
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in everything, result.stderr
    if case["reader"] in ENGINE_FACING:
        assert not any(sign in everything for sign in PANIC_SIGNS), result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    where = _where(case) if case["line"] is None else f"{_where(case)}:{case['line']}"
    assert lines[0].startswith(f"relnav: {where}: "), (lines[0], where)
    assert case["error"] in lines[0], (lines[0], case["error"])
    assert not wrote_output, "an output was written for a bad input"


def test_the_valid_inputs_the_cases_are_made_from_go_through(tmp_path: Path) -> None:
    run = _run_relnav("run", CORPUS / "base", "--out", tmp_path / "est.csv")
    assert run.returncode == 0, run.stderr
    for estimate in (tmp_path / "est.csv", CORPUS / "estimate" / "good.csv"):
        evaluated = _run_relnav("eval", estimate, "--truth", CORPUS / "base")
        assert evaluated.returncode == 0, evaluated.stderr
    imported = _run_relnav(
        "import",
        "icra2018",
        CORPUS / "icra2018" / "good.csv",
        "--out",
        tmp_path / "imported",
        "--manifest",
        CORPUS / "icra2018" / "MANIFEST.yaml",
    )
    assert imported.returncode == 0, imported.stderr
    assert (tmp_path / "imported" / "uwb.csv").is_file()
