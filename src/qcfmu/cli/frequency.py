"""``qcfmu frf --out DIR``: the car's frequency response from the road (CSV and plot)."""

from __future__ import annotations

import sys

from qcfmu.cli.options import UsageError, add_out_option, add_param_option, params_from_args
from qcfmu.core.parameters import car_parameters
from qcfmu.results import check_writable_dir


def register(subparsers):
    """Add the ``frf`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "frf",
        help="frequency response (transmissibility, gain and phase) of every body from "
        "the road, to CSV and a plot",
        description="Transmissibility of head, lower body, sprung mass and wheel (m per m of "
        "road) and of the head acceleration ((m/s2) per m) from the exact state "
        "space, with the natural frequencies and the ISO 2631-1 Wk-weighted head "
        "transmissibility. With piecewise-linear links (tire_contact, seat_contact, damper, "
        "bump_stops) it is the car linearised about rest, and says what that ignores "
        "(docs/hardware.md). Writes DIR/frf.csv (frequency [Hz], <signal>_gain, "
        "<signal>_phase [deg]) and DIR/frf.png.",
    )
    add_out_option(p, "results/frf", what="output folder (created)")
    p.add_argument(
        "--frequencies",
        metavar="FMIN:FMAX[:N] | F1,F2,...",
        help="log-spaced band FMIN to FMAX Hz with N points (default 0.1:80:400), "
        "or a comma-separated list of frequencies [Hz]",
    )
    add_param_option(p)
    p.set_defaults(func=_cli_frf)


def parse_frequencies(text: str | None):
    """The --frequencies value as an array [Hz]; UsageError naming the option."""
    from qcfmu import frequency  # heavy: scipy

    if text is None:
        return frequency.frequencies()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) not in (2, 3):
                raise ValueError("expected FMIN:FMAX or FMIN:FMAX:N")
            n = int(parts[2]) if len(parts) == 3 else frequency.N_FREQUENCIES
            return frequency.frequencies(float(parts[0]), float(parts[1]), n)
        return frequency.check_frequencies([float(x) for x in text.split(",") if x.strip()])
    except ValueError as exc:
        raise UsageError(f"--frequencies {text!r}: {exc}") from None


def _cli_frf(args) -> int:
    from qcfmu import frequency  # heavy: scipy
    from qcfmu.plots import frequency_response as plot_frf  # heavy: matplotlib

    params = car_parameters(params_from_args(args))
    if note := frequency.about_rest(params)[1]:
        print(f"qcfmu frf: note: {note}", file=sys.stderr)
    freqs = parse_frequencies(args.frequencies)
    out = check_writable_dir(args.out, "--out", create=True)
    fr = frequency.response(params, freqs)
    csv = fr.to_csv(out / "frf.csv")
    png = plot_frf(fr, out / "frf.png")
    modes = ", ".join(f"{f:.3f} Hz (ζ {z:.2f})" for f, z in fr.natural_frequencies())
    i = int(fr.gain("z_h").argmax())
    print(f"wrote {csv} ({freqs.size} frequencies, {freqs[0]:g}-{freqs[-1]:g} Hz) and {png}")
    print(f"natural frequencies: {modes}")
    print(
        f"peak head transmissibility |z_h/z_y| = {fr.gain('z_h')[i]:.3f} at "
        f"{fr.frequency[i]:.3f} Hz"
    )
    return 0
