# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Bring your own trajectory
#
# Write a trajectory design of your own, then let ipsac score it: `evaluate`
# schedules it exactly (network) or gives it the optimal precoders (letter),
# validates it independently, names every constraint it breaks, and with
# `certify=True` gives the gap to a certified upper bound on the optimum.

# %%
import math

import numpy as np

import ipsac
from ipsac.network import Scenario
from ipsac.network import evaluate as network_evaluate

# %% [markdown]
# ## The network model: a greedy fly-hover-fly
#
# Fly at full speed to the targets' centroid, hover there, and leave just in time
# to reach the end point in the last slot.


# %%
def fly_hover_fly(sc: Scenario, waypoint) -> np.ndarray:
    """Slot positions (N, 2): start -> waypoint at V_max, hover, waypoint -> end."""
    waypoint = np.asarray(waypoint, dtype=float)
    legs = []
    for a, b in ((sc.start_xy, waypoint), (waypoint, sc.end_xy)):
        moves = math.ceil(np.linalg.norm(b - a) / sc.step)
        legs.append(a + np.linspace(0.0, 1.0, moves + 1)[:, None] * (b - a))
    hover = sc.num_slots - len(legs[0]) - len(legs[1])
    if hover < 0:
        raise ValueError("the waypoint is too far to reach and leave in time")
    return np.vstack([legs[0], np.tile(waypoint, (hover, 1)), legs[1]])


sc = Scenario(duration=40, frame_length=20, slot=1.0)
q = fly_hover_fly(sc, sc.target_xy.mean(axis=0))
ev = network_evaluate(sc, q, certify=True)
print(ev)
print(f"rate {ev.rate:.4f} bit/s/Hz; the certified bound is {100 * ev.gap:.1f}% above it")

# %% [markdown]
# A design that breaks a constraint is not a traceback: its violations are named.

# %%
fast = q.copy()
fast[10] += (0.0, 80.0)  # a detour no UAV can fly in one slot
for v in network_evaluate(sc, fast).violations:
    print(v.constraint, "|", v.where, "|", f"{v.amount:.3g}", "|", v.detail)

# %% [markdown]
# ## The letter: hover at the edge of the sensing region
#
# The letter's trajectory is breakpoints `(t, x)` plus one sensing start per frame.
# Fly toward the user to the nearest point where sensing is feasible, hover there
# (sensing once per frame), and fly back in time.

# %%
p = ipsac.SystemParams(duration=20.0)
edge = p.sensing_interval[0]  # D - r: the feasible point nearest the user
leg = (p.x_start - edge) / p.max_speed
t = [0.0, leg, p.duration - leg, p.duration]
x = [p.x_start, edge, edge, p.x_end]
starts = np.arange(p.frames) * p.frame_length
starts[0] = math.ceil(leg * 10) / 10  # frame 1: sense once the hover has begun
lev = ipsac.evaluate(p, t, x, starts, certify=True)
print(lev)
best = ipsac.solve(p, "proposed")
print(f"the paper's design: {best.average_rate:.4f} bit/s/Hz; ours: {lev.rate:.4f} bit/s/Hz")
