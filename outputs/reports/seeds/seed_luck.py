"""Between-seed sd of the baseline (seeds 10-14) per measure and start; each sensitivity contrast
in units of sqrt(2) x that sd (two independently trained runs)."""
import csv
import math
import statistics


def read_rows(path: str) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


seeds = read_rows("outputs/reports/seeds/table.csv")
sens = read_rows("outputs/reports/sensitivity/table.csv")
con = read_rows("outputs/reports/sensitivity/contrasts.csv")
measures = ["objective", "human_time_pct", "switches", "incidents", "terminal_quality", "burst_pct"]
sd = {}
print("| start | measure | seeds 10-14: mean | sd | seed 0 | seed 0 - mean, in sd |")
print("| --- | --- | --- | --- | --- | --- |")
for start in ("ai_start", "human_start"):
    for m in measures:
        v = [float(r[f"{m}_mean"]) for r in seeds if r["start"] == start]
        sd[start, m] = statistics.stdev(v)
        s0 = next(float(r[f"{m}_mean"]) for r in sens
                  if r["start"] == start and r["configuration"] == "baseline")
        mean = statistics.mean(v)
        print(f"| {start.replace('_', ' ')} | {m} | {mean:.3f} | {sd[start, m]:.3f} | {s0:.3f} "
              f"| {(s0 - mean) / sd[start, m]:+.1f} |")
print()
print("| configuration | start | objective | z | Human time (pp) | z | switches | z |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for r in con:
    cells = []
    for m in ("objective", "human_time_pct", "switches"):
        c = float(r[f"{m}_mean"])
        cells += [f"{c:+.2f}", f"{c / (math.sqrt(2) * sd[r['start'], m]):+.1f}"]
    print(f"| {r['configuration']} | {r['start'].replace('_', ' ')} | " + " | ".join(cells) + " |")
