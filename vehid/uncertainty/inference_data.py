"""A sampler's posterior as ArviZ InferenceData, and as a NetCDF file.

The samplers (``nuts`` and ``mcmc_emcee``) keep their post-tuning draws per chain in the
result's ``extras``:

* ``chains``: shape (C, D, p), physical units, theta order (``result.names``);
* ``sigma_chains`` (when σ was sampled): shape (C, D), m/s²;
* ``sample_stats``: per-draw sampler statistics, each of shape (C, D), under ArviZ's names
  (``lp``, ``diverging``, ``tree_depth``, ``step_size``, ``energy``, ...).

For emcee every walker of every ensemble is one chain (as ArviZ's own ``from_emcee`` does);
the walkers of one ensemble are not independent, so ArviZ's R-hat over them is not the one
the strategy reports (its split R-hat over ensembles).

ArviZ is optional (the ``nuts`` extra) and imported only here. NetCDF files are written with
the ``h5netcdf`` engine, which ArviZ 0.x itself depends on.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._optional import require
from .._validation import as_finite_array, check_path
from ..problem.result import IdentificationResult

__all__ = ["inference_data", "to_netcdf"]


def inference_data(result: IdentificationResult) -> Any:
    """The posterior draws of a sampler's result as ArviZ InferenceData.

    Parameters
    ----------
    result : IdentificationResult
        From ``nuts`` or ``mcmc_emcee`` (anything with ``extras["chains"]``, module notes).

    Returns
    -------
    arviz.InferenceData
        Group ``posterior``: one variable per parameter name (dims ``chain``, ``draw``; SI
        units), plus ``sigma`` (m/s²) when σ was sampled. Group ``sample_stats``: the
        sampler's per-draw statistics. Attributes: ``strategy``, ``nfev``, ``wall_time``,
        ``success``, ``message``.

    Raises
    ------
    ValueError
        For a result that is not an IdentificationResult, has no ``extras["chains"]``, or
        whose chains do not match its parameter names.
    """
    if not isinstance(result, IdentificationResult):
        raise ValueError(
            f"result must be a vehid.IdentificationResult, got {type(result).__name__}"
        )
    if "chains" not in result.extras:
        raise ValueError(
            f"result of strategy {result.strategy!r} has no per-chain posterior draws "
            "(extras['chains']); only the samplers (nuts, mcmc_emcee) keep them"
        )
    names = list(result.names)
    chains = as_finite_array("extras['chains']", result.extras["chains"], ndim=3)
    if chains.shape[2] != len(names):
        raise ValueError(
            f"extras['chains'] must have shape (chains, draws, {len(names)}) for the parameter "
            f"names {names}, got {chains.shape}"
        )
    az = require("arviz", "nuts")
    posterior = {name: chains[..., i] for i, name in enumerate(names)}
    if "sigma_chains" in result.extras:
        posterior["sigma"] = as_finite_array(
            "extras['sigma_chains']", result.extras["sigma_chains"], shape=chains.shape[:2]
        )
    stats = {
        k: np.asarray(v) for k, v in result.extras.get("sample_stats", {}).items()
        if np.shape(v) == chains.shape[:2]
    }
    attrs = {
        "strategy": result.strategy,
        "nfev": int(result.nfev),
        "wall_time": float(result.wall_time),
        "success": int(result.success),
        "message": result.message,
    }
    return az.from_dict(posterior=posterior, sample_stats=stats or None, attrs=attrs)


def to_netcdf(result: IdentificationResult, path: Any) -> Path:
    """Write :func:`inference_data` of ``result`` to a NetCDF-4 file.

    Parameters
    ----------
    result : IdentificationResult
        From ``nuts`` or ``mcmc_emcee``.
    path : str or os.PathLike
        File to write (overwritten); its folder must exist. Read it back with
        ``arviz.from_netcdf(path)``.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        As :func:`inference_data`; for a path that is not a str or PathLike, or whose folder
        does not exist.
    """
    out = Path(check_path(path))
    if not out.parent.is_dir():
        raise ValueError(f"path's folder {str(out.parent)!r} does not exist (path {str(out)!r})")
    inference_data(result).to_netcdf(str(out), engine="h5netcdf")
    return out
