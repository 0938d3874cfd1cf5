r"""Source of the straight-line tangent kernels: the lane kernel's step and its derivative.

The kernel marches a block of candidates (one per SIMD lane, as
:mod:`vehid.model.lane_source`) and, beside each primal step, the tangent-linear step of the
same discrete recursion along T parameter directions (derivation in
:mod:`vehid.model.sensitivity`). Its primal step is :class:`~vehid.model.lane_source.StepWriter`'s,
so the prediction is the lane kernel's, bit for bit; the tangent needs of the primal step only
what depends on θ: the axle vectors p_a, the capacitance factors and the forcing.

Per step and lane, after the primal state update, the **forcing** of direction t is written
from the derivatives of the step coefficients ċ (only the entries that can be non-zero for the
direction's vehicle, :func:`tangent_key`):

.. math::

    F_a = \dot P_a + \textstyle\sum_b \dot M_{cc,ab}(\tilde h_b + g_b^T\ddot\eta)
          + \dot{\hat C}_{ab}(\dot{\tilde w}_b + \omega_b) + \dot K_{a,ab}\tilde w_b
          + \dot{\hat K}_{ab}\psi_b + \textstyle\sum_j \dot C_{z,aj}\dot{\tilde z}_j
          + \dot K_{z,aj}\tilde z_j ,\qquad
    F_{z,i} = \textstyle\sum_j \dot{D^{-1}}_{ij} b_j + D^{-1}_{ij}\dot b^{(c)}_j
              - \dot X_{c,ia}\omega_a - \dot X_{k,ia}\psi_a ,

with :math:`\dot b^{(c)} = -(\dot C_{ii}\dot{\tilde z} + \dot K_{ii}\tilde z + \dot C_{ic}
\dot{\tilde w} + \dot K_{ic}\tilde w)`. Then one loop over the directions runs the linear
tangent step (the primal step's arithmetic on the tangent state, the capacitance solve with
the primal's factors) with :math:`F_a` added to the contact force and :math:`F_z` to the
vehicle accelerations. The generated body holds one tangent step, whatever T, so the source
stays about twice the lane kernel's.
"""

from __future__ import annotations

import functools
from typing import Any

from .kernel import block_offsets
from .lane_source import BLOCK, JIT, StepWriter, load_kernel, supported

__all__ = ["MAX_DIRECTIONS", "kernel_for", "source", "tangent_key"]

#: Most tangent directions given a straight-line kernel (beyond: the per-candidate march).
MAX_DIRECTIONS = 24
_VERSION = 3


def tangent_key(
    base: tuple[Any, ...], directions: tuple[tuple[int, tuple[int, ...]], ...]
) -> tuple[Any, ...]:
    """The structure of a tangent kernel: the lane kernel's ``base`` key (not fused) and, per
    direction, (its vehicle, the offsets of the coefficients of one step class of that
    vehicle's block whose derivative may be non-zero)."""
    return (tuple(base), tuple((int(s), tuple(int(o) for o in offs))
                               for s, offs in directions))


def tangent_supported(key: tuple[Any, ...]) -> bool:
    """Whether ``key`` gets a straight-line tangent kernel."""
    base, dirs = key
    return supported(base) and not base[5] and 0 < len(dirs) <= MAX_DIRECTIONS


def source(key: tuple[Any, ...]) -> str:
    """Python source (numba) of the tangent kernel ``march`` of structure ``key``."""
    base, dirs = key
    lines: list[str] = []
    sw = StepWriter(base, lines)
    w, S, step = sw.w, sw.S, sw.step
    n, Q, NA, ND, NS = sw.n, sw.Q, sw.NA, sw.ND, sw.NS
    T = len(dirs)
    NF = NA + ND  # forcing rows per direction: contact forces, vehicle accelerations
    # rows appended to the lane kernel's: coefficient derivatives (per direction both step
    # classes of its listed offsets), tangent states, forcing, p vectors, capacitance factors
    # (multipliers, upper triangle, inverse pivots), the tangent's station accelerations
    dc_at, at = [], 0
    for _, offs in dirs:
        dc_at.append(at)
        at += len(offs)
    NDC = at  # derivative rows of one step class (dst holds both, st the step's)
    R_DC = sw.ROWS
    R_F = R_DC + NDC
    R_P = R_F + T * NF
    tri = [(r, i) for i in range(NA) for r in range(i + 1, NA)]
    R_L = R_P + NA * n
    R_U = R_L + len(tri)
    R_IV = R_U + len(tri)
    ROWS = R_IV + NA
    J = range(n)
    tri_at = {ri: k for k, ri in enumerate(tri)}

    def V(row: int) -> str:
        """Row ``row`` of the primal quantities saved for the tangent step."""
        return S(row)

    def switch(p: str) -> None:
        """Before the primal lane loop: the derivative rows of the step's class into st."""
        w(f"{p}if co != cur:")
        w(f"{p}    cur = co")
        w(f"{p}    for i in range({NDC}):")
        w(f"{p}        for ln in range(nl):")
        w(f"{p}            st[({R_DC} + i) * {BLOCK} + ln] = dst[(co * {NDC} + i) * {BLOCK} + ln]")

    def forcing(q: str) -> None:
        """Inside the primal lane loop: save what the tangent needs, write the forcing."""
        for a in range(NA):
            w(f"{q}gg{a} = {' + '.join(f'g{a}_1_{j} * ac{j}' for j in J)}")
            w(f"{q}tom{a} = {' + '.join(f'g{a}_4_{j} * ac{j}' for j in J)}")
            w(f"{q}tps{a} = {' + '.join(f'g{a}_0_{j} * ac{j}' for j in J)}")
            for j in J:
                w(f"{q}{V(R_P + a * n + j)} = p{a}_{j}")
            w(f"{q}{V(R_IV + a)} = iv{a}")
        for (r, i), k in tri_at.items():
            w(f"{q}{V(R_L + k)} = cap{r}_{i} * iv{i}")
            w(f"{q}{V(R_U + k)} = cap{i}_{r}")
        for t, (s, offs) in enumerate(dirs):
            d, A = sw.vehicles[s]
            _, a0, z0 = sw.offs[s]
            o = block_offsets(d, A)
            where = {off: k for k, off in enumerate(offs)}

            def dc(block: str, idx: int, t: int = t, where: dict[int, int] = where,
                   o: dict[str, int] = o) -> str | None:
                k = where.get(o[block] + idx)
                return None if k is None else S(R_DC + dc_at[t] + k)

            def total(pairs: list[tuple[str | None, str]]) -> str:
                terms = [f"{c} * {x}" if x else c for c, x in pairs if c is not None]
                return " + ".join(terms) if terms else "0.0"

            for i in range(d):
                pairs = [(dc("cii", i * d + jd), f"zdt{z0 + jd}") for jd in range(d)]
                pairs += [(dc("kii", i * d + jd), f"zt{z0 + jd}") for jd in range(d)]
                pairs += [(dc("cic", i * A + ia), f"wdt{a0 + ia}") for ia in range(A)]
                pairs += [(dc("kic", i * A + ia), f"wt{a0 + ia}") for ia in range(A)]
                w(f"{q}fb{i} = -({total(pairs)})")
            row = t * NF
            for ia in range(A):
                pairs = [(dc("load", ia), "")]
                for ib in range(A):
                    b = a0 + ib
                    pairs += [(dc("mcc", ia * A + ib), f"(ht{b} + gg{b})"),
                              (dc("chat", ia * A + ib), f"(wdt{b} + tom{b})"),
                              (dc("ka", ia * A + ib), f"wt{b}"),
                              (dc("khat", ia * A + ib), f"tps{b}")]
                pairs += [(dc("cz", ia * d + jd), f"zdt{z0 + jd}") for jd in range(d)]
                pairs += [(dc("kz", ia * d + jd), f"zt{z0 + jd}") for jd in range(d)]
                w(f"{q}{S(R_F + row + a0 + ia)} = {total(pairs)}")
            for i in range(d):
                pairs = [(dc("dinv", i * d + jd), f"bz{z0 + jd}") for jd in range(d)]
                pairs += [(sw.c(s, o["dinv"] + i * d + jd), f"fb{jd}") for jd in range(d)]
                pairs += [(dc("xc", i * A + ia), f"tom{a0 + ia}") for ia in range(A)]
                pairs += [(dc("xk", i * A + ia), f"tps{a0 + ia}") for ia in range(A)]
                plus = total(pairs[: 2 * d])
                minus = "".join(f" - {c} * {x}" for c, x in pairs[2 * d:] if c is not None)
                w(f"{q}{S(R_F + row + NA + z0 + i)} = {plus}{minus}")

    def tangent(output: bool) -> Any:
        def emit(p: str) -> None:
            """After the primal lane loop: the tangent step of every direction."""
            w(f"{p}for t in range({T}):")
            w(f"{p}    tb = t * {NS * BLOCK}")
            w(f"{p}    fb_ = ({R_F} + t * {NF}) * {BLOCK}")
            w(f"{p}    for ln in range(nl):")
            r = p + "        "

            def TS(i: int) -> str:
                return f"ts[tb + {i * BLOCK} + ln]"

            def F(i: int) -> str:
                return f"st[fb_ + {i * BLOCK} + ln]"

            for j in J:
                w(f"{r}a_ = {TS(2 * n + j)}")
                w(f"{r}dut{j} = {TS(j)} + hk * {TS(n + j)} + c1 * a_")
                w(f"{r}dvt{j} = {TS(n + j)} + c2 * a_")
                rhs = f"aw{j} * dut{j}"
                if sw.damped:
                    rhs += f" + ac_{j} * dvt{j}"
                w(f"{r}dx{j} = {rhs}")
            for i in range(ND):
                w(f"{r}dzt{i} = {TS(3 * n + i)} + hk * {TS(3 * n + ND + i)} "
                  f"+ c1 * {TS(3 * n + 2 * ND + i)}")
                w(f"{r}dzdt{i} = {TS(3 * n + ND + i)} + c2 * {TS(3 * n + 2 * ND + i)}")
            for a in range(NA):
                w(f"{r}dwt{a} = {' + '.join(f'g{a}_0_{j} * dut{j}' for j in J)}")
                w(f"{r}dwdt{a} = "
                  f"{' + '.join(f'g{a}_0_{j} * dvt{j} + g{a}_5_{j} * dut{j}' for j in J)}")
                w(f"{r}dht{a} = "
                  f"{' + '.join(f'g{a}_2_{j} * dvt{j} + g{a}_3_{j} * dut{j}' for j in J)}")
            for s, (d, A) in enumerate(sw.vehicles):
                _, a0, z0 = sw.offs[s]
                o = block_offsets(d, A)

                def c(block: str, idx: int, s: int = s, o: dict[str, int] = o) -> str:
                    return sw.c(s, o[block] + idx)

                for i in range(d):
                    terms = [f"{c('cii', i * d + jd)} * dzdt{z0 + jd} + "
                             f"{c('kii', i * d + jd)} * dzt{z0 + jd}" for jd in range(d)]
                    terms += [f"{c('cic', i * A + ia)} * dwdt{a0 + ia} + "
                              f"{c('kic', i * A + ia)} * dwt{a0 + ia}" for ia in range(A)]
                    w(f"{r}dbz{z0 + i} = -({' + '.join(terms)})")
                for ia in range(A):
                    a = a0 + ia
                    terms = [f"{c('mcc', ia * A + ib)} * dht{a0 + ib} + "
                             f"{c('chat', ia * A + ib)} * dwdt{a0 + ib} + "
                             f"{c('ka', ia * A + ib)} * dwt{a0 + ib}" for ib in range(A)]
                    terms += [f"{c('cz', ia * d + jd)} * dzdt{z0 + jd} + "
                              f"{c('kz', ia * d + jd)} * dzt{z0 + jd}" for jd in range(d)]
                    w(f"{r}dal_ = {' + '.join([*terms, F(a)])}")
                    for j in J:
                        w(f"{r}dx{j} -= gd{a}_{j} * dal_")
            for a in range(NA):
                w(f"{r}dzz{a} = {' + '.join(f'{V(R_P + a * n + j)} * dx{j}' for j in J)}")
            for i in range(NA):
                for rr in range(i + 1, NA):
                    w(f"{r}dzz{rr} -= {V(R_L + tri_at[(rr, i)])} * dzz{i}")
            for i in range(NA - 1, -1, -1):
                rest = "".join(f" - {V(R_U + tri_at[(cc, i)])} * dzz{cc}"
                               for cc in range(i + 1, NA))
                w(f"{r}dzz{i} = (dzz{i}{rest}) * {V(R_IV + i)}")
            for j in J:
                corr = " - ".join(f"g{a}_6_{j} * dzz{a}" for a in range(NA))
                w(f"{r}dac{j} = dx{j} - {corr}")
                w(f"{r}{TS(j)} = dut{j} + hb * dac{j}")
                w(f"{r}{TS(n + j)} = dvt{j} + hg * dac{j}")
                w(f"{r}{TS(2 * n + j)} = dac{j}")
            if ND:
                for a in range(NA):
                    w(f"{r}dom{a} = {' + '.join(f'g{a}_4_{j} * dac{j}' for j in J)}")
                    w(f"{r}dps{a} = {' + '.join(f'g{a}_0_{j} * dac{j}' for j in J)}")
            for s, (d, A) in enumerate(sw.vehicles):
                _, a0, z0 = sw.offs[s]
                o = block_offsets(d, A)
                for i in range(d):
                    plus = " + ".join(f"{sw.c(s, o['dinv'] + i * d + jd)} * dbz{z0 + jd}"
                                      for jd in range(d))
                    minus = "".join(
                        f" - {sw.c(s, o['xc'] + i * A + ia)} * dom{a0 + ia}"
                        f" - {sw.c(s, o['xk'] + i * A + ia)} * dps{a0 + ia}" for ia in range(A))
                    w(f"{r}dzdd_ = {plus}{minus} + {F(NA + z0 + i)}")
                    w(f"{r}{TS(3 * n + z0 + i)} = dzt{z0 + i} + hb * dzdd_")
                    w(f"{r}{TS(3 * n + ND + z0 + i)} = dzdt{z0 + i} + hg * dzdd_")
                    w(f"{r}{TS(3 * n + 2 * ND + z0 + i)} = dzdd_")
            if output:
                for qq in range(Q):
                    w(f"{r}jo[{qq * BLOCK} + ln] = {' + '.join(f'sp{qq}_{j} * dac{j}' for j in J)}")
                w(f"{p}    for qq in range({Q}):")
                w(f"{p}        for ln in range(nl):")
                w(f"{p}            jac[b0 + ln, qq, ko, t] = jo[qq * {BLOCK} + ln]")
        return emit

    w('"""Generated by vehid.model.tangent_source; do not edit (rewritten when it changes)."""')
    w("import numba")
    w("import numpy as np")
    w("")
    w("")
    w(JIT)
    w("def march(cl, dcl, weight, h, beta, gamma, omega2, cdamp, dg, vec, station_phi, bound,")
    w("          road, k_out, s_in, ds_in, out, jac, flags):")
    w(f"    L = {BLOCK}")
    w("    B = flags.shape[0]")
    w("    K1 = h.shape[0]")
    sw.constants()
    w(f"    st = np.empty({ROWS * BLOCK})")
    w(f"    ts = np.empty({T * NS * BLOCK})")
    w(f"    dst = np.empty({max(2 * NDC, 1) * BLOCK})")
    w(f"    jo = np.empty({Q * BLOCK})")
    w("    rho = np.zeros(L, dtype=np.int64)")
    w("    n_road = road.shape[0]")
    w("    for b0 in range(0, B, L):")
    w("        nl = min(L, B - b0)")
    sw.init_lanes()
    w(f"            for i in range({2 * NDC}):")
    w(f"                dst[i * {BLOCK} + ln] = dcl[i, bb]")
    w(f"            for t in range({T}):")
    w(f"                for i in range({NS}):")
    w(f"                    ts[(t * {NS} + i) * {BLOCK} + ln] = (")
    w("                        ds_in[bb, i, t] if ds_in.shape[0] > 0 else 0.0)")
    w(f"            for i in range({T * NF}):")
    w(f"                st[({R_F} + i) * {BLOCK} + ln] = 0.0")
    w("        cur = -1")
    # one step for the approach and the output grid (an approach step writes its stations to
    # index 0, which the first output step overwrites): half the source of two steps
    w("        for k in range(K1):")
    w("            ko = max(k - k_out, 0)")
    step(True, "            ", forcing, tangent(True), switch)
    sw.flag_lanes()
    w("    return 0")
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=64)
def kernel_for(key: tuple[Any, ...]) -> Any:
    """The compiled tangent ``march`` of structure ``key`` (written and imported on first use;
    numba-cached on disk like the lane kernels)."""
    return load_kernel(source(key), "tangent", _VERSION)
