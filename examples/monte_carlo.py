# %% [markdown]
# # A Monte Carlo over random placements
#
# A `seed` axis replaces the users and targets by a random placement per seed (the
# journal's 1 km square); `seed_summary` gives the mean rate over the seeds with its
# Student-t 95% confidence interval, and the plot draws it as a band. Kept small:
# raise the seeds and the duration for a real study.

# %%
import ipsac
from ipsac.network import Scenario
from ipsac.network.plotting import plot_network_sweep
from ipsac.sweep import seed_summary

SEEDS = range(4)
THRESHOLDS = [2e-5, 6e-5]
SCHEMES = ["straight-flight", "fly-hover-fly"]


def main():
    base = Scenario(duration=20.0, frame_length=20.0, slot=1.0)
    res = ipsac.sweep(
        base,
        vary={"seed": SEEDS, "gain_threshold": THRESHOLDS},
        schemes=SCHEMES,
        workers=1,
    )
    res.to_csv("mc.csv")
    for row in seed_summary(res):
        print(
            f"{row['scheme']:>16} Γ = {row['gain_threshold']:.0e}: mean {row['mean']:.3f}, "
            f"95% CI [{row['ci_low']:.3f}, {row['ci_high']:.3f}], n = {row['n']}"
        )
    plot_network_sweep(res, "gain_threshold", path="mc.png")
    print("wrote mc.csv and mc.png")


# %%
if __name__ == "__main__":  # sweeps with workers re-import this file ("spawn")
    main()
