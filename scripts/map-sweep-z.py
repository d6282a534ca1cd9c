#!/usr/bin/env python3
"""The broad sweep at 5% (docs/planner.md): each scene that `model = "auto"` handed to a
cheaper model (results/map-sweep-5) against MD at the same scene (results/map-sweep-md), in
σ of their statistical errors and in σ of the total error the plan certified; and the
sweep's CPU by auto against all by MD (auto's MD scenes plus map-sweep-md's).
Usage: scripts/map-sweep-z.py [RESULTS]  (a TSV on standard output)."""
import json, math, sys

root = sys.argv[1] if len(sys.argv) > 1 else "results"
load = lambda p: json.load(open(f"{root}/{p}"))
auto, md = load("map-sweep-5/summary.json"), load("map-sweep-md/summary.json")
cpu_a = {s["index"]: s["cpu_seconds"] for s in load("map-sweep-5/timing.json")["scenes"]}
cpu_m = {s["index"]: s["cpu_seconds"] for s in load("map-sweep-md/timing.json")["scenes"]}
key = lambda s: (s["dim"], round(s["density"], 6), round(s["alpha"], 4))
mds = {key(s): s for s in md["scenes"]}
print("dim\tphi_n\talpha\tmodel\tauto\tauto_err\tmd\tmd_err\trel\tz_stat\tbias_map\terr_map\tz_total\tcpu_auto\tcpu_md")
zs, zt, spent, all_md = [], [], 0.0, 0.0
for s in auto["scenes"]:
    spent += cpu_a[s["index"]]
    if s["model"] == "md":
        all_md += cpu_a[s["index"]]
        continue
    m = mds[key(s)]
    all_md += cpu_m[m["index"]]
    a, ea = s["N_eps2"]["value"], s["N_eps2"]["error"]
    v, ev = m["N_eps2"]["value"], m["N_eps2"]["error"]
    z = (a - v) / math.hypot(ea, ev)
    cand = [c for c in s["plan"]["candidates"] if c["model"] == s["model"]][0]["systematic"]
    # What the plan certified: the map's bias is its prediction, its error the systematic's.
    b, eb = cand["bias"], cand["error"]
    ztot = (a / v - 1 - b) / math.hypot(ea / v, ev * a / v**2, eb)
    zs.append(z)
    zt.append(ztot)
    print(f"{s['dim']}\t{s['density']}\t{s['alpha']}\t{s['model']}\t{a:.4f}\t{ea:.4f}\t{v:.4f}\t{ev:.4f}\t{100*(a/v-1):+.1f}%\t{z:+.2f}\t{100*b:+.1f}%\t{100*eb:.1f}%\t{ztot:+.2f}\t{cpu_a[s['index']]:.1f}\t{cpu_m[m['index']]:.1f}")
rms = lambda x: math.sqrt(sum(v * v for v in x) / len(x))
print(f"# {len(zs)} scenes: z (statistical) r.m.s. {rms(zs):.2f}, beyond 2: {sum(abs(v) > 2 for v in zs)} (chance {0.0455*len(zs):.2f}); "
      f"z (the map's bias and error beside them) r.m.s. {rms(zt):.2f}, beyond 2: {sum(abs(v) > 2 for v in zt)}")
print(f"# CPU: auto {spent:.0f} s, all by MD {all_md:.0f} s (auto's {len(auto['scenes'])-len(zs)} MD scenes + map-sweep-md's {len(zs)}): {spent/all_md:.3f}")
