"""``qcfmu plot FILE.csv``: one run at a glance (a CSV of simulate, reference or run)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from qcfmu.cli.options import UsageError, read_run
from qcfmu.core.iso8608 import class_letter
from qcfmu.core.parameters import ParameterError, car_parameters
from qcfmu.metrics import static_wheel_load
from qcfmu.results import check_writable_file, read_sidecar


def register(subparsers):
    """Add the ``plot`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "plot",
        help="plot one run from its CSV: road, displacements, head acceleration, tire "
        "force with the lift-off threshold, seat force, suspension travel",
        description="Draw a run written by `qcfmu simulate`, `qcfmu reference` or `qcfmu run` "
        "(a CSV with a 'time' column): road height, the four displacements, head "
        "acceleration, tire force with the lift-off threshold (the wheel is off the "
        "road where it would be negative), the seat cushion's force on the occupant "
        "(off the seat where it would be negative) and suspension travel, each link's "
        "time out of contact shaded (wheel off the road, occupant off the seat, "
        "suspension on a stop). The title and the links' words come from the settings "
        "beside the CSV (FILE.csv.json), when it has them.",
    )
    p.add_argument("file", metavar="FILE.csv", help="CSV with a header row and a 'time' column [s]")
    p.add_argument(
        "--out",
        metavar="FILE.png",
        help="the figure (default: FILE.png next to the CSV)",
    )
    p.add_argument(
        "--title",
        help="figure title (default: the run's source, road, speed and links from "
        "FILE.csv.json, or the file name without it)",
    )
    p.set_defaults(func=_cli_plot)


def road_words(road: Mapping) -> str:
    """A run's road (the ``road`` of its settings: RoadSpec fields) in words."""
    kind = road.get("profile", "road")
    if kind == "iso8608":
        return (
            f"ISO 8608 class {class_letter(int(road['roughness']))} road, "
            f"{road['length']:g} m, seed {road['seed']}"
        )
    if kind == "step":
        return f"step of {road['height']:g} m"
    if kind == "profile" and road.get("profile_file"):
        return f"measured profile {Path(road['profile_file']).name}"
    return f"{kind} (h = {road['height']:g} m, L = {road['length']:g} m)"


def run_title(name: str, about: Mapping | None) -> str:
    """The title of a run's figure: the file, and from its settings ``about`` (None: none)
    the source, the road, the speed and the car's piecewise-linear links."""
    from qcfmu.plots import links_words  # heavy: matplotlib

    if not about or "road" not in about:
        return f"{name} (no settings beside it)"
    words = links_words(about.get("car_parameters")) or "the paper's linear car"
    return (
        f"{name}: {about.get('source', 'run')}, {road_words(about['road'])} at "
        f"{about['speed_kmh']:g} km/h\n{words}"
    )


def _cli_plot(args) -> int:
    from qcfmu.plots import run_overview  # heavy: matplotlib

    table = read_run(args.file)
    if "time" not in table:
        raise UsageError(f"{args.file}: no 'time' column (columns: {', '.join(table)})")
    if table["time"].size < 2:
        raise UsageError(f"{args.file}: fewer than 2 rows")
    out = Path(args.out) if args.out else Path(args.file).with_suffix(".png")
    try:
        check_writable_file(out, "--out")
        about = read_sidecar(args.file)
        params = (
            car_parameters(about["car_parameters"]) if about and "car_parameters" in about else None
        )
    except (OSError, ValueError, KeyError, ParameterError) as exc:
        raise UsageError(str(exc)) from None
    if params is not None:
        load = static_wheel_load(params)
    elif "tire_force" in table and table.get("tire_deflection", [1.0])[0] == 0.0:
        load = float(table["tire_force"][0])  # the run starts at rest: the static load
    else:
        load = static_wheel_load(car_parameters())  # the default car's
    title = args.title or run_title(Path(args.file).name, about)
    path = run_overview(table, title, out, load, params)
    print(f"wrote {path}")
    return 0
