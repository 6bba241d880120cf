"""Scheme options: checked centrally (types, shapes, ranges, solvers) before a scheme runs.

Every refusal below happens in ``run_scheme`` before the scheme starts, so each case is
cheap even where the scheme itself would allocate terabytes or run for hours.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipsac import InfeasibleError, ParameterError
from ipsac.network import SCHEMES, Scenario, scheme_options, solve
from ipsac.network.schemes import optimal as O
from ipsac.network.schemes.options import OPTION_SPECS, check_value, conic_solvers
from ipsac.network.schemes.registry import check_qos_reachable, option_spec, run_scheme

SC = Scenario(duration=20.0, frame_length=20.0)  # N = 80, V_max dt = 7.5 m


def test_the_declared_specs_are_the_signatures_options_and_accept_every_default():
    import inspect

    assert set(OPTION_SPECS) == set(SCHEMES)
    for name, fn in SCHEMES.items():
        assert tuple(OPTION_SPECS[name]) == scheme_options(name), name
        assert option_spec(SCHEMES, name) is OPTION_SPECS[name]
        for p in list(inspect.signature(fn).parameters.values())[1:]:
            got = check_value(p.name, OPTION_SPECS[name][p.name], p.default, SC)
            assert got == p.default, (name, p.name)


@pytest.mark.parametrize(
    "scheme, options, needle",
    [
        # issue 18, as reported: exit 1 (or IndexError) before
        ("optimal", {"spacing": "x"}, "optimal option spacing: got 'x'"),
        ("optimal", {"lattices": 5}, "optimal option lattices: got 5"),
        ("optimal", {"lattices": [[1, 2, 3]]}, r"lattices\[0\]: got \[1, 2, 3\]; must be a pair"),
        ("optimal", {"starts": 5}, "optimal option starts: got 5"),
        ("optimal", {"starts": "fly-hover-fly"}, "list of at most 16 scheme names"),
        ("optimal", {"lattices": [(1.0, math.nan)]}, r"lattices\[0\] angle: got nan"),
        ("optimal", {"certify": "maybe"}, "certify: got 'maybe'; must be true or false"),
        ("optimal", {"tight_bound": "no"}, "tight_bound: got 'no'"),
        ("optimal", {"certify": 1}, "certify: got 1"),
        ("optimal", {"refine": True}, "refine: got True; must be an integer"),
        ("optimal", {"refine": 2.5}, "refine: got 2.5"),
        ("optimal", {"gap_tol": math.inf}, "gap_tol: got inf"),
        (
            "penalty-sca",
            {"solver": "BOGUS"},
            "solver: got 'BOGUS'; must be an installed cvxpy solver",
        ),
        ("low-complexity", {"solver": "BOGUS"}, "solver: got 'BOGUS'"),
        ("low-complexity", {"solver": "OSQP"}, "exponential-cone"),  # installed, but QPs only
        ("penalty-sca", {"init": 5}, "init: got 5"),
        ("penalty-sca", {"init": np.zeros((3, 2))}, r"init: got an array of shape \(3, 2\)"),
        ("penalty-sca", {"max_inner": True}, "max_inner: got True"),
        ("low-complexity", {"alignment": 1}, "alignment: got 1; must be one of frames, immediate"),
        # range limits on what sizes an array or counts work, with the range and what to change
        (
            "fly-hover-fly",
            {"grid": 100_000},
            r"grid: got 100000; must be an integer in \[3, 1001\].*lower grid",
        ),
        (
            "fly-hover-fly",
            {"candidates": 1_000_000_000},
            r"candidates: .*\[1, 100\].*lower candidates",
        ),
        (
            "optimal",
            {"spacing": 0.001},
            r"spacing: got 0.001; must be a length \[m\] in \[V_max dt \* 0.125 = 0.9375",
        ),
        (
            "optimal",
            {"lattices": [(0.5, 0.0)]},
            r"lattices\[0\] spacing: got 0.5.*raise the spacings",
        ),
        ("optimal", {"lattices": [(2.5, 0.0)] * 17}, "1 to 16"),
        (
            "optimal",
            {"refine": 1000},
            r"refine: got 1000; must be an integer in \[1, 8\].*lower refine",
        ),
        ("optimal", {"bound_spacing": 2.0, "refine": 8}, "bound_spacing / refine = 2 / 8"),
        ("optimal", {"polish_iterations": 10**9}, r"polish_iterations: .*\[0, 10000\]"),
        ("optimal", {"workers": 10**6}, r"workers: .*\[1, 64\]"),
        ("penalty-sca", {"max_sweeps": 10**9}, r"max_sweeps: .*\[1, 10000\]"),
        ("low-complexity", {"grid": 100_000}, r"grid: .*\[3, 1001\]"),
    ],
)
def test_bad_options_are_refused_before_the_scheme_runs(scheme, options, needle):
    with pytest.raises(ParameterError, match=needle):
        solve(SC, scheme, **options)


def test_numpy_scalars_and_integral_floats_are_accepted_and_normalized():
    spec = OPTION_SPECS["optimal"]
    assert check_value("x", spec["certify"], np.bool_(False), SC) is False
    got = check_value("x", spec["refine"], np.int64(3), SC)
    assert got == 3 and type(got) is int
    assert type(check_value("x", spec["gap_tol"], np.float32(0.25), SC)) is float
    assert check_value("x", spec["polish_iterations"], 5.0, SC) == 5
    assert check_value("x", spec["lattices"], [[2.5, 0], [3, 45]], SC) == ((2.5, 0.0), (3.0, 45.0))
    assert check_value("x", OPTION_SPECS["penalty-sca"]["solver"], "clarabel", SC) == "CLARABEL"
    assert "CLARABEL" in conic_solvers() and "OSQP" not in conic_solvers()
    # fly-hover-fly refused np.int64(5) (isinstance(grid, int)); the registry now passes an int
    sol = solve(SC, "fly-hover-fly", grid=np.int64(5), candidates=np.int64(1))
    assert sol.average_rate > 0


def test_the_limits_admit_every_documented_use():
    step = SC.step
    opt = OPTION_SPECS["optimal"]
    documented = {
        "spacing": 2.5,
        "bound_spacing": step / 2,
        "refine": 4,
        "gap_tol": 0.0099,
        "polish_iterations": 40,
        "start_iterations": 8,
        "workers": 2,
        "tight_bound": True,
        "lattices": [(f * step, a) for f, a in O.EXTRA_LATTICES],
    }
    for name, value in documented.items():
        check_value(name, opt[name], value, SC)
    check_value("grid", OPTION_SPECS["fly-hover-fly"]["grid"], 121, SC)
    check_value("grid", OPTION_SPECS["low-complexity"]["grid"], 61, SC)
    check_value("max_inner", OPTION_SPECS["penalty-sca"]["max_inner"], 3, SC)


def test_a_scheme_without_a_declared_spec_is_checked_from_its_defaults():
    calls = []

    def toy(sc, *, flag: bool = False, count: int = 3, weight: float = 1.0, label=None):
        calls.append((flag, count, weight, label))
        return solve(sc, "straight-flight")

    table = {"toy": toy}
    for bad, needle in (
        ({"flag": "yes"}, "flag"),
        ({"count": 2.5}, "count"),
        ({"weight": math.nan}, "weight"),
    ):
        with pytest.raises(ParameterError, match=needle):
            run_scheme(table, SC, "toy", **bad)
    assert not calls
    run_scheme(table, SC, "toy", flag=np.bool_(True), count=np.int64(4), label="anything")
    assert calls == [(True, 4, 1.0, "anything")] and type(calls[0][1]) is int


def test_a_qos_beyond_every_trajectory_is_named_as_such():
    # The best any slot can give: R^C directly above a user, log2(1 + gamma0 M P / H^2), shared
    # by the K users (one served per slot): on the defaults 13.2879 / 4 per user.
    gamma0 = 10 ** ((-30.0 + 100.0) / 10)
    ceiling = math.log2(1 + gamma0 * 16 * 0.1 / 40.0**2)
    assert ceiling == pytest.approx(13.2879, abs=1e-4)
    check_qos_reachable(SC.replace(min_rate=ceiling / 4 * (1 - 1e-9)))
    for scheme in ("fly-hover-fly", "straight-flight", "penalty-sca", "optimal"):
        with pytest.raises(
            InfeasibleError, match=r"^min_rate: .*lower min_rate to at most 3\.32"
        ) as err:
            solve(SC.replace(min_rate=100.0), scheme)
        assert "no position" not in str(err.value)
    with pytest.raises(InfeasibleError, match="^min_rate"):
        solve(SC.replace(min_rate=ceiling / 4 * 1.001), "fly-hover-fly")
