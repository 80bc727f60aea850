"""Where a file beamcart wrote came from: the one home of its provenance attributes.

Every JSON record, NetCDF file and figure beamcart writes says which beamcart wrote it, in the
same words:

* a JSON record starts with ``beamcart_version`` (:func:`record`); ``--force`` and the output
  folder rules recognise beamcart's folders by this key (:data:`VERSION_KEY`,
  :func:`beamcart.core.fileio.is_beamcart_folder`);
* a NetCDF file's global attributes start with ``Conventions = "CF-1.8"`` and
  ``beamcart_version`` (:func:`netcdf_attrs`);
* a figure or movie carries ``Software = "beamcart <version>"`` (:data:`SOFTWARE`,
  :func:`image_metadata`), by which ``beamcart plot`` and ``beamcart animate`` tell their own
  files from a user's (:func:`made_by_beamcart`).

What a record adds about its inputs (the config, its hash, the SI scales) is the caller's:
``RunConfig.provenance_record`` for a run config.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .version import __version__

__all__ = [
    "CONVENTIONS",
    "SOFTWARE",
    "VERSION_KEY",
    "image_metadata",
    "made_by_beamcart",
    "netcdf_attrs",
    "record",
    "run_description",
]

#: The key of beamcart's version in every JSON record and NetCDF file it writes.
VERSION_KEY = "beamcart_version"
#: The CF conventions every NetCDF file follows.
CONVENTIONS = "CF-1.8"
#: Who wrote a file, as figures, movies and ``beamcart --version`` say it.
SOFTWARE = f"beamcart {__version__}"


def record(fields: Mapping[str, Any] | None = None, **more: Any) -> dict[str, Any]:
    """Return a JSON record: ``beamcart_version`` first, then ``fields`` and ``more`` in order.

    Parameters
    ----------
    fields : mapping, optional
        The record's own entries (may repeat ``beamcart_version``; the value is the same).
    **more
        Further entries, after ``fields``.

    Returns
    -------
    dict
    """
    return {VERSION_KEY: __version__, **(fields or {}), **more}


def netcdf_attrs(fields: Mapping[str, Any] | None = None, **more: Any) -> dict[str, Any]:
    """Return the global attributes of a NetCDF file: ``Conventions``, then :func:`record`.

    Parameters
    ----------
    fields : mapping, optional
        The file's own attributes.
    **more
        Further attributes, after ``fields``.

    Returns
    -------
    dict
    """
    return {"Conventions": CONVENTIONS, **record(fields, **more)}


def run_description(config_sha256: str) -> str:
    """Describe a figure or movie of one run by its hash: ``"config sha256 <hash>"``.

    Parameters
    ----------
    config_sha256 : str
        The run's canonical hash (``Result.config_sha256``).

    Returns
    -------
    str
    """
    return f"config sha256 {config_sha256}"


def image_metadata(description: str) -> dict[str, str]:
    """Return the PNG metadata of a figure: ``Software`` (:data:`SOFTWARE`) and ``Description``.

    Parameters
    ----------
    description : str
        What the figure shows (e.g. :func:`run_description`).

    Returns
    -------
    dict
        For ``savefig(..., metadata=...)``.
    """
    return {"Software": SOFTWARE, "Description": description}


def made_by_beamcart(software: str) -> bool:
    """Tell whether a file's ``Software`` (or movie comment) names beamcart as its writer.

    Parameters
    ----------
    software : str
        The text a file carries (:func:`image_metadata`, a movie's comment).

    Returns
    -------
    bool
    """
    return software.startswith(SOFTWARE.split()[0])
