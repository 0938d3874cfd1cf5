"""Start-up of ``import vehid`` and of the command line's help, each in a fresh process.

::

    python benchmarks/bench_startup.py [--repeat 7]

Every command runs ``--repeat`` times in a new interpreter of this venv, alternating with the
others so that drift on a shared machine hits all alike; each line is the best wall time
(ms) and its ratio to ``python -c pass`` measured in the same run, and the heavy modules the
command loaded (numpy, scipy, numba; checked in a separate run with a wrapper that lists
``sys.modules``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

_MAIN = "from vehid.interfaces.cli import main; main({!r})"
#: (label, code run by ``python -c``)
CASES: tuple[tuple[str, str], ...] = (
    ("python -c pass", "pass"),
    ("import vehid", "import vehid"),
    ("vehid --help", _MAIN.format(["--help"])),
    ("vehid identify --help", _MAIN.format(["identify", "--help"])),
    ("vehid run --help", _MAIN.format(["run", "--help"])),
    ("vehid road --help", _MAIN.format(["road", "--help"])),
    ("import vehid; vehid.Objective", "import vehid; vehid.Objective"),
)
HEAVY = ("numpy", "scipy", "scipy.interpolate", "numba")


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def _loaded(code: str) -> list[str]:
    wrapper = (
        "import contextlib, io, sys\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n        exec(compile(sys.argv[1], '<bench>', 'exec'))\n"
        "    except SystemExit:\n        pass\n"
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", wrapper, code], capture_output=True, text=True,
                         check=False).stdout.strip().splitlines()
    return out[-1].split() if out else []


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    script = str(Path(sys.executable).with_name("vehid"))
    runs = [(label, [sys.executable, "-c", code]) for label, code in CASES]
    runs.append(("vehid --help (console script)", [script, "--help"]))
    best = {label: float("inf") for label, _ in runs}
    for _ in range(args.repeat):
        for label, argv_ in runs:
            best[label] = min(best[label], _wall(argv_))
    base = best["python -c pass"]
    print(f"best of {args.repeat}, fresh processes ({sys.executable})")
    print(f"{'':32s} {'ms':>7s} {'/ pass':>7s}  heavy modules loaded")
    for label, _ in runs:
        code = dict(CASES).get(label, _MAIN.format(["--help"]))
        heavy = " ".join(_loaded(code)) or "-"
        print(f"{label:32s} {best[label] * 1e3:7.1f} {best[label] / base:7.2f}  {heavy}")


if __name__ == "__main__":
    main()
