"""Nothing lost, nothing overwritten (issue 13): ``--out`` never replaces a user's files
silently, the refusal comes before the work, quick runs write to fresh folders, a training
directory is locked while a run writes it."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from deeppack import cli
from deeppack.fileio import check_out_dir, check_out_file, free_name, fresh_dir


def _refused(argv: list[str], capsys: pytest.CaptureFixture, match: str) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"deeppack {argv[0]}: error:") and "\n" not in err, err
    assert match in err, err


@pytest.fixture
def full_dir(tmp_path: Path) -> Path:
    d = tmp_path / "mine"
    d.mkdir()
    (d / "notes.txt").write_text("keep me")
    return d


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "mine.png"
    f.write_text("keep me")
    return f


EVAL = ["evaluate", "--policy", "first-fit", "--benchmark", "paper-unit-3x3", "--no-progress"]


@pytest.mark.parametrize(
    "argv",
    [
        EVAL,
        ["reproduce", "--episodes", "1", "--no-progress"],
        ["demo", "--policy", "first-fit", "--max-steps", "1"],
        ["train", "--preset", "strong", "--bin", "3x3", "--steps", "10"],
    ],
    ids=["evaluate", "reproduce", "demo", "train"],
)
def test_out__non_empty_folder_refused_before_any_work(argv, full_dir, capsys):
    if argv[0] == "train":
        pytest.importorskip("torch")
    _refused([*argv, "--out", str(full_dir)], capsys, "not empty; pass --force")
    assert sorted(p.name for p in full_dir.iterdir()) == ["notes.txt"]
    assert (full_dir / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("verb", ["evaluate", "reproduce", "demo"])
def test_out__existing_file_as_folder_refused(verb, a_file, capsys):
    _refused([verb, "--out", str(a_file)], capsys, "is a file, not a folder")
    assert a_file.read_text() == "keep me"


def test_pack__existing_out_file_refused_unless_force(a_file, capsys):
    argv = ["pack", "--example", "--policy", "max-contact", "--out", str(a_file)]
    _refused(argv, capsys, "already exists; pass --force")
    assert a_file.read_text() == "keep me"
    pytest.importorskip("PIL")
    assert cli.main([*argv, "--force"]) == 0
    assert a_file.read_bytes().startswith(b"\x89PNG")


def test_pack__default_picture_never_replaces_an_earlier_one(tmp_path, monkeypatch, capsys):
    pytest.importorskip("PIL")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "annotated.png").write_text("keep me")
    assert cli.main(["pack", "--example", "--policy", "max-contact"]) == 0
    assert "picture: annotated-2.png" in capsys.readouterr().out
    assert (tmp_path / "annotated.png").read_text() == "keep me"


def test_evaluate__force_writes_into_a_non_empty_folder(full_dir, capsys):
    assert cli.main([*EVAL, "--episodes", "2", "--out", str(full_dir), "--force"]) == 0
    assert (full_dir / "summary.json").is_file() and (full_dir / "notes.txt").is_file()


def test_reproduce__default_out_is_a_fresh_folder_never_docs_results(monkeypatch, tmp_path):
    import deeppack.reproduce as R

    seen = {}

    def fake(cfg):
        seen["out"] = cfg.out
        return R.Report("", {}, [])

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(R, "reproduce", fake)
    assert cli.main(["reproduce", "--episodes", "20", "--no-progress"]) == 0
    out = seen["out"]
    assert out.parent == Path("runs") and out.name.startswith("reproduce-") and not out.exists()
    assert R.ReproduceConfig().out is None


def test_noise_table__existing_out_refused_and_default_is_fresh(tmp_path, a_file):
    import subprocess
    import sys

    script = Path(__file__).parent.parent / "docs" / "vision" / "noise_table.py"
    env = {"PYTHONPATH": str(Path(__file__).parent.parent / "src"), "PATH": "/usr/bin:/bin"}
    res = subprocess.run(
        [sys.executable, str(script), "--scenes", "2", "--out", str(a_file)],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2 and "already exists; pass --force" in res.stderr
    assert a_file.read_text() == "keep me"
    src = script.read_text()
    assert 'fresh_dir("noise_table")' in src and 'with_name("noise_table.md")' not in src


def test_fileio__checks_and_fresh_names(tmp_path, full_dir, a_file):
    assert check_out_dir(tmp_path / "new") == tmp_path / "new"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert check_out_dir(empty) == empty
    assert check_out_dir(full_dir, force=True) == full_dir
    with pytest.raises(ValueError, match="not empty"):
        check_out_dir(full_dir)
    with pytest.raises(ValueError, match="already exists"):
        check_out_file(a_file)
    with pytest.raises(ValueError, match="is a folder"):
        check_out_file(full_dir, force=True)
    assert free_name(a_file) == a_file.with_name("mine-2.png")
    a, b = fresh_dir("x", tmp_path), fresh_dir("x", tmp_path)
    assert a == b and not a.exists() and a.parent == tmp_path
    a.mkdir()
    assert fresh_dir("x", tmp_path) != a


# ---------------------------------------------------------------------- training directories
@contextlib.contextmanager
def _held_by_another_process(run_dir: Path):
    """A child process holding ``run_dir``'s lock for the block."""
    code = (
        "import sys, time\n"
        "from deeppack.training.common import run_lock\n"
        "with run_lock(sys.argv[1]):\n"
        "    print('locked', flush=True)\n"
        "    time.sleep(60)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parent.parent / "src")}
    child = subprocess.Popen(
        [sys.executable, "-c", code, str(run_dir)], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        assert child.stdout.readline().strip() == "locked"
        yield child
    finally:
        child.kill()
        child.wait()


def test_run_lock__another_process_is_refused_at_once_and_released_on_exit(tmp_path):
    from deeppack.training.common import run_lock

    run = tmp_path / "run"
    with _held_by_another_process(run) as child:
        t0 = time.perf_counter()
        busy = pytest.raises(ValueError, match=f"in use by another run \\(pid {child.pid}\\)")
        with busy, run_lock(run):
            pass
        assert time.perf_counter() - t0 < 1
    with run_lock(run), run_lock(run):  # free once the child is gone; re-entrant in a process
        pass


def test_train__directory_in_use_by_another_run_refused_at_once(tmp_path, capsys):
    pytest.importorskip("torch")
    out = tmp_path / "run"
    with _held_by_another_process(out):
        argv = ["train", "--preset", "strong", "--bin", "3x3", "--steps", "10", "--out", str(out)]
        _refused([*argv, "--force", "--no-progress"], capsys, "in use by another run")
    assert sorted(p.name for p in out.iterdir()) == [".deeppack.lock"]


def test_run_log__takes_the_lock_for_library_callers_too(tmp_path):
    from deeppack.training.common import RunLog

    run = tmp_path / "run"
    with _held_by_another_process(run), pytest.raises(ValueError, match="in use by another"):
        RunLog(run, ["step"], ["step"], "t")
    log = RunLog(run, ["step"], ["step"], "t")
    log.close()


def test_write_csv__concurrent_writers_never_share_a_temp_file(tmp_path):
    from deeppack.training.common import write_csv

    path = tmp_path / "metrics.csv"
    errors: list[BaseException] = []

    def writer(k: int) -> None:
        try:
            for i in range(30):
                write_csv(path, [{"step": i, "who": k}], ["step", "who"])
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert path.read_text().startswith("step,who\n")
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.csv"]


def test_reproduce_json__ships_pat_as_named_benchmarks():
    from deeppack import benchmarks

    assert benchmarks.GROUPS["pat"] == ("pat-10x10", "pat-20x20", "pat-40x40")
    for name in benchmarks.GROUPS["pat"]:
        b = benchmarks.get(name)
        seqs = b.sequences(3)
        assert len(seqs) == 3 and b.episodes == 1000
        assert all(sum(w * h for w, h in s) == b.width * b.height for s in seqs)
    folder = benchmarks.PAT_DIR
    assert (folder / "LICENSE").read_text().startswith("MIT License")
    assert "JeepWay/PaT" in (folder / "SOURCE.md").read_text()
    assert json.loads((folder / "strip-10x10.jsonl").read_text().splitlines()[0])["bin"] == [10, 10]


# ---------------------------------------------------------------------- CLI text
@pytest.mark.parametrize(
    "verb,default",
    [
        ("reproduce", "runs/reproduce-YYYYmmdd-HHMMSS"),
        ("demo", "deeppack-demo"),
        ("pack", "annotated.png"),
        ("train", "runs/GENERATOR-WxH__PRESET__SEED__TIME"),
        ("evaluate", "default: none"),
    ],
)
def test_help__names_the_default_output(verb, default, capsys):
    with pytest.raises(SystemExit):
        cli.main([verb, "--help"])
    text = "".join(capsys.readouterr().out.split())  # argparse wraps lines, also at hyphens
    assert "".join(default.split()) in text and "--force" in text


def test_pack__fallback_note_is_whole(capsys, tmp_path, monkeypatch):
    import deeppack.agents as agents
    from deeppack.commands.pack import choose_policy

    monkeypatch.setattr(agents, "MODELS_DIR", tmp_path)  # no models at all: no generalist
    _, name, note = choose_policy(None, (7, 7))
    assert name == "max-contact"
    assert note == "agent:7x7 not available (no trained model for a 7 x 7 grid); using max-contact"
