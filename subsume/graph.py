"""Wiring diagrams in the style of Brooks 1986, Figures 3-8: modules as boxes, S and I nodes on wires.

Pure SVG, no Graphviz needed. Layout: one row per layer (level 0 at the bottom, as in the paper), and
within the system columns by depth along the data flow from the robot's sensors.
"""

from __future__ import annotations

from html import escape

from .wiring import ROBOT, System

BOX_W, BOX_H, COL, PAD = 118, 40, 190, 40


# status and feedback lines (busy, odometry, encoders) run against the flow: they do not set columns
_FEEDBACK = ("busy", "odometry", "encoders")


def _depths(system: System) -> dict[str, int]:
    """Column of each module: the longest path to it from the robot's sensors along forward wires."""
    edges: dict[str, set[str]] = {m: set() for m in system.modules}
    for sink, inp in system.inputs.items():
        dst = sink.split(".")[0]
        if dst == ROBOT or inp.kind.kind in _FEEDBACK:
            continue
        for src in inp.sources():
            s = src.split(".")[0]
            if s != dst:
                edges[s].add(dst)
    depth = dict.fromkeys(system.modules, 0)
    for _ in range(len(system.modules)):  # Bellman-Ford style; a cycle stops growing at the bound
        changed = False
        for a, outs in edges.items():
            for b in outs:
                if depth[b] < depth[a] + 1 <= len(system.modules):
                    depth[b] = depth[a] + 1
                    changed = True
        if not changed:
            break
    return depth


def layout(system: System) -> dict[str, tuple[float, float]]:
    depth = _depths(system)
    rows = {layer: i for i, layer in enumerate(system.layers)}
    cells: dict[tuple[int, int], list[str]] = {}
    for name, spec in system.modules.items():
        if name != ROBOT:
            cells.setdefault((rows.get(spec.layer, 0), max(1, depth[name])), []).append(name)
    stack = {r: max((len(v) for (rr, _), v in cells.items() if rr == r), default=1) for r in rows.values()}
    heights = {r: stack[r] * (BOX_H + 14) + 40 for r in stack}
    tops: dict[int, float] = {}
    y = PAD
    for r in sorted(rows.values(), reverse=True):  # the highest layer on top, level 0 at the bottom
        tops[r] = y
        y += heights[r]
    pos: dict[str, tuple[float, float]] = {}
    for (r, d), names in cells.items():
        for k, name in enumerate(sorted(names)):
            pos[name] = (PAD + d * COL, tops[r] + k * (BOX_H + 14))
    maxd = max((d for (_, d) in cells), default=1)
    y0 = tops.get(0, PAD)
    # the robot, drawn twice as in the paper's figures: sensors on the left, motors on the right
    pos[ROBOT + ":in"] = (PAD, y0)
    pos[ROBOT + ":out"] = (PAD + (maxd + 1) * COL, y0)
    return pos


def svg(system: System) -> str:
    pos = layout(system)
    width = max(x for x, _ in pos.values()) + BOX_W + PAD
    height = max(y for _, y in pos.values()) + BOX_H + PAD * 2
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0f}" height="{height:.0f}" '
        f'font-family="Helvetica, Arial, sans-serif" font-size="12">',
        '<defs><marker id="a" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
        'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z"/></marker></defs>',
        '<rect width="100%" height="100%" fill="white"/>',
        f'<text x="{PAD}" y="22" font-size="15" font-weight="bold">{escape(system.name)}: '
        f"{escape(' + '.join(system.layers))}</text>",
    ]

    def anchor(mod: str, side: str) -> tuple[float, float]:
        key = mod if mod != ROBOT else ROBOT + (":in" if side == "out" else ":out")
        x, y = pos[key]
        return (x + BOX_W, y + BOX_H / 2) if side == "out" else (x, y + BOX_H / 2)

    def line(
        a: tuple[float, float],
        b: tuple[float, float],
        label: str = "",
        arrow: bool = True,
        dash: bool = False,
    ) -> None:
        mx = (a[0] + b[0]) / 2
        d = f"M{a[0]:.1f},{a[1]:.1f} C{mx:.1f},{a[1]:.1f} {mx:.1f},{b[1]:.1f} {b[0]:.1f},{b[1]:.1f}"
        extra = ' stroke-dasharray="4,3"' if dash else ""
        marker = ' marker-end="url(#a)"' if arrow else ""
        out.append(f'<path d="{d}" fill="none" stroke="black"{extra}{marker}/>')
        if label:
            out.append(
                f'<text x="{mx:.1f}" y="{(a[1] + b[1]) / 2 - 4:.1f}" text-anchor="middle" font-size="10" '
                f'fill="#333">{escape(label)}</text>'
            )

    def node(c: tuple[float, float], letter: str, T: float) -> None:
        out.append(f'<circle cx="{c[0]:.1f}" cy="{c[1]:.1f}" r="9" fill="white" stroke="black"/>')
        out.append(f'<text x="{c[0]:.1f}" y="{c[1] + 4:.1f}" text-anchor="middle" font-weight="bold">{letter}</text>')
        out.append(f'<text x="{c[0] + 11:.1f}" y="{c[1] - 9:.1f}" font-size="9" fill="#555">{T:g}s</text>')

    suppressed: dict[str, list[str]] = {}  # a module's suppressed inputs, each S node at its own height
    for sink, inp in system.inputs.items():
        if inp.suppressors:
            suppressed.setdefault(sink.split(".")[0], []).append(sink)
    for sink, inp in system.inputs.items():
        dmod, dport = sink.split(".")
        b = anchor(dmod, "in")
        if inp.suppressors and len(mine := suppressed[dmod]) > 1:
            b = (b[0], b[1] + (mine.index(sink) - (len(mine) - 1) / 2) * 16)
        inhibited = {s: system.inhibitors.get(s, []) for s in inp.sources()}
        if inp.suppressors:
            # the S nodes sit on the wire just before the sink, the highest layer nearest the sink
            sx = b[0] - 26 * len(inp.suppressors)
            if inp.original:
                a = anchor(inp.original.split(".")[0], "out")
                line(a, (sx - 9, b[1]), inp.original.split(".")[1], arrow=False)
            for k, s in enumerate(inp.suppressors):
                c = (sx + 26 * k, b[1])
                node(c, "S", s.T)
                by = anchor(s.by.split(".")[0], "out")
                line(by, (c[0], c[1] - 9), s.by.split(".")[1])
            line((b[0] - 26 + 9, b[1]), b, "", arrow=True)
        elif inp.original:
            line(anchor(inp.original.split(".")[0], "out"), b, dport)
        for src, inhs in inhibited.items():
            for inh in inhs:
                a = anchor(src.split(".")[0], "out")
                c = (a[0] + 14, a[1])
                node(c, "I", inh.T)
                line(anchor(inh.by.split(".")[0], "out"), (c[0], c[1] + 9), inh.by.split(".")[1], dash=True)
    for r in system.resets:
        a = anchor(r.by.split(".")[0], "out")
        x, y = pos[r.module]
        line(a, (x + BOX_W / 2, y + BOX_H), "reset", dash=True)
    for box, (x, y) in pos.items():
        label = box.split(":")[0]
        fill = "#f2f2f2" if box.startswith(ROBOT) else "white"
        out.append(f'<rect x="{x}" y="{y}" width="{BOX_W}" height="{BOX_H}" rx="3" fill="{fill}" stroke="black"/>')
        out.append(f'<text x="{x + BOX_W / 2}" y="{y + BOX_H / 2 + 4}" text-anchor="middle">{escape(label)}</text>')
    for layer in system.layers:
        ys = [pos[m][1] for m, spec in system.modules.items() if spec.layer == layer and m in pos]
        if ys:
            out.append(f'<text x="4" y="{min(ys) - 6:.0f}" font-size="10" fill="#888">{escape(layer)}</text>')
    out.append("</svg>")
    return "\n".join(out)
