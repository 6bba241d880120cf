"""Network plots draw, save, and reject what they cannot draw."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

from ipsac.network import Scenario, solve
from ipsac.network.plotting import plot_network_solution, plot_network_trajectory


def test_plots(tmp_path):
    sol = solve(Scenario(duration=20.0, frame_length=10.0), "straight-flight")
    fig = plot_network_solution(sol, tmp_path / "s.pdf")
    assert (tmp_path / "s.pdf").stat().st_size > 1000
    assert len(fig.axes) == 2
    ax = plot_network_trajectory(sol, discs=False)
    assert ax.get_xlabel() == "x [m]"
    plt.close("all")
    with pytest.raises(TypeError, match="NetworkSolution"):
        plot_network_solution(object())


def test_numerical_modules_do_not_import_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, ipsac.network, ipsac.cli.network, ipsac.network.schemes.benchmarks; "
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
