# %% [markdown]
# # The network model: edit the scenario, run, look
#
# Edit the scenario in the first cell and run the file (`python
# examples/network_edit_and_run.py`, or cell by cell in an editor that reads the
# jupytext percent format). It solves the cheap schemes, validates each solution,
# and plots the best one's trajectory and rate per slot.

# %%
from ipsac.network import Scenario, solve, validate_network
from ipsac.network.plotting import plot_network_solution

scenario = Scenario(
    duration=20.0,  # T [s]
    frame_length=20.0,  # T_L [s]: every target is sensed once per frame
    slot=0.5,  # dt [s]
    users=[[250.0, 400.0], [350.0, 450.0], [600.0, 300.0]],  # [m]
    targets=[[400.0, 250.0], [500.0, 350.0]],  # [m]
    gain_threshold=6e-5,  # the journal's Γ
)

# %% Solve and validate
solutions = {}
for scheme in ["straight-flight", "fly-hover-fly", "low-complexity"]:
    sol = solve(scenario, scheme)
    solutions[scheme] = sol
    print(f"{scheme:>16}: {sol.average_rate:.4f} bit/s/Hz, valid: {validate_network(sol).ok}")

# %% The best of them: who is served, what is sensed, where
best = max(solutions.values(), key=lambda s: s.average_rate)
print("served user per slot:", best.user)
print("sensed target per slot (-1: none):", best.target)
plot_network_solution(best, "network.png")
print("wrote network.png")
