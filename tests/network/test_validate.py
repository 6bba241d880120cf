"""validate_network: SF and FHF pass on the defaults and on random scenarios; every
check fails on a solution broken on purpose."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from ipsac import InfeasibleError
from ipsac.network import NetworkSolution, Scenario, solve, validate_network
from ipsac.network import model as nm


@pytest.fixture(scope="module")
def defaults():
    sc = Scenario()
    return {s: solve(sc, s) for s in ("straight-flight", "fly-hover-fly")}


@pytest.mark.parametrize("scheme", ["straight-flight", "fly-hover-fly"])
def test_benchmarks_validate_on_defaults(defaults, scheme):
    sol = defaults[scheme]
    rep = validate_network(sol)
    assert rep.ok, str(rep)
    assert rep.recomputed_rate == pytest.approx(sol.average_rate, rel=1e-12)
    assert {c.name for c in rep.checks} >= {
        "schedule",
        "start/end",
        "speed",
        "sensing once per frame",
        "sensing gain",
        "power",
        "slot rates",
        "QoS",
        "average rate",
    }
    # JSON round trip keeps it valid
    assert validate_network(NetworkSolution.from_json(sol.to_json())).ok


def tamper(sol, **changes):
    return dataclasses.replace(sol, **changes)


def failed(sol):
    rep = validate_network(sol)
    assert not rep.ok
    return {c.name for c in rep.failed}


def test_tampering_breaks_each_check(defaults):
    sol = defaults["straight-flight"]
    sc = sol.scenario
    n = sc.num_slots
    # start/end
    q = sol.q.copy()
    q[-1] += [0.0, 1e-3]
    assert "start/end" in failed(tamper(sol, q=q))
    # speed: a jump in the middle
    q = sol.q.copy()
    q[100] += [sc.step, 0.0]
    assert "speed" in failed(tamper(sol, q=q))
    # schedule indices
    user = sol.user.copy()
    user[3] = sc.num_users
    assert "schedule" in failed(tamper(sol, user=user))
    # sensing once per frame: drop one sensing slot, or sense a target twice
    s = sol.sensing_slots
    target = sol.target.copy()
    target[s[0]] = -1
    assert failed(tamper(sol, target=target)) >= {"sensing once per frame"}
    target = sol.target.copy()
    free = np.setdiff1d(np.arange(sc.slots_per_frame), s)[0]
    target[free] = sol.target[s[0]]
    assert "sensing once per frame" in failed(tamper(sol, target=target))
    # sensing gain: MRT toward the served user in a sensing slot where the constraint binds
    rho = nm.correlation(sc, sol.q[s])[np.arange(s.size), sol.user[s], sol.target[s]]
    u = nm.power_fraction(sc, sol.q[s])[np.arange(s.size), sol.target[s]]
    i = s[int(np.argmax(u - rho**2))]
    assert np.max(u - rho**2) > 0
    w = sol.precoder.copy()
    w[i] = nm.mrt_precoder(sc, sol.q[i], sc.user_xy[sol.user[i]])
    assert "sensing gain" in failed(tamper(sol, precoder=w))
    # power: 1 % too much
    w = sol.precoder * np.sqrt(1.01)
    assert "power" in failed(tamper(sol, precoder=w))
    # slot rates and the average
    rate = sol.rate.copy()
    rate[7] *= 1 + 1e-6
    assert failed(tamper(sol, rate=rate)) >= {"slot rates", "average rate"}
    # QoS: the same schedule under a stricter min_rate
    assert failed(tamper(sol, scenario=sc.replace(min_rate=1.0))) == {"QoS"}
    # QoS: starve a user by handing its slots to another
    user = sol.user.copy()
    user[user == 0] = 1
    assert "QoS" in failed(tamper(sol, user=user))
    # certificate below the rate
    assert "certificate" in failed(
        tamper(sol, certificate={"upper_bound": sol.average_rate - 0.1, "gap": 0.0})
    )
    assert validate_network(
        tamper(sol, certificate={"upper_bound": sol.average_rate + 0.1, "gap": 0.1})
    ).ok
    # non-finite values
    w = sol.precoder.copy()
    w[0, 0] = np.nan
    assert failed(tamper(sol, precoder=w)) == {"schedule"}
    assert n == sol.q.shape[0]


@st.composite
def scenarios(draw):
    k, j = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    h = draw(st.floats(25, 80))
    mx, my = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    mp = mx * my * 0.1
    # radius of the sensing discs: 80-200 m, targets within 60 m of the centre
    radius = draw(st.floats(80, 200))
    gamma = mp / (h**2 + radius**2) * draw(st.floats(0.0, 1.0))
    centre = np.array([200.0, 200.0])
    nl = draw(st.integers(j, j + 10))
    slot = draw(st.sampled_from([0.25, 0.5, 1.0, 2.0]))
    frames = draw(st.integers(1, 3))
    speed = draw(st.floats(5, 40))
    n = nl * frames
    start = centre + rng.uniform(-150, 150, 2)
    reach = speed * slot * (n - 1) * 0.99
    direction = rng.normal(size=2)
    end = start + direction / np.linalg.norm(direction) * min(reach, draw(st.floats(0, 300)))
    return Scenario(
        users=rng.uniform(0, 400, (k, 2)).tolist(),
        targets=(centre + rng.uniform(-60, 60, (j, 2))).tolist(),
        antennas_x=mx,
        antennas_y=my,
        altitude=h,
        gain_threshold=gamma,
        min_rate=draw(st.sampled_from([0.0, 0.05, 0.25, 1.0])),
        duration=frames * nl * slot,
        frame_length=nl * slot,
        slot=slot,
        max_speed=speed,
        start=tuple(start),
        end=tuple(end),
    )


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenarios())
def test_benchmarks_validate_on_random_scenarios(sc):
    for scheme, options in (("straight-flight", {}), ("fly-hover-fly", {"grid": 31})):
        try:
            sol = solve(sc, scheme, **options)
        except InfeasibleError as exc:
            event(f"{scheme} infeasible: {str(exc)[:60]}")
            continue
        event(f"{scheme} feasible")
        rep = validate_network(sol)
        assert rep.ok, str(rep)


@pytest.mark.parametrize("bad", ["x", None, {"scheme": "x"}])
def test_a_non_solution_is_a_parameter_error(bad):
    from ipsac import ParameterError

    with pytest.raises(ParameterError, match="expected an ipsac.network.NetworkSolution"):
        validate_network(bad)  # AttributeError before


def test_details_count_frames_slots_users_and_targets_from_1(defaults):
    sol = defaults["straight-flight"]
    sc = sol.scenario
    s = sol.sensing_slots
    target = sol.target.copy()
    free = np.setdiff1d(np.arange(sc.slots_per_frame), s)[0]
    target[free] = sol.target[s[0]]  # the first frame senses that target twice
    first = int(sol.target[s[0]])
    rep = validate_network(tamper(sol, target=target))
    detail = {c.name: c.detail for c in rep.checks}
    assert detail["sensing once per frame"] == f"frame 1 senses target {first + 1} 2 times"
    rate = sol.rate.copy()
    rate[0] *= 1 + 1e-6  # array index 0 is slot 1
    detail = {c.name: c.detail for c in validate_network(tamper(sol, rate=rate)).checks}
    assert "(slot 1: reported" in detail["slot rates"]
    user = sol.user.copy()
    user[user == 0] = 1  # user index 0 (user 1) never served
    detail = {c.name: c.detail for c in validate_network(tamper(sol, user=user)).checks}
    assert "user 1)" in detail["QoS"] and "(frame 1," in detail["QoS"]
