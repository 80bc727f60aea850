"""A full disk (issue #23, item 1): one line, exit 1, no temporary left, earlier output intact.

Two kinds of test:

* in this process, without root: every writer's file write raises an injected
  ``OSError(ENOSPC)`` (and the up-front free-space check sees a nearly full disk);
* as root, on a real small tmpfs mounted by the test (``system``: real processes): ``run`` as the
  issue reported it (set 2 onto 300 kB), and ``run``, ``design``, ``slowflow``, ``sweep`` and
  ``animate`` with ``--force`` onto an earlier result of theirs on a disk filled up to a few
  kilobytes, so the replacement fails: the earlier files keep their SHA-256.
"""

from __future__ import annotations

import errno
import hashlib
import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from beamcart.apps.cli import main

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

SWEEP = """
base = "c.toml"
[grid]
"controller.kdp" = [0.0, 0.3]
"""

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: the one line the user sees
LINE = re.compile(
    r"beamcart: error: (no space left on device|disk quota exceeded) writing (?P<path>\S+?)"
    r"(: (?P<needed>\d+) bytes needed(, (?P<free>\d+) free)?)?"
)
NOISE = ("Traceback", "Exception ignored", "Segmentation fault", "Error writing", "HDF5")


def _one_line(err: str) -> re.Match[str]:
    for word in NOISE:
        assert word not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    m = LINE.fullmatch(lines[0])
    assert m is not None, lines[0]
    assert ".tmp" not in m["path"], lines[0]  # the user's path, not a hidden temporary
    return m


def _tree(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` (a file: itself)."""
    files = [folder] if folder.is_file() else sorted(p for p in folder.rglob("*") if p.is_file())
    return {str(p.relative_to(folder.parent)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in files}  # fmt: skip


def _job(cmd: str, work: Path, out: Path) -> list[str]:
    """The command line of ``cmd`` writing ``out`` (inputs in ``work``), quiet."""
    if cmd == "run":
        return ["-q", "run", str(work / "c.toml"), "--out", str(out)]
    if cmd == "design":
        return ["-q", "design", str(work / "c.toml"), "--bounds", "kdp=0:3", "--grid", "3",
                "--local", "none", "--executor", "serial", "--out", str(out)]  # fmt: skip
    if cmd == "slowflow":
        return ["-q", "slowflow", str(EXAMPLES / "set1.toml"), "--no-full", "--out", str(out)]
    if cmd == "sweep":
        return ["-q", "sweep", str(work / "s.toml"), "--executor", "serial", "--out", str(out)]
    if cmd == "tune":
        return ["-q", "tune", "--m", "1", "--profile", "trapezoid", "--dt", "20", "--out", str(out)]
    if cmd in ("animate", "plot"):
        extra = ["--frames", "30"] if cmd == "animate" else []
        return ["-q", cmd, str(work / "r" / "response.nc"), *extra, "--out", str(out)]
    raise AssertionError(cmd)


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Inputs: a short run config, a 2-run sweep over it, and a saved run of it (``r``)."""
    w = tmp_path_factory.mktemp("fulldisk")
    (w / "c.toml").write_text(CFG)
    (w / "s.toml").write_text(SWEEP)
    assert main(["-q", "run", str(w / "c.toml"), "--out", str(w / "r"), "--no-plot"]) == 0
    return w


# ------------------------------------------------------------------ injected, in this process
def _enospc() -> OSError:
    return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _inject(monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    """Make every write of a file whose name contains ``name`` fail with ENOSPC.

    The writers beamcart's files go through (whichever the code uses): pathlib's writes,
    xarray's NetCDF writer, matplotlib's savefig, Pillow's save, NumPy's savetxt.
    """
    import matplotlib.figure
    import numpy as np
    import PIL.Image
    import xarray as xr

    def hit(target: Any) -> bool:
        return isinstance(target, str | os.PathLike) and name in Path(target).name

    def wrap(owner: Any, attr: str, pos: int) -> None:
        real = getattr(owner, attr)

        def fake(*args: Any, **kwargs: Any) -> Any:
            target = args[pos] if len(args) > pos else next(iter(kwargs.values()), None)
            if hit(target):
                raise _enospc()
            return real(*args, **kwargs)

        monkeypatch.setattr(owner, attr, fake)

    wrap(Path, "write_text", 0)
    wrap(Path, "write_bytes", 0)
    wrap(xr.Dataset, "to_netcdf", 1)
    wrap(matplotlib.figure.Figure, "savefig", 1)
    wrap(PIL.Image.Image, "save", 1)
    wrap(np, "savetxt", 0)


INJECTED = [
    ("run", "response.nc"),
    ("run", "summary.json"),
    ("run", "response.png"),
    ("design", "landscape.nc"),
    ("slowflow", "slowflow.nc"),
    ("sweep", "run_00001"),
    ("sweep", "table.csv"),
    ("tune", "tuning.csv"),
    ("animate", ".gif"),
    ("plot", ".png"),
]


@pytest.mark.parametrize(("cmd", "name"), INJECTED, ids=[f"{c}-{n}" for c, n in INJECTED])
def test_injected_enospc_gives_one_line_and_keeps_the_earlier_output(
    cmd: str, name: str, work: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    out = tmp_path / {"animate": "m.gif", "plot": "p.png"}.get(cmd, "out")
    assert main(_job(cmd, work, out)) == 0  # the earlier result
    before = _tree(out)
    capsys.readouterr()
    _inject(monkeypatch, name)
    assert main([*_job(cmd, work, out), "--force"]) == 1
    m = _one_line(capsys.readouterr().err)
    assert m["path"].startswith(str(out))
    if cmd != "sweep" or name == "table.csv":  # a sweep's run records are its own files
        assert name in m["path"]
    assert _tree(out) == before  # untouched
    assert sorted(os.listdir(tmp_path)) == [out.name]  # no temporary left beside it


def test_a_fresh_sweep_stopped_by_a_full_disk_keeps_its_records_and_resumes(
    work: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    out = tmp_path / "sw"
    with monkeypatch.context() as mp:
        _inject(mp, "run_00001")
        assert main(_job("sweep", work, out)) == 1
    _one_line(capsys.readouterr().err)
    # in place (a sweep resumes where it stopped): the finished record, no temporary
    records = sorted(os.listdir(out / "runs"))
    assert len(records) == 1 and records[0].startswith("run_00000_")
    assert not list(out.rglob(".*"))
    assert main(_job("sweep", work, out)) == 0  # once there is room: resumed
    assert len(list((out / "runs").iterdir())) == 2


def test_mp4_of_an_ffmpeg_that_ran_out_of_space_is_not_committed(
    work: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    """imageio-ffmpeg does not check ffmpeg's exit status: a movie cut short was kept, exit 0."""
    import imageio_ffmpeg

    fake = tmp_path / "ffmpeg"
    fake.write_text(
        "#!/bin/sh\ncat > /dev/null\n"
        "echo '[out#0/mp4 @ 0x1] Error writing trailer: No space left on device' >&2\n"
        'for a; do last="$a"; done; printf x > "$last"; exit 1\n'
    )
    fake.chmod(0o755)
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: str(fake))
    out = tmp_path / "m.mp4"
    assert main(_job("animate", work, out)) == 1
    m = _one_line(capsys.readouterr().err)
    assert m["path"] == str(out)
    assert sorted(os.listdir(tmp_path)) == ["ffmpeg"]


def test_free_space_is_checked_before_writing(
    work: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    from beamcart.core import fileio

    monkeypatch.setattr(fileio, "free_bytes", lambda path: 50_000)
    out = tmp_path / "out"
    assert main(_job("run", work, out)) == 1
    m = _one_line(capsys.readouterr().err)
    assert m["path"] == str(out / "response.nc")
    assert int(m["needed"]) > 50_000 and int(m["free"]) == 50_000
    assert os.listdir(tmp_path) == []
    # a disk with less than any output folder takes is refused before the computation
    monkeypatch.setattr(fileio, "free_bytes", lambda path: 4096)
    assert main(_job("design", work, out)) == 1
    m = _one_line(capsys.readouterr().err)
    assert m["path"] == str(out) and int(m["free"]) == 4096
    assert os.listdir(tmp_path) == []


def test_the_disk_full_error_names_the_file_and_survives_pickling() -> None:
    """A sweep's process or Dask worker raises it; the caller must get the same error back."""
    from beamcart.core.fileio import DiskFullError

    e = DiskFullError("/x/out/response.nc", needed=8192, free=4096)
    line = "no space left on device writing /x/out/response.nc: 8192 bytes needed, 4096 free"
    assert str(e) == line
    assert isinstance(e, OSError) and e.errno == errno.ENOSPC
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is DiskFullError and str(back) == str(e)
    q = DiskFullError("/x/runs/a.json", code=errno.EDQUOT)
    assert str(pickle.loads(pickle.dumps(q))) == "disk quota exceeded writing /x/runs/a.json"


# ---------------------------------------------------------------------- a real small tmpfs
@pytest.fixture
def disk(tmp_path: Path) -> Any:
    """Mount a small tmpfs (``disk(size)`` returns its folder); unmounted after the test."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    mounts: list[Path] = []

    def mount(size: str = "300k") -> Path:
        d = tmp_path / f"disk{len(mounts)}"
        d.mkdir()
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(d)],
            capture_output=True,
            text=True,
            check=False,
        )
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
        mounts.append(d)
        return d

    try:
        yield mount
    finally:
        for d in reversed(mounts):
            r = subprocess.run(["umount", str(d)], capture_output=True, check=False)
            if r.returncode != 0:
                subprocess.run(["umount", "-l", str(d)], capture_output=True, check=False)


def _cli(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "beamcart", *args],
        env={**os.environ, "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def _fill(d: Path, leave: int) -> None:
    """Fill the filesystem of ``d`` up to ``leave`` bytes free (a filler file of ours)."""
    st = os.statvfs(d)
    n = st.f_bavail * st.f_frsize - leave
    with open(d / "filler", "wb") as f:
        f.write(b"\0" * max(n, 0))
    st = os.statvfs(d)
    assert st.f_bavail * st.f_frsize <= leave


@pytest.mark.system
def test_run_onto_a_300k_disk_gives_one_line_and_leaves_nothing(disk: Any) -> None:
    """The issue's case: set 2 onto 300 kB ended in a segfault with ~240 lines of h5py errors."""
    d = disk("300k")
    for _ in range(2):  # the rerun finds the disk as empty as before
        r = _cli(["run", str(EXAMPLES / "set2.toml"), "--out", str(d / "out2"), "-q"])
        assert r.returncode == 1, r.stderr
        m = _one_line(r.stderr)
        assert m["path"] == str(d / "out2" / "response.nc")
        assert int(m["needed"]) > int(m["free"])
        assert os.listdir(d) == []  # `ls -a`: no hidden temporary
    assert shutil.disk_usage(d).used < 16 * 1024


@pytest.mark.parametrize("cmd", ["run", "design"])
def test_a_real_enospc_past_the_free_space_check_is_caught(
    cmd: str, disk: Any, work: Path, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    """The check passes (another process could fill the disk after it): the write itself fails."""
    from beamcart.core import fileio

    d = disk("1m")
    out = d / "out"
    assert main(_job(cmd, work, out)) == 0
    before = _tree(out)
    capsys.readouterr()
    _fill(d, 8192)
    monkeypatch.setattr(fileio, "free_bytes", lambda path: 1 << 60)
    assert main([*_job(cmd, work, out), "--force"]) == 1
    m = _one_line(capsys.readouterr().err)
    assert m["path"].startswith(str(out)) and m["free"] is None
    assert _tree(out) == before
    assert sorted(os.listdir(d)) == ["filler", "out"]


#: the commands of the real-disk test: the disk each one's earlier result fits on, and the free
#: space left for the replacement (above the 16 KiB floor of an output folder)
REAL = {
    "run": ("2m", 40_000),
    "design": ("2m", 40_000),
    "slowflow": ("6m", 40_000),
    "sweep": ("2m", 40_000),
    "animate": ("2m", 8192),
}


@pytest.mark.system
@pytest.mark.parametrize("cmd", list(REAL))
def test_force_onto_a_full_disk_keeps_the_earlier_result(
    cmd: str, disk: Any, work: Path, capsys: Any
) -> None:
    size, leave = REAL[cmd]
    d = disk(size)
    out = d / ("m.mp4" if cmd == "animate" else "out")
    assert main(_job(cmd, work, out)) == 0  # the earlier result, on this disk
    capsys.readouterr()
    before = _tree(out)
    _fill(d, leave)
    r = _cli([*_job(cmd, work, out), "--force"])
    assert r.returncode == 1, r.stderr
    m = _one_line(r.stderr)
    assert m["path"].startswith(str(out))
    assert _tree(out) == before
    assert sorted(os.listdir(d)) == sorted(["filler", out.name])  # `ls -a`: no temporary
