"""The bench's targets, which of them a report meets, and the report as a text table."""

from __future__ import annotations

from typing import Any

__all__ = ['TARGETS', 'format_report', 'verdict']

TARGETS = {
    'filter_vs_floor': 0.5,
    'graph_rtf': 300.0,
    'graph_vs_passthrough': 0.7,
    'hop_p99_ms': 2.0,
    'memory_growth_mb': 10.0,
    'messages_lost': 0,
}
"""What the figures should reach: ratios and real-time factor at least, latency and memory
growth below, no message lost."""


def _at_least(target: str, value: float, **extra: Any) -> dict[str, Any]:
    limit = TARGETS[target]
    return {'value': value, **extra, 'target': limit, 'met': value >= limit}


def _below(target: str, value: float) -> dict[str, Any]:
    limit = TARGETS[target]
    return {'value': value, 'target': limit, 'met': value < limit}


def verdict(report: dict[str, Any]) -> dict[str, Any]:
    """Which targets the report's figures meet, per target (value, target, met)."""
    out: dict[str, Any] = {}
    core = report.get('core')
    if core:
        out['filter_vs_floor'] = _at_least('filter_vs_floor', core['filter_one_call']['ratio'])
    graph = report.get('graph')
    if graph:
        rows = graph['rows']
        best = max(rows, key=lambda row: row['rtf'])
        out['graph_rtf'] = _at_least('graph_rtf', best['rtf'], chunk=best['chunk'])
        out['graph_rtf_by_chunk'] = {row['chunk']: row['rtf'] for row in rows}
        out['graph_vs_passthrough'] = _at_least(
            'graph_vs_passthrough',
            min(row['ratio'] for row in rows),
            by_chunk={row['chunk']: row['ratio'] for row in rows},
        )
        lost = sum(row['messages_lost'] for row in rows)
        out['messages_lost'] = {'value': lost, 'target': 0, 'met': lost == 0}
    lat = report.get('latency')
    if lat and lat['hops_ms']:
        worst = max(
            (h['p99_ms'] or 0.0) for k, h in lat['hops_ms'].items() if not k.startswith('playback')
        )
        out['hop_p99_ms'] = _below('hop_p99_ms', worst)
    mem = report.get('memory')
    if mem:
        out['memory_growth_mb'] = _below('memory_growth_mb', mem['growth_mb'])
        if 'graph' in mem:
            out['graph_memory_growth_mb'] = _below('memory_growth_mb', mem['graph']['growth_mb'])
        if 'import' in mem:
            out['import_memory_growth_mb'] = _below('memory_growth_mb', mem['import']['growth_mb'])
    return out


def format_report(r: dict[str, Any]) -> str:
    """The report as text: the machine, a block per section that ran, the targets."""
    m = r['machine']
    blocks = [
        [
            f'limb-bcg bench ({r["mode"]}), {m["date"]}: {m["cpu"]}, {m["cores"]} cores, '
            f'{m["memory"]}; Python {m["python"]}, numpy {m["numpy"]}, scipy '
            f'{m["scipy"]}, rclpy {m["rclpy"]}'
        ]
    ]
    if 'core' in r:
        blocks.append(_core(r['core']))
    if 'graph' in r:
        blocks.append(_graph(r['graph']))
    for key, title in (
        ('latency', 'pipeline'),
        ('latency_with_recorder', 'pipeline + recorder, same process'),
    ):
        if key in r:
            blocks.append(_latency(r[key], title))
    if 'memory' in r:
        blocks.append(_memory(r['memory']))
    if 'processes' in r:
        blocks.append(_processes(r['processes'], r.get('latency', {})))
    targets = '; '.join(
        f'{k} {_fmt(v.get("value"))} ({"met" if v["met"] else "NOT met"}, target {v["target"]})'
        for k, v in r['verdict'].items()
        if isinstance(v, dict) and 'met' in v
    )
    blocks.append([f'targets: {targets}', f'elapsed {r["elapsed_s"]:.0f} s'])
    return '\n\n'.join('\n'.join(block) for block in blocks)


def _core(c: dict[str, Any]) -> list[str]:
    lines = [
        f'1. core: {c["samples"]} samples ({c["seconds_of_data"]:g} s at '
        f'{c["fs_hz"]:g} Hz), best of {c["repeat"]}; floor: {c["floor"]}',
        f'   {"what":30} {"samples/s":>11} {"floor":>11} {"ratio":>7}',
    ]
    for key, row in c.items():
        if isinstance(row, dict):  # a figure (the rest describes the run)
            lines.append(
                f'   {key:30} {row["samples_per_s"]:11.3g} '
                f'{row["floor_samples_per_s"]:11.3g} {row["ratio"]:7.3f}'
            )
    return lines


def _graph(g: dict[str, Any]) -> list[str]:
    lines = [
        f'2. graph replay ({g["nodes"]}; {g["executor"]}, one process), floor: pass-through graph',
        f'   {"chunk":>5} {"data s":>7} {"wall s":>7} {"RTF":>6} {"pass RTF":>8} '
        f'{"ratio":>6} {"lost":>5} {"CPU":>5} {"RSS MB":>7}',
    ]
    for row in g['rows']:
        lines.append(
            f'   {row["chunk"]:5d} {row["seconds_of_data"]:7.0f} '
            f'{row["wall_s"]:7.2f} {row["rtf"]:6.0f} {row["passthrough_rtf"]:8.0f} '
            f'{row["ratio"]:6.2f} {row["messages_lost"]:5d} '
            f'{row["cpu_share"]:5.2f} {row["peak_rss_mb"]:7.1f}'
        )
    for row in g['rows']:
        busy = ', '.join(f'{k} {v:.2f}' for k, v in sorted(row['busy_share_by_node'].items()))
        lines.append(f'   chunk {row["chunk"]}: time in callbacks / wall: {busy}')
    return lines


def _latency(lat: dict[str, Any], title: str) -> list[str]:
    lines = [
        f'3. live latency ({title}), rate 1.0, {lat["fs_hz"]:g} Hz, {lat["chunk"]}-sample '
        f'chunks, {lat["seconds"]:.0f} s (publication times)'
    ]
    for k, h in {**lat['hops_ms'], **lat['end_to_end_ms']}.items():
        lines.append(f'   {k:42} {_p50_p99(h)} max {_ms(h["max_ms"])} (n {h["n"]})')
    share = ', '.join(f'{k} {v:.3f}' for k, v in lat['cpu_share_by_node'].items())
    slow = ', '.join(f'{k} {v}' for k, v in sorted(lat['callbacks_over_1ms'].items()))
    return [
        *lines,
        f'   CPU share (callbacks / wall): {share}; whole process {lat["process_cpu_share"]:.3f}',
        f'   callbacks over 1 ms: {slow or "none"}',
    ]


def _memory(mem: dict[str, Any]) -> list[str]:
    lines = [f'4. memory ({mem["what"]}): {_growth(mem, " peak RSS")}']
    if 'graph' in mem:
        lines.append(f'   {mem["graph"]["what"]}: {_growth(mem["graph"])}')
    if 'import' in mem:
        imp = mem['import']
        s, lg = imp['short'], imp['long']
        lines += [
            f'   {imp["what"]}: idle {imp["idle_mb"]:.0f} MB; {_growth(imp, " peak RSS")}',
            f'   peak vs idle {s["vs_idle"]:.2f} ({s["seconds_of_data"] / 3600:g} h) and '
            f'{lg["vs_idle"]:.2f} ({lg["seconds_of_data"] / 3600:g} h); long / short '
            f'{imp["long_vs_short"]:.3f}; import {s["import_s"]:.0f} s / {lg["import_s"]:.0f} s; '
            f'24 h would take about {imp["estimated_24h_s"] / 60:.0f} min (write + import)',
        ]
    return lines


def _processes(p: dict[str, Any], latency: dict[str, Any]) -> list[str]:
    lines = [
        f'5. processes (chunk {p["chunk"]}): replay RTF {p["rtf_multi"]:.0f} as '
        f'4 processes vs {p["rtf_one"]:.0f} in one ({p["ratio"]:.2f})',
        '   live, rate 1.0, 50-sample chunks (publication times):',
    ]
    one = {**latency.get('end_to_end_ms', {}), **(p.get('one_process_hops_ms') or {})}
    for k, h in {**p['multi']['hops_ms'], **p['multi']['end_to_end_ms']}.items():
        other = f'; one process {_p50_p99(one[k])}' if one.get(k) else ''
        lines.append(f'   {k:42} 4 processes {_p50_p99(h)}{other}')
    return lines


def _growth(entry: dict[str, Any], what: str = '') -> str:
    short, long = entry['short'], entry['long']
    return (
        f'{short["seconds_of_data"]:g} s -> {short["peak_rss_mb"]:.1f} MB, '
        f'{long["seconds_of_data"]:g} s -> {long["peak_rss_mb"]:.1f} MB{what}; growth '
        f'{entry["growth_mb"]:+.1f} MB'
    )


def _p50_p99(h: dict[str, Any]) -> str:
    return f'p50 {_ms(h["p50_ms"])} p99 {_ms(h["p99_ms"])}'


def _ms(v: float | None) -> str:
    return '   -  ' if v is None else f'{v:6.2f}'


def _fmt(v: Any) -> str:
    return f'{v:.3g}' if isinstance(v, float) else str(v)
