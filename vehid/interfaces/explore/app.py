"""The Bokeh document and server of ``vehid explore``, on 127.0.0.1 only.

Every widget change recomputes :func:`~vehid.interfaces.explore.logic.explore_state` in the
server (sliders on release) and pushes the new bound, record, fit and contact force to the
page. Widgets and outputs carry CSS classes ``vehid-<name>`` (``vehid-noise``,
``vehid-bound``, ...) for the browser test.
"""

from __future__ import annotations

import html
import socket
import time
from typing import Any

import numpy as np

from ..._optional import require
from .logic import (
    DEFAULT_PARAMETERS,
    LEVEL,
    MODELS,
    ROADS,
    SPEED_RANGE,
    ExploreInputs,
    ExploreState,
    explore_state,
    parameter_range,
)

__all__ = ["HOST", "bound_html", "make_document", "make_server", "serve"]

#: The only interface the explorer listens on.
HOST = "127.0.0.1"
_STATIONS = ("1", "2", "3", "4", "6")
_Z90 = 1.6448536269514722  # standard normal 95 % quantile: a central 90 % interval is ± z σ


def bound_html(state: ExploreState) -> str:
    """The table of bound and fit, one row per parameter, as HTML."""
    rows = []
    for i, name in enumerate(state.names):
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td>{state.truth[i]:.4g}</td>"
            f"<td>{state.relative_bound[i]:.2f}</td><td>{state.estimate[i]:.4g}</td>"
            f"<td>[{state.lower[i]:.4g}, {state.upper[i]:.4g}]</td>"
            f"<td>{state.relative_error[i]:+.2f}</td><td>{html.escape(state.units[i])}</td></tr>"
        )
    road = ("road smooth" if state.inputs.road == "none"
            else f"road class {state.inputs.road} integrated out of the bound; the fit ignores it")
    head = ("<tr><th>parameter</th><th>truth</th><th>CRLB std %</th><th>LS estimate</th>"
            f"<th>{100 * LEVEL:g} % interval</th><th>error %</th><th>unit</th></tr>")
    return (f"<b>Cramér–Rao bound and least-squares fit</b> ({road}; "
            f"{html.escape(state.bound.weakest_description)})"
            f"<table style='border-collapse:collapse' border='1' cellpadding='3'>{head}"
            f"{''.join(rows)}</table>")


#: Kernel structures this process has computed (vehicle model, stations, road or not).
_SEEN: set[tuple[str, str, bool]] = set()


def _structure(model: str, stations: str, road: str) -> tuple[str, str, bool]:
    return model, stations, road != "none"


def _options(values: tuple[str, ...]) -> list[Any]:
    return list(values)


def _status(state: ExploreState, seconds: float) -> str:
    parts = ", ".join(f"{k} {v:.2f}" for k, v in state.timings.items())
    notes = "".join(f"<br>⚠ {html.escape(n)}" for n in state.notes)
    return (f"updated in {seconds:.2f} s ({parts}; fit {state.nfev} model evaluations){notes}"
            "<br><i>A new structure (model, stations, road) compiles its kernels once: "
            "seconds for two_dof, up to minutes for half_car on a busy machine.</i>")


def make_document(doc: Any) -> None:
    """Fill a Bokeh document with the explorer's widgets, figures and callbacks."""
    require("bokeh", "explore")
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource, FactorRange
    from bokeh.models.widgets import Div, Select, Slider, Spinner
    from bokeh.plotting import figure

    def slider(title: str, lo: float, hi: float, value: float, step: float, key: str,
               fmt: str = "0[.]00") -> Slider:
        return Slider(title=title, start=lo, end=hi, value=value, step=step, format=fmt,
                      css_classes=[f"vehid-{key}"], width=260)

    noise = slider("noise level (%)", 0.5, 20.0, 5.0, 0.5, "noise")
    speed = slider("speed (m/s)", SPEED_RANGE[0], SPEED_RANGE[1], 17.0, 1.0, "speed")
    stations = Select(title="stations (Table 6 layouts)", value="1", options=_options(_STATIONS),
                      css_classes=["vehid-stations"], width=260)
    model = Select(title="vehicle model", value="two_dof", options=_options(MODELS),
                   css_classes=["vehid-model"], width=260)
    road = Select(title="road (ISO 8608 class)", value="none", options=_options(ROADS),
                  css_classes=["vehid-road"], width=260)
    seed = Spinner(title="seed (noise, road, starts)", low=0, step=1, value=0, width=260,
                   css_classes=["vehid-seed"])
    params_box = column()
    param_sliders: dict[str, Slider] = {}
    status = Div(text="computing…", css_classes=["vehid-status"], width=280)
    table = Div(text="", css_classes=["vehid-bound"], width=760)

    record = ColumnDataSource(data={"t": [], "measured": [], "clean": [], "fitted": []})
    pars = ColumnDataSource(data={"name": [], "err": [], "lo": [], "hi": [], "b": [], "nb": []})
    force = ColumnDataSource(data={"t": [], "f0": [], "g0": [], "f1": [], "g1": []})

    names = FactorRange()
    fig_b = figure(x_range=names, height=240, width=760, toolbar_location=None,
                   title=f"fit error (dot) and its {100 * LEVEL:g} % interval; grey: ± z·CRLB, "
                         "the narrowest unbiased 90 % interval", y_axis_label="% of truth")
    fig_b.vbar(x="name", bottom="nb", top="b", width=0.6, source=pars, color="#cccccc")
    fig_b.scatter(x="name", y="err", size=9, source=pars, color="#d62728")
    fig_b.segment(x0="name", x1="name", y0="lo", y1="hi", source=pars, color="#d62728")
    for end in ("lo", "hi"):
        fig_b.scatter(x="name", y=end, marker="dash", size=14, source=pars, color="#d62728")
    fig_r = figure(height=210, width=760, toolbar_location=None, x_axis_label="t (s)",
                   y_axis_label="m/s²", title="record at the first station")
    fig_r.scatter("t", "measured", source=record, size=3, color="#999999", legend_label="noisy")
    fig_r.line("t", "clean", source=record, color="#1f77b4", legend_label="noise-free")
    fig_r.line("t", "fitted", source=record, color="#d62728", line_dash="dashed",
               legend_label="fit")
    fig_f = figure(height=210, width=760, toolbar_location=None, x_axis_label="t (s)",
                   y_axis_label="kN", title="contact force (truth solid, fit dashed)")
    fig_f.line("t", "f0", source=force, color="#1f77b4", legend_label="axle 1")
    fig_f.line("t", "g0", source=force, color="#1f77b4", line_dash="dashed")
    second = [fig_f.line("t", "f1", source=force, color="#2ca02c",
                         legend_label="axle 2 (half car)"),
              fig_f.line("t", "g1", source=force, color="#2ca02c", line_dash="dashed")]
    for fig in (fig_r, fig_f):
        fig.legend.location = "top_right"
        fig.legend.orientation = "horizontal"
        fig.legend.click_policy = "hide"

    def rebuild_params() -> None:
        param_sliders.clear()
        for name, value in DEFAULT_PARAMETERS[model.value].items():
            lo, hi = parameter_range(model.value, name)
            s = slider(name, lo, hi, value, (hi - lo) / 200.0, f"param-{name}", "0.[000]a")
            s.on_change("value_throttled", lambda attr, old, new: schedule())
            param_sliders[name] = s
        params_box.children = list(param_sliders.values())

    def inputs() -> ExploreInputs:
        return ExploreInputs(noise=noise.value / 100.0, n_stations=int(stations.value),
                             speed=float(speed.value), model=model.value, road=road.value,
                             seed=int(seed.value or 0),
                             parameters={k: s.value for k, s in param_sliders.items()})

    def update() -> None:
        t0 = time.perf_counter()
        try:
            state = explore_state(inputs())
        except (ValueError, RuntimeError) as exc:
            status.text = f"<b style='color:#b00'>{html.escape(str(exc))}</b>"
            return
        p = state.truth
        pars.data = {
            "name": list(state.names), "err": state.relative_error,
            "lo": 100.0 * (state.lower / p - 1.0), "hi": 100.0 * (state.upper / p - 1.0),
            "b": _Z90 * state.relative_bound, "nb": -_Z90 * state.relative_bound}
        names.factors = list(state.names)
        record.data = {"t": state.t, "measured": state.measured[0], "clean": state.clean[0],
                       "fitted": state.fitted[0]}
        n_axles = state.force_true.shape[0]
        f, g = state.force_true / 1e3, state.force_fit / 1e3
        zeros = np.full_like(state.t, np.nan)
        force.data = {"t": state.t, "f0": f[0], "g0": g[0],
                      "f1": f[1] if n_axles > 1 else zeros, "g1": g[1] if n_axles > 1 else zeros}
        for line in second:
            line.visible = n_axles > 1
        _SEEN.add(_structure(model.value, stations.value, road.value))
        table.text = bound_html(state)
        status.text = _status(state, time.perf_counter() - t0)

    def schedule() -> None:
        key = _structure(model.value, stations.value, road.value)
        status.text = ("computing…" if key in _SEEN else
                       "compiling the kernels of a new structure, once: seconds for "
                       "two_dof, up to minutes for half_car on a busy machine…")
        doc.add_next_tick_callback(update)

    def on_model(attr: str, old: Any, new: Any) -> None:
        rebuild_params()
        schedule()

    rebuild_params()
    for w in (noise, speed):
        w.on_change("value_throttled", lambda attr, old, new: schedule())
    for choice in (stations, road, seed):
        choice.on_change("value", lambda attr, old, new: schedule())
    model.on_change("value", on_model)
    controls = column(Div(text="<h2 style='margin:0'>vehid explore</h2>"), noise, stations,
                      speed, model, road, seed, Div(text="<b>true vehicle</b> (SI units)"),
                      params_box, status, width=300)
    doc.add_root(row(controls, column(table, fig_b, fig_r, fig_f)))
    doc.title = "vehid explore"
    update()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def make_server(port: int = 0) -> Any:
    """A Bokeh server of the explorer on ``HOST`` (not started).

    Parameters
    ----------
    port : int
        TCP port, 1-65535; 0 picks a free one.

    Raises
    ------
    ValueError
        For a port outside 0-65535.
    OSError
        If the port cannot be bound (in use, not permitted).
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in 0-65535, got {port!r}")
    require("bokeh", "explore")
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.server.server import Server

    port = port or _free_port()
    return Server({"/": Application(FunctionHandler(make_document))}, address=HOST, port=port,
                  allow_websocket_origin=[f"{HOST}:{port}"], num_procs=1)


def serve(port: int = 0, open_browser: bool = True, prewarm: bool = True) -> None:
    """Serve the explorer on ``http://127.0.0.1:PORT/`` until interrupted.

    ``prewarm`` computes the first page's state before serving (the numba kernels of its
    structure are compiled or loaded from the cache then, not on the first page load).
    """
    server = make_server(port)  # binds first: a bad port fails before any work
    if prewarm:
        explore_state(ExploreInputs())
        _SEEN.add(_structure("two_dof", "1", "none"))
    server.start()
    print(f"vehid explore: serving on http://{HOST}:{server.port}/ (Ctrl-C to stop)",
          flush=True)
    if open_browser:
        server.io_loop.add_callback(server.show, "/")
    try:
        server.io_loop.start()
    finally:
        server.stop()
