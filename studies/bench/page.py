"""Generate the "Performance" docs page from ``auvoa bench --json``.

    auvoa bench --json > bench.json
    python -m studies.bench.page bench.json      # writes docs/generated/performance.md
                                                 # and docs/img/scaling.png

or ``python -m studies.bench.page --run [--quick]`` to run the benchmarks first. The page
names the machine and the command.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from pathlib import Path
from typing import Any

from studies.atomic import write_bytes_atomic, write_text_atomic
from studies.stats import markdown_table


def _f(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def _verdict(r: dict[str, Any]) -> str:
    t, s = r.get("target"), r.get("speedup")
    if t is None or s is None:
        return "–"
    return "meets" if s >= t else "below"


def scaling_figure(sc: dict[str, Any]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    ms, ns = sc["M"], sc["N"]
    for solver, row in sc["table_ms"].items():
        y = [row.get(f"M{m}-N{ns[0]}", math.nan) for m in ms]
        axes[0].loglog(ms, y, "o-", label=solver)
        m0 = 5 if 5 in ms else ms[0]
        y = [row.get(f"M{m0}-N{n}", math.nan) for n in ns]
        axes[1].loglog(ns, y, "o-", label=solver)
    axes[0].set_xlabel(f"obstacles M (N = {ns[0]})")
    axes[1].set_xlabel(f"horizon N (M = {5 if 5 in ms else ms[0]})")
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    for ax in axes:
        ax.set_ylabel("planner step (ms)")
        ax.grid(alpha=0.3, which="both")
        for axis in (ax.xaxis, ax.yaxis):  # plain numbers (2, 5, 10), not 2 x 10^0
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.set_xticks(ms if ax is axes[0] else ns)
        ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


#: Labels of the parts of an episode (``sweep-throughput``'s ``breakdown_ms``), in order.
BREAKDOWN = {
    "planner_scd": "planner step: SCD (Algorithm 1)",
    "planner_problem": "planner step: building the step's problem",
    "planner_cost_build": "planner step: compiled-cost builds (graph, C kernel; once a structure)",
    "planner_solve": "planner step: the solve (SA)",
    "planner_other": "planner step: the rest (predictions, fields, command)",
    "tracking": "tracker updates (target and obstacles)",
    "plant": "true vehicle over the step (plant)",
    "simulation_other": "rest of the simulation loop (true positions, sensor, rows)",
    "metrics": "episode metrics",
    "setup": "episode set-up (scenario, planner, checks)",
}


def throughput_section(tp: dict[str, Any]) -> str:
    """The ``sweep-throughput`` details: episodes per second by planner and executor, the
    projected 10,000-episode study, and where an SCD-SAPF episode's time goes."""
    out = [
        "\n### Episode throughput\n",
        f"SCD-SAPF + SA on the families ({', '.join(tp['families'])}), {tp['episodes']} "
        "episodes a run, fresh encounters for each pair of runs (family seeds "
        f"{', '.join(str(x) for x in tp.get('family_seeds', []))}), {tp['workers']} workers: "
        f"{_f(tp['episodes_per_s_serial'], '.2f')} episodes/s serial, "
        f"{_f(tp['episodes_per_s_process'], '.2f')} with the process executor "
        f"({_f(tp['speedup'], '.2f')}x; CPU per episode "
        f"{_f(tp.get('cpu_overhead'), '.3f')}x the serial one). A 10,000-episode study with "
        f"the process executor: **{_f(tp['projected_10000_episodes_s'], '.0f')} s** projected "
        f"on this machine (goal < {_f(tp['projected_target_s'], '.0f')} s).\n",
    ]
    rows = [
        ["scd-sapf", str(tp["episodes"]), _f(tp["episodes_per_s_serial"], ".2f"),
         _f(tp["episodes_per_s_process"], ".2f"), _f(tp.get("cpu_serial_ms"), ".1f")]
    ]  # fmt: skip
    for name, r in tp.get("planners", {}).items():
        rows.append(
            [name, str(r["episodes"]), _f(r["episodes_per_s_serial"], ".2f"),
             _f(r["episodes_per_s_process"], ".2f"), _f(r.get("cpu_ms_serial"), ".1f")]
        )  # fmt: skip
    head = ["planner", "episodes", "episodes/s serial", "episodes/s process"]
    out.append(markdown_table([*head, "CPU ms an episode (serial)"], rows))
    b = tp.get("breakdown_ms") or {}
    if b:
        total = b["episode"]
        brows = [
            [label, _f(b[k], ".2f"), _f(100 * b[k] / total, ".1f")]
            for k, label in BREAKDOWN.items()
            if k in b
        ]
        brows.append(["the episode", _f(total, ".2f"), "100"])
        out.append(
            f"\nWhere an SCD-SAPF episode's time goes ({b['episodes']} episodes, instrumented, "
            "serial). The store adds "
            f"{_f(tp.get('store_append_ms_per_episode'), '.2f')} ms an episode (journal append) "
            f"and {_f(tp.get('store_consolidate_ms_per_run'), '.0f')} ms a run (the Parquet "
            "file):\n\n" + markdown_table(["part", "ms an episode", "%"], brows)
        )
    return "\n".join(out)


def render(data: dict[str, Any], *, command: str) -> tuple[str, bytes | None]:
    results = data["results"]
    m = data["machine"]
    rows = []
    for name, r in results.items():
        if name == "scaling":
            continue
        rows.append(
            [name, _f(r.get("ours_ms")), r.get("peer") or "–", _f(r.get("peer_ms")),
             _f(r.get("speedup"), ".1f"), _f(r.get("target"), ".1f"), _verdict(r)]
        )  # fmt: skip
    text = [
        f"<!-- generated by `{command}`; do not edit -->\n",
        f"Machine: {m['platform']}, {m['cpu_count']} CPUs ({m['processor']}), Python "
        f"{m['python']}, numpy {m['numpy']}. Shared and noisy: compare the ratios, measured in "
        "the same run, rather than the absolute times.\n",
        markdown_table(
            ["benchmark", "ours (ms)", "peer", "peer (ms)", "speedup", "target", "verdict"], rows
        ),
    ]
    extras = []
    for name, r in results.items():
        more = {
            k: v
            for k, v in r.items()
            if k
            not in (
                "ours_ms",
                "peer",
                "peer_ms",
                "speedup",
                "target",
                "table_ms",
                "table_p95_ms",
                "table_nit",
                "table_nfev",
                "errors",
                "M",
                "N",
                "slopes",
            )
            and not isinstance(v, dict | list)  # per-structure details stay in the JSON
        }
        if more:
            extras.append(
                f"- `{name}`: "
                + ", ".join(
                    f"{k} = {_f(v) if isinstance(v, float) else v}" for k, v in more.items()
                )
            )
    if extras:
        text.append("\nFurther fields of each benchmark:\n\n" + "\n".join(extras) + "\n")
    tp = results.get("sweep-throughput")
    if tp:
        text.append(throughput_section(tp))
    fig = None
    sc = results.get("scaling")
    if sc:
        ms, ns = sc["M"], sc["N"]
        head = (
            ["solver"]
            + [f"M={mm}, N={nn}" for mm in ms for nn in ns]
            + ["slope in M", "slope in N"]
        )
        srows = []
        for solver, row in sc["table_ms"].items():
            sl = sc["slopes"][solver]
            srows.append(
                [solver]
                + [_f(row.get(f"M{mm}-N{nn}"), ".3f") for mm in ms for nn in ns]
                + [_f(sl["slope_M"], ".2f"), _f(sl["slope_N"], ".2f")]
            )
        text.append(
            "\n### Scaling of the planner step (ms)\n\n"
            + (f"{sc['situations']}.\n\n" if sc.get("situations") else "")
            + markdown_table(head, srows)
        )
        if sc.get("table_nit"):
            irows = [
                [solver]
                + [
                    f"{_f(row.get(f'M{mm}-N{nn}'), '.0f')} / "
                    f"{_f(sc['table_nfev'][solver].get(f'M{mm}-N{nn}'), '.0f')}"
                    for mm in ms
                    for nn in ns
                ]
                for solver, row in sc["table_nit"].items()
            ]
            text.append(
                "\n### Solver work per planner step (median iterations / evaluations)\n\n"
                + markdown_table(head[:-2], irows)
            )
        text.append("\n![Planner step vs M and N](img/scaling.png)\n")
        fig = scaling_figure(sc)
    return "\n".join(text), fig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="?", help="output of `auvoa bench --json` (else --run)")
    ap.add_argument("--run", action="store_true", help="run the benchmarks now")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="docs/generated/performance.md")
    ap.add_argument("--figure", default="docs/img/scaling.png")
    args = ap.parse_args(argv)
    from studies.bench.runner import machine, run

    if args.json:
        data = {"results": json.loads(Path(args.json).read_text()), "machine": machine()}
        command = f"auvoa bench --json > {args.json} && python -m studies.bench.page {args.json}"
    else:
        data = {"results": run(quick=args.quick), "machine": machine()}
        command = "python -m studies.bench.page --run" + (" --quick" if args.quick else "")
    text, fig = render(data, command=command)
    write_text_atomic(Path(args.out), text)
    if fig is not None:
        write_bytes_atomic(Path(args.figure), fig)
    print(text)
    return 0


if __name__ == "__main__":
    from studies.entry import module_main

    raise SystemExit(module_main("studies.bench.page", main))
