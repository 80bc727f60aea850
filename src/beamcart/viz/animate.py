"""Movies of a run: the deflected beam, the cart and its spring-mass, strip charts below.

A frame at sample time ``t`` draws

* the beam ``v(x, t) = sum_i alpha_i(t) phi_i(x)`` reconstructed from the recorded modal
  coordinates and the basis (the clamped-free modes of eqs. 2.33-2.36 unless another basis is
  given), times the exaggeration factor ``X``, with the clamp at ``x = 0`` and a grey band
  spanning the deflections the beam went through since the previous frame (frames are further
  apart than a beam period at most speeds: the band shows the amplitude the frame skips);
* the cart at ``(s(t), X v(s(t), t))`` on the deformed beam;
* the mass at ``(s + X p, X v(s) + h + X q)``: its true offset (p along the beam, q across it,
  relative to the cart) times the same ``X``, drawn a fixed height ``h`` above the cart
  (:attr:`Scene.rest_height`, not to scale) with a p spring from a post on the cart and a q
  spring from the cart;
* strip charts of the tip deflection, p and q over the whole run, with a cursor at ``t``;
* a caption: time, cart position and speed, the four gains and the exaggeration factor.

The frames are snapped to sample times of the result, so what is drawn is the recorded state,
never an interpolation. MP4 is written through the ffmpeg binary that the ``imageio-ffmpeg``
package installs (run here, so that its exit status and its messages are checked: a full disk
is a :class:`~beamcart.core.fileio.DiskFullError`, never a movie cut short), GIF through Pillow
(in memory, then written once its size is known to fit); both carry a ``beamcart`` comment (what
``--force`` checks before it replaces a file). Only :mod:`numpy`, matplotlib and the writers are
needed: this module imports ``fileio``, ``params`` and ``basis`` and is duck-typed on results.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.fileio import atomic_write, disk_full_errno, write_bytes
from ..core.provenance import made_by_beamcart
from ..model.basis import basis_for
from ..model.params import check_real, supports

if TYPE_CHECKING:  # pragma: no cover
    from ..model.basis import ModeBasis
    from ..solvers.result import Result

__all__ = [
    "FORMATS",
    "Movie",
    "Scene",
    "animate",
    "auto_exaggeration",
    "frame_times",
    "is_beamcart_movie",
]

#: Movie formats by file suffix.
FORMATS = (".mp4", ".gif")
#: Default frame rate (frames per second of video) and speed (time units per second of video).
DEFAULT_FPS = 30.0
DEFAULT_SPEED = 10.0
#: A GIF holds every frame in memory until it is written: at most this many frames.
MAX_GIF_FRAMES = 2000
#: Longest GIF frame: its delay is a 16-bit count of centiseconds.
MAX_GIF_DELAY_CS = 65535


def check_gif_fps(fps: float, name: str = "fps =") -> None:
    """Refuse a frame rate whose GIF frames would outlast the format's 16-bit delay.

    Parameters
    ----------
    fps : float
        Frames per second.
    name : str
        How the message names the rate (``"--fps"`` from the command line).

    Raises
    ------
    ValueError
        If a frame would last more than ``MAX_GIF_DELAY_CS`` centiseconds.
    """
    if 100.0 / fps > MAX_GIF_DELAY_CS:
        raise ValueError(
            f"{name} {fps:g} gives GIF frames of {1.0 / fps:.4g} s; a GIF frame lasts at most "
            f"{MAX_GIF_DELAY_CS / 100:g} s (fps >= {100.0 / MAX_GIF_DELAY_CS:.3g}); write .mp4"
        )


#: At most this many frames in any movie (a typo in --fps or --speed, not a movie).
MAX_FRAMES = 100_000
# where the bounds of a time within the record come from (messages name them)
_FIRST_SAMPLE = "the first sample time of the run"
_LAST_SAMPLE = "the last sample time of the run"
#: Fraction of the beam length the largest exaggerated amplitude may reach with ``"auto"``.
AUTO_REACH = 0.25


def auto_exaggeration(amplitude: float, reach: float = AUTO_REACH) -> float:
    """Exaggeration factor that makes ``amplitude`` reach about ``reach`` (1-2-5 steps, >= 1).

    Parameters
    ----------
    amplitude : float
        Largest deflection or mass offset of the run (units of l), >= 0.
    reach : float
        Target size of the exaggerated amplitude (units of l).

    Returns
    -------
    float
        The largest of 1, 2, 5, 10, 20, ... not above ``reach / amplitude``; 1 for a run that
        does not move or already moves more than ``reach``.
    """
    if not amplitude > 0.0 or amplitude >= reach:
        return 1.0
    raw = reach / amplitude
    decade = 10.0 ** math.floor(math.log10(raw))
    step = max(f for f in (1.0, 2.0, 5.0) if f * decade <= raw * (1 + 1e-12))
    return float(min(step * decade, 1e9))


def frame_times(
    t: np.ndarray,
    fps: float = DEFAULT_FPS,
    speed: float | None = None,
    frames: int | None = None,
    start: float | None = None,
    stop: float | None = None,
) -> np.ndarray:
    """Sample indices of the frames of a movie of a record sampled at ``t``.

    Frame ``k`` shows the sample nearest to ``start + k speed / fps`` (``speed`` time units per
    second of video); with ``frames`` the frames span ``[start, stop]`` evenly instead.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times of the result.
    fps : float
        Frames per second of video, in (0, 120].
    speed : float, optional
        Time units per second of video (default :data:`DEFAULT_SPEED`); not with ``frames``.
    frames : int, optional
        Number of frames, >= 2, spread evenly over ``[start, stop]``.
    start, stop : float, optional
        Part of the record to show (default all of it).

    Returns
    -------
    numpy.ndarray
        Integer sample indices, one per frame (nondecreasing).

    Raises
    ------
    ValueError
        Naming the parameter, its value and the allowed range.
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        raise ValueError(f"the result has {t.size} samples; a movie needs at least 2")
    fps = check_real("fps", fps, lo=0.0, lo_open=True, hi=120.0)
    span = {"lo": t[0], "hi": t[-1], "lo_from": _FIRST_SAMPLE, "hi_from": _LAST_SAMPLE}
    t0 = float(t[0]) if start is None else check_real("start", start, **span)
    t1 = float(t[-1]) if stop is None else check_real("stop", stop, **span)
    if t1 <= t0:
        raise ValueError(f"stop = {t1:g} must be after start = {t0:g}")
    if frames is not None and speed is not None:
        raise ValueError("give speed or frames, not both (frames sets the speed)")
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, int | np.integer):
            raise ValueError(f"frames = {frames!r} must be an integer in [2, {MAX_FRAMES}]")
        if not 2 <= frames <= MAX_FRAMES:
            raise ValueError(f"frames = {frames} must be an integer in [2, {MAX_FRAMES}]")
        nominal: np.ndarray = np.linspace(t0, t1, int(frames))
    else:
        sp = check_real(
            "speed", DEFAULT_SPEED if speed is None else speed, lo=0.0, lo_open=True, hi=1e9
        )
        n = math.floor((t1 - t0) * fps / sp + 1e-9) + 1
        if n > MAX_FRAMES:
            raise ValueError(
                f"fps = {fps:g} and speed = {sp:g} give {n} frames over {t1 - t0:g} time units "
                f"(at most {MAX_FRAMES}): raise speed or lower fps"
            )
        if n < 2:
            raise ValueError(
                f"speed = {sp:g} shows {t1 - t0:g} time units in less than two frames at "
                f"fps = {fps:g}: lower speed"
            )
        nominal = np.asarray(t0 + np.arange(n) * sp / fps, dtype=float)
    idx = np.searchsorted(t, nominal)
    idx = np.clip(idx, 1, t.size - 1)
    left = nominal - t[idx - 1] <= t[idx] - nominal
    return np.where(left, idx - 1, idx).astype(int)


def _zigzag(
    a: tuple[float, float],
    b: tuple[float, float],
    aspect: float,
    turns: int = 6,
    width: float = 0.012,
) -> tuple[np.ndarray, np.ndarray]:
    """Draw a spring from ``a`` to ``b``; ``aspect`` = y data units per x data unit on screen."""
    ax_, ay = a[0], a[1] / aspect
    bx, by = b[0], b[1] / aspect
    dx, dy = bx - ax_, by - ay
    length = math.hypot(dx, dy)
    u = np.linspace(0.0, 1.0, 2 * turns + 3)
    off = np.zeros_like(u)
    off[1:-1:2] = width
    off[2:-1:2] = -width
    off[1] = off[-2] = 0.0
    nx, ny = (-dy / length, dx / length) if length > 0 else (0.0, 0.0)
    x = ax_ + u * dx + off * nx
    y = ay + u * dy + off * ny
    return x, y * aspect


class Scene:
    """A figure that draws a result at any of its sample times (one frame of a movie).

    Parameters
    ----------
    result : Result
        A run (or anything with ``t``, ``alpha``, ``p``, ``q``, ``s``, ``sdot``, ``tip``,
        ``gains`` and ``system.n_modes``).
    exaggerate : "auto" or float
        Factor ``X`` on every drawn displacement (v, p, q): ``"auto"`` (default) picks one with
        :func:`auto_exaggeration` from the largest deflection and mass offset of the run.
    basis : ModeBasis, optional
        The basis the run was computed with (default the clamped-free modes). A run's recorded
        tip deflection must equal its modal coordinates times this basis at ``x = 1``;
        otherwise (another basis was used) the scene refuses to draw it.
    points : int
        Points along the drawn beam.
    size : tuple of float
        Figure size in inches.
    dpi : float
        Pixels per inch of the frames.
    title : str, optional
        Static title (default: the run's controller kind and velocity gains).

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    x : numpy.ndarray
        Positions along the beam of :attr:`beam`'s points.
    exaggeration : float
        The factor ``X``.
    rest_height : float
        Height above the cart at which the mass is drawn at ``p = q = 0`` (not to scale).
    beam, cart, mass, spring_p, spring_q, post : matplotlib.lines.Line2D
        The moving artists: :attr:`beam` holds ``(x, X v(x, t))``, :attr:`cart` one point
        ``(s, X v(s, t))``, :attr:`mass` one point ``(s + X p, X v(s, t) + rest_height + X q)``.
    band : matplotlib.patches.Polygon
        Deflections since the previous frame (exaggerated).
    cursors : list of matplotlib.lines.Line2D
        The time cursors of the strip charts.
    caption : matplotlib.text.Text
        Time, cart position and speed, gains, exaggeration.
    """

    def __init__(
        self,
        result: Any,
        exaggerate: str | float = "auto",
        basis: ModeBasis | None = None,
        points: int = 81,
        size: tuple[float, float] = (8.0, 6.4),
        dpi: float = 100.0,
        title: str | None = None,
    ) -> None:
        from matplotlib.figure import Figure
        from matplotlib.patches import Polygon, Rectangle

        self.result = result
        n = int(result.system.n_modes)
        self._basis = basis if basis is not None else basis_for(result.system)
        left, right = supports(str(getattr(result.system, "boundary", "clamped-free")))
        if int(self._basis.n) != n:
            raise ValueError(f"basis has {self._basis.n} modes; the result has {n}")
        if not 11 <= points <= 2001:
            raise ValueError(f"points = {points} must be in [11, 2001]")
        self.x = np.linspace(0.0, 1.0, points)
        self._phi = np.asarray(self._basis.eval(self.x), dtype=float)  # (points, n)
        self._phi1 = np.asarray(self._basis.eval(1.0), dtype=float)  # (n,)
        alpha = np.asarray(result.alpha, dtype=float)
        self._alpha = alpha
        tip = alpha @ self._phi1
        scale = max(float(np.max(np.abs(result.tip))), 1e-300)
        if float(np.max(np.abs(tip - result.tip))) > 1e-7 * scale + 1e-14:
            raise ValueError(
                "the result's recorded tip deflection does not equal its modal coordinates in "
                "this basis at x = 1: it was computed with another basis (pass basis=...)"
            )
        self._v = alpha @ self._phi.T  # (samples, points)
        self._t = np.asarray(result.t, dtype=float)
        self._s = np.asarray(result.s, dtype=float)
        self._sd = np.asarray(result.sdot, dtype=float)
        self._p = np.asarray(result.p, dtype=float)
        self._q = np.asarray(result.q, dtype=float)
        self._gains = {k: np.asarray(v, dtype=float) for k, v in result.gains.items()}
        phi_s = np.asarray(self._basis.eval(np.clip(self._s, 0.0, 1.0)), dtype=float)
        self._under = np.einsum("ij,ij->i", phi_s, alpha)  # v(s(t), t)
        amp = max(
            float(np.max(np.abs(self._v))),
            float(np.max(np.abs(self._p))),
            float(np.max(np.abs(self._q))),
        )
        if exaggerate == "auto":
            self.exaggeration = auto_exaggeration(amp)
        elif isinstance(exaggerate, str):
            raise ValueError(
                f"exaggerate = {exaggerate!r} must be 'auto' or a number in [1e-3, 1e9]"
            )
        else:
            self.exaggeration = check_real("exaggerate", exaggerate, lo=1e-3, hi=1e9)
        X = self.exaggeration
        reach = max(X * amp, 0.02)
        self.rest_height = max(0.6 * reach, 0.05)
        top = reach + self.rest_height + reach + 0.03
        bottom = -(reach + 0.05)
        self._prev: int | None = None

        fig = Figure(figsize=size, dpi=dpi)
        self.figure = fig
        top_gs = fig.add_gridspec(1, 1, left=0.11, right=0.97, top=0.88, bottom=0.50)
        low_gs = fig.add_gridspec(3, 1, hspace=0.12, left=0.11, right=0.97, top=0.43, bottom=0.08)
        axb = fig.add_subplot(top_gs[0])
        axs = [fig.add_subplot(low_gs[i]) for i in (0, 1, 2)]
        for a in axs[1:]:
            a.sharex(axs[0])
        self.ax_beam, self.ax_strips = axb, axs
        axb.set_xlim(-0.08, 1.08)
        axb.set_ylim(bottom, top)
        axb.set_xlabel("x (units of l)", labelpad=1)
        axb.set_ylabel(f"X v(x, t), X = {X:g}")
        axb.axhline(0.0, color="0.8", lw=0.6, zorder=0)
        h = 0.6 * (top - bottom)
        for x0, kind in ((0.0, left), (1.0, right)):  # the supports of result.system.boundary
            if kind == "clamped":
                axb.add_patch(
                    Rectangle(
                        (x0 - 0.06 if x0 == 0.0 else x0, -h / 2), 0.06, h,
                        fc="0.75", ec="k", hatch="///", lw=0.8,
                    )
                )  # fmt: skip
            elif kind == "pinned":
                axb.plot([x0], [0.0], "^", color="0.75", mec="k", ms=12, zorder=1)
        axb.text(
            0.99,
            0.96,
            f"displacements x {X:g} (v, p, q)",
            transform=axb.transAxes,
            ha="right",
            va="top",
            fontsize=9,
            color="tab:purple",
        )
        fig.suptitle(title if title is not None else _default_title(result), fontsize=10, y=0.985)
        # data units of y per data unit of x on screen, for round springs
        bb = axb.get_position()
        w_in, h_in = bb.width * size[0], bb.height * size[1]
        self._aspect = ((top - bottom) / h_in) / (1.16 / w_in)

        anim: dict[str, Any] = {"animated": True}
        self.band = Polygon(np.zeros((4, 2)), closed=True, fc="0.6", ec="none", alpha=0.35, **anim)
        axb.add_patch(self.band)
        (self.beam,) = axb.plot([], [], "k-", lw=2.2, **anim)
        (self.post,) = axb.plot([], [], "-", color="tab:blue", lw=1.5, **anim)
        (self.spring_p,) = axb.plot([], [], "-", color="0.3", lw=1.0, **anim)
        (self.spring_q,) = axb.plot([], [], "-", color="0.3", lw=1.0, **anim)
        (self.cart,) = axb.plot([], [], "s", color="tab:blue", ms=11, mec="k", **anim)
        (self.mass,) = axb.plot([], [], "o", color="tab:red", ms=10, mec="k", **anim)

        self.cursors = []
        self._dots = []
        if right == "free":  # the first strip: the tip, or the midspan between two supports
            first = (np.asarray(result.tip, dtype=float), "tip v(1,t)")
        else:
            mid = np.asarray(self._basis.eval(0.5), dtype=float)
            first = (alpha @ mid, "midspan v(1/2,t)")
        self._first = first[0]
        for a, (sig, lab) in zip(axs, (first, (self._p, "p"), (self._q, "q")), strict=True):
            a.plot(self._t, sig, color="k", lw=0.5)
            a.set_ylabel(lab, fontsize=9)
            a.tick_params(labelsize=8)
            a.grid(alpha=0.3)
            self.cursors.append(a.axvline(self._t[0], color="tab:red", lw=1.0, **anim))
            (d,) = a.plot([], [], "o", color="tab:red", ms=3, **anim)
            self._dots.append(d)
        for a in axs[:-1]:
            a.tick_params(labelbottom=False)
        axs[-1].set_xlabel("t (nondimensional)", labelpad=1)
        axs[0].set_xlim(self._t[0], self._t[-1])
        self.caption = fig.text(
            0.5, 0.935, "", ha="center", va="center", fontsize=9, family="monospace", animated=True
        )
        self._animated = [
            self.band,
            self.beam,
            self.post,
            self.spring_p,
            self.spring_q,
            self.cart,
            self.mass,
            *self.cursors,
            *self._dots,
            self.caption,
        ]
        self._background: Any = None

    # -- geometry ------------------------------------------------------------------------
    @property
    def times(self) -> np.ndarray:
        """Sample times of the result."""
        return self._t

    def index(self, t: float) -> int:
        """Index of the sample nearest to time ``t``.

        Parameters
        ----------
        t : float
            A time within the record.

        Returns
        -------
        int
        """
        t = check_real(
            "t", t, lo=self._t[0], hi=self._t[-1], lo_from=_FIRST_SAMPLE, hi_from=_LAST_SAMPLE
        )
        i = int(np.clip(np.searchsorted(self._t, t), 1, self._t.size - 1))
        return i - 1 if t - self._t[i - 1] <= self._t[i] - t else i

    def deflection(self, i: int) -> np.ndarray:
        """``v(x, t_i)`` at :attr:`x` (not exaggerated), from the modal coordinates.

        Parameters
        ----------
        i : int
            Sample index.

        Returns
        -------
        numpy.ndarray
        """
        return self._v[i]

    def update(self, t: float, previous: float | None = None) -> float:
        """Move every artist to the sample nearest ``t``; returns the time drawn.

        Parameters
        ----------
        t : float
            Time to draw (snapped to the nearest sample).
        previous : float, optional
            Time of the previous frame: the grey band spans the deflections between the two
            (default: the last time drawn).

        Returns
        -------
        float
            The sample time drawn.
        """
        return self._update(self.index(t), None if previous is None else self.index(previous))

    def _update(self, i: int, j: int | None = None) -> float:
        X = self.exaggeration
        j = (i if self._prev is None else self._prev) if j is None else j
        lo, hi = sorted((j, i))
        seg = self._v[lo : hi + 1]
        vmin, vmax = seg.min(axis=0), seg.max(axis=0)
        self.band.set_xy(
            np.column_stack([np.r_[self.x, self.x[::-1]], X * np.r_[vmin, vmax[::-1]]])
        )
        self.beam.set_data(self.x, X * self._v[i])
        s, vs = float(self._s[i]), float(self._under[i])
        yc = X * vs
        xm = s + X * float(self._p[i])
        ym = yc + self.rest_height + X * float(self._q[i])
        self.cart.set_data([s], [yc])
        self.mass.set_data([xm], [ym])
        xp = s - 0.09
        self.post.set_data([s, xp, xp], [yc, yc, ym])
        self.spring_p.set_data(*_zigzag((xp, ym), (xm, ym), self._aspect, turns=5))
        self.spring_q.set_data(*_zigzag((s, yc), (xm, ym), self._aspect, turns=6))
        ti = float(self._t[i])
        for c, d, sig in zip(
            self.cursors, self._dots, (self._first, self._p, self._q), strict=True
        ):
            c.set_xdata([ti, ti])
            d.set_data([ti], [float(sig[i])])
        g = self._gains
        self.caption.set_text(
            f"t = {ti:7.2f}   s = {s:.3f}   s' = {float(self._sd[i]):.2e}   "
            f"K_p = {g['kp'][i]:.3g}  K_q = {g['kq'][i]:.3g}  K_dp = {g['kdp'][i]:.3g}  "
            f"K_dq = {g['kdq'][i]:.3g}"
        )
        self._prev = i
        return ti

    # -- pixels --------------------------------------------------------------------------
    def _draw(self) -> None:
        canvas: Any = self.figure.canvas
        if self._background is None:
            canvas.draw()  # the static part (animated artists are skipped)
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        canvas.restore_region(self._background)
        for a in self._animated:
            self.figure.draw_artist(a)

    def rgb(self) -> np.ndarray:
        """Render the current frame as pixels ``(height, width, 3)``, uint8.

        Returns
        -------
        numpy.ndarray
        """
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        if not isinstance(self.figure.canvas, FigureCanvasAgg):
            FigureCanvasAgg(self.figure)
        self._draw()
        canvas: Any = self.figure.canvas
        buf = np.asarray(canvas.buffer_rgba())
        return np.ascontiguousarray(buf[:, :, :3])


def _default_title(result: Any) -> str:
    ctl = getattr(result, "controller", {}) or {}
    kind = ctl.get("kind", "constant")
    title = (
        f"m = {result.system.m:g}, {kind} controller, K_dp = {ctl.get('kdp', 0):g}, "
        f"K_dq = {ctl.get('kdq', 0):g} ({result.system.formulation})"
    )
    if not result.complete:  # an interrupted or failed run says so on every frame
        title += f"\nINCOMPLETE RUN: stopped at t = {float(result.t[-1]):g}"
    return title


@dataclass(frozen=True)
class Movie:
    """What :func:`animate` wrote.

    Attributes
    ----------
    path : Path
        The movie file.
    format : str
        ``"mp4"`` or ``"gif"``.
    frames : int
        Number of frames.
    fps : float
        Frames per second (for a GIF: 100 / the whole-centisecond frame delay).
    duration : float
        Seconds of video, ``frames / fps``.
    speed : float
        Time units of the run per second of video (mean over the movie).
    exaggeration : float
        Factor on every drawn displacement.
    times : numpy.ndarray
        Sample time of each frame.
    render_time : float
        Seconds spent drawing and encoding.
    """

    path: Path
    format: str
    frames: int
    fps: float
    duration: float
    speed: float
    exaggeration: float
    times: np.ndarray
    render_time: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the frame times).

        Returns
        -------
        dict
        """
        return {
            "path": str(self.path),
            "format": self.format,
            "frames": self.frames,
            "fps": self.fps,
            "duration_s": self.duration,
            "speed": self.speed,
            "exaggeration": self.exaggeration,
            "t_first": float(self.times[0]),
            "t_last": float(self.times[-1]),
            "render_time_s": self.render_time,
        }


def _comment(result: Any) -> str:
    from ..core.provenance import SOFTWARE, run_description

    return f"{SOFTWARE}; {run_description(getattr(result, 'config_sha256', ''))}"


def movie_format(path: str | Path) -> str:
    """Format of a movie path from its suffix (``"mp4"`` or ``"gif"``).

    Parameters
    ----------
    path : str or Path
        Output file name.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If the suffix is not one of :data:`FORMATS`.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"out = {str(path)!r} must end in {' or '.join(FORMATS)}")
    return suffix[1:]


def is_beamcart_movie(path: str | Path) -> bool:
    """Tell whether ``path`` is a movie that beamcart wrote (its ``beamcart`` comment).

    Parameters
    ----------
    path : str or Path
        An MP4 or GIF file.

    Returns
    -------
    bool
    """
    path = Path(path)
    if not path.is_file():
        return False
    try:
        if path.suffix.lower() == ".gif":
            from PIL import Image

            with Image.open(path) as im:
                c = im.info.get("comment", b"")
            text = c.decode("utf-8", "replace") if isinstance(c, bytes) else str(c)
            return made_by_beamcart(text)
        import imageio_ffmpeg

        out = subprocess.run(
            [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        return any(
            line.strip().startswith("comment") and ": beamcart" in line
            for line in out.stderr.splitlines()
        )
    except Exception:
        return False


def _bar(total: int, progress: Any) -> Callable[[int], None]:
    """Make a progress reporter: ``progress`` is False, True (tqdm) or callable(done, total)."""
    if callable(progress):
        return lambda done: progress(done, total)
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", desc="rendering", leave=False, file=sys.stderr)

        def tick(done: int) -> None:
            bar.update(done - bar.n)
            if done >= total:
                bar.close()

        return tick
    return lambda done: None


def animate(
    result: Result,
    out: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    speed: float | None = None,
    frames: int | None = None,
    exaggerate: str | float = "auto",
    start: float | None = None,
    stop: float | None = None,
    basis: ModeBasis | None = None,
    size: tuple[float, float] = (8.0, 6.4),
    dpi: float = 100.0,
    title: str | None = None,
    progress: bool | Callable[[int, int], None] = False,
) -> Movie:
    """Render a run as an MP4 or GIF movie (the layout of :class:`Scene`).

    Parameters
    ----------
    result : Result
        The run (e.g. :func:`beamcart.load` of a ``response.nc``).
    out : str or Path
        ``*.mp4`` (H.264 through imageio-ffmpeg's ffmpeg) or ``*.gif`` (Pillow); written
        atomically (a reader sees no half-written movie; Ctrl-C leaves nothing behind).
    fps : float
        Frames per second of video, in (0, 120]. A GIF stores frame delays in whole
        centiseconds: its fps becomes ``100 / round(100 / fps)`` (30 -> 33.3).
    speed : float, optional
        Time units of the run per second of video (default 10: a 400-unit traverse is 40 s).
    frames : int, optional
        Number of frames over the record instead of ``speed``.
    exaggerate : "auto" or float
        Factor on every drawn displacement (:class:`Scene`); stated on every frame.
    start, stop : float, optional
        Part of the record (default all).
    basis : ModeBasis, optional
        The basis the run used (default the clamped-free modes).
    size, dpi : tuple of float, float
        Frame size in inches and pixels per inch (default 800 x 640 pixels).
    title : str, optional
        Title on every frame.
    progress : bool or callable
        True: a progress bar on stderr; a callable is called as ``progress(done, total)``.

    Returns
    -------
    Movie

    Raises
    ------
    ValueError
        For a bad argument (named, with its value and the allowed range).
    KeyboardInterrupt
        On Ctrl-C, after removing the partial file.
    """
    fmt = movie_format(out)
    idx = frame_times(result.t, fps, speed, frames, start, stop)
    if fmt == "gif":
        check_gif_fps(fps)
        delay_cs = max(2, round(100.0 / fps))  # browsers treat 0-1 cs as 10 cs
        fps = 100.0 / delay_cs
        if idx.size > MAX_GIF_FRAMES:
            raise ValueError(
                f"a GIF of {idx.size} frames is too large (at most {MAX_GIF_FRAMES}): write "
                ".mp4, or raise speed, or lower fps or frames"
            )
    pixels = (size[0] * dpi, size[1] * dpi)
    if fmt == "mp4" and any(abs(p / 16 - round(p / 16)) > 1e-9 for p in pixels):
        raise ValueError(
            f"size x dpi = {pixels[0]:g} x {pixels[1]:g} pixels: an MP4 needs multiples of 16"
        )
    scene = Scene(result, exaggerate=exaggerate, basis=basis, size=size, dpi=dpi, title=title)
    tick = _bar(int(idx.size), progress)
    t0 = time.perf_counter()
    comment = _comment(result)

    def frames_iter() -> Any:
        scene._prev = int(idx[0])
        for k, i in enumerate(idx):
            scene._update(int(i))
            yield scene.rgb()
            tick(k + 1)

    if fmt == "mp4":
        atomic_write(out, lambda tmp: _write_mp4(tmp, frames_iter(), pixels, fps, comment))
    else:
        write_bytes(out, _gif_bytes(frames_iter(), fps, comment))
    times = np.asarray(result.t)[idx]
    span = float(times[-1] - times[0])
    return Movie(
        path=Path(out),
        format=fmt,
        frames=int(idx.size),
        fps=float(fps),
        duration=float(idx.size / fps),
        speed=span * fps / max(idx.size - 1, 1),
        exaggeration=scene.exaggeration,
        times=times,
        render_time=time.perf_counter() - t0,
    )


def _write_mp4(
    tmp: Path, frames: Any, pixels: tuple[float, float], fps: float, comment: str
) -> None:
    """Encode ``frames`` (RGB arrays) as H.264 into ``tmp`` with imageio-ffmpeg's ffmpeg.

    ffmpeg runs in a session of its own (a Ctrl-C in the terminal reaches beamcart only, which
    stops it) with its messages captured: a failure is raised, not printed, and a full disk
    (``No space left on device`` in its messages) is an ``OSError`` with that errno, which
    :func:`~beamcart.core.fileio.atomic_write` turns into its one-line error. (imageio-ffmpeg's
    own writer lets ffmpeg print to the terminal and ignores its exit status: a movie cut short
    by a full disk was kept and the command exited 0.)
    """
    from fractions import Fraction

    import imageio_ffmpeg

    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-hide_banner", "-v", "error",
        "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{round(pixels[0])}x{round(pixels[1])}",
        "-pix_fmt", "rgb24", "-r", str(Fraction(fps).limit_denominator()), "-i", "-", "-an",
        "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-preset", "veryfast", "-crf", "23",
        "-metadata", f"comment={comment}", "-movflags", "+faststart", "-f", "mp4", str(tmp),
    ]  # fmt: skip
    p = subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    stdin, stderr = p.stdin, p.stderr
    assert stdin is not None and stderr is not None
    err: list[bytes] = []
    # drained while the frames go in: ffmpeg blocks on a full stderr pipe
    reader = threading.Thread(target=lambda: err.append(stderr.read()), daemon=True)
    reader.start()
    try:
        try:
            for frame in frames:
                stdin.write(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
            stdin.close()
        except BrokenPipeError:  # ffmpeg stopped early: its status and messages say why
            pass
        rc = p.wait()
    except BaseException:  # Ctrl-C or a failing frame: stop ffmpeg, the caller removes tmp
        p.kill()
        p.wait()
        with contextlib.suppress(OSError):
            stdin.close()
        raise
    finally:
        reader.join(5.0)
        stderr.close()
    text = b"".join(err).decode("utf-8", "replace").strip()
    code = disk_full_errno(OSError(text))
    if code is not None:
        raise OSError(code, os.strerror(code), str(tmp))
    if rc != 0:
        last = text.splitlines()[-1] if text else "no message"
        raise RuntimeError(f"ffmpeg could not write the movie (exit status {rc}): {last}")


def _gif_bytes(frames: Any, fps: float, comment: str) -> bytes:
    """Encode ``frames`` (RGB arrays) as an animated GIF with Pillow, in memory."""
    from PIL import Image

    images: list[Any] = []
    palette = None
    for frame in frames:
        im = Image.fromarray(frame)
        if palette is None:  # one palette for the whole movie (no flicker between frames)
            palette = im.quantize(colors=64, method=Image.Quantize.MEDIANCUT)
        images.append(im.quantize(palette=palette, dither=Image.Dither.NONE))
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=False,
        disposal=1,
        comment=comment.encode("utf-8"),
    )
    return buf.getvalue()
