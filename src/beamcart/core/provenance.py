"""Where a file beamcart wrote came from: the one home of its provenance attributes.

Every JSON record, NetCDF file and figure beamcart writes says which beamcart wrote it, in the
same words:

* a JSON record starts with ``beamcart_version`` (:func:`record`); ``--force`` and the output
  folder rules recognise beamcart's folders by this key (:data:`VERSION_KEY`,
  :func:`beamcart.core.fileio.is_beamcart_folder`);
* a NetCDF file's global attributes start with ``Conventions = "CF-1.8"``, the CF
  description of the file (``title``, ``history``, ``source``, ``references``) and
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
    "REFERENCES",
    "SOFTWARE",
    "SOURCE",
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
#: What made the data of a NetCDF file unless its writer says otherwise (CF ``source``: the
#: model and its version).
SOURCE = (
    f"{SOFTWARE}: Galerkin model of a flexible cantilever beam carrying a traversing "
    "spring-mass cart (docs/model.md), integrated by explicit embedded Runge-Kutta"
)
#: What every NetCDF file cites (CF ``references``): the thesis the model comes from.
REFERENCES = (
    "Vibration Suppression in a Traversing Mass Cantilever Beam System, M.Sc.Eng. thesis "
    "(Control Engineering), Lakehead University; beamcart's docs/model.md for the model as "
    "implemented"
)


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


def netcdf_attrs(
    fields: Mapping[str, Any] | None = None,
    *,
    title: str,
    source: str = SOURCE,
    **more: Any,
) -> dict[str, Any]:
    """Return the global attributes of a NetCDF file: the CF ones, then :func:`record`.

    The CF 1.8 attributes (section 2.6) come first: ``Conventions``, ``title``, ``history``
    (``created by beamcart <version>``, with no date: a file's content depends on its inputs
    alone, so that a resumed sweep's table is identical to an uninterrupted one's and a
    script writes what the CLI writes), ``source`` and ``references`` (:data:`REFERENCES`).

    Parameters
    ----------
    fields : mapping, optional
        The file's own attributes.
    title : str
        What the file holds (CF ``title``).
    source : str
        What made its data (default :data:`SOURCE`, the full model).
    **more
        Further attributes, after ``fields``.

    Returns
    -------
    dict
    """
    return {
        "Conventions": CONVENTIONS,
        "title": title,
        "history": f"created by {SOFTWARE}",
        "source": source,
        "references": REFERENCES,
        **record(fields, **more),
    }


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
