#!/usr/bin/env python3
"""Markdown results table: our `host-sim eval --json` files beside the SGBM baseline.

    python3 scripts/results_table.py --ours out/eval_f32.json [--ours out/eval_int8.json ...] \
        --sgbm docs/results/sgbm.json --out docs/results/RESULTS.md \
        [--montage docs/img/results_montage.png] [--data-arg ../shared/data/stereo]

Each input is labelled by its `precision` field (suffixed with the file name,
or a number, when two inputs share one), or by --label given once per --ours. Per-dataset rows are unweighted means over that
dataset's scenes (dataset = scene dir up to the first '-'); the overall row is
the unweighted mean over all scenes, the same as the `mean` of host-sim eval.
Standard library only.
"""

import argparse
import hashlib
import json
import os
import shlex
import sys

DATASETS = [
    "middlebury2001",
    "middlebury2003",
    "middlebury2005",
    "middlebury2006",
    "middlebury2014",
    "kitti2012",
    "kitti2015",
]
METRICS = [("epe", "EPE px", 3), ("bad2", "bad-2 %", 2), ("d1", "D1 %", 2)]


def dataset_of(scene):
    return scene.split("-", 1)[0]


def load(path):
    with open(path, "rb") as f:
        raw = f.read()
    try:
        r = json.loads(raw)
    except json.JSONDecodeError as e:
        sys.exit(f"{path}: not JSON ({e})")
    for k in ("model", "precision", "scenes"):
        if k not in r:
            sys.exit(f"{path}: no {k!r} field; expected host-sim eval --json output")
    scenes = {}
    for s in r["scenes"]:
        for k in ("scene", "epe", "bad2", "d1", "valid_px"):
            if k not in s:
                sys.exit(f"{path}: scene entry without {k!r}: {s}")
        if s["scene"] in scenes:
            sys.exit(f"{path}: scene {s['scene']} listed twice")
        scenes[s["scene"]] = s
    return dict(path=path, sha=hashlib.sha256(raw).hexdigest()[:12], model=r["model"],
                precision=str(r["precision"]), scenes=scenes, mean=r.get("mean"))


def mean_of(src, names, key):
    vals = [src["scenes"][n][key] for n in names if n in src["scenes"] and src["scenes"][n]["valid_px"] > 0]
    return (sum(vals) / len(vals), len(vals)) if vals else (None, 0)


def fmt(v, digits):
    return "–" if v is None else f"{v:.{digits}f}"


def bold_best(cells, values):
    """Bold the smallest value of a metric group (all metrics here are lower-is-better)."""
    present = [v for v in values if v is not None]
    if len(present) < 2:
        return cells
    best = min(present)
    return [f"**{c}**" if v is not None and v == best else c for c, v in zip(cells, values)]


def table(rows, sources, labels, first_cols):
    """rows: list of (first-column cells, {source index: {metric: value}})."""
    head = list(first_cols)
    for _, name, _ in METRICS:
        head += [f"{name} {lab}" for lab in labels]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(first_cols) + ["---:"] * (len(head) - len(first_cols))) + "|"]
    for first, vals in rows:
        cells = list(first)
        for key, _, digits in METRICS:
            v = [vals[i].get(key) for i in range(len(sources))]
            cells += bold_best([fmt(x, digits) for x in v], v)
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def eval_command(src, data_arg):
    """The host-sim eval command line that writes such a file, rebuilt from its fields."""
    if src["precision"] == "sgbm":
        return (f"scripts/.venv/bin/python scripts/sgbm_baseline.py --data {data_arg} "
                f"--json {src['path']}")
    model = src["model"]
    cmd = f"cargo run --release -p host-sim -- eval --data {data_arg}"
    if model.endswith(")") and "(" in model:
        inside = model[model.rindex("(") + 1 : -1]
        if inside != "embedded default":
            cmd += f" --model {shlex.quote(inside)}"
    cmd += f" --precision {src['precision']} --json {src['path']}"
    return cmd


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ours", action="append", required=True, help="host-sim eval --json output (repeatable)")
    ap.add_argument("--sgbm", required=True, help="scripts/sgbm_baseline.py --json output")
    ap.add_argument("--out", required=True, help="markdown file to write")
    ap.add_argument("--label", action="append", help="column label for the matching --ours (default: its precision)")
    ap.add_argument("--montage", help="picture to embed (path as seen from the repo root)")
    ap.add_argument("--data-arg", default="../shared/data/stereo", help="--data value shown in the command lines")
    a = ap.parse_args(argv)

    sources = [load(p) for p in a.ours] + [load(a.sgbm)]
    if a.label and len(a.label) != len(a.ours):
        sys.exit(f"--label given {len(a.label)} times but --ours {len(a.ours)} times")
    if a.label:
        labels = list(a.label)
    else:
        prec = [s["precision"] for s in sources[:-1]]
        labels = [f"{p} ({os.path.basename(s['path'])})" if prec.count(p) > 1 else p for p, s in zip(prec, sources)]
        labels = [f"{lab} #{i + 1}" if labels.count(lab) > 1 else lab for i, lab in enumerate(labels)]
    labels.append("SGBM")

    all_scenes = []
    for s in sources:
        for n in s["scenes"]:
            if n not in all_scenes:
                all_scenes.append(n)
    order = {d: i for i, d in enumerate(DATASETS)}
    first_seen = {n: i for i, n in enumerate(all_scenes)}
    all_scenes.sort(key=lambda n: (order.get(dataset_of(n), len(order)), dataset_of(n), first_seen[n]))
    datasets = []
    for n in all_scenes:
        if dataset_of(n) not in datasets:
            datasets.append(dataset_of(n))

    warnings = []
    for s, lab in zip(sources, labels):
        missing = [n for n in all_scenes if n not in s["scenes"]]
        if missing:
            warnings.append(f"`{lab}` lacks {len(missing)} scene(s): {', '.join(missing)}; its means are over the scenes it has.")
        if s["mean"]:
            m, _ = mean_of(s, all_scenes, "bad2")
            if m is not None and abs(m - s["mean"].get("bad2", m)) > 1e-6:
                warnings.append(f"`{lab}`: mean bad-2 recomputed from its scenes ({m:.4f}) differs from the file's `mean` ({s['mean']['bad2']:.4f}).")
        if "seeded" in s["model"] or "untrained" in s["model"]:
            warnings.append(f"`{lab}`: the model name ({s['model']}) suggests a seeded, untrained model; its figures say nothing about accuracy.")
    px = {}
    for s, lab in zip(sources, labels):
        for n, e in s["scenes"].items():
            if n in px and px[n][0] != e["valid_px"]:
                warnings.append(f"{n}: valid_px {e['valid_px']} in `{lab}` but {px[n][0]} in `{px[n][1]}` (different GT or data?)")
            px.setdefault(n, (e["valid_px"], lab))

    ds_rows = []
    for d in datasets:
        names = [n for n in all_scenes if dataset_of(n) == d]
        vals = [{k: mean_of(s, names, k)[0] for k, _, _ in METRICS} for s in sources]
        ds_rows.append(((d, str(len(names))), vals))
    vals = [{k: mean_of(s, all_scenes, k)[0] for k, _, _ in METRICS} for s in sources]
    ds_rows.append((("**all (mean of scenes)**", str(len(all_scenes))), vals))

    sc_rows = []
    for n in all_scenes:
        vals = [{k: (s["scenes"][n][k] if n in s["scenes"] else None) for k, _, _ in METRICS} for s in sources]
        sc_rows.append(((n, str(px[n][0])), vals))

    out_dir = os.path.dirname(os.path.abspath(a.out))
    lines = [
        "# Results on the real stereo scenes",
        "",
        "> **Generated file.** Every number below is copied from (or averaged over) the JSON files listed "
        "under *Inputs*, by `scripts/results_table.py`; nothing was measured while writing this page. "
        "Regenerate it rather than editing it.",
        "",
        "Metrics are those of `host-sim eval` (host-sim/src/eval/metrics.rs): every pixel with valid ground truth, "
        "at GT resolution, no occlusion masks. EPE = mean absolute error in px; bad-2 = % of pixels with error > 2 px; "
        "D1 = % with error > 3 px and > 5 % of GT (KITTI outlier rate). Lower is better; the best value of each "
        "metric per row is in bold. Dataset rows are unweighted means over that dataset's scenes; the last row is "
        "the unweighted mean over all scenes (as host-sim eval's `mean`).",
        "",
        "## Inputs",
        "",
        "| label | file | sha256 (12) | model | scenes |",
        "|---|---|---|---|---:|",
    ]
    for s, lab in zip(sources, labels):
        lines.append(f"| {lab} | `{s['path']}` | `{s['sha']}` | {s['model']} | {len(s['scenes'])} |")
    lines += ["", "Commands (the eval commands are rebuilt from each file's `model` and `precision` fields; "
              "the data path is as given to this script with `--data-arg`):", "", "```sh"]
    for s in sources:
        lines.append(eval_command(s, a.data_arg))
    lines.append("python3 " + " ".join(shlex.quote(x) for x in ["scripts/results_table.py"] + (argv if argv is not None else sys.argv[1:])))
    lines += ["```", ""]
    if warnings:
        lines += ["**Warnings**", ""] + [f"- {w}" for w in warnings] + [""]
    lines += ["## Per dataset", "", table(ds_rows, sources, labels, ("dataset", "scenes")), "",
              "## Per scene", "", table(sc_rows, sources, labels, ("scene", "valid px")), ""]
    if a.montage:
        rel = os.path.relpath(os.path.abspath(a.montage), out_dir)
        lines += ["## Pictures", "",
                  "Left image, ground truth, ours, SGBM, our error, SGBM error (error bands as in "
                  "host-sim/src/io/colormap.rs: blue = small, red = large, the white/yellow boundary is the D1 threshold; "
                  "black = no GT).", "", f"![results montage]({rel})", ""]
    os.makedirs(out_dir, exist_ok=True)
    with open(a.out, "w") as f:
        f.write("\n".join(lines).rstrip("\n") + "\n")
    print(f"wrote {a.out} ({len(sources)} sources, {len(all_scenes)} scenes)")
    for w in warnings:
        print("warning:", w, file=sys.stderr)


if __name__ == "__main__":
    main()
