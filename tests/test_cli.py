"""The ``teleop-asp`` console script: ``run`` writes what it says; every error is one line
on stderr and exit status 2; every option's help shows its default; progress in a log is
whole lines."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

import teleop_asp as ta
from teleop_asp import ConfigError, load, scenarios
from teleop_asp._progress import Progress
from teleop_asp.cli import main
from teleop_asp.experiment import load_scenario


def test_run_writes_metrics_scenario_and_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    toml = tmp_path / "short.toml"
    scenarios.paper_tuned(4).replace(name="short", duration=2.0).save(toml)
    assert main(["run", str(toml), "--out", str(tmp_path / "out"), "--no-plots"]) == 0
    d = tmp_path / "out" / "short"
    m = json.loads((d / "metrics.json").read_text())
    run = load(d / "run.npz")
    assert len(run) == 2000
    assert run.scenario.seed == 4
    assert m["pos_rmse"] == pytest.approx(run.metrics()["pos_rmse"])
    table = (tmp_path / "out" / "metrics.md").read_text()
    assert "| stable | yes |" in table
    assert "short (seed 4)" in capsys.readouterr().out


def test_run_seed_override_and_builtin_names(tmp_path: Path) -> None:
    assert main(["run", "paper_tuned", "--seed", "3", "--out", str(tmp_path), "--no-plots"]) == 0
    assert load(tmp_path / "paper_tuned" / "run.npz").scenario.seed == 3


def test_unknown_scenario_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as e:
        load_scenario("papr")
    assert e.value.field == "scenario"


def test_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "run" in out and "demo" in out


# --- errors: one line on stderr, exit status 2 ------------------------------------------


def _short_toml(tmp_path: Path) -> Path:
    toml = tmp_path / "short.toml"
    scenarios.paper_tuned().replace(name="short", duration=1.0).save(toml)
    return toml


def _one_error_line(capsys: pytest.CaptureFixture[str], *words: str) -> str:
    err = capsys.readouterr().err
    assert err.startswith("teleop-asp") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, err
    return err


def test_unknown_scenario_suggests_the_close_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "paper_tunned", "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "did you mean 'paper_tuned'")


def test_console_script_exits_2_without_a_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "teleop_asp.cli", "run", "paper_tunned", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["run", "paper_tuned", "--seed", "-1"], ["seed"]),
        (["run", "paper_tuned", "--seed", str(2**63)], ["seed"]),
        (["run", "missing.toml"], ["missing.toml", "No such file"]),
        (["compare", "papr", "--seeds", "1"], ["unknown scenario"]),
        (["sweep", "--delays", "0.2:0.1", "--seeds", "1"], ["LOW <= HIGH"]),
        (["compare", "--controllers", "zz", "--seeds", "1"], ["zz"]),
    ],
)
def test_errors_of_the_commands_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: list[str]
) -> None:
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    _one_error_line(capsys, *words)


def test_bad_toml_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[wall\nk_e = 1\n")
    assert main(["run", str(bad), "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "TOML")
    bad.write_text("[wall]\nk_e = -1.0\n")
    assert main(["run", str(bad), "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "wall.k_e")


@pytest.mark.parametrize("command", ["run", "compare", "sweep", "reproduce"])
def test_an_unwritable_out_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    toml = _short_toml(tmp_path)
    a_file = tmp_path / "file"
    a_file.write_text("")
    for out in ("/dev/null/x", str(a_file), str(a_file / "sub")):
        assert main([command, str(toml), "--out", out]) == 2
        _one_error_line(capsys, out.split("/")[-1])


def test_a_bug_keeps_its_traceback(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Not a TeleopError nor an OSError: a bug, which is not hidden."""
    from teleop_asp import experiment

    def boom(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(experiment, "load_scenario", boom)
    with pytest.raises(ZeroDivisionError):
        main(["run", "paper", "--out", str(tmp_path)])


# --- --seeds ----------------------------------------------------------------------------


@pytest.mark.parametrize("seeds", ["0", "-1", "5:5", "7:3", "-2:3", "a", "1:2:3", "", "2.5"])
@pytest.mark.parametrize("command", ["compare", "sweep", "reproduce"])
def test_bad_seeds_are_an_error(
    capsys: pytest.CaptureFixture[str], command: str, seeds: str
) -> None:
    with pytest.raises(SystemExit) as e:
        main([command, "--seeds", seeds])
    assert e.value.code == 2
    _one_error_line(capsys, "--seeds")


def test_bad_sweep_seeds_are_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "--sweep-seeds", "0"])
    assert e.value.code == 2
    _one_error_line(capsys, "--sweep-seeds")


def test_seeds_take_a_count_or_a_range(tmp_path: Path) -> None:
    toml, out = _short_toml(tmp_path), tmp_path / "out"
    assert main(["compare", str(toml), "--controllers", "direct", "--seeds", "100:102",
                 "--out", str(out)]) == 0  # fmt: skip
    rows = (out / "compare.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1] for r in rows] == ["100", "101"]
    assert main(["compare", str(toml), "--controllers", "direct", "--seeds", "3",
                 "--out", str(out)]) == 0  # fmt: skip
    rows = (out / "compare.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1] for r in rows] == ["0", "1", "2"]


# --- help -------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [[], ["run"], ["compare"], ["sweep"], ["reproduce"], ["demo"]])
def test_help_of_every_command(capsys: pytest.CaptureFixture[str], command: list[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main([*command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "%%" not in out and "%(" not in out
    options = [line for line in out.splitlines() if line.strip().startswith("--")]
    if command and command != ["demo"]:
        text = out[out.index("options:") :]
        # every option but --help shows its default
        for opt in ("--out", "--seeds", "--seed", "--controllers", "--stiffness", "--delays"):
            if f"  {opt} " in text:
                block = text[text.index(f"  {opt} ") :].split("\n  -")[0]
                assert "(default:" in " ".join(block.split()), (opt, block)
        assert options


def test_compare_help_shows_the_percent_sign(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "95 % interval" in out and "(default: 20)" in out
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "95 % intervals" in " ".join(capsys.readouterr().out.split())


# --- progress ---------------------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_in_a_log_is_whole_lines() -> None:
    log = io.StringIO()
    with Progress(5, "runs", stream=log, interval=0.0) as bar:
        for _ in range(5):
            bar.update()
    text = log.getvalue()
    assert "\r" not in text and text.endswith("\n")
    assert text.splitlines() == [f"runs: {k}/5" for k in range(1, 6)]


def test_progress_in_a_log_is_rate_limited_but_ends() -> None:
    log = io.StringIO()
    with Progress(1000, "runs", stream=log) as bar:  # the default: a line every 10 s
        for _ in range(1000):
            bar.update()
    assert log.getvalue().splitlines() == ["runs: 1/1000", "runs: 1000/1000"]


def test_progress_on_a_terminal_redraws_one_line() -> None:
    tty = _Terminal()
    with Progress(3, "runs", stream=tty) as bar:
        for _ in range(3):
            bar.update()
    assert "\r" in tty.getvalue() and "3/3" in tty.getvalue()


def test_progress_disabled_writes_nothing() -> None:
    for stream in (io.StringIO(), _Terminal()):
        with Progress(3, "runs", stream=stream, enabled=False) as bar:
            bar.update(3)
        assert stream.getvalue() == ""


def test_monte_carlo_progress_in_a_log(monkeypatch: pytest.MonkeyPatch) -> None:
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    s = scenarios.paper_tuned().replace(duration=0.2)
    ta.monte_carlo(s, range(3), threads=1, chunk=1, progress=True)
    ta.compare(s, ["direct"], range(2), threads=1, progress=True)
    ta.stiffness_sweep(s, [1.0], ["direct"], [0], threads=1, progress=True)
    text = log.getvalue()
    assert "\r" not in text
    assert text.splitlines() == ["runs: 1/3", "runs: 3/3", "runs: 2/2", "sweep points: 1/1"]
