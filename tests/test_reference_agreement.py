"""The fast batched kernel against the plain per-step NumPy reference (same equations)."""

import numpy as np
import pytest

import vehid
from vehid.reference import reference_simulate


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("case", [1, 5])
def test_simulate_matches_reference(case):
    sc = vehid.paper_case(case).scenario
    if case == 5:
        sc = sc.replace(stations=(18.0, 60.0, 100.0), acceleration=0.4)
    r = vehid.simulate(sc)
    ref = reference_simulate(sc, sc.theta())
    assert _rel(r.acceleration, ref["acceleration"]) < 1e-9
    assert _rel(r.displacement, ref["displacement"]) < 1e-9
    assert _rel(r.contact_force, ref["contact_force"]) < 1e-9
    assert _rel(r.modal_displacement, ref["q"]) < 1e-9
    assert _rel(r.sprung_displacement, ref["y2"]) < 1e-9
    assert _rel(r.sprung_acceleration, ref["ddy2"]) < 1e-9


def test_batch_matches_reference_for_many_candidates():
    sc = vehid.paper_case(5).scenario.replace(stations=(12.0, 60.0, 108.0))
    rng = np.random.default_rng(3)
    truth = sc.theta()
    thetas = truth * rng.uniform(0.5, 1.5, size=(4, truth.size))
    out = vehid.simulate_batch(sc, thetas)
    assert out.shape == (4, 3, sc.n_steps + 1)
    for i in range(4):
        ref = reference_simulate(sc, thetas[i])
        assert _rel(out[i], ref["acceleration"]) < 1e-9


def test_contact_force_zero_off_bridge_and_static_on_average():
    sc = vehid.paper_case(5).scenario
    r = vehid.simulate(sc)
    x = r.position
    off = (x < 0) | (x > sc.bridge.length)
    assert np.all(r.contact_force[off] == 0.0)
    w = np.array([(v.unsprung_mass + v.sprung_mass) * sc.gravity for v in sc.vehicles])
    on_mean = np.array([r.contact_force[s, ~off[s]].mean() for s in range(3)])
    np.testing.assert_allclose(on_mean, w, rtol=0.02)
