"""The controller registry: every controller kind a config accepts, by ``kind``.

Last module of ``beamcart.control``: it imports each controller class, so :data:`CONTROLLERS`
is complete as soon as ``beamcart.control`` is imported (``import beamcart`` does).
"""

from __future__ import annotations

from .controllers import ConstantGains, InternalResonanceController
from .response import ResponseTunedController

__all__ = ["CONTROLLERS", "register_controller"]


#: Controllers the config can build, by ``kind``: the one registry, complete on import (every
#: kind of this subpackage is listed here). A user's own class joins it with
#: :func:`register_controller`.
CONTROLLERS: dict[str, type] = {
    cls.kind: cls for cls in (ConstantGains, InternalResonanceController, ResponseTunedController)
}


def register_controller(cls: type) -> type:
    """Add a controller class to :data:`CONTROLLERS` under its ``kind`` (idempotent).

    Parameters
    ----------
    cls : type
        A controller class with a ``kind`` class attribute and a ``to_dict`` method.

    Returns
    -------
    type
        ``cls`` (usable as a decorator).

    Raises
    ------
    ValueError
        If ``cls`` has no ``kind`` or another class is registered under it.
    """
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"{cls!r} has no string class attribute 'kind'")
    old = CONTROLLERS.get(kind)
    same = old is not None and (old.__module__, old.__qualname__) == (
        cls.__module__,
        cls.__qualname__,
    )  # a reloaded module registers its class again
    if old is not None and not same:
        raise ValueError(f"controller kind {kind!r} is already registered by {old!r}")
    CONTROLLERS[kind] = cls
    return cls
