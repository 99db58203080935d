"""The results page's tables of the other benchmarks (``bench psl``, ``sim``,
``loop``, ``faults``, ``live``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING


if TYPE_CHECKING:
    pass
from khepera.app.bench.report.common import _Malformed, _f, _get, _markdown, _number, _provenance


# --- psl, sim, loop, faults, live ---------------------------------------------------


def _psl(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "PSL's learning and prediction throughput on deterministic streams from a seeded "
            "variable-order Markov source (events per second of one process), and memory.\n"
        )
    ]
    for name, data in files:
        sizes = _get(data, "sizes", name=name)
        if not isinstance(sizes, list) or not sizes:
            raise _Malformed(f"{name}: the psl JSON's 'sizes' is not a list of rows.")
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"Counting policy {data.get('counting', '-')}, Python "
            f"{data.get('python', '-')}.\n"
        )
        rows = []
        for row in sizes:
            if not isinstance(row, dict):
                raise _Malformed(f"{name}: a row of the psl JSON's 'sizes' is not an object.")
            memory = row.get("peak_bytes")
            rows.append(
                [
                    f"{row.get('events', '-'):,}",
                    f"{row.get('hypotheses', 0):,}",
                    row.get("longest_body", "-"),
                    f"{row.get('learn_events_per_s', 0):,}",
                    row.get("learn_us_per_event", "-"),
                    f"{row.get('learn_events_per_s_gc_off', 0):,}",
                    f"{row.get('predict_events_per_s', 0):,}",
                    row.get("held_out_hit_rate", "-"),
                    "-" if memory is None else f"{memory / 1e6:.1f}",
                    row.get("bytes_per_hypothesis", "-"),
                ]
            )
        parts.append(
            _markdown(
                [
                    "events",
                    "hypotheses",
                    "longest body",
                    "learn ev/s",
                    "learn us/event",
                    "learn ev/s, GC off",
                    "predict ev/s",
                    "held-out hit rate",
                    "peak MB",
                    "bytes/hypothesis",
                ],
                rows,
            )
        )
        oracle = [
            row for row in sizes if isinstance(row, dict) and "learn_speedup_over_oracle" in row
        ]
        for row in oracle:
            parts.append(
                f"Against the literal oracle at {row['events']:,} events: learning "
                f"{row['learn_speedup_over_oracle']}x faster, prediction "
                f"{row.get('predict_speedup_over_oracle', '-')}x faster.\n"
            )
        if "cost_ratio_largest_to_smallest" in data:
            parts.append(
                f"Per-event learning cost, largest over smallest stream: "
                f"{data['cost_ratio_largest_to_smallest']}x.\n"
            )
    return "\n".join(parts)


def _sim(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "The simulated robot in virtual time: how many times faster than real time the "
            "10 Hz stage loop runs, with the world and without it (the wire and the firmware "
            "only), and the line timing of a burst at 9600 baud.\n"
        )
    ]
    for name, data in files:
        if "digest" in data and "realtime_factor" not in data:
            parts.append(_provenance([(name, data)]))
            parts.append(
                f"Behaviour digest `{data['digest']}` ({data.get('replies', '-')} replies).\n"
            )
            continue
        rows = _sim_rows(name, data)
        parts.append(
            _provenance([(name, data)]) + f"Python {data.get('python', '-')}, "
            f"{data.get('machine', '-')}; medians of the runs listed.\n"
        )
        parts.append(_markdown(["measure", "median", "runs"], rows))
    return "\n".join(parts)


def _sim_rows(name: str, data: dict) -> list[list[str]]:
    """The rows of one ``bench sim`` file's table: measure, median, runs."""
    rows = [
        [
            "stage loop, real-time factor (wall)",
            f"{_number(data, 'realtime_factor', name=name):.0f}x",
            ", ".join(f"{r:.0f}" for r in data.get("realtime_factor_runs", [])),
        ],
        [
            "stage loop, real-time factor per CPU second",
            f"{_number(data, 'realtime_factor_cpu', name=name):.0f}x",
            "",
        ],
        [
            "stage loop without the world (wall)",
            f"{_number(data, 'realtime_factor_wire_only', name=name):.0f}x",
            ", ".join(f"{r:.0f}" for r in data.get("realtime_factor_wire_only_runs", [])),
        ],
    ]
    if "workload_realtime_factor_cpu" in data:
        rows.append(
            [
                "driver's loop with controller and recognition, per CPU second",
                (
                    f"{data['workload_realtime_factor_cpu']:.0f}x (goal "
                    f"{data.get('workload_goal', '-')}x)"
                ),
                ", ".join(f"{r:.0f}" for r in data.get("workload_realtime_factor_cpu_runs", [])),
            ]
        )
        rows.append(
            [
                "CPU per stage, with the world / without it",
                (
                    f"{data.get('workload_cpu_us_per_stage', math.nan):.0f} / "
                    f"{data.get('workload_wire_only_cpu_us_per_stage', math.nan):.0f} us"
                ),
                "",
            ]
        )
    layers = data.get("workload_layers") or {}
    if layers:
        rows.append(
            [
                "per stage: driver / line / firmware / world",
                " / ".join(
                    f"{layers.get(k, math.nan):.0f}"
                    for k in (
                        "driver_us_per_stage",
                        "line_us_per_stage",
                        "firmware_us_per_stage",
                        "world_us_per_stage",
                    )
                )
                + " us",
                "",
            ]
        )
    for key, label in (
        ("burst_virtual", "100 N at 9600 baud, virtual time"),
        ("burst_realtime", "100 N at 9600 baud, real time"),
    ):
        burst = data.get(key)
        if isinstance(burst, dict):
            rows.append(
                [
                    label,
                    (
                        f"{burst.get('elapsed_s', math.nan):.3f} s (line bound "
                        f"{burst.get('line_bound_s', math.nan):.3f} s, ratio "
                        f"{burst.get('ratio', math.nan):.4f})"
                    ),
                    "",
                ]
            )
    return rows


def _loop(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Stages per second of the sensor-motor loop (`D` + `N`) on the simulated robot "
            "in real time, against the line's bound at each baud rate.\n"
        )
    ]
    for name, data in files:
        results = _get(data, "results", name=name)
        rows = [
            [
                baud,
                r.get("bytes_per_stage"),
                r.get("critical_bytes"),
                r.get("stages_per_s"),
                r.get("bound_stages_per_s"),
                r.get("fraction_of_bound"),
                r.get("retries"),
            ]
            for baud, r in results.items()
        ]
        parts.append(_provenance([(name, data)]) + f"Latency {data.get('latency_s', '-')} s.\n")
        parts.append(
            _markdown(
                [
                    "baud",
                    "bytes/stage",
                    "critical bytes",
                    "stages/s",
                    "bound",
                    "fraction of bound",
                    "retries",
                ],
                rows,
            )
        )
    return "\n".join(parts)


def _faults(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Every recorded value compared with what the simulated firmware answered before "
            'the wire\'s faults; "default" is what the driver does by itself (strict here), '
            '"no-strict" is `--no-strict`.\n'
        )
    ]
    for name, data in files:
        results = _get(data, "results", name=name)
        modes: list[str] = []
        for per in results.values():
            modes += [m for m in per if m != "spec" and m not in modes]
        rows = []
        for fault, per in results.items():
            row = [fault]
            for key in ("wrong_values", "stages_per_s", "lost_stages", "recovery_s"):
                row.append(" / ".join(_f(per[m].get(key), 2) if m in per else "-" for m in modes))
            rows.append(row)
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"{data.get('stages', '-')} stages per fault and mode at "
            f"{data.get('rate_hz', '-')} Hz, readings "
            f"{', '.join(data.get('readings', []))}; cells: {' / '.join(modes)}.\n"
        )
        parts.append(
            _markdown(["fault", "wrong values", "stages/s", "lost stages", "recovery s"], rows)
        )
    return "\n".join(parts)


def _live(files: list[tuple[str, dict]]) -> str:
    parts = [
        (
            "Cost per stage of recognition (PSLE, PSLH, Bayes, three skills) plus live "
            "learning, CPU microseconds of one process; the wall clock's p99 includes the "
            "scheduler's slices; the stage period is 100 ms.\n"
        )
    ]
    for name, data in files:
        sizes = _get(data, "sizes", name=name)
        rows = [
            [
                f"{r.get('events', 0):,}",
                f"{r.get('hypotheses_h', 0):,} / {r.get('hypotheses_skills', 0):,}",
                _f(r.get("p50_us"), 0),
                _f(r.get("p99_us"), 0),
                _f(r.get("max_us"), 0),
                f"{_f(r.get('learn_p50_us'), 0)} / {_f(r.get('learn_p99_us'), 0)}",
                f"{_f(r.get('recognize_p50_us'), 0)} / {_f(r.get('recognize_p99_us'), 0)}",
                f"{r.get('wall_p99_us', math.nan) / 1000:.1f} ms",
                r.get("overruns_10hz", "-"),
                f"{r.get('to_dict_s', '-')} s",
            ]
            for r in sizes
        ]
        parts.append(
            _provenance([(name, data)], str(data.get("seed", "-")))
            + f"{data.get('stages_timed', '-')} stages timed per size.\n"
        )
        parts.append(
            _markdown(
                [
                    "events in H",
                    "hypotheses (H / skills)",
                    "p50 us",
                    "p99 us",
                    "max us",
                    "learning alone p50 / p99",
                    "recognition alone p50 / p99",
                    "wall p99",
                    "overruns of 100 ms",
                    "save (`to_dict`)",
                ],
                rows,
            )
        )
    return "\n".join(parts)
