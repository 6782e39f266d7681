#!/usr/bin/env python3
"""Plots per-stage latency of a SafeDrive run from its frames.jsonl.

Each line of the JSONL is one frame: {"frame": 12, "t_s": 0.48, "latency_ms": {"capture": 1.2, "score": 35.0, ...}}.
Lines without "latency_ms" are skipped; a stage missing from a line (or null) leaves a hole in its curve.
Writes two PNGs: latency over time (one curve per stage) and a histogram per stage; prints p50/p95/max per stage.

usage: plot_latency.py FRAMES_JSONL [--out-dir DIR] [--title TEXT]
"""
import argparse
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display on servers and in CI
import matplotlib.pyplot as plt  # noqa: E402


def fail(msg):
    print("plot_latency: " + msg, file=sys.stderr)
    sys.exit(2)


def read_frames(path):
    """Returns (stages in first-seen order, list of (t_s, {stage: ms}))."""
    stages, rows = [], []
    try:
        f = open(path, encoding="utf-8")
    except OSError as e:
        fail(f"{path}: cannot open: {e.strerror}")
    with f:
        for lineno, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as e:
                fail(f"{path}:{lineno}: not JSON ({e.msg} at column {e.colno})")
            if not isinstance(obj, dict):
                fail(f"{path}:{lineno}: a line must be a JSON object")
            lat = obj.get("latency_ms")
            if lat is None:
                continue
            if not isinstance(lat, dict):
                fail(f"{path}:{lineno}: latency_ms must be an object of stage: milliseconds")
            t = obj.get("t_s")
            if not isinstance(t, (int, float)) or isinstance(t, bool):
                fail(f"{path}:{lineno}: t_s must be a number")
            values = {}
            for stage, ms in lat.items():
                if stage not in stages:
                    stages.append(stage)
                if ms is None:
                    continue
                if not isinstance(ms, (int, float)) or isinstance(ms, bool) or not math.isfinite(ms):
                    fail(f"{path}:{lineno}: latency_ms.{stage} must be a finite number or null")
                values[stage] = float(ms)
            rows.append((float(t), values))
    return stages, rows


def percentile(sorted_values, p):
    """Nearest rank, as LatencyStats does."""
    k = max(1, math.ceil(p / 100.0 * len(sorted_values)))
    return sorted_values[min(k, len(sorted_values)) - 1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("frames_jsonl")
    ap.add_argument("--out-dir", help="folder for the PNGs (default: the JSONL's folder)")
    ap.add_argument("--title", default=None)
    args = ap.parse_args()

    stages, rows = read_frames(args.frames_jsonl)
    if not rows:
        fail(f"{args.frames_jsonl}: no line has latency_ms")
    out_dir = args.out_dir or os.path.dirname(os.path.abspath(args.frames_jsonl))
    os.makedirs(out_dir, exist_ok=True)
    title = args.title or os.path.basename(args.frames_jsonl)

    series = {}
    for s in stages:
        pts = [(t, v[s]) for t, v in rows if s in v]
        series[s] = pts

    fig, ax = plt.subplots(figsize=(11, 5), dpi=100)
    for s in stages:
        if series[s]:
            ax.plot([p[0] for p in series[s]], [p[1] for p in series[s]], linewidth=0.9, label=s)
    ax.set_xlabel("media time t_s [s]")
    ax.set_ylabel("latency [ms]")
    ax.set_title(f"{title}: latency per stage over time")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    over_time = os.path.join(out_dir, "latency_over_time.png")
    fig.savefig(over_time)
    plt.close(fig)

    n = len(stages)
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.5 * cols, 3.2 * nrows), dpi=100, squeeze=False)
    for i, s in enumerate(stages):
        ax = axes[i // cols][i % cols]
        vals = sorted(p[1] for p in series[s])
        if vals:
            ax.hist(vals, bins=min(50, max(5, len(vals) // 4)), color="C%d" % (i % 10))
            p50, p95 = percentile(vals, 50), percentile(vals, 95)
            ax.axvline(p50, color="k", linestyle="--", linewidth=0.8)
            ax.axvline(p95, color="r", linestyle="--", linewidth=0.8)
            ax.set_title(f"{s}: p50 {p50:.1f}  p95 {p95:.1f}  max {vals[-1]:.1f} ms", fontsize="small")
            print(f"{s:<16} n={len(vals):6d}  p50={p50:9.3f}  p95={p95:9.3f}  max={vals[-1]:9.3f} ms")
        else:
            ax.set_title(f"{s}: no samples", fontsize="small")
        ax.set_xlabel("ms")
    for j in range(n, nrows * cols):
        axes[j // cols][j % cols].axis("off")
    fig.suptitle(f"{title}: latency histograms")
    fig.tight_layout()
    hist = os.path.join(out_dir, "latency_hist.png")
    fig.savefig(hist)
    plt.close(fig)
    print(f"wrote {over_time} and {hist}")


if __name__ == "__main__":
    main()
