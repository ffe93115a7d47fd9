"""A worked analysis of pmsim's outputs with pandas and matplotlib.

Loads a sweep (``sweep.csv``), one run's cycle trace (``trace.csv``) and its
report (``report.json``), checks them, and draws two plots:

* ``frame_time_by_bottleneck.png``: frame time against the first swept key,
  one marker per bottleneck kind (compute, memory-latency, memory-bandwidth);
* ``unit_states.png``: each unit's five states over the run, from the trace,
  one panel per unit of chip 0.

Usage (see the README)::

    python docs/analysis.py SWEEP_DIR RUN_DIR [--out DIR]

RUN_DIR is any timing run folder, e.g. one of the sweep's points. Needs
pandas and matplotlib (``pip install pandas matplotlib``).
"""

import argparse
import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

# The report format this script was written for (docs/report-format.md).
SCHEMA_VERSION = 3
STATES = ["busy", "starved", "blocked", "mem_wait", "idle"]
# trace.csv columns that hold text; every other one is an integer count.
TRACE_TEXT_COLUMNS = {"component", "kind"}


def read_report(run_dir):
    """report.json as a dict, after checking its format version."""
    report = json.loads((run_dir / "report.json").read_text())
    version = report.get("schema_version")
    if version != SCHEMA_VERSION:
        sys.exit(f"{run_dir}/report.json has schema_version {version}, "
                 f"this script reads {SCHEMA_VERSION}: see docs/report-format.md")
    return report


def read_sweep(sweep_dir):
    """sweep.csv indexed by point, and the swept keys (the columns before `status`)."""
    sweep = pd.read_csv(sweep_dir / "sweep.csv", index_col="point")
    columns = list(pd.read_csv(sweep_dir / "sweep.csv", nrows=0).columns)
    return sweep, columns[: columns.index("status")]


def read_trace(run_dir):
    """trace.csv with every count an integer.

    A cell is empty where a column does not apply to a row's kind (a FIFO
    has no `busy`, a unit no `occupancy`), which plain `read_csv` turns into
    floats; pandas' nullable `Int64` keeps them integers, empty cells `<NA>`.
    """
    path = run_dir / "trace.csv"
    header = pd.read_csv(path, nrows=0).columns
    dtype = {c: ("string" if c in TRACE_TEXT_COLUMNS else "Int64") for c in header}
    return pd.read_csv(path, dtype=dtype)


def plot_frame_time(sweep, key, out):
    """Frame time against `key`, one series per bottleneck kind."""
    ok = sweep[sweep["status"] == "ok"].sort_values(key)
    fig, ax = plt.subplots(figsize=(6, 4))
    for kind, points in ok.groupby("bottleneck.kind"):
        ax.plot(points[key], points["frame_time_ms"], "o-", label=kind)
    if ok[key].max() / max(ok[key].min(), 1e-12) > 30:
        ax.set_xscale("log")
    ax.set_xlabel(key)
    ax.set_ylabel("frame time [ms]")
    ax.set_title("Frame time by bottleneck kind")
    ax.legend(title="bottleneck")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def plot_unit_states(trace, out):
    """The five states of each unit of chip 0, per trace interval, stacked."""
    units = trace[(trace["kind"] != "fifo") & (trace["chip"] == 0)]
    names = list(dict.fromkeys(units["component"]))
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names)), sharex=True)
    for ax, name in zip(axes, names):
        rows = units[units["component"] == name]
        length = rows[STATES].sum(axis=1).astype("float64")
        fractions = [rows[s].astype("float64") / length for s in STATES]
        ax.stackplot(rows["cycle"].astype("float64"), fractions, labels=STATES, step="pre")
        ax.set_ylabel(name, rotation=0, ha="right", fontsize=8)
        ax.set_ylim(0, 1)
    axes[0].legend(ncol=5, fontsize=7, loc="lower left", bbox_to_anchor=(0, 1))
    axes[-1].set_xlabel("cycle")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweep", type=pathlib.Path, help="a folder pmsim sweep or collect wrote")
    parser.add_argument("run", type=pathlib.Path, help="a timing run folder (trace.csv, report.json)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("."), help="where the plots go")
    args = parser.parse_args()

    sweep, keys = read_sweep(args.sweep)
    trace = read_trace(args.run)
    report = read_report(args.run)
    if not keys:
        sys.exit(f"{args.sweep}/sweep.csv has no swept key to plot against")

    # What pandas read is what the formats promise.
    assert str(trace["busy"].dtype) == "Int64" and str(trace["occupancy"].dtype) == "Int64"
    unit_rows = trace[trace["kind"] != "fifo"]
    assert (unit_rows[STATES].sum(axis=1) > 0).all(), "every unit row covers its interval"
    for state in STATES:
        total = trace[(trace["chip"] == 0) & (trace["component"] == "photon_gatherer")][state].sum()
        unit = next(u for u in report["units"] if u["chip"] == 0 and u["name"] == "photon_gatherer")
        assert abs(total / report["cycles"] - unit[state]) < 1e-9, state
    assert sweep["frame_time_ms"].dtype == "float64" and sweep["cycles"].dtype == "int64"

    args.out.mkdir(parents=True, exist_ok=True)
    plot_frame_time(sweep, keys[0], args.out / "frame_time_by_bottleneck.png")
    plot_unit_states(trace, args.out / "unit_states.png")
    best = sweep[sweep["status"] == "ok"]["frame_time_ms"].idxmin()
    print(f"{len(sweep)} points, best {best} at {sweep.loc[best, 'frame_time_ms']:.3f} ms; "
          f"bottleneck kinds: {', '.join(sorted(sweep['bottleneck.kind'].dropna().unique()))}")
    print(f"{report['scene']}: {report['cycles']} cycles; {len(trace)} trace rows; "
          f"plots in {args.out}")


if __name__ == "__main__":
    main()
