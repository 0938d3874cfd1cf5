"""The Kalman filters on a rough road: the road known (an input of every step) or ignored.

Case 1's bridge with a quarter car (tyre known), 300 steps, 3 modes, on a class-B road with a
20 m approach. The state space marches the approach from the quasi-static start on the road
and must then give the forward model's record; the EKF must recover noise-free parameters
from the centre of bounds 50 % either side; the road's unknown treatments are refused with
their name.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import vehid
from vehid.model.measurement import MeasurementChain, Sampling
from vehid.model.record_model import RecordModel
from vehid.model.vehicle import QuarterCar
from vehid.problem.road_objective import RoadObjective
from vehid.strategies._statespace import CoupledStateSpace

CAR = {"M1": 4800.0, "M2": 27000.0, "c": 86000.0, "k": 9.12e6, "kt": 5e6, "ct": 1e3}
KNOWN = {"kt_1": 5e6, "ct_1": 1e3}


def _scenario(n_steps: int = 300) -> vehid.Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", vehid.PlausibilityWarning)
        return vehid.paper_case(1).scenario.replace(
            vehicles=(vehid.Vehicle(QuarterCar(), **CAR),), n_steps=n_steps, n_modes=3
        )


def _settings(seed: int = 3, road_class: str = "B") -> vehid.RoadSettings:
    return vehid.RoadSettings(road_class=road_class, band=(0.011, 1.0), approach=20.0,
                              contact_length=0.2, seed=seed)


def _space(sc: vehid.Scenario) -> vehid.ParameterSpace:
    layout = vehid.ParameterSpace.from_models(sc.models, known=KNOWN).layout
    th = sc.theta()[:4]
    return vehid.ParameterSpace(0.5 * th, 1.5 * th, layout)


def test_state_space_on_a_road_marches_the_approach_like_the_forward_model() -> None:
    sc = _scenario()
    rough = _settings().apply(sc)
    ss = CoupledStateSpace.from_scenario(rough.with_vehicles(rough.models), _space(sc).layout)
    assert ss.k_out == rough.n_approach_steps > 0
    theta = sc.theta()[:4] * np.array([1.1, 0.9, 1.2, 0.8])
    full = np.concatenate([theta, [5e6, 1e3]])
    expected = vehid.simulate_batch(rough, full[None])[0]
    got = ss.simulate(theta)
    assert got.shape == expected.shape
    # measured: 3.5e-15 of the peak (the same step, applied one time point at a time)
    assert np.max(np.abs(got - expected)) < 1e-12 * np.max(np.abs(expected))
    # the quarter car starts at the road's height whatever its parameters (a rigid body on
    # one axle): the start does not depend on them
    assert np.max(np.abs(ss.initial_jacobian(theta))) < 1e-8


@pytest.mark.parametrize(("strategy", "tolerance"), [("ekf", 1e-8), ("ukf", 1e-4)])
def test_kalman_filter_with_the_known_road_recovers_noise_free_parameters(
    strategy: str, tolerance: float
) -> None:
    sc = _scenario()
    rs = _settings()
    record = vehid.simulate(rs.apply(sc)).acceleration
    obj = RoadObjective(sc, record, _space(sc), treatment="known", road=rs)
    res = vehid.identify(obj, strategy, noise_level=0.001, rng=0)
    theta = sc.theta()[:4]
    # measured: EKF 6e-15, UKF 1.3e-5 (its second-order bias, strategies/ukf.py)
    assert np.max(np.abs(res.x / theta - 1.0)) < tolerance
    assert res.success


def test_ekf_on_a_record_model_on_a_road_measures_at_the_samples() -> None:
    sc = _scenario(150)
    rs = _settings()
    chain = MeasurementChain(Sampling(150 / sc.duration, 151, 0.0), 0.0)
    record = RecordModel(rs.apply(RecordModel(sc, chain, 2).simulation), chain, 2)
    y = record.predict_batch(sc.theta()[None])[0]
    obj = RoadObjective(RecordModel(sc, chain, 2), y, _space(sc), treatment="known", road=rs)
    res = vehid.identify(obj, "ekf", noise_level=0.001, rng=0)
    # measured: 1.2e-14
    assert np.max(np.abs(res.x / sc.theta()[:4] - 1.0)) < 1e-8


def test_ignoring_the_road_in_a_filter_is_far_off() -> None:
    sc = _scenario()
    record = vehid.simulate(_settings().apply(sc)).acceleration
    obj = RoadObjective(sc, record, _space(sc), treatment="ignored")
    res = vehid.identify(obj, "ekf", noise_level=0.05, rng=0)
    # the road's response read as vehicle dynamics: measured 50 % (three parameters at a
    # bound) and a failure report, where the known road gives 1.2 % at this noise
    assert np.max(np.abs(res.x / sc.theta()[:4] - 1.0)) > 0.3
    assert not res.success


@pytest.mark.parametrize("treatment", ["profiled", "marginal"])
@pytest.mark.parametrize("strategy", ["ekf", "ukf"])
def test_unknown_road_treatments_are_refused_by_name(strategy: str, treatment: str) -> None:
    sc = _scenario(100)
    record = vehid.simulate(_settings().apply(sc)).acceleration
    obj = RoadObjective(sc, record, _space(sc), treatment=treatment, road=_settings(),
                        sigma=1e-3)
    with pytest.raises(ValueError, match=f"treatment '{treatment}'.*least_squares"):
        vehid.identify(obj, strategy)


def test_a_state_space_with_a_road_needs_its_scenario() -> None:
    rough = _settings().apply(_scenario(100))
    with pytest.raises(ValueError, match="scenario must be given for a geometry with a road"):
        CoupledStateSpace(rough.geometry, 1, rough.models)
