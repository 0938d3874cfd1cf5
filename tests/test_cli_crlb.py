"""`vehid crlb`: the bound printed for a config, and one-line errors."""

from pathlib import Path

import numpy as np

import vehid
from vehid.cli import main

CONFIGS = Path(__file__).resolve().parents[1] / "experiments" / "configs"


def test_crlb_command_prints_the_bound(capsys):
    assert main(["crlb", str(CONFIGS / "case1.toml"), "--noise", "0.05"]) == 0
    out = capsys.readouterr().out
    res = vehid.crlb(vehid.paper_case(1).scenario, noise_level=0.05)
    for name, rel in zip(res.names, res.relative_std, strict=True):
        line = next(ln for ln in out.splitlines() if ln.startswith(name))
        assert f"{100 * rel:.3g}" in line
    assert "weakest combination" in out
    # F scales as 1/sigma^2: the bound doubles when the noise doubles
    res2 = vehid.crlb(vehid.paper_case(1).scenario, noise_level=0.10)
    np.testing.assert_allclose(res2.relative_std, 2 * res.relative_std, rtol=1e-9)


def test_crlb_command_rejects_zero_noise(capsys):
    assert main(["crlb", str(CONFIGS / "case1.toml"), "--noise", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--noise must be > 0" in err
