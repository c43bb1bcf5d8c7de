"""Facts for the shipped model's card, read from the training logs: wall time and final losses per stage.
Copies the logs beside the model (data/model/training_logs/) and prints a markdown table.

    PYTHONPATH=tools /usr/bin/python3 -m bpc_ref.model_card --run runs/shipped --out data/model
"""
import argparse
import json
import os
import shutil

STAGES = ["vae", "pae", "text", "denoiser", "flow", "lcm", "control-flow", "control-lcm"]


def stage_summary(path):
    recs = [json.loads(l) for l in open(path) if l.strip()]
    steps = [r for r in recs if "event" not in r]
    last = steps[-1]
    tail = steps[-5:]
    # a resumed stage may log more terms than its first part did: only those every tail record has
    losses = {k: sum(r[k] for r in tail) / len(tail) for k in last
              if k not in ("step", "wall_s", "T") and isinstance(last[k], (int, float)) and all(k in r for r in tail)}
    return {"steps": last["step"], "wall_min": max(r["wall_s"] for r in recs) / 60.0, "losses": losses}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run", default="runs/shipped")
    ap.add_argument("--out", default="data/model")
    args = ap.parse_args(argv)
    logs = os.path.join(args.out, "training_logs")
    os.makedirs(logs, exist_ok=True)
    print("| stage | steps | wall time (min) | final losses (mean of the last 5 logged) |")
    print("|---|---|---|---|")
    total = 0.0
    for s in STAGES:
        p = os.path.join(args.run, s + ".log")
        if not os.path.exists(p):
            print("| %s | not trained | | |" % s)
            continue
        shutil.copy(p, os.path.join(logs, s + ".log"))
        r = stage_summary(p)
        total += r["wall_min"]
        loss = ", ".join("%s %.4g" % kv for kv in r["losses"].items())
        print("| %s | %d | %.1f | %s |" % (s, r["steps"], r["wall_min"], loss))
    vae_eval = os.path.join(args.run, "vae_eval.txt")  # written by scripts/train_all.sh (bpc_ref.evaluate_vae)
    if os.path.exists(vae_eval):
        shutil.copy(vae_eval, os.path.join(logs, "vae_eval.json"))
    print("\nsum of stage wall times: %.1f min (stages run two at a time, see scripts/train_all.sh)" % total)


if __name__ == "__main__":
    main()
