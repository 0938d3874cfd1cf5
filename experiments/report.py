"""Tables of a results database: accuracy, cost, success rates, ERT and the paper's layout.

Every table is a pandas DataFrame and is written as CSV (full precision), Markdown and LaTeX
(booktabs ``tabular``; formatted by this module, so neither ``tabulate`` nor ``jinja2`` is
needed). A *condition* is (scenario, station layout, noise level, road treatment); a
*strategy* is a strategy label of the spec (a strategy with particular options). The road
treatment (``treatment`` column: ``"known"`` unless the spec's ``road_treatments`` say
otherwise) is a column of every table of runs loaded by :func:`load_runs`.

Definitions
-----------
- error: eq. (34), ``|estimate − true| / true × 100`` per parameter; a run's max error is the
  largest over its parameters.
- RMSE: ``sqrt(mean(error²))`` over the runs (per parameter) of a condition, in %.
- success at target τ: the run finished without error and its max error is <= τ %. Failed
  runs count as unsuccessful.
- ERT (COCO's expected running time) for target τ: the evaluations of all runs, successful or
  not, divided by the number of successes; ∞ without success. The stored ``nfev`` is the
  run's total, also for a successful run (which may have reached τ earlier), so this ERT is an
  upper bound of COCO's. A run that raised counts with the evaluations it recorded (0 if
  none). The 95 % interval is a percentile bootstrap over the runs with a fixed seed.
- coverage: for runs that stored a 90 % interval, the fraction of runs whose interval holds
  the true value, with a Clopper–Pearson 95 % interval.

Which runs
----------
A database may hold several specs (a spec edited and resumed is a new spec; runs whose
definition did not change are shared and stored once). A report covers the runs one spec plans
(:func:`select_runs`): by default the spec run last, or one chosen by its hash, or every spec
pooled (``"all"``). The choice, and "N of M planned runs stored" for a study that is not
finished, head every Markdown and LaTeX table (``DataFrame.attrs["caption"]``). The database is
opened read-only (SQLite ``mode=ro``): a report never writes to it.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vehid._output import atomic_write_text

from .store import ResultStore

__all__ = [
    "AT_OPTIMUM",
    "CONDITION",
    "TARGETS",
    "Selection",
    "accuracy_table",
    "comparison_table",
    "ert_table",
    "fisher_crlb",
    "load_runs",
    "paper_tables",
    "select_runs",
    "summary_table",
    "to_latex",
    "to_markdown",
    "write_report",
    "write_table",
]

#: Error targets of the success rates and the ERT, %.
TARGETS: tuple[float, ...] = (10.0, 5.0, 2.0, 1.0)
#: A run is "at the optimum" when its estimate is at most this many bound standard deviations
#: from its record's least-squares optimum (:func:`vehid.optimum_distance`). The eq. (30)
#: optimum itself lies 0.1-0.2 from it with six stations (measured on Cases 4 and 5 at 10 %),
#: so minimisers of either cost form count; an error the search adds stays below half the
#: bound's standard deviation.
AT_OPTIMUM = 0.5
#: Columns that identify a condition and a strategy in every table (a table of runs with a
#: ``treatment`` column, as :func:`load_runs` gives, adds it before ``strategy``).
CONDITION: tuple[str, ...] = ("scenario", "n_stations", "stations", "noise", "strategy")
#: The road treatment of runs that do not name one.
KNOWN = "known"


def _keys(df: Any) -> tuple[str, ...]:
    """The condition and strategy columns of ``df``: :data:`CONDITION`, with ``treatment``
    before ``strategy`` when ``df`` has that column."""
    if "treatment" in getattr(df, "columns", ()):
        return (*CONDITION[:4], "treatment", CONDITION[4])
    return CONDITION

#: A CRLB provider: given a condition (keys ``scenario_json``, ``stations``, ``noise``,
#: ``truth``, ``names``, ``cost_form``, ``bounds``, ``noise_seed`` and ``treatment`` of the
#: condition's first run) it returns the bound on the relative standard deviation of every
#: identified parameter, % (array of shape (p,)).
CrlbProvider = Callable[[Mapping[str, Any]], ArrayLike]


def fisher_crlb(condition: Mapping[str, Any]) -> NDArray[np.float64]:
    """The default :data:`CrlbProvider`: vehid's Cramér–Rao bound of a condition, %.

    The scenario (any vehicle models) is rebuilt from the stored JSON with the condition's
    stations and true vehicles; the noise level is the eq. (27) level of the condition. The
    parameters the run's bounds hold known (``bounds["known"]``) are known to the bound too
    (:func:`vehid.crlb`'s ``known``), so the bound is that of the identified parameters. On a
    road the bound is that of the profile of the condition's first run (``noise_seed``): the
    road is θ-independent, but the vehicles' response to it is not. A noise-free condition has
    no bound (NaN).

    For a road treatment other than ``"known"`` (``condition["treatment"]``) the road is
    unknown to the identification: the bound is the marginal one, the road a nuisance with its
    class's prior (:func:`vehid.uncertainty.road_fisher.road_crlb`), at the noise σ of the
    first run's noise-free record on its road. It holds for every estimator of that
    information, so ``ignored`` runs get it too.
    """
    from vehid.uncertainty.fisher import crlb as _crlb

    from .records import DataSpec, bound_model, crossings
    from .spec import road_of, scenario_from_dict

    if str(condition.get("treatment") or KNOWN) != KNOWN:
        return _marginal_crlb(condition)

    noise = float(condition["noise"])
    truth = np.asarray(_maybe_json(condition["truth"]), dtype=np.float64)
    if noise <= 0.0:
        return np.full(truth.size, np.nan)
    scen_data = _maybe_json(condition["scenario_json"])
    scenario = scenario_from_dict(scen_data)
    stations = _maybe_json(condition["stations"])
    scenario = scenario.replace(stations=tuple(float(x) for x in stations))
    road = road_of(scen_data)
    data = DataSpec.from_dict(scen_data.get("data"))
    if road is not None:  # the truth's road, covering a record's simulation too
        scenario = crossings(scenario, road, int(condition.get("noise_seed") or 0), KNOWN,
                             data)[0]
    bounds = _maybe_json(condition.get("bounds")) or {}
    known = dict(bounds.get("known") or {}) or None
    model: Any = scenario if data.is_plain else bound_model(data, scenario)
    res = _crlb(model, theta=scenario.theta(), noise_level=noise, known=known)
    return np.asarray(res.relative_std, dtype=np.float64) * 100.0


def _marginal_crlb(condition: Mapping[str, Any]) -> NDArray[np.float64]:
    """The road-as-nuisance bound of :func:`fisher_crlb` (a treatment other than known), %."""
    from vehid import noise_sigma
    from vehid.model.record_model import RecordModel
    from vehid.model.road_basis import RoadBasis
    from vehid.model.solver import simulate
    from vehid.problem.parameters import ConvoyLayout
    from vehid.uncertainty.road_fisher import road_crlb

    from .records import DataSpec, bound_model, on_road
    from .spec import road_of, scenario_from_dict

    noise = float(condition["noise"])
    truth = np.asarray(_maybe_json(condition["truth"]), dtype=np.float64)
    if noise <= 0.0:
        return np.full(truth.size, np.nan)
    scen_data = _maybe_json(condition["scenario_json"])
    road = road_of(scen_data)
    if road is None:
        raise ValueError("a road treatment other than 'known' needs a rough road")
    data = DataSpec.from_dict(scen_data.get("data"))
    stations = _maybe_json(condition["stations"])
    smooth = scenario_from_dict(scen_data).replace(stations=tuple(float(x) for x in stations))
    settings = road.truth_road(int(condition.get("noise_seed") or 0))
    model: Any = smooth
    if data.is_plain:
        clean = simulate(on_road(smooth, settings)).acceleration
        reach = smooth
    else:  # the record's bound: its chain, on a model fine enough for it
        model = bound_model(data, smooth)
        reach = model.simulation.replace(road=None, approach=0.0)
        rough = RecordModel(on_road(reach, settings), model.chain, model.steps_per_sample,
                            extrapolate=model.extrapolate)
        clean = rough.predict_batch(reach.theta()[None])[0]
    sigma = noise_sigma(clean, noise)
    bounds = _maybe_json(condition.get("bounds")) or {}
    known = dict(bounds.get("known") or {})
    layout = None
    if known:
        names = ConvoyLayout.all_names_of(smooth.models)
        free = np.array([n not in known for n in names])
        fixed = np.array([known.get(n, math.nan) for n in names], dtype=float)
        layout = ConvoyLayout(smooth.models, free, fixed)
    res = road_crlb(model, RoadBasis.from_settings(settings, reach), sigma, layout=layout)
    return np.asarray(res.relative_std, dtype=np.float64) * 100.0


def treatment_label(scen_data: Any) -> str:
    """The road treatment of a stored scenario: ``"known"`` unless it names another."""
    from .spec import treatment_of

    return treatment_of(_maybe_json(scen_data))


def road_label(scen_data: Any) -> str:
    """The road of a stored scenario for tables: ``"smooth"`` or
    :attr:`~vehid.experiments.records.RoadSpec.label` (``"C"``)."""
    from .spec import road_of

    road = road_of(_maybe_json(scen_data))
    return "smooth" if road is None else road.label


def damping_label(scen_data: Any) -> str:
    """The bridge damping of a stored scenario for tables: ``"none"``, ``"modal 0.02"`` (one
    ratio or one per mode) or ``"rayleigh 0.02, 0.02 at 2, 10 Hz"``."""
    d = _maybe_json(scen_data).get("damping")
    if d is None:
        return "none"
    ratios = ", ".join(f"{r:g}" for r in d["ratios"])
    if d["kind"] == "rayleigh":
        freqs = ", ".join(f"{f:g}" for f in d["frequencies"])
        return f"rayleigh {ratios} at {freqs} Hz"
    return f"{d['kind']} {ratios}"


def data_table(df: Any) -> Any:
    """Which model made each scenario's data, how it was recorded, which model identified.

    Columns ``scenario``, ``vehicles`` (the models), ``road``, ``damping`` (see
    :func:`road_label`, :func:`damping_label`) and ``data`` (one line,
    :meth:`DataSpec.describe`, and the road's :meth:`RoadSpec.describe`).
    """
    from .records import DataSpec
    from .spec import road_of, scenario_from_dict

    pd = _pandas()
    rows = []
    for label, g in df.groupby("scenario", sort=False):
        scen_data = _maybe_json(g["scenario_json"].iloc[0])
        scenario = scenario_from_dict(scen_data)
        text = DataSpec.from_dict(scen_data.get("data")).describe(scenario)
        road = road_of(scen_data)
        if road is not None:
            treatments = list(dict.fromkeys(g["scenario_json"].map(treatment_label)))
            how = ("known to the model" if treatments == [KNOWN]
                   else f"treated as {', '.join(treatments)}")
            text += f"; {road.describe()}, {how}"
        rows.append({
            "scenario": label,
            "vehicles": ", ".join(m.describe() for m in scenario.models),
            "road": road_label(scen_data),
            "damping": damping_label(scen_data),
            "data": text,
        })
    return _captioned(pd.DataFrame(rows), df)


def _maybe_json(value: Any) -> Any:
    return json.loads(value) if isinstance(value, str) else value


def _pandas() -> Any:
    from vehid._optional import require

    require("pandas", "experiments")
    import pandas as pd

    return pd


# ----------------------------------------------------------------------------- loading
@dataclass(frozen=True)
class Selection:
    """Which runs of a results database a report covers.

    Attributes
    ----------
    spec : str or None
        Hash of the selected spec; None when every spec is pooled.
    study : str
        Study name(s).
    planned : int or None
        Runs the selected spec plans (None when pooled, or not recorded).
    stored : int
        Of those, runs stored (all runs when pooled).
    n_specs : int
        Specs the database knows.
    caption : str
        One line saying all that, for table headers and the command line.
    """

    spec: str | None
    study: str
    planned: int | None
    stored: int
    n_specs: int
    caption: str

    @property
    def complete(self) -> bool:
        """True unless a known number of planned runs is not all stored."""
        return self.planned is None or self.stored >= self.planned


def _pick_spec(store: ResultStore, spec: str, known: Sequence[str]) -> str:
    """The full hash that ``spec`` ("latest" or a hash or unique prefix) names."""
    if spec == "latest":
        latest = store.latest_spec()
        if latest is None:
            raise ValueError(f"results database {str(store.path)!r} holds no runs")
        return latest
    text = spec.strip().lower()
    matches = [h for h in known if h.lower().startswith(text)] if len(text) >= 4 else []
    if text in known:
        return text
    if len(matches) == 1:
        return matches[0]
    listing = ", ".join(known) or "none"
    what = "matches several specs" if matches else "is not a spec of this database"
    raise ValueError(
        f"--spec {spec!r} {what} (give 'latest', 'all' or a hash of at least 4 characters; "
        f"specs: {listing})"
    )


def _select(db_path: str | os.PathLike[str], spec: str | None, with_rows: bool
            ) -> tuple[Selection, list[dict[str, Any]], list[dict[str, Any]]]:
    spec = "latest" if spec is None else spec
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"spec must be 'latest', 'all' or a spec hash, got {spec!r}")
    with ResultStore(db_path, readonly=True) as store:
        studies = store.studies()
        known = store.spec_hashes()
        names = {str(s["spec_hash"]): str(s["name"]) for s in studies}
        if spec.strip().lower() == "all":
            rows = store.rows() if with_rows else []
            stored = len(rows) if with_rows else store.count()
            if stored == 0:
                raise ValueError(f"results database {str(db_path)!r} holds no runs")
            studies_text = ", ".join(dict.fromkeys(names.values())) or "specs not recorded"
            caption = (f"all {len(known)} spec(s) of the database pooled ({studies_text}): "
                       f"{stored} runs")
            return Selection(None, studies_text, None, stored, len(known), caption), rows, studies
        chosen = _pick_spec(store, spec, known)
        planned = store.planned(chosen)
        if planned is not None:
            rows = store.rows(plan=chosen, decode=with_rows)
        else:  # a database written before plans were recorded: the runs this spec wrote
            rows = store.rows(spec_hash=chosen, decode=with_rows)
            planned = next((int(s["n_planned"]) for s in studies
                            if s["spec_hash"] == chosen and s["n_planned"] is not None), None)
        stored = len(rows)
        if not with_rows:
            rows = []
    study = names.get(chosen, str(rows[0]["study"]) if rows else "?")
    which = "the latest" if spec == "latest" else "chosen"
    of = f" of {len(known)} specs in the database" if len(known) > 1 else ""
    if planned is None:
        count = f"{stored} runs stored (planned runs not recorded)"
    elif stored >= planned:
        count = f"all {planned} planned runs stored"
    else:
        count = f"{stored} of {planned} planned runs stored (incomplete)"
    caption = f"study {study}, spec {chosen} ({which}{of}): {count}"
    if stored == 0:
        raise ValueError(f"results database {str(db_path)!r} holds no runs of spec {chosen} "
                         f"(study {study}; {count})")
    selected = Selection(chosen, study, planned, stored, len(known), caption)
    return selected, rows, [s for s in studies if s["spec_hash"] == chosen]


def select_runs(db_path: str | os.PathLike[str], spec: str | None = "latest") -> Selection:
    """Which runs a report of ``db_path`` covers, without reading them.

    Parameters
    ----------
    db_path : path
        Results database (opened read-only).
    spec : str or None
        ``"latest"`` (default; also None): the spec run last; ``"all"``: every run pooled; else
        a spec hash or a unique prefix of at least 4 characters.

    Raises
    ------
    ValueError
        A :class:`~vehid.experiments.store.StoreError` for a file that is not a vehid results
        database (or is damaged); an unknown spec; no runs.
    """
    return _select(db_path, spec, with_rows=False)[0]


def load_runs(
    db_path: str | os.PathLike[str], spec: str | None = "latest", *,
    spec_hash: str | None = None,
) -> Any:
    """The runs of one spec of a results database (:func:`select_runs`) as a DataFrame.

    JSON columns are decoded (``estimate``, ``truth``, ``errors``, ``names``, ``lower``,
    ``upper``, ``trace``, ``options``: lists / dicts, or None), ``strategy`` is the strategy
    label (the registry name is ``method``), ``stations`` a text label such as ``"18, 60"``,
    and ``failed`` is True for runs that raised. ``attrs["selection"]`` is the
    :class:`Selection` and ``attrs["caption"]`` its one-line description.

    Parameters
    ----------
    db_path : path
        Results database (opened read-only).
    spec : str or None
        ``"latest"`` (default), ``"all"`` or a spec hash (prefix); see :func:`select_runs`.
    spec_hash : str, optional
        Same as ``spec`` (the older keyword).

    Raises
    ------
    ValueError
        If the database does not exist, is not a vehid results database or holds no runs (of
        the spec).
    """
    pd = _pandas()
    selection, rows, studies = _select(db_path, spec_hash or spec, with_rows=True)
    df = pd.DataFrame(rows)
    df = df.rename(
        columns={
            "strategy": "method",
            "estimate_json": "estimate",
            "truth_json": "truth",
            "errors_json": "errors",
            "names_json": "names",
            "interval_lower_json": "lower",
            "interval_upper_json": "upper",
            "trace_json": "trace",
            "options_json": "options",
        }
    )
    df["strategy"] = df["strategy_label"]
    df["stations"] = df["stations_json"].map(lambda s: ", ".join(f"{x:g}" for x in s))
    df["failed"] = df["error"].notna()
    df["optimum_distance"] = pd.to_numeric(
        df["extras_json"].map(lambda e: e.get("optimum_distance") if isinstance(e, dict) else None),
        errors="coerce",
    )
    df["contact_loss"] = df["extras_json"].map(
        lambda e: bool(e.get("contact_loss") or e.get("truth_contact_loss"))
        if isinstance(e, dict) else False
    )
    df["road"] = df["scenario_json"].map(road_label)
    df["treatment"] = df["scenario_json"].map(treatment_label)
    df["damping"] = df["scenario_json"].map(damping_label)
    df["success"] = df["success"].astype(bool)
    df["nfev"] = pd.to_numeric(df["nfev"]).fillna(0).astype(int)
    for col in ("max_error", "wall_time", "cpu_time", "fun"):
        df[col] = pd.to_numeric(df[col], errors="coerce")
    out = _ordered(df, *_spec_orders(studies))
    out.attrs.update(selection=selection, caption=selection.caption)
    return out


def _captioned(table: Any, runs: Any) -> Any:
    """``table`` with the caption of the runs it summarises (see :func:`load_runs`)."""
    if "caption" in getattr(runs, "attrs", {}):
        table.attrs["caption"] = runs.attrs["caption"]
    return table


def _natural_key(text: str) -> list[Any]:
    """Sort key reading digit runs as numbers: ``ga_pop5 < ga_pop10``, ``case2 < case10``."""
    return [(0, int(part), "") if part.isdigit() else (1, 0, part)
            for part in re.split(r"(\d+)", text) if part]


def _spec_orders(studies: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[str]]:
    """Scenario and strategy labels in the order the recorded specs list them
    (:func:`~vehid.experiments.spec.listed_labels` of each stored spec text), so that tables
    do not depend on the order in which parallel workers finished."""
    from .spec import listed_labels

    scenarios: list[str] = []
    strategies: list[str] = []
    for study in studies:
        scen, strat = listed_labels(str(study.get("spec_text") or ""))
        scenarios += scen
        strategies += strat
    return scenarios, strategies


def _ordered(
    df: Any, scenario_order: Sequence[str] = (), strategy_order: Sequence[str] = ()
) -> Any:
    """Sort by scenario and strategy in the given orders (labels not in them after, in
    natural order), then by layout, noise and seed: the same tables however the runs were
    scheduled."""
    pd = _pandas()
    out = df.copy()
    for col, order in (("scenario", scenario_order), ("strategy", strategy_order)):
        present = set(out[col])
        known = [v for v in dict.fromkeys(order) if v in present]
        rest = sorted(present - set(known), key=_natural_key)
        out[col] = pd.Categorical(out[col], categories=known + rest)
    by = ["scenario", "n_stations", "stations", "noise", "strategy", "seed_index"]
    cols = ["scenario", "strategy"]
    if "treatment" in out.columns:  # in the order of TREATMENTS, then any other
        from vehid.problem.road_objective import TREATMENTS

        present = set(out["treatment"])
        order = [t for t in TREATMENTS if t in present] + sorted(present - set(TREATMENTS))
        out["treatment"] = pd.Categorical(out["treatment"], categories=order)
        by.insert(4, "treatment")
        cols.append("treatment")
    out = out.sort_values(by, kind="stable")
    for col in cols:
        out[col] = out[col].astype(str)
    return out.reset_index(drop=True)


def _groups(df: Any, keys: Sequence[str] | None = None) -> Any:
    return df.groupby(list(_keys(df) if keys is None else keys), sort=False, observed=True)


def _long_errors(df: Any) -> Any:
    """One row per (run, parameter) of the runs without error."""
    pd = _pandas()
    ok = df[~df["failed"]]
    keys = _keys(df)
    records = []
    for _, r in ok.iterrows():
        lower, upper = r["lower"], r["upper"]
        for i, name in enumerate(r["names"]):
            t, x = r["truth"][i], r["estimate"][i]
            covered = (
                None if lower is None or upper is None else bool(lower[i] <= t <= upper[i])
            )
            records.append({
                **{k: r[k] for k in keys},
                "seed_index": r["seed_index"],
                "parameter": name,
                "index": i,
                "true": t,
                "estimate": x,
                "error": r["errors"][i],
                "signed_error": (x - t) / t * 100.0,
                "covered": covered,
            })
    return pd.DataFrame.from_records(records)


# ------------------------------------------------------------------------------ tables
def _iqr(values: Any) -> float:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan
    q75, q25 = np.percentile(v, [75.0, 25.0])
    return float(q75 - q25)


def summary_table(df: Any, targets: Sequence[float] = TARGETS) -> Any:
    """Per condition and strategy: runs, failures, max error, RMSE, success rates, cost.

    Columns: the :data:`CONDITION` columns (with ``treatment``, the road treatment, when the
    runs have it), ``road`` (``"smooth"`` or the road class,
    :func:`road_label`) and ``damping`` (:func:`damping_label`) of the scenario, ``runs``,
    ``failed`` (runs that raised),
    ``converged`` (fraction whose strategy reported success), ``max_err_median`` and
    ``max_err_iqr`` (%), ``rmse`` (% over every parameter and run), ``contact_loss``
    (fraction of runs whose data crossing or estimate loses wheel contact, which the model
    cannot represent), ``at_optimum`` (fraction
    of all runs whose estimate is within :data:`AT_OPTIMUM` bound standard deviations of its
    record's least-squares optimum, :func:`vehid.optimum_distance`; NaN for noise-free
    conditions and databases written before the runner stored the distance),
    ``optimum_distance_median``, ``success@τ%`` per target, ``nfev_median``,
    ``wall_median_s``, ``cpu_median_s``.
    """
    pd = _pandas()
    targets = _check_targets(targets)
    out = []
    keys = _keys(df)
    for key, g in _groups(df):
        ok = g[~g["failed"]]
        errs = np.array([e for e in ok["errors"]], dtype=np.float64).ravel()
        row: dict[str, Any] = dict(zip(keys, key, strict=True))
        row.update(
            road=str(g["road"].iloc[0]) if "road" in g else "smooth",
            damping=str(g["damping"].iloc[0]) if "damping" in g else "none",
            runs=len(g),
            failed=int(g["failed"].sum()),
            converged=float(ok["success"].mean()) if len(ok) else math.nan,
            max_err_median=float(ok["max_error"].median()) if len(ok) else math.nan,
            max_err_iqr=_iqr(ok["max_error"]),
            rmse=float(np.sqrt(np.mean(errs**2))) if errs.size else math.nan,
            contact_loss=float(g["contact_loss"].mean()),
        )
        dist = ok["optimum_distance"].to_numpy(dtype=float)
        known = np.isfinite(dist)
        row.update(
            at_optimum=float(np.sum(dist[known] <= AT_OPTIMUM) / len(g)) if known.any()
            else math.nan,
            optimum_distance_median=float(np.median(dist[known])) if known.any() else math.nan,
        )
        for tau in targets:
            row[f"success@{tau:g}%"] = float(
                ((~g["failed"]) & (g["max_error"] <= tau)).sum() / len(g)
            )
        row.update(
            nfev_median=float(ok["nfev"].median()) if len(ok) else math.nan,
            wall_median_s=float(ok["wall_time"].median()) if len(ok) else math.nan,
            cpu_median_s=float(ok["cpu_time"].median()) if len(ok) else math.nan,
        )
        out.append(row)
    return _captioned(pd.DataFrame(out), df)


def _condition_label(row: Mapping[str, Any]) -> str:
    label = f"{row['scenario']} {row['noise']:.0%} {int(row['n_stations'])} st"
    treatment = row.get("treatment", KNOWN)
    return label if treatment in (KNOWN, None) else f"{label} {treatment}"


def comparison_table(summary: Any, value: str = "max_err_median") -> Any:
    """One row per strategy, one column per condition: ``value`` of :func:`summary_table`.

    Parameters
    ----------
    summary : pandas.DataFrame
        Output of :func:`summary_table`.
    value : str
        The summary column to spread, e.g. ``"max_err_median"`` (%), ``"nfev_median"`` or
        ``"wall_median_s"``.

    Returns
    -------
    pandas.DataFrame
        Column ``strategy`` then one column per condition, labelled
        ``"<scenario> <noise %> <n> st"`` (and the road treatment when it is not ``known``)
        in the summary's order; a strategy not run on a condition gets NaN.
    """
    pd = _pandas()
    keys = _keys(summary)
    if value not in summary.columns or value in keys:
        options = [c for c in summary.columns if c not in keys]
        raise ValueError(f"value must be a summary column, one of {options}, got {value!r}")
    if summary.empty:
        return _captioned(pd.DataFrame({"strategy": []}), summary)
    labels = [_condition_label(r) for _, r in summary.iterrows()]
    if len(set(zip(labels, summary["strategy"], strict=True))) < len(labels):
        # two layouts with the same number of stations: add the positions
        labels = [f"{lab} ({r['stations']})" for lab, (_, r) in
                  zip(labels, summary.iterrows(), strict=True)]
    wide = summary.assign(condition=labels).pivot(
        index="strategy", columns="condition", values=value
    )
    wide = wide.reindex(index=list(dict.fromkeys(summary["strategy"])),
                        columns=list(dict.fromkeys(labels)))
    wide.columns.name = None
    return _captioned(wide.reset_index(), summary)


def _clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    from scipy.stats import beta

    if n == 0:
        return math.nan, math.nan
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def accuracy_table(df: Any, crlb: CrlbProvider | None = None) -> Any:
    """Per condition, strategy and parameter: error statistics and interval coverage.

    Columns: the :data:`CONDITION` columns, ``parameter``, ``true``, ``n`` (runs without
    error), ``median_estimate``, ``bias`` (mean signed error, %), ``median_err``, ``iqr_err``,
    ``rmse`` (%), then ``n_intervals``, ``coverage90`` and its Clopper–Pearson 95 % bounds
    ``coverage_lo`` / ``coverage_hi`` (NaN without intervals), and, with a ``crlb`` provider,
    ``crlb`` (%) and ``rmse_over_crlb``.
    """
    pd = _pandas()
    long = _long_errors(df)
    if long.empty:
        return _captioned(pd.DataFrame(), df)
    bounds = _crlb_lookup(df, crlb) if crlb is not None else {}
    keys = _keys(long)
    out = []
    for key, g in _groups(long, (*keys, "parameter")):
        row: dict[str, Any] = dict(zip((*keys, "parameter"), key, strict=True))
        cov = g["covered"].dropna()
        k, n = int(cov.sum()), len(cov)
        lo, hi = _clopper_pearson(k, n)
        row.update(
            true=float(g["true"].iloc[0]),
            n=len(g),
            median_estimate=float(g["estimate"].median()),
            bias=float(g["signed_error"].mean()),
            median_err=float(g["error"].median()),
            iqr_err=_iqr(g["error"]),
            rmse=float(np.sqrt(np.mean(g["error"] ** 2))),
            n_intervals=n,
            coverage90=k / n if n else math.nan,
            coverage_lo=lo,
            coverage_hi=hi,
        )
        if crlb is not None:
            cond = tuple(key[:len(keys) - 1])  # the condition without the strategy
            b = bounds.get(cond)
            value = float(b[int(g["index"].iloc[0])]) if b is not None else math.nan
            row["crlb"] = value
            row["rmse_over_crlb"] = row["rmse"] / value if value > 0 else math.nan
        out.append(row)
    return _captioned(pd.DataFrame(out), df)


def _crlb_lookup(df: Any, crlb: CrlbProvider) -> dict[tuple[Any, ...], Any]:
    """CRLB (% per parameter) of every condition (scenario, n_stations, stations, noise and,
    when the runs have it, treatment), one call of ``crlb`` at its first run each."""
    out: dict[tuple[Any, ...], Any] = {}
    shared: dict[str, Any] = {}  # fisher_crlb: one marginal bound for all unknown-road treatments
    for key, g in _groups(df, _keys(df)[:-1]):
        r = g.iloc[0]
        cond = {
            "scenario_json": r["scenario_json"],
            "stations": r["stations_json"],
            "noise": r["noise"],
            "truth": r["truth"],
            "names": r["names"],
            "cost_form": r["cost_form"],
            "bounds": r.get("bounds_json"),
            "noise_seed": r.get("noise_seed"),
            "treatment": r.get("treatment", KNOWN),
        }
        if crlb is fisher_crlb:
            scen = _maybe_json(r["scenario_json"])
            scen = {k: v for k, v in scen.items() if k != "treatment"}
            tag = json.dumps([scen, r["stations_json"], float(r["noise"]), cond["bounds"],
                              cond["noise_seed"], cond["treatment"] == KNOWN], sort_keys=True,
                             default=str)
            if tag not in shared:
                shared[tag] = np.asarray(crlb(cond), dtype=np.float64)
            out[tuple(key)] = shared[tag]
            continue
        out[tuple(key)] = np.asarray(crlb(cond), dtype=np.float64)
    return out


def _ert(nfev: Any, success: Any) -> float:
    k = int(np.sum(success))
    return float(np.sum(nfev)) / k if k else math.inf


def ert_table(
    df: Any, targets: Sequence[float] = TARGETS, n_boot: int = 1000, seed: int = 0
) -> Any:
    """Expected running time (COCO) per condition, strategy and target, with a bootstrap CI.

    Columns: the :data:`CONDITION` columns, ``target`` (%), ``runs``, ``successes``, ``ert``
    (forward evaluations; inf without success), ``ert_lo`` / ``ert_hi`` (2.5 and 97.5 %
    percentiles of ``n_boot`` resamples of the runs with ``numpy.random.default_rng(seed)``).
    """
    pd = _pandas()
    targets = _check_targets(targets)
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1, got {n_boot!r}")
    rng = np.random.default_rng(seed)
    keys = _keys(df)
    out = []
    for key, g in _groups(df):
        nfev = g["nfev"].to_numpy(dtype=np.float64)
        max_err = g["max_error"].to_numpy(dtype=np.float64)
        ok = ~g["failed"].to_numpy()
        idx = rng.integers(0, len(g), size=(n_boot, len(g)))
        for tau in targets:
            succ = ok & (np.nan_to_num(max_err, nan=np.inf) <= tau)
            k = succ[idx].sum(axis=1)
            total = nfev[idx].sum(axis=1)
            boot = np.where(k > 0, total / np.maximum(k, 1), np.inf)
            lo, hi = np.quantile(boot, [0.025, 0.975], method="inverted_cdf")
            out.append({
                **dict(zip(keys, key, strict=True)),
                "target": tau,
                "runs": len(g),
                "successes": int(succ.sum()),
                "ert": _ert(nfev, succ),
                "ert_lo": float(lo),
                "ert_hi": float(hi),
            })
    return _captioned(pd.DataFrame(out), df)


def _paper_label(case: int, noise: float, stations: Sequence[float], options: Mapping[str, Any]
                 ) -> str | None:
    """The PAPER_RESULTS condition label matching a run, or None."""
    from vehid.problem.cases import STATION_LAYOUTS

    n = len(stations)
    if tuple(stations) != STATION_LAYOUTS.get(n):
        return None
    pct = f"{noise:.0%}"
    if case == 1:
        return "noise-free" if noise == 0.0 else None
    if case == 2:
        return f"pop={options.get('population_size', 30)}" if noise == 0.05 else None
    if case == 3:
        return f"noise={pct}"
    if case == 4:
        return f"stations={n} noise={pct}"
    if case == 5:
        return f"stations={n}" if noise == 0.10 else None
    return None


def paper_tables(df: Any) -> dict[int, Any]:
    """The layout of the paper's Tables 2, 4, 5, 7 and 9 for the runs on paper cases.

    For each case (key) a DataFrame with one row per condition, strategy and parameter:
    ``table`` (the paper's table), ``condition`` (the paper's label), ``strategy``,
    ``parameter``, ``true``, ``paper`` (identified value printed in the paper), ``paper_err``
    (%, eq. 34 recomputed), ``n`` (runs), ``estimate`` (median over the seeds), ``err_median``
    and ``err_iqr`` (%), ``err_max`` (%). Conditions the paper did not study are left out.
    """
    pd = _pandas()
    from .paper_tables import PAPER_RESULTS

    cases = df[df["case_number"].notna() & ~df["failed"]]
    out: dict[int, Any] = {}
    for case in sorted({int(c) for c in cases["case_number"]}):
        sub = cases[cases["case_number"] == case]
        labels = [
            _paper_label(case, r["noise"], r["stations_json"], r["options"])
            for _, r in sub.iterrows()
        ]
        sub = sub.assign(condition=labels)
        sub = sub[sub["condition"].notna()]
        records = []
        for (cond, strat), g in _groups(sub, ("condition", "strategy")):
            paper = PAPER_RESULTS.get((case, cond))
            truth = g["truth"].iloc[0]
            est = np.array(list(g["estimate"]), dtype=np.float64)
            err = np.array(list(g["errors"]), dtype=np.float64)
            for i, name in enumerate(g["names"].iloc[0]):
                pv = paper.values[i] if paper else math.nan
                records.append({
                    "table": paper.table if paper else "",
                    "condition": cond,
                    "strategy": strat,
                    "parameter": name,
                    "true": truth[i],
                    "paper": pv,
                    "paper_err": abs(pv - truth[i]) / truth[i] * 100.0,
                    "n": len(g),
                    "estimate": float(np.median(est[:, i])),
                    "err_median": float(np.median(err[:, i])),
                    "err_iqr": _iqr(err[:, i]),
                    "err_max": float(np.max(err[:, i])),
                })
        if records:
            out[case] = _captioned(pd.DataFrame(records), df)
    return out


# --------------------------------------------------------------------------- formatting
def _cell(value: Any, latex: bool = False) -> str:
    if value is None:
        return "--" if latex else "–"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "--" if latex else "–"
        if math.isinf(v):
            return ("$\\infty$" if latex else "∞") if v > 0 else ("$-\\infty$" if latex else "-∞")
        return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.3g}"
    return _latex_escape(str(value)) if latex else str(value).replace("|", "\\|")


def _is_numeric(series: Any) -> bool:
    pd = _pandas()
    return bool(pd.api.types.is_numeric_dtype(series)) and not pd.api.types.is_bool_dtype(series)


def _caption(df: Any) -> str | None:
    caption = getattr(df, "attrs", {}).get("caption")
    return " ".join(str(caption).split()) if caption else None


def to_markdown(df: Any) -> str:
    """A GitHub-flavoured Markdown pipe table (numbers right-aligned, 3 significant digits),
    headed by the runs it covers (``df.attrs["caption"]``, see :func:`load_runs`) if known."""
    cols = [str(c) for c in df.columns]
    align = ["---:" if _is_numeric(df[c]) else ":---" for c in df.columns]
    caption = _caption(df)
    lines = [] if caption is None else [f"Runs: {caption}", ""]
    lines += [
        "| " + " | ".join(c.replace("|", "\\|") for c in cols) + " |",
        "| " + " | ".join(align) + " |",
    ]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}


def _latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text)


def to_latex(df: Any) -> str:
    """A booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), after a comment line naming
    the runs it covers (``df.attrs["caption"]``) if known."""
    spec = "".join("r" if _is_numeric(df[c]) else "l" for c in df.columns)
    caption = _caption(df)
    lines = [] if caption is None else [f"% Runs: {caption}"]
    lines += [
        f"\\begin{{tabular}}{{{spec}}}",
        "\\toprule",
        " & ".join(_latex_escape(str(c)) for c in df.columns) + " \\\\",
        "\\midrule",
    ]
    for row in df.itertuples(index=False):
        lines.append(" & ".join(_cell(v, latex=True) for v in row) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(lines) + "\n"


def write_table(df: Any, out_dir: str | os.PathLike[str], stem: str) -> list[Path]:
    """Write ``stem``.csv, .md and .tex into ``out_dir``; the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.csv", out / f"{stem}.md", out / f"{stem}.tex"]
    _atomic(paths[0], df.to_csv(index=False))
    _atomic(paths[1], to_markdown(df))
    _atomic(paths[2], to_latex(df))
    return paths


def _atomic(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def _check_targets(targets: Sequence[float]) -> tuple[float, ...]:
    try:
        out = tuple(float(t) for t in targets)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"targets must be a sequence of numbers (%), got {targets!r}") from exc
    if not out or any(not (math.isfinite(t) and t > 0) for t in out):
        raise ValueError(f"targets must be positive finite error levels (%), got {targets!r}")
    return out


# ------------------------------------------------------------------------------ report
def write_report(
    db_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    targets: Sequence[float] = TARGETS,
    figures: bool = True,
    crlb: CrlbProvider | None = None,
    spec_hash: str | None = None,
    n_boot: int = 1000,
    spec: str | None = "latest",
    metric: str = "max_error",
    baseline: str | None = None,
    alpha: float = 0.05,
    tie_rtol: float = 1e-3,
) -> list[Path]:
    """Write every table (CSV, Markdown, LaTeX) and figure (PNG) of a results database.

    Parameters
    ----------
    db_path : path
        Results database written by :func:`vehid.experiments.runner.run_study`.
    out_dir : path
        Output folder (created).
    targets : sequence of float
        Error targets, %.
    figures : bool
        Also draw the figures of :mod:`vehid.experiments.figures` (needs matplotlib).
    crlb : callable, optional
        CRLB provider (see :data:`CrlbProvider`) adding ``crlb`` and ``rmse_over_crlb`` to the
        accuracy table.
    spec_hash : str, optional
        Same as ``spec`` (the older keyword).
    n_boot : int
        Bootstrap resamples of the ERT intervals.
    spec : str or None
        Which runs (:func:`select_runs`): ``"latest"`` (default) the spec run last, ``"all"``
        every spec pooled, or a spec hash (unique prefix). The choice heads every Markdown and
        LaTeX table. The database is only read (SQLite ``mode=ro``).
    metric : str
        The per-run value the comparison statistics rank
        (:data:`vehid.experiments.stats.METRICS`; default ``"max_error"``, %).
    baseline : str, optional
        Strategy label the Wilcoxon signed-rank tests compare every other strategy with
        (Holm-corrected); default the first strategy of each condition.
    alpha : float
        Significance level of the statistics tables and of the CD diagrams' bars.
    tie_rtol : float
        Metric values of one record within this relative distance are tied in the ranks
        (:func:`vehid.experiments.stats.tie_within`).

    Returns
    -------
    list of Path
        The files written: ``summary``, ``comparison_error`` and ``comparison_nfev`` (strategies
        × conditions: median max error %, median forward evaluations), ``accuracy``, ``ert``
        and ``paper_case<K>`` tables,
        ``runs.csv`` (one row per run, flat) and the figures; the comparison statistics
        (:mod:`vehid.experiments.stats`): ``statistics.md`` (every condition's Friedman test,
        mean ranks and post-hoc p-values, or why it was skipped, or one line saying that
        scikit-posthocs is not installed), the tables ``friedman``, ``mean_ranks``,
        ``nemenyi`` and ``wilcoxon_baseline``, ``fixed_budget`` (best cost ÷ the record's
        best at 100, 1 000 and 10 000 evaluations) and one CD diagram per condition
        (``figures/cd_<scenario>_<n>.png``).

    Raises
    ------
    ValueError
        A bad ``metric``, ``baseline`` (not a strategy of the runs) or ``alpha``, besides the
        errors of :func:`load_runs`.
    """
    from . import stats

    if metric not in stats.METRICS:
        raise ValueError(f"metric must be one of {sorted(stats.METRICS)}, got {metric!r}")
    stats._check_alpha(alpha)
    stats.tie_within(np.zeros((1, 1)), tie_rtol)  # checks tie_rtol
    df = load_runs(db_path, spec_hash or spec)
    strategies = list(dict.fromkeys(df["strategy"]))
    if baseline is not None and baseline not in strategies:
        raise ValueError(f"baseline must be a strategy label of the runs, one of {strategies}, "
                         f"got {baseline!r}")
    out = Path(out_dir)
    written: list[Path] = []
    summary = summary_table(df, targets)
    written += write_table(summary, out, "summary")
    written += write_table(comparison_table(summary, "max_err_median"), out, "comparison_error")
    written += write_table(comparison_table(summary, "nfev_median"), out, "comparison_nfev")
    acc = accuracy_table(df, crlb)
    if not acc.empty:
        written += write_table(acc, out, "accuracy")
    written += write_table(ert_table(df, targets, n_boot=n_boot), out, "ert")
    written += write_table(data_table(df), out, "data")
    for case, table in paper_tables(df).items():
        written += write_table(table, out, f"paper_case{case}")
    written.append(_write_runs_csv(df, out))
    if figures:
        from .figures import write_figures

        written += write_figures(df, out / "figures", targets=targets)
    written += _write_statistics(df, out, metric, baseline, alpha, figures, tie_rtol)
    return written


def _write_statistics(df: Any, out: Path, metric: str, baseline: str | None, alpha: float,
                      figures: bool, tie_rtol: float = 1e-3) -> list[Path]:
    """The comparison statistics of :func:`write_report` (tables, CD diagrams, Markdown)."""
    from . import stats

    written: list[Path] = []
    budget = stats.fixed_budget_table(df)
    if not budget.empty:
        written += write_table(_captioned(budget, df), out, "fixed_budget")
    path = out / "statistics.md"
    missing = stats.missing_library()
    if missing is not None:
        _atomic(path, missing + "\n")
        return [*written, path]
    tests = stats.compare_strategies(df, metric, baseline, tie_rtol)
    for stem, table in (("friedman", stats.friedman_table(tests)),
                        ("mean_ranks", stats.ranks_table(tests)),
                        ("nemenyi", stats.nemenyi_table(tests, alpha)),
                        ("wilcoxon_baseline", stats.baseline_table(tests, alpha))):
        if not table.empty:
            written += write_table(_captioned(table, df), out, stem)
    links: dict[int, str] = {}
    if figures:
        from .figures import write_cd_diagrams

        cd = write_cd_diagrams(tests, out / "figures", alpha)
        written += list(cd.values())
        links = {i: p.relative_to(out).as_posix() for i, p in cd.items()}
    _atomic(path, stats.statistics_markdown(tests, _caption(df), alpha, links, tie_rtol))
    written.append(path)
    return written


def _write_runs_csv(df: Any, out: Path) -> Path:
    """Flat per-run CSV: one column per parameter estimate and error."""
    flat = df.drop(columns=["trace", "error", "scenario_json", "extras_json", "bounds_json"])
    for col in ("estimate", "errors", "lower", "upper", "options", "truth", "names",
                "stations_json"):
        flat[col] = flat[col].map(lambda v: json.dumps(v) if v is not None else "")
    path = out / "runs.csv"
    out.mkdir(parents=True, exist_ok=True)
    _atomic(path, flat.to_csv(index=False))
    return path
