"""Output files and folders (beamcart.fileio): never lose a user's data (issue #10, items 1, 2, 18).

The process tests run the real command line (``python -m beamcart``) in temporary folders.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from beamcart.apps.cli import main
from beamcart.core.fileio import (
    BUILDING_MARKER,
    OutputDir,
    OutputError,
    atomic_write,
    check_output_path,
    digest,
)

CFG = """
[system]
m = 1.0
[motion]
kind = "trapezoid"
t1 = 2.0
t2 = 4.0
t3 = 6.0
[solver]
sample_dt = 0.05
"""


def _cli(args, cwd, **kw):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "beamcart", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        **kw,
    )


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_canonical_digest_ignores_key_order_and_numpy_types():
    import numpy as np

    assert digest({"a": 1.0, "b": [1, 2]}) == digest({"b": [np.int64(1), 2], "a": np.float64(1)})
    assert digest({"a": 1.0}) != digest({"a": 1.0000001})


@pytest.mark.system
def test_force_never_deletes_the_current_directory(tmp_path):
    (tmp_path / "c.toml").write_text(CFG)
    (tmp_path / "notes.txt").write_text("my notes")
    before = _tree(tmp_path)
    for cmd in (["run", "c.toml", "--out", ".", "--force"], ["run", "c.toml", "--out", ".."]):
        p = _cli(cmd, cwd=tmp_path)
        assert p.returncode == 2, p.stderr
        assert p.stderr.count("\n") == 1 and "current directory or one of its parents" in p.stderr
    assert _tree(tmp_path) == before


@pytest.mark.system
def test_sweep_usage_error_with_force_deletes_nothing(tmp_path):
    (tmp_path / "c.toml").write_text(CFG)
    (tmp_path / "s.toml").write_text('base = "c.toml"\n[grid]\n"controller.kdq" = [0.0, 0.2]\n')
    res = tmp_path / "results"
    p = _cli(["sweep", "s.toml", "--out", "results", "--executor", "serial"], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    (res / "notes.txt").write_text("do not lose me")
    before = _tree(tmp_path)
    bad = [
        [
            "sweep",
            "s.toml",
            "--out",
            "results",
            "--force",
            "--executor",
            "process",
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
        ["sweep", "s.toml", "--out", ".", "--force", "--executor", "serial"],
        ["sweep", "missing.toml", "--out", "results", "--force"],
    ]
    for cmd in bad:
        p = _cli(cmd, cwd=tmp_path)
        assert p.returncode == 2, (cmd, p.stderr)
        assert p.stderr.startswith("beamcart: error:") and p.stderr.count("\n") == 1
        assert _tree(tmp_path) == before, cmd


def test_force_replaces_only_beamcart_folders(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    assert main(["run", str(cfg), "--out", str(mine), "--force", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "was not written by beamcart" in err and (mine / "thesis.tex").exists()
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "-q"]) == 0  # with its figure
    assert main(["run", str(cfg), "--out", str(out), "--force", "--no-plot", "-q"]) == 0
    assert not (out / "response.png").exists() and (out / "summary.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "mine", "out"]


@pytest.mark.system
def test_concurrent_runs_never_replace_each_other_silently(tmp_path):
    """Three runs race for one folder: one wins, each loser is refused and loses nothing.

    A loser is refused in one of two ways, depending on when it checked the destination: up
    front (the winner had committed already: nothing of the loser's is written), or at commit
    (it checked before the winner committed: its result is kept under the name it printed).
    Which one happens depends on the scheduler (CI saw both), so both are accepted here; the
    test below forces the second one.
    """
    (tmp_path / "c.toml").write_text(CFG)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "beamcart", "run", "c.toml", "--out", "out", "--no-plot"]
    procs = [
        subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2, 2], results
    printed = []
    for rc, err in results:
        if rc != 2:
            continue
        if "written by another process meanwhile" in err:
            assert "this result is in" in err, err
            printed.append(err.rsplit("this result is in ", 1)[1].strip())
        else:
            assert "--out out already exists and is not empty" in err, err
    # the winner's result is complete; each late loser's is kept under the name it printed
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["complete"] is True
    kept = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("out."))
    assert kept == sorted(Path(k).name for k in printed)
    for k in kept:
        assert json.loads((tmp_path / k / "summary.json").read_text())["complete"] is True
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.system
def test_a_run_keeps_its_result_when_its_folder_is_filled_meanwhile(tmp_path):
    """Deterministic race with a real process: the destination fills while the run computes."""
    (tmp_path / "c.toml").write_text(CFG + "t_end = 400.0\n")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "beamcart", "run", "c.toml", "--out", "out", "--no-plot"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    # the run has checked its destination once its building folder exists
    while not list(tmp_path.glob(".out.tmp-*")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.005)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("a user's notes")
    rc, err = proc.wait(timeout=120), proc.stderr.read()
    assert rc == 2 and "written by another process meanwhile" in err, err
    assert (tmp_path / "out" / "notes.txt").read_text() == "a user's notes"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["notes.txt"]
    assert err.rstrip().endswith("this result is in out.1"), err
    assert json.loads((tmp_path / "out.1" / "summary.json").read_text())["complete"] is True
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_commit_refuses_a_destination_filled_meanwhile(tmp_path):
    dest = tmp_path / "d"
    a = OutputDir(dest, force=False)
    (a.path("summary.json")).write_text('{"beamcart_version": "x"}')
    dest.mkdir()
    (dest / "user.txt").write_text("someone else's")
    with pytest.raises(OutputError, match=r"nothing was replaced, this result is in .*d\.1"):
        a.commit()
    assert (dest / "user.txt").read_text() == "someone else's"
    assert (tmp_path / "d.1" / "summary.json").exists()


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_files_and_folders_respect_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        f = atomic_write(tmp_path / "f.json", lambda p: p.write_text("{}"))
        d = OutputDir(tmp_path / "dir", force=False)
        (d.path("x.txt")).write_text("x")
        dest = d.commit()
    finally:
        os.umask(old)
    assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask
    assert stat.S_IMODE(dest.stat().st_mode) == 0o777 & ~mask


@pytest.mark.parametrize(
    ("target", "match"),
    [
        ("file/sub", "lies under"),
        ("file", "exists and is not a directory"),
        ("/proc/beamcart-test", "not a place for output"),
        ("/sys/beamcart-test", "not a place for output"),
        ("", "must not be empty"),
    ],
)
def test_bad_output_paths_are_refused_before_anything_is_written(tmp_path, target, match):
    (tmp_path / "file").write_text("x")
    path = target if target.startswith("/") or not target else str(tmp_path / target)
    with pytest.raises(OutputError, match=match):
        check_output_path(path, force=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_parent_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    with pytest.raises(OutputError, match="not writable"):
        check_output_path(ro / "out", force=False)


def test_stale_cleanup_removes_only_beamcart_temp_folders_of_dead_processes(tmp_path):
    from beamcart.core.fileio import clean_stale

    dead = 2**22 + 12345  # above the default pid_max: no such process
    ours = tmp_path / f".out.tmp-{dead}-abcd1234"
    old = tmp_path / f".other.tmp-{dead}-old"  # its destination 'other' is missing: keep it
    user = tmp_path / f".mine.tmp-{dead}-notes"  # not a name beamcart gives
    live = tmp_path / f".out.tmp-{os.getpid()}-zzzz9999"
    mine = tmp_path / f".notes.tmp-{dead}-zyxw9876"  # beamcart's name, but not beamcart's
    for d in (ours, old, user, live, mine):
        d.mkdir()
    (ours / BUILDING_MARKER).touch()  # what a killed OutputDir leaves
    (ours / "response.nc").write_text("partial")
    (mine / "thesis.tex").write_text("years of work")
    assert clean_stale(tmp_path) == [ours]
    assert old.exists() and user.exists() and live.exists() and mine.exists()


def test_force_refuses_to_delete_the_users_files_inside_a_beamcart_folder(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG)
    out = tmp_path / "res"
    assert main(["run", str(cfg), "--out", str(out), "--no-plot", "-q"]) == 0
    (out / "notes.md").write_text("precious")
    (out / "analysis").mkdir()
    before = _tree(out)
    assert main(["run", str(cfg), "--out", str(out), "--force", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "holds files beamcart did not write (analysis, notes.md)" in err
    assert _tree(out) == before
    (out / "notes.md").unlink()
    (out / "analysis").rmdir()
    inside = out / "my.toml"  # the config itself inside the output folder
    inside.write_text(CFG)
    assert main(["run", str(inside), "--out", str(out), "--force", "--no-plot"]) == 2
    assert inside.exists()


def test_symlink_and_live_temp_folders_are_left_alone(tmp_path):
    from beamcart.core.fileio import clean_stale

    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(OutputError, match="symbolic link"):
        check_output_path(link, force=True)
    # a folder being built by a live OutputDir is locked: even a 'dead' pid in its name (another
    # pid namespace) does not make it stale
    d = OutputDir(tmp_path / "x", force=False)
    fake = d.tmp.with_name(f".x.tmp-{2**22 + 7}-abcdefgh")
    d.tmp.rename(fake)
    d.tmp = fake
    assert clean_stale(tmp_path) == [] and fake.exists()
    d.discard()


def test_files_named_like_beamcart_outputs_are_still_the_users(tmp_path, capsys):
    """Ownership is by exact name per command, not by pattern (a re-test found fig_mine.png)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG)
    out = tmp_path / "res"
    assert main(["run", str(cfg), "--out", str(out), "--no-plot", "-q"]) == 0
    (out / "fig_mine.png").write_text("mine")
    (out / "extra_notes.png").write_text("mine")
    (out / ".mydata.20240101.tmp").write_text("mine")
    (out / "table.csv").write_text("mine")  # a sweep's name, but this is a run folder
    (out / "runs").mkdir()
    (out / "runs" / "run_my_notes.json").write_text("{}")
    before = _tree(out)
    assert main(["run", str(cfg), "--out", str(out), "--force", "--no-plot"]) == 2
    err = capsys.readouterr().err
    for name in ("fig_mine.png", "extra_notes.png", ".mydata.20240101.tmp", "table.csv", "runs"):
        assert name in err
    assert _tree(out) == before


def test_a_sweep_resumes_beside_the_users_notes(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(CFG)
    spec = tmp_path / "s.toml"
    spec.write_text('base = "c.toml"\n[grid]\n"controller.kdq" = [0.0, 0.2]\n')
    out = tmp_path / "sw"
    args = ["sweep", str(spec), "--out", str(out), "--executor", "serial"]
    assert main(args) == 0
    (out / "notes.md").write_text("my notes")
    assert main(args) == 0  # resumed in place: nothing deleted
    assert (out / "notes.md").read_text() == "my notes"
    assert main([*args, "--force"]) == 2  # --force would delete the notes: refused
    assert "notes.md" in capsys.readouterr().err and (out / "notes.md").exists()


def test_stale_cleanup_keeps_a_users_old_named_folder(tmp_path):
    from beamcart.core.fileio import clean_stale

    (tmp_path / "thesis").mkdir()
    old = tmp_path / f".thesis.tmp-{2**22 + 9}-old"  # named like a moved-aside result
    old.mkdir()
    (old / "thesis.tex").write_text("years of work")
    assert clean_stale(tmp_path) == [] and (old / "thesis.tex").exists()


def test_force_replaces_only_the_folder_it_saw(tmp_path):
    """Two --force runs racing: the later commit keeps its result aside, nothing is lost."""
    dest = tmp_path / "d"
    first = OutputDir(dest, force=False)
    first.path("summary.json").write_text('{"beamcart_version": "first"}')
    first.commit()
    a = OutputDir(dest, force=True)  # both agree to replace "first"
    b = OutputDir(dest, force=True)
    a.path("summary.json").write_text('{"beamcart_version": "a"}')
    b.path("summary.json").write_text('{"beamcart_version": "b"}')
    b.commit()  # replaces "first", as asked
    with pytest.raises(OutputError, match=r"written by another process meanwhile.*d\.1"):
        a.commit()  # would replace b's result, which a never saw
    assert json.loads((dest / "summary.json").read_text())["beamcart_version"] == "b"
    assert json.loads((tmp_path / "d.1" / "summary.json").read_text())["beamcart_version"] == "a"
    # and a destination that appears meanwhile is not replaced either
    c = OutputDir(tmp_path / "e", force=True)
    c.path("summary.json").write_text('{"beamcart_version": "c"}')
    other = OutputDir(tmp_path / "e", force=False)
    other.path("summary.json").write_text('{"beamcart_version": "other"}')
    other.commit()
    with pytest.raises(OutputError, match="meanwhile"):
        c.commit()
    assert json.loads((tmp_path / "e.1" / "summary.json").read_text())["beamcart_version"] == "c"


@pytest.mark.system
def test_two_forced_runs_racing_for_one_folder_keep_both_results(tmp_path):
    """Real processes: a --force run is frozen (SIGSTOP) while it computes, a short --force run
    commits meanwhile, then the first one goes on (SIGCONT) and must not replace it."""
    (tmp_path / "long.toml").write_text(CFG + "t_end = 400.0\n")
    (tmp_path / "short.toml").write_text(CFG)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    base = [sys.executable, "-m", "beamcart", "run"]
    assert _cli(["run", "short.toml", "--out", "out", "--no-plot"], cwd=tmp_path).returncode == 0
    cmd = [*base, "long.toml", "--out", "out", "--no-plot", "--force"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".out.tmp-*")):  # it has seen "out" and started computing
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.002)
    proc.send_signal(signal.SIGSTOP)
    try:
        assert proc.poll() is None, "the long run ended before it could be frozen"
        short = _cli(["run", "short.toml", "--out", "out", "--no-plot", "--force"], cwd=tmp_path)
        assert short.returncode == 0, short.stderr
    finally:
        proc.send_signal(signal.SIGCONT)
    rc, err = proc.wait(timeout=300), proc.stderr.read()
    assert rc == 2 and "written by another process meanwhile" in err, err
    assert err.rstrip().endswith("this result is in out.1"), err
    t_final = {
        k: json.loads((tmp_path / k / "summary.json").read_text())["t_final"]
        for k in ("out", "out.1")
    }
    assert t_final == {"out": pytest.approx(6.0), "out.1": pytest.approx(400.0)}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
