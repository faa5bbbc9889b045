"""benchmarks/results.py: the README's figures table, each row with its machine, date, commit
and command, written between the marker lines and nowhere else."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "results.py"


@pytest.fixture(scope="module")
def results():
    if not SCRIPT.is_file():
        pytest.skip("needs the source checkout")
    spec = importlib.util.spec_from_file_location("cfmpc_results_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    yield mod
    del sys.modules[spec.name]


PROV = {"date": "2026-12-30T10:00:00+00:00", "machine": {"cpu": "Test CPU 9000", "nproc": 4},
        "commit": "abc1234", "command": "cfmpc walk --json docs/results/walk-5s.json"}

WALK = {"outcome": "completed", "mean_speed_mps": 0.2994, "velocity_rmse_mps": 0.0801,
        "height_rmse_m": 0.00137, "solve_ms": {"median": 2.359, "p95": 3.4, "max": 9.0},
        "realtime_factor": 3.28}

BENCH = {"machine": {"cpu": "Test CPU 9000", "logical_cpus": 4},
         "speedup_vs_wb_only": 1.4636, "speedup_vs_wb_only_same_T": 8.3858,
         "variants": {"cascade": {"median_ms": 2.338, "p99_ms": 4.3365}}}

README = """# title

Some text that must stay.
<!-- figures:begin -->
| stale | table |
| --- | --- |
<!-- figures:end -->

## After

More text | with a pipe.
"""


def _write(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def _row(table: str, label: str) -> list[str]:
    (line,) = [s for s in table.splitlines() if s.startswith(f"| {label}")]
    return [c.strip() for c in line.strip("|").split(" | ")]


def test_a_row_carries_machine_date_commit_and_command(results, tmp_path):
    _write(tmp_path / "walk-5s.json", {**WALK, "provenance": PROV})
    bench_prov = {**PROV, "command": "cfmpc bench --robot heron --json x.json"}
    _write(tmp_path / "bench-heron.json", {**BENCH, "provenance": bench_prov})
    table = results.render_table(tmp_path)
    label, result, machine, date, commit, command = _row(table, "default walk")
    assert "0.299 m/s" in result and "1.4 mm" in result and "2.36 ms" in result
    assert "realtime factor 3.28" in result
    assert machine == "Test CPU 9000, 4 CPUs"
    assert date == "2026-12-30" and commit == "abc1234"
    assert command == "`cfmpc walk --json docs/results/walk-5s.json`"
    assert results.LEGACY_MARK not in label
    row = _row(table, "control tick, heron")
    assert "median 2.34 ms" in row[1] and "p99 4.34 ms" in row[1]
    assert "1.46x (same N)" in row[1] and "8.39x" in row[1]
    assert row[2:] == ["Test CPU 9000, 4 CPUs", "2026-12-30", "abc1234",
                       "`cfmpc bench --robot heron --json x.json`"]
    # figures without a file say so instead of showing a number
    assert "not measured yet" in _row(table, "control tick, g1")[1]
    assert results.LEGACY_MARK not in table


def test_a_file_without_provenance_is_marked_and_shows_only_what_it_proves(results, tmp_path):
    # not a git checkout: no commit can be proven; the command comes from the folder's README
    (tmp_path / "README.md").write_text(
        "| file | command |\n| --- | --- |\n"
        "| `bench-NAME.json` (NAME = heron, g1) | "
        "`cfmpc bench --robot NAME --record-duration 3 --json bench-NAME.json` |\n")
    _write(tmp_path / "bench-g1.json", BENCH)
    table = results.render_table(tmp_path)
    label, _, machine, date, commit, command = _row(table, "control tick, g1")
    assert label.endswith(results.LEGACY_MARK)
    assert machine == "Test CPU 9000, 4 CPUs"  # the bench file names its machine
    assert date == "not recorded" and commit == "not recorded"
    assert command == "`cfmpc bench --robot g1 --record-duration 3 --json bench-g1.json`"
    assert table.rstrip().splitlines()[-1].startswith(results.LEGACY_MARK)


def test_the_markers_content_is_replaced_and_the_rest_untouched(results, tmp_path):
    out = results.replace_between_markers(README, "| new |\n")
    before, after = README.split("<!-- figures:begin -->\n")[0], README.split(
        "<!-- figures:end -->")[1]
    assert out == before + "<!-- figures:begin -->\n| new |\n<!-- figures:end -->" + after
    assert "stale" not in out
    # idempotent: rendering again gives the same file
    assert results.replace_between_markers(out, "| new |\n") == out


@pytest.mark.parametrize("text", [
    "no markers\n",
    "<!-- figures:end -->\nx\n<!-- figures:begin -->\n",
    "<!-- figures:begin -->\n<!-- figures:begin -->\n<!-- figures:end -->\n",
])
def test_missing_or_misordered_markers_are_one_error(results, text):
    with pytest.raises(results.ResultsError, match="figures:begin"):
        results.replace_between_markers(text, "| t |\n")


def test_table_only_rewrites_the_readme_between_the_markers(results, tmp_path, capsys):
    res = tmp_path / "res"
    _write(res / "walk-20s.json", {**WALK, "provenance": PROV})
    readme = tmp_path / "README.md"
    readme.write_text(README)
    assert results.main(["--table-only", "--out", str(res), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# title\n\nSome text that must stay.\n<!-- figures:begin -->\n")
    assert text.endswith("<!-- figures:end -->\n\n## After\n\nMore text | with a pipe.\n")
    assert "| walk, 20 s | completed" in text and "stale" not in text
    readme.write_text("no markers\n")
    assert results.main(["--table-only", "--out", str(res), "--readme", str(readme)]) == 2
    assert "figures:begin" in capsys.readouterr().err
    assert results.main(["--only", "nonsense", "--readme", str(readme)]) == 2


def test_a_run_records_its_provenance_in_the_json(results, tmp_path):
    fig = next(f for f in results.FIGURES if f.key == "walk-20s")
    seen = []

    def fake_cfmpc(args):  # stands in for the cfmpc command: writes what walk writes
        seen.append(args)
        _write(Path(args[args.index("--json") + 1]), WALK)
        return 0

    path = results.run_figure(fig, tmp_path, tmp_path / "logs", ["--duration", "0.5"],
                              "abc1234+dirty", runner=fake_cfmpc)
    (args,) = seen
    assert args[:3] == ["walk", "--duration", "20"] and args[-2:] == ["--duration", "0.5"]
    prov = json.loads(path.read_text())["provenance"]
    assert prov["commit"] == "abc1234+dirty"
    assert prov["command"] == "cfmpc " + " ".join(args)
    assert prov["machine"]["cpu"] and prov["machine"]["nproc"] >= 1
    assert prov["date"][:4].isdigit() and "T" in prov["date"]
    assert json.loads(path.read_text())["mean_speed_mps"] == WALK["mean_speed_mps"]

    def failing(args):
        return 2

    with pytest.raises(results.ResultsError, match="exit 2"):
        results.run_figure(fig, tmp_path / "none", tmp_path / "logs", [], "x", runner=failing)


def test_commit_id_names_the_checkout(results):
    cid = results.commit_id()
    assert cid.startswith("unknown") or len(cid.split("+")[0]) >= 7


@pytest.mark.slow
def test_a_tiny_real_run_writes_its_json_and_row(results, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(README)
    rc = results.main(["--only", "walk-5s", "--out", str(tmp_path / "res"), "--logs",
                       str(tmp_path / "logs"), "--extra-args", "--duration 0.3",
                       "--readme", str(readme)])
    assert rc == 0
    data = json.loads((tmp_path / "res" / "walk-5s.json").read_text())
    assert data["duration_s"] == pytest.approx(0.3)
    assert data["provenance"]["command"].startswith("cfmpc walk --out ")
    assert data["provenance"]["command"].endswith("--duration 0.3")
    label, result, machine, date, commit, command = _row(readme.read_text(), "default walk")
    assert result.startswith(data["outcome"]) and machine != "not recorded"
    assert date == data["provenance"]["date"][:10] and commit == data["provenance"]["commit"]
