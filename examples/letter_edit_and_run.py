# %% [markdown]
# # The letter: edit the parameters, run, look
#
# Edit the values in the first cell and run the file (`python
# examples/letter_edit_and_run.py`, or cell by cell in an editor that reads the
# jupytext percent format). It solves the letter's schemes, validates each
# solution, and plots the paper's design.

# %%
import ipsac
from ipsac.letter.plotting import plot_solution

params = ipsac.SystemParams().replace(
    duration=50.0,  # T [s]: a multiple of the frame length
    frame_length=5.0,  # T_f [s]
    gain_threshold=6e-5,  # the paper's Γ̃
    max_speed=30.0,  # V_max [m/s]
    target_distance=400.0,  # D [m]
)

# %% Solve every scheme and validate it from the signal model alone
for scheme in ["upper-bound", "proposed", "precoder-only", "time-division"]:
    sol = ipsac.solve(params, scheme)
    report = ipsac.validate(sol)
    print(f"{scheme:>14}: {sol.average_rate:.6f} bit/s/Hz, valid: {report.ok}")

# %% The optimum with its certificate (a short one: only looser)
best = ipsac.solve(params, "optimal", certify_time=0.5)
print(f"optimal: {best.average_rate:.6f} <= {best.certificate.upper_bound:.6f}")

# %% Plot the Proposed design
plot_solution(ipsac.solve(params, "proposed"), "proposed.png")
print("wrote proposed.png")
