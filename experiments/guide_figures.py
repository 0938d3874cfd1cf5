"""The figures and tables of ``docs/guide.md`` that the standard report does not draw.

Two groups:

* **No database needed** (a few seconds): the paper's reported errors for Cases 2–5 beside
  the Cramér–Rao bound of the same configuration (:func:`paper_vs_crlb_table`,
  :func:`plot_paper_vs_crlb`), and the sensor-placement study, Table 6 against D-optimal
  layouts (:func:`single_station_table`, :func:`placement_table`,
  :func:`plot_sensor_placement`).
* **From the guide's results databases** (``experiments/specs/guide_*.toml``): the method
  comparison across noise levels (:func:`noise_table`, :func:`plot_rmse_over_crlb`, and the
  report's accuracy-vs-cost and error-vs-noise figures with the per-level scenarios merged),
  interval coverage (:func:`plot_coverage`) and RMSE against the bound per station layout
  (:func:`plot_stations`).

Command line (from the repository root)::

    python -m vehid.experiments.guide_figures --out docs/figures \\
        [--noise-db /tmp/guide/guide_noise.db] [--bound-db /tmp/guide/guide_bound.db] \\
        [--coverage-db /tmp/guide/guide_coverage.db] \\
        [--stations-db /tmp/guide/guide_stations.db] [--tables DIR]

Every table is printed as Markdown on stdout (and written as CSV, Markdown and LaTeX into
``--tables`` if given); every figure is a PNG in ``--out``.

Merged labels: the guide's noise spec has one scenario per noise level (``case3_05``, ...) and
one Kalman-filter variant per level (``ekf_05`` is the EKF told the noise is 5 %), because a
spec cannot tie a strategy option to the condition. :func:`merge_level_labels` strips the
``_NN`` suffix from both so a method keeps one name and colour across the levels.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import vehid
from vehid._output import atomic_path
from vehid.placement import candidate_grid

__all__ = [
    "PARAMETER_MARKERS",
    "bound_table",
    "build",
    "coverage_table",
    "main",
    "merge_level_labels",
    "noise_table",
    "paired_table",
    "paper_distance_summary",
    "paper_distance_table",
    "paper_summary",
    "paper_vs_crlb_table",
    "paper_wide_table",
    "placement_table",
    "plot_accuracy_cost",
    "plot_bound",
    "plot_coverage",
    "plot_paper_vs_crlb",
    "plot_rmse_over_crlb",
    "plot_sensor_placement",
    "plot_stations",
    "single_station_table",
    "stations_table",
]

#: Marker of each parameter kind in the scatter figures.
PARAMETER_MARKERS = {"M1": "o", "M2": "s", "c": "^", "k": "D"}
#: Resolution of the PNGs (keeps each well under 150 KB).
DPI = 100
_LEVEL_SUFFIX = re.compile(r"_\d{2}$")


def _plt() -> Any:
    from vehid._optional import require

    require("matplotlib", "experiments")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pd() -> Any:
    from vehid._optional import require

    require("pandas", "experiments")
    import pandas as pd

    return pd


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    plt = _plt()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    return p


def _kind(name: str) -> str:
    """Parameter kind of a name such as ``M1_2`` -> ``M1``."""
    return name.split("_")[0]


def _check_level(noise: Any) -> float:
    try:
        value = float(noise)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"noise must be a fraction in (0, 1), got {noise!r}") from exc
    if not 0.0 < value < 1.0:
        raise ValueError(f"noise must be a fraction in (0, 1), got {noise!r}")
    return value


# ------------------------------------------------------------------ paper vs CRLB
def paper_vs_crlb_table(cases: Sequence[int] = (2, 3, 4, 5)) -> Any:
    """The paper's identified values for noisy conditions beside the Cramér–Rao bound.

    Parameters
    ----------
    cases : sequence of int
        Paper cases with noise (2..5).

    Returns
    -------
    pandas.DataFrame
        One row per condition and parameter: ``case``, ``table`` (the paper's table),
        ``condition``, ``noise`` (fraction), ``stations`` (text, m), ``parameter``, ``true``,
        ``paper`` (identified value printed in the paper), ``paper_err`` (%, eq. 34 recomputed),
        ``crlb`` (% relative std bound of the configuration at its noise level) and
        ``err_over_crlb``. Several labels share one printed result (Case 2 pop=30, Case 3 5 %
        and Case 4 one station 5 % are the same run): ``duplicate_of`` names the first
        condition with the same values (empty otherwise) and ``result_id`` the first such
        condition of every row (its own label when it is the first).
    """
    from .reproduce import condition_crlb, conditions

    pd = _pd()
    rows: list[dict[str, Any]] = []
    seen: dict[tuple[float, ...], str] = {}
    for case in cases:
        if case not in (2, 3, 4, 5):
            raise ValueError(f"cases must be paper cases with noise (2..5), got {case!r}")
        truth = vehid.paper_case(case).scenario.theta()
        names = vehid.ParameterSpace.names_for(truth.size)
        for cond in conditions(case):
            paper = cond.paper
            if paper is None or cond.noise <= 0.0:
                continue
            bound = condition_crlb(cond)
            key = (cond.noise, *cond.stations, *paper.values)
            first = seen.setdefault(key, f"case {case} {cond.label}")
            dup = "" if first == f"case {case} {cond.label}" else first
            for i, name in enumerate(names):
                err = abs(paper.values[i] - truth[i]) / truth[i] * 100.0
                rows.append({
                    "case": case,
                    "table": paper.table,
                    "condition": cond.label,
                    "noise": cond.noise,
                    "stations": ", ".join(f"{x:g}" for x in cond.stations),
                    "parameter": name,
                    "true": float(truth[i]),
                    "paper": float(paper.values[i]),
                    "paper_err": err,
                    "crlb": float(bound[i]),
                    "err_over_crlb": err / float(bound[i]),
                    "duplicate_of": dup,
                    "result_id": first,
                })
    return pd.DataFrame(rows)


def paper_wide_table(table: Any) -> Any:
    """:func:`paper_vs_crlb_table` with one row per condition and vehicle.

    Returns
    -------
    pandas.DataFrame
        ``case``, ``condition``, ``vehicle``, then per parameter kind ``<kind> err/CRLB %``
        as text ``"paper error / bound"`` (both %), and ``max ratio`` (largest paper error ÷
        CRLB of the row).
    """
    pd = _pd()
    rows = []
    for (case, cond), g in table.groupby(["case", "condition"], sort=False):
        n_veh = len(g) // 4
        for v in range(n_veh):
            part = g.iloc[4 * v : 4 * v + 4]
            row: dict[str, Any] = {"case": int(case), "condition": cond, "vehicle": v + 1}
            for _, r in part.iterrows():
                row[f"{_kind(r['parameter'])} err/CRLB %"] = (
                    f"{r['paper_err']:.2f} / {r['crlb']:.2f}"
                )
            row["max ratio"] = float(part["err_over_crlb"].max())
            rows.append(row)
    return pd.DataFrame(rows)


def _distinct_conditions(cases: Sequence[int]) -> list[Any]:
    """Paper conditions with noise whose reported values are not a repeat of an earlier one."""
    from .reproduce import conditions

    seen: set[tuple[Any, ...]] = set()
    out = []
    for case in cases:
        for cond in conditions(case):
            paper = cond.paper
            if paper is None or cond.noise <= 0.0:
                continue
            key = (cond.noise, cond.stations, paper.values)
            if key not in seen:
                seen.add(key)
                out.append(cond)
    return out


def paper_distance_table(cases: Sequence[int] = (3, 4, 5)) -> Any:
    """How far each reported result lies from the truth in the metric of the bound.

    For a reported θ̂ let δ = ln θ̂ − ln θ and F the Fisher information (log-parameters) of the
    configuration. ``d² = δᵀ F δ`` is the squared Mahalanobis distance; for an efficient
    unbiased estimator it follows χ² with p degrees of freedom (mean p), whatever the
    correlations between the parameters. Along the unit eigenvectors v_i of F (eigenvalues λ_i
    ascending) the standardised components ``z_i = sqrt(λ_i) v_iᵀ δ`` are then independent
    standard normals.

    Parameters
    ----------
    cases : sequence of int
        Paper cases with noise; Case 2 is left out by default (eight results of one
        configuration, probably one noisy record) and repeats of an earlier result are skipped.

    Returns
    -------
    pandas.DataFrame
        ``case``, ``condition``, ``p``, ``d2``, ``chi2_cdf`` (P(χ²_p <= d²): under the model a
        uniform number; small means "closer to the truth than the noise allows"), and
        ``z_weakest`` .. : |z_i| along the eigen-directions, weakest first (one-vehicle
        cases: ``z1`` .. ``z4``; Case 5: ``z1`` .. ``z12``).
    """
    from scipy.stats import chi2

    pd = _pd()
    rows = []
    for cond in _distinct_conditions(cases):
        pc = vehid.paper_case(cond.case)
        truth = pc.scenario.theta()
        scenario = pc.scenario.replace(stations=cond.stations)
        fisher = vehid.fisher_information(scenario, noise_level=cond.noise)
        lam, vec = np.linalg.eigh(fisher)
        assert cond.paper is not None
        delta = np.log(np.asarray(cond.paper.values) / truth)
        d2 = float(delta @ fisher @ delta)
        z = np.abs(vec.T @ delta) * np.sqrt(lam)
        row: dict[str, Any] = {
            "case": cond.case, "condition": cond.label, "p": truth.size, "d2": d2,
            "chi2_cdf": float(chi2.cdf(d2, truth.size)),
        }
        row.update({f"z{i + 1}": float(v) for i, v in enumerate(z)})
        rows.append(row)
    return pd.DataFrame(rows)


def paper_distance_summary(dist: Any) -> Any:
    """Totals of :func:`paper_distance_table`: Σ d² against χ² with Σ p degrees of freedom, and
    the RMS of the standardised error along each eigen-direction of the one-vehicle cases.

    Returns
    -------
    pandas.DataFrame
        One row ``all`` (``n`` conditions, ``sum_d2``, ``dof``, ``chi2_cdf`` = P(χ²_dof <=
        Σ d²), meaningful if the conditions' noise records were independent) and, for the
        one-vehicle conditions, rows ``z1 (weakest)`` .. ``z4 (strongest)`` with ``rms``
        (1 for an efficient unbiased estimator).
    """
    from scipy.stats import chi2

    pd = _pd()
    dof = int(dist["p"].sum())
    total = float(dist["d2"].sum())
    rows: list[dict[str, Any]] = [{
        "quantity": "all", "n": len(dist), "sum_d2": total, "dof": dof,
        "chi2_cdf": float(chi2.cdf(total, dof)), "rms": math.nan,
    }]
    one = dist[dist["p"] == 4]
    labels = ["z1 (weakest)", "z2", "z3", "z4 (strongest)"]
    for i, label in enumerate(labels):
        v = one[f"z{i + 1}"].to_numpy(dtype=float)
        rows.append({
            "quantity": label, "n": int(v.size), "sum_d2": math.nan, "dof": math.nan,
            "chi2_cdf": math.nan, "rms": float(np.sqrt(np.mean(v**2))),
        })
    return pd.DataFrame(rows)


def paper_summary(table: Any) -> Any:
    """Per parameter kind, one reported value per configuration: how far below the bound.

    Case 2 is left out: its eight results share one configuration (5 %, one station at 60 m)
    with Case 3's first and probably one noisy record, so they are not independent draws;
    Case 4's repeats of Case 3 results are dropped (``duplicate_of``). What remains is one
    result per (noise level, layout): Case 3 (5), Case 4 (12 new) and Case 5 (2).

    Returns
    -------
    pandas.DataFrame
        ``kind``, ``n`` (reported values), ``median_ratio`` (median paper error ÷ CRLB),
        ``below_0.1`` (count with ratio < 0.1), ``expected_below_0.1`` (what an efficient
        unbiased estimator gives: n · P(|Z| < 0.1) with Z standard normal, 0.080 n) and
        ``p_value``: binomial probability of at least that many below 0.1 under that model
        *if* the configurations' noise records were independent (the paper does not say).
    """
    from scipy.stats import binom, norm

    pd = _pd()
    uniq = table[table["case"] != 2].drop_duplicates(["result_id", "parameter"])
    p0 = float(2.0 * norm.cdf(0.1) - 1.0)
    out = []
    for kind in PARAMETER_MARKERS:
        sub = uniq[uniq["parameter"].map(_kind) == kind]
        r = sub["err_over_crlb"].to_numpy(dtype=float)
        k = int(np.sum(r < 0.1))
        out.append({
            "kind": kind,
            "n": int(r.size),
            "median_ratio": float(np.median(r)),
            "below_0.1": k,
            "expected_below_0.1": p0 * r.size,
            "p_value": float(binom.sf(k - 1, r.size, p0)),
        })
    return pd.DataFrame(out)


def plot_paper_vs_crlb(table: Any, path: str | os.PathLike[str]) -> Path:
    """Paper's error (%) against the CRLB (%) of the same configuration, log-log.

    One marker per distinct reported value (duplicates dropped), shape by parameter kind,
    colour by case; the lines ``error = CRLB`` and ``error = 0.1 CRLB``. An efficient unbiased
    estimator's errors scatter around the first line (|error| / CRLB is half-normal, median
    0.67); only 8 % of them fall below the second.
    """
    plt = _plt()
    uniq = table[table["duplicate_of"] == ""]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    cmap = plt.get_cmap("tab10")
    cases = sorted(set(int(c) for c in uniq["case"]))
    for ci, case in enumerate(cases):
        for kind, marker in PARAMETER_MARKERS.items():
            sub = uniq[(uniq["case"] == case) & (uniq["parameter"].map(_kind) == kind)]
            if sub.empty:
                continue
            ax.scatter(sub["crlb"], np.maximum(sub["paper_err"], 1e-3), marker=marker,
                       color=cmap(ci), s=28, alpha=0.8, edgecolor="k", linewidth=0.3)
    lo, hi = 0.1, 40.0
    xs = np.array([lo, hi])
    ax.plot(xs, xs, "k-", lw=1, label="error = CRLB")
    ax.plot(xs, 0.1 * xs, "k--", lw=1, label="error = 0.1 CRLB")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(1e-3, hi)
    ax.set_xlabel("Cramér–Rao bound on the relative std (%)")
    ax.set_ylabel("paper's reported error (%)")
    handles = [plt.Line2D([], [], color=cmap(i), marker="o", ls="", label=f"case {c}")
               for i, c in enumerate(cases)]
    handles += [plt.Line2D([], [], color="gray", marker=m, ls="", label=k)
                for k, m in PARAMETER_MARKERS.items()]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=7, ncol=2, loc="upper left")
    ax.set_title("Paper's errors (Tables 4, 5, 7, 9) vs the bound", fontsize=10)
    ax.grid(True, which="both", alpha=0.2)
    return _save(fig, path)


# ------------------------------------------------------------------ sensor placement
def _case_scenario(case: int) -> vehid.Scenario:
    if case not in (4, 5):
        raise ValueError(f"case must be 4 (one vehicle) or 5 (three vehicles), got {case!r}")
    pc = vehid.paper_case(case)
    return pc.scenario.replace(stations=pc.station_layouts[0])


def single_station_table(case: int = 4, noise: float = 0.10) -> Any:
    """CRLB of every one-station layout on the 2 m candidate grid, σ fixed.

    σ is eq. (27) at ``noise`` for the record of the case's first Table 6 layout (fixed for
    every position, like one accelerometer moved along the bridge).

    Returns
    -------
    pandas.DataFrame
        ``x`` (m), one column per parameter (% relative std bound), ``logdet``.
    """
    pd = _pd()
    level = _check_level(noise)
    scenario = _case_scenario(case)
    grid = candidate_grid(scenario)
    scores = vehid.compare_layouts(scenario, [[float(x)] for x in grid], level)
    names = vehid.ParameterSpace.names_for(4 * scenario.n_vehicles)
    rows = []
    for s in scores:
        row: dict[str, Any] = {"x": s.layout[0]}
        row.update({n: 100.0 * float(v) for n, v in zip(names, s.relative_std, strict=True)})
        row["logdet"] = s.logdet
        rows.append(row)
    return pd.DataFrame(rows)


def placement_table(
    case: int = 4,
    noise: float = 0.10,
    ks: Sequence[int] | None = None,
    min_separation: float = 6.0,
) -> Any:
    """Table 6 layouts against D-optimal ones, under both σ rules.

    Parameters
    ----------
    case : {4, 5}
        One vehicle (Case 4) or the three-vehicle convoy (Case 5).
    noise : float
        Eq. (27) noise level (fraction).
    ks : sequence of int, optional
        Numbers of stations; default the case's Table 6 layouts (Case 4: 1, 2, 3, 4, 6;
        Case 5: 2, 6).
    min_separation : float
        Smallest distance between two D-optimal stations, m (Table 6 spaces its stations at
        least 12 m apart; without a separation the optimum stacks sensors side by side).

    Returns
    -------
    pandas.DataFrame
        One row per (sigma_mode, k, layout kind): ``sigma_mode``, ``k``, ``layout``
        (``"Table 6"`` or ``"D-optimal"``), ``stations`` (text), ``logdet``, ``gm_crlb``
        (``100 exp(-logdet / 2p)``, the D-criterion as a relative std: the geometric mean of
        the bound ellipsoid's semi-axes, %; what the D-optimal layout minimises), ``max_crlb``
        (largest relative-std bound over the parameters, %), ``weakest`` (its parameter) and
        ``crlb`` (the bound of every parameter, %, as text).
    """
    pd = _pd()
    level = _check_level(noise)
    scenario = _case_scenario(case)
    pc = vehid.paper_case(case)
    layouts = {len(lay): lay for lay in pc.station_layouts}
    ks = tuple(layouts) if ks is None else tuple(int(k) for k in ks)
    names = vehid.ParameterSpace.names_for(4 * scenario.n_vehicles)
    rows = []
    for mode in ("fixed", "per_layout"):
        for k in ks:
            opt = vehid.optimal_stations(scenario, k, level, sigma_mode=mode,
                                         min_separation=min_separation)
            entries = [("D-optimal", opt.stations, opt.logdet, opt.relative_std)]
            if k in layouts:
                (paper,) = opt.compare([layouts[k]])
                entries.insert(0, ("Table 6", paper.layout, paper.logdet, paper.relative_std))
            for kind, stations, logdet, rel in entries:
                i = int(np.argmax(rel))
                rows.append({
                    "sigma_mode": mode,
                    "k": k,
                    "layout": kind,
                    "stations": ", ".join(f"{x:g}" for x in stations),
                    "logdet": float(logdet),
                    "gm_crlb": 100.0 * math.exp(-float(logdet) / (2.0 * len(names))),
                    "max_crlb": 100.0 * float(rel[i]),
                    "weakest": names[i],
                    "crlb": " ".join(f"{100.0 * v:.2g}" for v in rel),
                })
    return pd.DataFrame(rows)


def plot_sensor_placement(
    single: Any, placements: Sequence[tuple[str, Any]], path: str | os.PathLike[str],
    supports: Sequence[float] = (0.0, 36.0, 84.0, 120.0),
) -> Path:
    """Left: CRLB of one station along the bridge. Right: the D-criterion vs stations.

    Parameters
    ----------
    single : DataFrame
        :func:`single_station_table` output.
    placements : sequence of (title, DataFrame)
        :func:`placement_table` outputs (one line pair per σ rule).
    path : path
        PNG to write.
    supports : sequence of float
        Support positions drawn as vertical lines, m.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 1 + len(placements), figsize=(4.0 * (1 + len(placements)), 3.3))
    ax = axes[0]
    for name in [c for c in single.columns if c not in ("x", "logdet")]:
        ax.plot(single["x"], single[name], label=name, lw=1.4)
    for s in supports:
        ax.axvline(s, color="k", lw=0.6, alpha=0.5)
    ax.set_yscale("log")
    ax.set_xlabel("station position x (m)")
    ax.set_ylabel("CRLB relative std (%)")
    ax.set_title("one station, σ fixed (case 4, 10 %)", fontsize=9)
    ax.grid(True, which="both", alpha=0.2)
    ax.legend(fontsize=7)
    styles = {("Table 6", "fixed"): ("C0", "-", "o"), ("D-optimal", "fixed"): ("C0", "--", "s"),
              ("Table 6", "per_layout"): ("C3", "-", "o"),
              ("D-optimal", "per_layout"): ("C3", "--", "s")}
    for ax, (title, table) in zip(axes[1:], placements, strict=True):
        for (kind, mode), (color, ls, marker) in styles.items():
            sub = table[(table["layout"] == kind) & (table["sigma_mode"] == mode)]
            if sub.empty:
                continue
            ax.plot(sub["k"], sub["gm_crlb"], ls=ls, marker=marker, color=color,
                    label=f"{kind}, σ {mode.replace('_', '-')}")
        ax.set_xlabel("number of stations")
        ax.set_ylabel("(det F)^(-1/2p): geometric-mean bound (%)")
        ax.set_title(title, fontsize=9)
        ax.set_xticks(sorted(set(int(k) for k in table["k"])))
        ax.grid(True, alpha=0.2)
        ax.legend(fontsize=7)
    return _save(fig, path)


# ------------------------------------------------------------------ from the databases
def merge_level_labels(df: Any) -> Any:
    """Strip a trailing ``_NN`` (noise level in %) from the scenario and strategy labels."""
    out = df.copy()
    for col in ("scenario", "strategy"):
        out[col] = out[col].map(lambda s: _LEVEL_SUFFIX.sub("", str(s)))
    return out


def _accuracy(db: str | os.PathLike[str]) -> tuple[Any, Any]:
    from .report import accuracy_table, fisher_crlb, load_runs

    df = merge_level_labels(load_runs(db))
    # fisher_crlb returns an ndarray, which report.CrlbProvider's Sequence[float] does not name
    provider: Any = fisher_crlb
    return df, accuracy_table(df, provider)


def noise_table(df: Any, acc: Any) -> Any:
    """Per noise level and strategy: RMSE ÷ CRLB per parameter, accuracy and cost.

    Returns
    -------
    pandas.DataFrame
        ``noise`` (%), ``strategy``, ``runs``, ``<param> rmse/crlb`` per parameter,
        ``max_err_median`` (%), ``nfev_median``, ``wall_median_s``, ``converged`` (fraction of
        runs the strategy itself reported as successful).
    """
    pd = _pd()
    rows = []
    for (noise, strat), g in df.groupby(["noise", "strategy"], sort=False):
        ok = g[~g["failed"]]
        row: dict[str, Any] = {"noise": 100.0 * float(noise), "strategy": strat, "runs": len(g)}
        a = acc[(acc["noise"] == noise) & (acc["strategy"] == strat)]
        for _, r in a.iterrows():
            row[f"{r['parameter']} rmse/crlb"] = float(r["rmse_over_crlb"])
        row.update(
            max_err_median=float(ok["max_error"].median()),
            nfev_median=float(ok["nfev"].median()),
            wall_median_s=float(ok["wall_time"].median()),
            converged=float(ok["success"].mean()),
        )
        rows.append(row)
    return pd.DataFrame(rows).sort_values(["noise"], kind="stable").reset_index(drop=True)


def paired_table(df: Any, reference: str = "ls") -> Any:
    """Each strategy against ``reference`` on the same noisy records (common random numbers).

    Returns
    -------
    pandas.DataFrame
        Per scenario, layout, noise level and strategy: ``pairs`` (records both solved),
        ``max_rel_diff`` (largest |θ̂ / θ̂_ref − 1| over parameters and records),
        ``cost_excess_min`` / ``cost_excess_max`` (final cost ÷ the reference's final cost,
        minus 1; negative means the strategy found a better fit than the reference) and
        ``better_fits`` (records with a cost ratio below 1 − 1e-6).
    """
    pd = _pd()
    if reference not in set(df["strategy"]):
        raise ValueError(f"reference strategy {reference!r} is not in the runs")
    ok = df[~df["failed"]]
    rows = []
    for key, g in ok.groupby(["scenario", "n_stations", "stations", "noise"], sort=False):
        ref = g[g["strategy"] == reference].set_index("seed_index")
        for strat, s in g.groupby("strategy", sort=False):
            if strat == reference:
                continue
            s = s.set_index("seed_index")
            common = s.index.intersection(ref.index)
            if common.empty:
                continue
            est = np.array(list(s.loc[common, "estimate"]), dtype=float)
            est_ref = np.array(list(ref.loc[common, "estimate"]), dtype=float)
            ratio = (s.loc[common, "fun"] / ref.loc[common, "fun"]).to_numpy(dtype=float)
            rows.append({
                "scenario": key[0], "stations": key[2], "noise": 100.0 * float(key[3]),
                "strategy": strat, "pairs": int(common.size),
                "max_rel_diff": float(np.max(np.abs(est / est_ref - 1.0))),
                "cost_excess_min": float(np.min(ratio) - 1.0),
                "cost_excess_max": float(np.max(ratio) - 1.0),
                "better_fits": int(np.sum(ratio < 1.0 - 1e-6)),
            })
    return pd.DataFrame(rows)


def plot_rmse_over_crlb(acc: Any, path: str | os.PathLike[str]) -> Path:
    """RMSE ÷ CRLB against the noise level, one panel per parameter, one line per strategy.

    1 is the best an unbiased estimator can do; a method that finds the global least-squares
    optimum sits near 1 (within the sampling spread of an RMSE over n seeds, about
    1 ± 1/sqrt(2 n)).
    """
    plt = _plt()
    params = list(dict.fromkeys(acc["parameter"]))
    strategies = list(dict.fromkeys(acc["strategy"]))
    cmap = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, len(params), figsize=(3.3 * len(params), 3.4), squeeze=False)
    for ax, par in zip(axes[0], params, strict=True):
        for i, strat in enumerate(strategies):
            sub = acc[(acc["parameter"] == par) & (acc["strategy"] == strat)].sort_values("noise")
            ax.plot(100.0 * sub["noise"], sub["rmse_over_crlb"], "o-", color=cmap(i % 10),
                    label=strat, ms=4)
        n = int(acc["n"].max())
        ax.axhspan(1.0 - 1.0 / math.sqrt(2 * n), 1.0 + 1.0 / math.sqrt(2 * n), color="k",
                   alpha=0.08)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("noise level (%)")
        ax.set_title(par, fontsize=9)
        ax.grid(True, which="both", alpha=0.2)
    axes[0][0].set_ylabel("RMSE ÷ CRLB")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Accuracy relative to the Cramér–Rao bound (case 3, 1 station)", fontsize=10)
    return _save(fig, path)


def plot_accuracy_cost(df: Any, path: str | os.PathLike[str], max_cols: int = 2) -> Path:
    """Max error (%) against forward evaluations, one panel per noise level (``max_cols``
    per row): every run faint, each strategy's median bold with interquartile bars."""
    plt = _plt()
    levels = sorted(set(float(v) for v in df["noise"]))
    strategies = list(dict.fromkeys(df["strategy"]))
    cmap = plt.get_cmap("tab10")
    cols = min(max_cols, len(levels))
    rows = math.ceil(len(levels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.4 * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[len(levels):]:
        ax.set_visible(False)
    ok = df[~df["failed"]]
    for ax, level in zip(flat, levels, strict=False):
        sub = ok[ok["noise"] == level]
        for i, strat in enumerate(strategies):
            s = sub[sub["strategy"] == strat]
            if s.empty:
                continue
            x = s["nfev"].to_numpy(dtype=float)
            y = np.maximum(s["max_error"].to_numpy(dtype=float), 1e-6)
            ax.scatter(x, y, s=8, alpha=0.25, color=cmap(i % 10))
            xm, ym = float(np.median(x)), float(np.median(y))
            xerr = np.abs(np.percentile(x, [25, 75]) - xm)[:, None]
            yerr = np.abs(np.percentile(y, [25, 75]) - ym)[:, None]
            ax.errorbar(xm, ym, xerr=xerr, yerr=yerr, fmt="o", ms=6, color=cmap(i % 10),
                        capsize=3, label=strat)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("forward evaluations")
        ax.set_ylabel("max parameter error (%)")
        ax.set_title(f"noise {100 * level:g} %", fontsize=9)
        ax.grid(True, which="both", alpha=0.2)
    flat[0].legend(fontsize=7, ncol=2)
    fig.suptitle("Accuracy vs cost, case 3 (one vehicle, one station), 20 seeds", fontsize=10)
    return _save(fig, path)


def bound_table(acc: Any) -> Any:
    """RMSE, bias and CRLB per noise level and parameter (one strategy's accuracy table)."""
    cols = ["noise", "strategy", "parameter", "n", "bias", "rmse", "crlb", "rmse_over_crlb"]
    out = acc[cols].copy()
    out["noise"] = 100.0 * out["noise"]
    return out.reset_index(drop=True)


def plot_bound(acc: Any, path: str | os.PathLike[str]) -> Path:
    """Left: RMSE (markers) and CRLB (lines) per parameter against the noise level. Right:
    RMSE ÷ CRLB with the ±1/sqrt(2 n) sampling band around 1."""
    plt = _plt()
    params = list(dict.fromkeys(acc["parameter"]))
    cmap = plt.get_cmap("tab10")
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9.6, 3.6))
    for i, par in enumerate(params):
        sub = acc[acc["parameter"] == par].sort_values("noise")
        x = 100.0 * sub["noise"].to_numpy(dtype=float)
        ax0.plot(x, sub["crlb"], "-", color=cmap(i), lw=1.2)
        ax0.plot(x, sub["rmse"], PARAMETER_MARKERS[_kind(par)], color=cmap(i), label=par, ms=5)
        ax1.plot(x, sub["rmse_over_crlb"], PARAMETER_MARKERS[_kind(par)] + "-", color=cmap(i),
                 label=par, ms=5)
    n = int(acc["n"].min())
    ax1.axhspan(1.0 - 1.0 / math.sqrt(2 * n), 1.0 + 1.0 / math.sqrt(2 * n), color="k",
                alpha=0.08, label=f"1 sd of an RMSE over n = {n}: ±1/√(2n)")
    ax1.axhline(1.0, color="k", lw=0.8)
    ax0.set_xscale("log")
    ax0.set_yscale("log")
    ax1.set_xscale("log")
    for ax in (ax0, ax1):
        ax.set_xlabel("noise level (%)")
        ax.grid(True, which="both", alpha=0.2)
        ax.legend(fontsize=7)
    ax0.set_ylabel("RMSE (markers), CRLB (lines), %")
    ax1.set_ylabel("RMSE ÷ CRLB")
    strat = ", ".join(dict.fromkeys(acc["strategy"]))
    fig.suptitle(f"Case 3, {strat}: accuracy against the bound", fontsize=10)
    return _save(fig, path)


def coverage_table(df: Any, acc: Any) -> Any:
    """Coverage of the 90 % intervals per strategy and parameter.

    Parameters
    ----------
    df : DataFrame
        The runs (:func:`vehid.experiments.report.load_runs`), for the interval widths.
    acc : DataFrame
        Their accuracy table with a ``crlb`` column.

    Returns
    -------
    pandas.DataFrame
        ``strategy``, ``parameter``, ``n_intervals``, ``coverage90`` with its Clopper–Pearson
        bounds ``coverage_lo`` / ``coverage_hi``, ``rmse_over_crlb``, ``width_over_crlb``
        (mean relative interval width ÷ (2 · 1.645 · CRLB): 1 for an interval as narrow as
        the bound allows), ``covered`` (count), the binomial 95 % region of a calibrated method
        ``accept_lo`` .. ``accept_hi`` (``scipy.stats.binom.interval(0.95, n, 0.9)``) and
        ``calibrated`` (count inside it).
    """
    from scipy.stats import binom, norm

    out = acc[acc["n_intervals"] > 0][
        ["strategy", "parameter", "n_intervals", "coverage90", "coverage_lo", "coverage_hi",
         "rmse_over_crlb", "crlb"]
    ].copy()
    z = float(norm.ppf(0.95))
    ok = df[~df["failed"] & df["lower"].notna() & df["upper"].notna()]
    widths: dict[tuple[str, str], float] = {}
    for strat, g in ok.groupby("strategy", sort=False):
        lo = np.array(list(g["lower"]), dtype=float)
        hi = np.array(list(g["upper"]), dtype=float)
        truth = np.array(list(g["truth"]), dtype=float)
        mean_width = np.mean((hi - lo) / truth, axis=0) * 100.0
        for name, w in zip(g["names"].iloc[0], mean_width, strict=True):
            widths[(str(strat), str(name))] = float(w)
    out["width_over_crlb"] = [
        widths.get((str(s), str(p)), math.nan) / (2.0 * z * c)
        for s, p, c in zip(out["strategy"], out["parameter"], out["crlb"], strict=True)
    ]
    out = out.drop(columns=["crlb"])
    out["covered"] = (out["coverage90"] * out["n_intervals"]).round().astype(int)
    region = [binom.interval(0.95, int(n), 0.9) for n in out["n_intervals"]]
    out["accept_lo"] = [int(r[0]) for r in region]
    out["accept_hi"] = [int(r[1]) for r in region]
    out["calibrated"] = (out["covered"] >= out["accept_lo"]) & (out["covered"] <= out["accept_hi"])
    return out.reset_index(drop=True)


def plot_coverage(cov: Any, path: str | os.PathLike[str]) -> Path:
    """Empirical coverage of the 90 % intervals with Clopper–Pearson 95 % bars, per strategy
    and parameter; the shaded band is the binomial 95 % region of a calibrated method."""
    plt = _plt()
    strategies = list(dict.fromkeys(cov["strategy"]))
    params = list(dict.fromkeys(cov["parameter"]))
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    width = 0.8 / max(len(params), 1)
    for j, par in enumerate(params):
        sub = cov[cov["parameter"] == par].set_index("strategy").reindex(strategies)
        x = np.arange(len(strategies)) + (j - (len(params) - 1) / 2) * width
        y = sub["coverage90"].to_numpy(dtype=float)
        err = np.vstack([y - sub["coverage_lo"].to_numpy(dtype=float),
                         sub["coverage_hi"].to_numpy(dtype=float) - y])
        ax.errorbar(x, y, yerr=err, fmt=PARAMETER_MARKERS[_kind(par)], capsize=2, label=par,
                    ms=5)
    n = int(cov["n_intervals"].max())
    lo, hi = int(cov["accept_lo"].iloc[0]), int(cov["accept_hi"].iloc[0])
    ax.axhspan(lo / n, hi / n, color="k", alpha=0.08,
               label=f"binomial 95 % region ({lo}..{hi} of {n})")
    ax.axhline(0.9, color="k", lw=0.8)
    ax.set_xticks(np.arange(len(strategies)))
    ax.set_xticklabels([lab.replace("_", "\n", 1) if len(lab) > 10 else lab
                        for lab in strategies], fontsize=8)  # long labels on two lines
    ax.set_ylabel("coverage of the 90 % interval")
    ax.set_ylim(max(0.0, float(np.nanmin(cov["coverage_lo"])) - 0.05), 1.01)
    ax.set_title("Case 1, 5 % noise: do the 90 % intervals hold the truth 90 % of the time?",
                 fontsize=9)
    ax.grid(True, axis="y", alpha=0.2)
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    return _save(fig, path)


def stations_table(acc: Any) -> Any:
    """RMSE and CRLB per scenario, layout, strategy and parameter (the columns the guide shows)."""
    cols = ["scenario", "n_stations", "stations", "noise", "strategy", "parameter", "n", "rmse",
            "crlb", "rmse_over_crlb"]
    return acc[cols].reset_index(drop=True)


def plot_stations(acc: Any, path: str | os.PathLike[str]) -> Path:
    """One panel per scenario. One vehicle: RMSE (markers, one shape per strategy) and CRLB
    (lines) per parameter against the number of stations. Several vehicles: RMSE ÷ CRLB of
    every parameter, one colour per layout, one shape per strategy."""
    plt = _plt()
    scenarios = list(dict.fromkeys(acc["scenario"]))
    strategies = list(dict.fromkeys(acc["strategy"]))
    shapes = ["o", "x", "^", "s"]
    fig, axes = plt.subplots(1, len(scenarios), figsize=(5.2 * len(scenarios), 3.8),
                             squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax, scen in zip(axes[0], scenarios, strict=True):
        sub = acc[acc["scenario"] == scen]
        params = list(dict.fromkeys(sub["parameter"]))
        strats = [s for s in strategies if s in set(sub["strategy"])]
        if len(params) <= 4:
            for pi, par in enumerate(params):
                p = sub[sub["parameter"] == par]
                bound = p.drop_duplicates("n_stations").sort_values("n_stations")
                ax.plot(bound["n_stations"], bound["crlb"], "-", color=cmap(pi), lw=1.2,
                        label=f"{par} CRLB")
                for si, strat in enumerate(strats):
                    q = p[p["strategy"] == strat].sort_values("n_stations")
                    dx = (si - (len(strats) - 1) / 2) * 0.08
                    ax.scatter(q["n_stations"] + dx, q["rmse"], color=cmap(pi),
                               marker=shapes[si % 4], s=22)
            for si, strat in enumerate(strats):
                ax.scatter([], [], color="gray", marker=shapes[si % 4], label=f"RMSE {strat}")
            ax.set_yscale("log")
            ax.set_xticks(sorted(set(int(k) for k in sub["n_stations"])))
            ax.set_xlabel("number of stations (Table 6 layouts)")
            ax.set_ylabel("RMSE (markers), CRLB (lines), %")
        else:
            layouts = list(dict.fromkeys(sub["stations"]))
            x = np.arange(len(params))
            for li, lay in enumerate(layouts):
                for si, strat in enumerate(strats):
                    q = sub[(sub["stations"] == lay) & (sub["strategy"] == strat)]
                    q = q.set_index("parameter").reindex(params)
                    dx = (li * len(strats) + si - (len(layouts) * len(strats) - 1) / 2) * 0.15
                    ax.scatter(x + dx, q["rmse_over_crlb"], color=cmap(li), s=22,
                               marker=shapes[si % 4], label=f"{strat}, stations {lay} m")
            ax.axhline(1.0, color="k", lw=0.8)
            top = float(np.nanmax(sub["rmse_over_crlb"].to_numpy(dtype=float)))
            ax.set_ylim(top=2.5 * top)  # room for the legend above the points
            ax.set_xticks(x)
            ax.set_xticklabels(params, rotation=60, fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("RMSE ÷ CRLB")
        n = int(sub["n"].max())
        ax.set_title(f"{scen}, 10 % noise, {n} seeds", fontsize=9)
        ax.grid(True, which="both", alpha=0.2)
        ax.legend(fontsize=6, ncol=2)
    return _save(fig, path)


# ------------------------------------------------------------------ command line
def _emit(df: Any, stem: str, tables: Path | None) -> None:
    from .report import to_markdown, write_table

    print(f"\n### {stem}\n")
    print(to_markdown(df))
    if tables is not None:
        write_table(df, tables, stem)


def _check_db(name: str, path: str | None) -> Path | None:
    if path is None:
        return None
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{name}: results database {str(p)!r} does not exist; run its spec first")
    return p


def build(
    out: str | os.PathLike[str],
    *,
    noise_db: str | None = None,
    bound_db: str | None = None,
    coverage_db: str | None = None,
    stations_db: str | None = None,
    tables: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write every guide figure that the given inputs allow; print the tables.

    Parameters
    ----------
    out : path
        Folder of the PNGs (created).
    noise_db, bound_db, coverage_db, stations_db : path, optional
        Results databases of ``guide_noise.toml``, ``guide_bound.toml``,
        ``guide_coverage.toml`` and ``guide_stations.toml``; figures of a missing one are
        skipped.
    tables : path, optional
        Also write every table as CSV, Markdown and LaTeX here.

    Returns
    -------
    list of Path
        The figures written.
    """
    from .figures import plot_error_vs_noise

    out_dir = Path(out)
    tab_dir = Path(tables) if tables is not None else None
    dbs = {k: _check_db(k, v) for k, v in
           (("--noise-db", noise_db), ("--bound-db", bound_db),
            ("--coverage-db", coverage_db), ("--stations-db", stations_db))}
    written: list[Path] = []
    paper = paper_vs_crlb_table()
    _emit(paper, "paper_vs_crlb", tab_dir)
    _emit(paper_wide_table(paper), "paper_vs_crlb_wide", tab_dir)
    _emit(paper_summary(paper), "paper_vs_crlb_summary", tab_dir)
    dist = paper_distance_table()
    _emit(dist, "paper_distance", tab_dir)
    _emit(paper_distance_summary(dist), "paper_distance_summary", tab_dir)
    written.append(plot_paper_vs_crlb(paper, out_dir / "paper_vs_crlb.png"))
    single = single_station_table(4, 0.10)
    _emit(single, "single_station", tab_dir)
    place4, place5 = placement_table(4, 0.10), placement_table(5, 0.10)
    _emit(place4, "placement_case4", tab_dir)
    _emit(place5, "placement_case5", tab_dir)
    written.append(plot_sensor_placement(
        single, [("case 4: one vehicle, 10 %", place4), ("case 5: three vehicles, 10 %", place5)],
        out_dir / "sensor_placement.png",
    ))
    if dbs["--noise-db"] is not None:
        df, acc = _accuracy(dbs["--noise-db"])
        _emit(noise_table(df, acc), "noise_methods", tab_dir)
        _emit(paired_table(df, "ls"), "noise_paired_vs_ls", tab_dir)
        written.append(plot_rmse_over_crlb(acc, out_dir / "rmse_over_crlb_vs_noise.png"))
        written.append(plot_error_vs_noise(df, out_dir / "error_vs_noise.png"))
        written.append(plot_accuracy_cost(df, out_dir / "accuracy_vs_cost_noise.png"))
    if dbs["--bound-db"] is not None:
        _, acc = _accuracy(dbs["--bound-db"])
        _emit(bound_table(acc), "bound", tab_dir)
        written.append(plot_bound(acc, out_dir / "bound_vs_noise.png"))
    if dbs["--coverage-db"] is not None:
        df, acc = _accuracy(dbs["--coverage-db"])
        cov = coverage_table(df, acc)
        _emit(cov, "coverage", tab_dir)
        written.append(plot_coverage(cov, out_dir / "coverage.png"))
    if dbs["--stations-db"] is not None:
        df, acc = _accuracy(dbs["--stations-db"])
        _emit(stations_table(acc), "stations", tab_dir)
        _emit(paired_table(df, "ls"), "stations_paired_vs_ls", tab_dir)
        written.append(plot_stations(acc, out_dir / "stations_rmse_vs_crlb.png"))
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m vehid.experiments.guide_figures",
        description="figures and tables of docs/guide.md",
    )
    parser.add_argument("--out", required=True, help="folder of the PNG figures")
    parser.add_argument("--noise-db", help="database of experiments/specs/guide_noise.toml")
    parser.add_argument("--bound-db", help="database of experiments/specs/guide_bound.toml")
    parser.add_argument("--coverage-db", help="database of experiments/specs/guide_coverage.toml")
    parser.add_argument("--stations-db", help="database of experiments/specs/guide_stations.toml")
    parser.add_argument("--tables", help="also write the tables (CSV, Markdown, LaTeX) here")
    args = parser.parse_args(argv)
    try:
        paths = build(args.out, noise_db=args.noise_db, bound_db=args.bound_db,
                      coverage_db=args.coverage_db, stations_db=args.stations_db,
                      tables=args.tables)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("\nfigures:\n" + "\n".join(f"  {p}" for p in paths))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
