"""Control systems as data: ``check``, ``graph`` and ``systems``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .. import wiring
from .common import errors

SystemArg = Annotated[str, typer.Argument(help="System name (see `subsume systems`) or a wiring file.")]


@errors
def check(
    system: SystemArg,
    deployment: Annotated[
        str | None, typer.Option("--deployment", "-D", help="Also check a deployment manifest against it.")
    ] = None,
) -> None:
    """Validate a system (and a deployment manifest) without starting anything: exit 2 with the file
    and entry of the first problem."""
    s = wiring.load(system, deployment=deployment)
    mods = [m for m in s.modules if m != wiring.ROBOT]
    med = s.mediated_inputs()
    typer.echo(
        f"{s.name}: OK — layers {' + '.join(s.layers)}; {len(mods)} modules; "
        f"{sum(1 for _ in s.inputs)} wired inputs, {len(med)} mediated; hosts {', '.join(s.hosts())}"
    )
    for inp in med:
        sup = ", ".join(f"{x.by} (T={x.T:g}s, {x.layer})" for x in inp.suppressors)
        typer.echo(f"  {inp.sink:<18} ← {inp.original or '-'}" + (f"  suppressed by {sup}" if sup else ""))
    for port, inhs in s.inhibitors.items():
        for i in inhs:
            typer.echo(f"  {port:<18} inhibited by {i.by} (T={i.T:g}s, {i.layer})")


@errors
def graph(
    system: SystemArg,
    output: Annotated[Path, typer.Option("--output", "-o", help="SVG file to write.")] = Path("system.svg"),
) -> None:
    """Draw a system's wiring diagram, in the style of the paper's Figures 3-8, as SVG."""
    from ..graph import svg

    s = wiring.load(system)
    output.write_text(svg(s))
    typer.echo(f"wrote {output}")


def systems() -> None:
    """List the systems found in the search path ($SUBSUME_SYSTEMS_PATH, then the shipped ones)."""
    for name in wiring.available():
        try:
            s = wiring.load(name)
            typer.echo(f"{name:<10} {' + '.join(s.layers)}")
        except Exception as err:
            typer.echo(f"{name:<10} BROKEN: {err}")
