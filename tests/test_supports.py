"""The supports registry (issue #22): one entry per boundary kind, and nothing else to edit.

* the registry is complete and consistent: every name of ``BOUNDARIES`` is an entry, spelled
  ``<left>-<right>``; every entry names a family of modes, known formulations and loads;
* every entry's modes are orthonormal, with the stiffness ``k_i^4``, and satisfy the end
  conditions its ``left`` and ``right`` claim (:data:`END_CONDITIONS`), to 1e-9 of the mode's
  scale;
* the refusals read the registry, and their messages name the supports that do allow the thing;
* adding one entry (a copy of the registry with a new kind reusing an existing family of modes)
  is all it takes for ``System(boundary=...)`` to validate, ``basis_for`` to build its modes, the
  kernel to take its closed form and a run to give the same numbers as the kind it copies.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import beamcart as bc
from beamcart.model import supports as supports_module
from beamcart.model.basis import (
    CLOSED_FORM,
    MODE_SHAPES,
    basis_for,
    cantilever,
    closed_form_kinds,
    make_basis,
    mode_shapes,
)
from beamcart.model.kernel import make_kernel
from beamcart.model.params import BOUNDARIES, FORMULATIONS, LOADS, supports
from beamcart.model.supports import (
    END_CONDITIONS,
    SUPPORTS,
    Support,
    allowing,
    describe,
    require,
    support,
)

SENSING = "the sensing controllers read the tip signal v(1, t) and are designed for"
SLOWFLOW = "the slow flow is derived and validated for"


def test_the_registry_is_complete_and_consistent():
    assert BOUNDARIES == tuple(SUPPORTS)
    assert bc.System().boundary == BOUNDARIES[0] == "clamped-free"
    for name, s in SUPPORTS.items():
        assert name == f"{s.left}-{s.right}"
        assert supports(name) == s.ends == (s.left, s.right)
        assert s.left in END_CONDITIONS and s.right in END_CONDITIONS
        assert s.modes in MODE_SHAPES
        assert mode_shapes(name) is MODE_SHAPES[s.modes]
        assert s.label
        assert s.formulations is None or set(s.formulations) <= set(FORMULATIONS)
        assert s.loads is None or set(s.loads) <= set(LOADS)
        # what the entry allows, System accepts
        for form in FORMULATIONS:
            for load in LOADS:
                if s.allows(formulation=form, load=load):
                    bc.System(boundary=name, formulation=form, load=load)
    assert (
        CLOSED_FORM == closed_form_kinds() == ("clamped-free", "clamped-clamped", "clamped-pinned")
    )
    # the thesis's analyses and the large-amplitude formulation: the cantilever only
    assert allowing(lambda s: s.sensing) == ("clamped-free",)
    assert allowing(lambda s: s.slowflow) == ("clamped-free",)
    assert allowing(lambda s: s.allows(formulation="large_amplitude")) == ("clamped-free",)
    assert all(allowing(lambda s, ld=ld: s.allows(load=ld)) == BOUNDARIES for ld in LOADS)


@pytest.mark.parametrize("name", list(SUPPORTS))
def test_every_entry_gives_orthonormal_modes_with_its_end_conditions(name):
    n = 4
    b = basis_for(bc.System(boundary=name, n_modes=n))
    assert b.kind == name and b.n == n
    xg, wg = np.polynomial.legendre.leggauss(96)
    xg, wg = 0.5 * (xg + 1.0), 0.5 * wg
    phi, ddphi = b.eval(xg, 0), b.eval(xg, 2)
    assert np.max(np.abs((phi * wg[:, None]).T @ phi - np.eye(n))) < 1e-12
    k4 = b.k**4
    gram2 = (ddphi * wg[:, None]).T @ ddphi
    assert np.max(np.abs(gram2 - np.diag(k4)) / np.sqrt(np.outer(k4, k4))) < 1e-12
    assert np.array_equal(b.stiffness(), k4)
    # phi^(d) scales as k^d max|phi|: each condition of each end, relative to that
    scale = np.max(np.abs(b.eval(np.linspace(0.0, 1.0, 2001))), axis=0)
    for x0, end in ((0.0, support(name).left), (1.0, support(name).right)):
        for d in END_CONDITIONS[end]:
            got = np.abs(b.eval(x0, d)) / (b.k**d * scale)
            assert np.all(got < 1e-9), (name, x0, end, d, got)
    # the exact phi_1(1) an entry states is that of its modes
    tip = support(name).tip_phi1
    if tip is not None:
        assert abs(b.values(1.0)[0] - tip) < 1e-12 * abs(tip)


def test_unknown_supports_and_bad_entries_are_refused():
    names = ", ".join(SUPPORTS)
    with pytest.raises(ValueError, match=f"boundary = 'free' is not one of {names}$"):
        support("free")
    with pytest.raises(ValueError, match="is not one of"):
        support(["clamped-free"])  # not a name (and not hashable): a ValueError too
    with pytest.raises(ValueError, match="boundary = 'free'"):
        bc.System(boundary="free")
    with pytest.raises(ValueError, match="support end 'glued' is not one of clamped, pinned"):
        Support(left="glued", right="free", modes="clamped-free", label="x")
    with pytest.raises(ValueError, match=r"Support\.loads must be None or a tuple"):
        Support(left="clamped", right="free", modes="clamped-free", label="x", loads="force")
    with pytest.raises(TypeError, match="feature = 'label' is not a boolean field"):
        require("clamped-free", "label", "x")


def test_refusals_name_the_supports_that_allow_the_thing():
    # the messages the solvers and the slow flow give today, derived from the registry
    for feature, reason in (("sensing", SENSING), ("slowflow", SLOWFLOW)):
        require("clamped-free", feature, reason)
        with pytest.raises(ValueError) as err:
            require("pinned-pinned", feature, reason)
        assert str(err.value) == (
            f"boundary = 'pinned-pinned': {reason} the cantilever (boundary = 'clamped-free') only"
        )
    assert describe(()) == "no support"
    with pytest.raises(ValueError, match=r"inextensible cantilever \(the closed-form modes of "
                       r"boundary = 'clamped-free'\)"):  # fmt: skip
        make_kernel(bc.System(boundary="pinned-pinned", formulation="large_amplitude"),
                    bc.Stationary(0.5))  # fmt: skip


def test_one_entry_is_all_a_new_support_takes(monkeypatch):
    """A copy of the cantilever under a new name, and a support that carries only a force."""
    copy = dataclasses.replace(
        SUPPORTS["clamped-free"], label="copied cantilever", sensing=False, formulations=("thesis",)
    )
    forced = dataclasses.replace(SUPPORTS["pinned-pinned"], label="force bridge", loads=("force",))
    monkeypatch.setattr(
        supports_module, "SUPPORTS", {**SUPPORTS, "copy-cantilever": copy, "force-only": forced}
    )
    system = bc.System(boundary="copy-cantilever", n_modes=4, formulation="thesis")
    assert supports("copy-cantilever") == ("clamped", "free")
    b = basis_for(system)
    ref = cantilever(4)
    assert b.kind == "copy-cantilever" and np.array_equal(b.k, ref.k)
    x = np.linspace(0.0, 1.0, 33)
    for d in range(4):
        assert np.array_equal(b.eval(x, d), ref.eval(x, d))
    assert b.closed_form and "copy-cantilever" in closed_form_kinds()
    with pytest.raises(ValueError, match="n_modes = 17"):
        make_basis("copy-cantilever", 17)  # the family's range
    # the kernel takes the closed form; a run is the cantilever's, number for number
    kw = dict(t_end=2.0, initial=bc.Initial(tip=1e-3, at=0.5))
    r = bc.simulate(system, bc.Stationary(0.5), **kw)
    r0 = bc.simulate(dataclasses.replace(system, boundary="clamped-free"), bc.Stationary(0.5), **kw)
    assert np.array_equal(r.t, r0.t) and np.array_equal(r.y, r0.y)
    assert r.config_sha256 != r0.config_sha256  # a different support, a different run
    # what the entry does not allow is refused, naming those that do
    with pytest.raises(ValueError, match=r"boundary = 'clamped-free'\)"):
        make_kernel(dataclasses.replace(system, formulation="large_amplitude"), bc.Stationary(0.5))
    with pytest.raises(ValueError, match=r"^boundary = 'copy-cantilever': the sensing"):
        require("copy-cantilever", "sensing", SENSING)
    with pytest.raises(
        ValueError,
        match=r"boundary = 'force-only' does not allow load = 'spring_mass'; these do: "
        r"clamped-free, pinned-pinned, clamped-clamped, clamped-pinned, copy-cantilever$",
    ):
        bc.System(boundary="force-only")
    assert basis_for(bc.System(boundary="force-only", load="force", n_modes=3)).n == 3


def test_an_entry_naming_no_family_of_modes_is_refused(monkeypatch):
    bad = dataclasses.replace(SUPPORTS["clamped-free"], modes="nope")
    monkeypatch.setattr(supports_module, "SUPPORTS", {**SUPPORTS, "bad-modes": bad})
    bc.System(boundary="bad-modes")  # the entry itself is a valid support name
    with pytest.raises(ValueError, match="names the modes 'nope', not one of clamped-free"):
        make_basis("bad-modes", 4)
