"""The supports registry: every boundary kind of the beam and every fact about it, in one table.

:data:`SUPPORTS` maps each name accepted for :attr:`beamcart.model.params.System.boundary` to a
:class:`Support`: the end condition at ``x = 0`` and at ``x = 1``, the family of mode shapes
that :mod:`beamcart.model.basis` builds for it (:data:`beamcart.model.basis.MODE_SHAPES`), which
formulations and loads model it, which analyses are derived for it, and what its modes give in
closed form. Everything else reads the entry: :data:`beamcart.model.params.BOUNDARIES`,
:func:`beamcart.model.params.supports`, the validation of :class:`~beamcart.model.params.System`,
:func:`beamcart.model.basis.basis_for`, the kernel's closed-form path and the refusals of the
large-amplitude formulation, the sensing controllers and the slow flow. A new support is one
entry here (and, if its modes are new, one :class:`~beamcart.model.basis.ModeShapes`).

The lookups (:func:`support`, :func:`allowing`, :func:`require`) read :data:`SUPPORTS` when
called, and every check goes through them (only :data:`~beamcart.model.params.BOUNDARIES`
copies the names, at import), so an entry added to it (or a registry swapped in, as
``tests/test_supports.py`` does) takes effect everywhere at once.

First module of ``beamcart.model``: it imports nothing of beamcart, so :mod:`.params` can derive
its names from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["END_CONDITIONS", "SUPPORTS", "Support", "allowing", "describe", "require", "support"]

#: The end conditions a support may have, and the derivatives of every mode ``phi_i^(j)`` that
#: vanish there: clamped ``phi = phi' = 0``, pinned ``phi = phi'' = 0`` (no deflection, no
#: moment), free ``phi'' = phi''' = 0`` (no moment, no shear).
END_CONDITIONS: dict[str, tuple[int, int]] = {"clamped": (0, 1), "pinned": (0, 2), "free": (2, 3)}


@dataclass(frozen=True, kw_only=True)
class Support:
    """One boundary kind of the beam: its ends, its modes and what models it.

    Parameters
    ----------
    left, right : str
        End conditions at ``x = 0`` and ``x = 1``, keys of :data:`END_CONDITIONS`.
    modes : str
        Key of the mode-shape family in :data:`beamcart.model.basis.MODE_SHAPES` (root finding,
        range of modes, evaluation; whether the kernel has them in closed form).
    label : str
        What the beam is called in messages, e.g. ``"cantilever"``.
    formulations : tuple of str, optional
        The :data:`~beamcart.model.params.FORMULATIONS` that model this support; None (default)
        for every one. Checked where a formulation is assembled (the large-amplitude one:
        :func:`beamcart.model.exact.check_supported`, in the kernel).
    loads : tuple of str, optional
        The :data:`~beamcart.model.params.LOADS` it may carry; None (default) for every one.
        Checked by :class:`~beamcart.model.params.System`.
    sensing : bool
        Whether the sensing controllers (which read the tip signal ``v(1, t)``) are designed
        for it (``reads_sensors``; refused by :func:`beamcart.simulate` otherwise).
    slowflow : bool
        Whether the slow flow (:mod:`beamcart.analysis.slowflow`) is derived and validated for
        it.
    tip_phi1 : float, optional
        ``phi_1(1)`` of its own modes, exactly, when known in closed form (2 for the cantilever,
        whose modes all have ``phi_i(1) = +-2``): the initial first-mode shape of a tip
        deflection at ``x = 1`` uses it instead of evaluating the mode. None otherwise.
    """

    left: str
    right: str
    modes: str
    label: str
    formulations: tuple[str, ...] | None = None
    loads: tuple[str, ...] | None = None
    sensing: bool = False
    slowflow: bool = False
    tip_phi1: float | None = None

    def __post_init__(self) -> None:
        for end in (self.left, self.right):
            if end not in END_CONDITIONS:
                raise ValueError(f"support end {end!r} is not one of {', '.join(END_CONDITIONS)}")
        for name in ("formulations", "loads"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, tuple) and all(isinstance(v, str) for v in value)
            ):
                raise ValueError(f"Support.{name} must be None or a tuple of names, got {value!r}")

    @property
    def ends(self) -> tuple[str, str]:
        """``(left, right)``: the end conditions at ``x = 0`` and ``x = 1``."""
        return self.left, self.right

    def allows(self, *, formulation: str | None = None, load: str | None = None) -> bool:
        """Whether this support may be modelled by ``formulation`` and carry ``load``.

        Parameters
        ----------
        formulation : str, optional
            A :attr:`~beamcart.model.params.System.formulation` (not checked when None).
        load : str, optional
            A :attr:`~beamcart.model.params.System.load` (not checked when None).

        Returns
        -------
        bool
        """
        ok_f = formulation is None or self.formulations is None or formulation in self.formulations
        ok_l = load is None or self.loads is None or load in self.loads
        return ok_f and ok_l


#: Every support :attr:`System.boundary <beamcart.model.params.System.boundary>` accepts, by
#: name: ``"<left>-<right>"``. The first is the thesis's cantilever (the default); the others
#: are the classical bridge and girder supports.
SUPPORTS: dict[str, Support] = {
    f"{s.left}-{s.right}": s
    for s in (
        Support(
            left="clamped",
            right="free",
            modes="clamped-free",
            label="cantilever",
            sensing=True,
            slowflow=True,
            tip_phi1=2.0,
        ),
        # the large-amplitude formulation is inextensible: held axially at both ends, the beam
        # would have to stretch to deflect (docs/model.md, "Exact kinematics")
        Support(
            left="pinned",
            right="pinned",
            modes="pinned-pinned",
            label="simply supported beam",
            formulations=("lagrangian", "thesis"),
        ),
        Support(
            left="clamped",
            right="clamped",
            modes="clamped-clamped",
            label="beam clamped at both ends",
            formulations=("lagrangian", "thesis"),
        ),
        Support(
            left="clamped",
            right="pinned",
            modes="clamped-pinned",
            label="propped cantilever",
            formulations=("lagrangian", "thesis"),
        ),
    )
}


def support(boundary: str) -> Support:
    """Return the registry entry of a boundary kind.

    Parameters
    ----------
    boundary : str
        A name of :data:`SUPPORTS`, e.g. ``"clamped-free"``.

    Returns
    -------
    Support

    Raises
    ------
    ValueError
        If ``boundary`` is not one of :data:`SUPPORTS`.
    """
    if not isinstance(boundary, str) or boundary not in SUPPORTS:
        raise ValueError(f"boundary = {boundary!r} is not one of {', '.join(SUPPORTS)}")
    return SUPPORTS[boundary]


def allowing(test: Callable[[Support], bool]) -> tuple[str, ...]:
    """Return the names of the supports whose entry passes ``test``, in registry order.

    Parameters
    ----------
    test : callable
        ``Support -> bool``, e.g. ``lambda s: s.allows(formulation="large_amplitude")`` or
        ``lambda s: s.sensing``.

    Returns
    -------
    tuple of str
    """
    return tuple(name for name, s in SUPPORTS.items() if test(s))


def describe(names: tuple[str, ...]) -> str:
    """Name supports in a message: ``"the cantilever (boundary = 'clamped-free')"``.

    Parameters
    ----------
    names : tuple of str
        Names of :data:`SUPPORTS` (as :func:`allowing` gives them).

    Returns
    -------
    str
        Each as ``the <label> (boundary = '<name>')``, joined by ``" or "``; ``"no support"``
        for none.
    """
    parts = [f"the {support(n).label} (boundary = {n!r})" for n in names]
    return " or ".join(parts) if parts else "no support"


def require(boundary: str, feature: str, reason: str) -> None:
    """Refuse a boundary kind whose entry does not have ``feature``.

    Parameters
    ----------
    boundary : str
        A name of :data:`SUPPORTS`.
    feature : {"sensing", "slowflow"}
        A boolean field of :class:`Support`.
    reason : str
        The start of the message, completed by the supports that have the feature, e.g.
        ``"the slow flow is derived and validated for"``.

    Raises
    ------
    ValueError
        ``"boundary = '<boundary>': <reason> the <label> (boundary = '<name>') only"`` when
        the entry lacks the feature (or ``boundary`` is not one of :data:`SUPPORTS`).
    TypeError
        If ``feature`` is not a boolean field of :class:`Support`.
    """
    entry = support(boundary)
    if not isinstance(getattr(entry, feature, None), bool):
        raise TypeError(f"feature = {feature!r} is not a boolean field of Support")
    if not getattr(entry, feature):
        have = allowing(lambda s: bool(getattr(s, feature)))
        raise ValueError(f"boundary = {boundary!r}: {reason} {describe(have)} only")
