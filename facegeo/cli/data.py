"""Data-set sub-commands: ``facegeo synth`` (synthetic parametric faces) and
``facegeo morph`` (faces sampled from a morphable-model file)."""

from __future__ import annotations

import argparse

from facegeo.core.errors import ConfigError

_EPILOG = ("Writes DIR/scans/<scan_id>.ply, DIR/manifest.csv (scan_id,subject,expression,path), "
           "DIR/truth.csv (scan_id,nose_x,nose_y,nose_z: the true nose tip in scan coordinates, "
           "mm) and DIR/poses.csv (scan_id, pose_00..pose_23: the applied pose, generator frame "
           "-> scan, row-major 3 x 4; holes, fragments); --scanner range adds DIR/views.csv "
           "(scan_id, scanner, yaw, pitch, roll in degrees, nose_visible, face_visible, points, "
           "occluders). The same seed gives byte-identical files.")


def _pair(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    return lo, hi


def _show_pair(pair) -> str:
    return ",".join(f"{x:g}" for x in pair)


def _expressions(text: str) -> list[str]:
    names = [e.strip() for e in text.split(",") if e.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one expression")
    return names


def _add_common(p: argparse.ArgumentParser, known: tuple[str, ...], generate,
                more: tuple[str, ...] = ()) -> None:
    """The options of both generators; defaults from `generate` (`generate_synth` or
    `generate_morph`) and `ScannerSettings`."""
    from facegeo.cli._defaults import param_default
    from facegeo.data.range_scanner import RangeScannerSettings as RS
    from facegeo.data.scanner import ScannerSettings as S

    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--subjects", type=int, default=3, metavar="N",
                   help="number of subjects (default 3)")
    also = f"; also known: {','.join(more)}" if more else ""
    p.add_argument("--expressions", type=_expressions, default=list(known), metavar="LIST",
                   help=f"comma-separated expressions (default {','.join(known)}{also})")
    p.add_argument("--seed", type=int, default=param_default(generate, "seed"), metavar="S",
                   help="random seed (default %(default)s)")
    g = p.add_argument_group("scanner effects")
    g.add_argument("--scanner", choices=("mesh", "range"), default="mesh",
                   help="mesh: the whole front of the face, posed and perturbed; range: one "
                        "viewpoint, one ray per grid cell, a neck (default %(default)s)")
    g.add_argument("--no-scanner", action="store_true",
                   help="no scanner effects: clean, frontal meshes in the generator frame "
                        "(with --scanner range: a frontal, noiseless range scan without neck)")
    g.add_argument("--noise", type=float, default=S.noise, metavar="MM",
                   help="Gaussian noise, standard deviation per coordinate (default "
                        "%(default)s mm)")
    g.add_argument("--max-rotation", type=float, default=S.max_rotation, metavar="DEG",
                   help="pose rotation bound about each axis (default %(default)s degrees)")
    g.add_argument("--max-translation", type=float, default=S.max_translation, metavar="MM",
                   help="pose translation bound per axis (default %(default)s mm)")
    g.add_argument("--holes", type=int, default=S.holes, metavar="N",
                   help="small interior holes (default %(default)s)")
    g.add_argument("--rim-touching", type=float, default=S.rim_touching, metavar="P",
                   help="probability that a hole touches the outer rim at one vertex (a "
                        "pinched rim; default %(default)s)")
    g.add_argument("--fragments", type=int, default=S.fragments, metavar="N",
                   help="stray disconnected fragments (default %(default)s)")
    g.add_argument("--rim-trim", type=float, default=S.rim_trim, metavar="MM",
                   help="maximum depth of the ragged trimming of the outer boundary (default "
                        "%(default)s mm)")
    g.add_argument("--surface-jitter", type=float, default=S.surface_jitter, metavar="F",
                   help="vertex slide along the surface, fraction of a triangle (default "
                        "%(default)s)")
    r = p.add_argument_group("range scanner (--scanner range; facegeo.data.range_scanner)")
    r.add_argument("--yaw", type=_pair, default=RS.yaw, metavar="LO,HI",
                   help=f"yaw range, uniform; a negative LO needs '=': --yaw=-30,30 (default "
                        f"{_show_pair(RS.yaw)} degrees)")
    r.add_argument("--pitch", type=_pair, default=RS.pitch, metavar="LO,HI",
                   help=f"pitch range, uniform; positive tilts the nose down (default "
                        f"{_show_pair(RS.pitch)} degrees)")
    r.add_argument("--max-roll", type=float, default=RS.max_roll, metavar="DEG",
                   help="roll bound (default %(default)s degrees)")
    r.add_argument("--grid-pitch", type=float, default=RS.grid_pitch, metavar="MM",
                   help="spacing of the rays at the sensor distance (default %(default)s mm)")
    r.add_argument("--sensor-distance", type=float, default=RS.sensor_distance, metavar="MM",
                   help="sensor to frontal nose tip; 0 = parallel rays (default %(default)s mm)")
    r.add_argument("--depth-noise", type=float, default=RS.depth_noise, metavar="MM",
                   help="Gaussian depth error along the ray (default %(default)s mm)")
    r.add_argument("--dropout", type=float, default=RS.dropout, metavar="F",
                   help="fraction of pixels missing at random (default %(default)s)")
    r.add_argument("--spikes", type=float, default=RS.spikes, metavar="F",
                   help="fraction of pixels with a large depth error (default %(default)s)")
    r.add_argument("--neck-length", type=float, default=RS.neck_length, metavar="MM",
                   help="neck below the face; 0 = none (default %(default)s mm)")
    r.add_argument("--shoulders", type=float, default=RS.shoulders, metavar="MM",
                   help="shoulder flare beyond the neck; 0 = none (default %(default)s mm)")
    for name in ("hand", "glasses", "hair"):
        what = {"hand": "a hand over the mouth", "glasses": "a glasses frame",
                "hair": "hair over the forehead"}[name]
        r.add_argument(f"--{name}", type=float, default=getattr(RS, name), metavar="P",
                       help=f"probability per scan of {what} (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _scanner(args):
    from facegeo.data.range_scanner import RangeScannerSettings
    from facegeo.data.scanner import ScannerSettings

    if args.scanner == "range":
        changes = dict(yaw=args.yaw, pitch=args.pitch, max_roll=args.max_roll,
                       grid_pitch=args.grid_pitch, sensor_distance=args.sensor_distance,
                       depth_noise=args.depth_noise, dropout=args.dropout, spikes=args.spikes,
                       neck_length=args.neck_length, shoulders=args.shoulders, hand=args.hand,
                       glasses=args.glasses, hair=args.hair)
        if args.no_scanner:
            defaults = RangeScannerSettings()
            clean = RangeScannerSettings.clean()
            # options left at their defaults take the clean values
            changes = {k: (getattr(clean, k) if v == getattr(defaults, k) else v)
                       for k, v in changes.items()}
            return clean.with_(**changes)
        return RangeScannerSettings().with_(**changes)
    if args.no_scanner:
        return ScannerSettings.none()
    return ScannerSettings().with_(
        noise=args.noise, max_rotation=args.max_rotation, max_translation=args.max_translation,
        holes=args.holes, fragments=args.fragments, rim_trim=args.rim_trim,
        surface_jitter=args.surface_jitter, rim_touching=args.rim_touching)


def _run_synth(args) -> int:
    from facegeo.data.synthetic import generate_synth

    if args.vertices < 100:
        raise ConfigError(f"--vertices must be at least 100, got {args.vertices}")
    rows = generate_synth(args.out, args.subjects, args.expressions, args.seed,
                          n_vertices=args.vertices, scanner=_scanner(args),
                          show_progress=False if args.quiet else None)
    if not args.quiet:
        print(f"wrote {len(rows)} scans to {args.out}")
    return 0


def _run_morph(args) -> int:
    from facegeo.data.morphable import generate_morph

    rows = generate_morph(args.model, args.out, args.subjects, args.expressions, args.seed,
                          n_modes=args.modes, scanner=_scanner(args),
                          show_progress=False if args.quiet else None)
    if not args.quiet:
        print(f"wrote {len(rows)} scans to {args.out}")
    return 0


def register(subparsers) -> None:
    """Add ``synth`` and ``morph`` to `subparsers`."""
    from facegeo.cli._defaults import param_default
    from facegeo.data.morphable import EXPRESSIONS as MORPH_EXPRESSIONS
    from facegeo.data.morphable import STRONG_EXPRESSIONS
    from facegeo.data.morphable import generate_morph
    from facegeo.data.synthetic import EXPRESSIONS as SYNTH_EXPRESSIONS
    from facegeo.data.synthetic import generate_synth

    p = subparsers.add_parser(
        "synth", help="generate a synthetic data set of parametric faces",
        description="Generate simulated scans of synthetic parametric faces: identities drawn "
                    "per subject, named expressions, scanner effects (pose, irregular density, "
                    "noise, holes, fragments, ragged boundary).",
        epilog=_EPILOG)
    _add_common(p, SYNTH_EXPRESSIONS, generate_synth)
    p.add_argument("--vertices", type=int, default=param_default(generate_synth, "n_vertices"),
                   metavar="N", help="approximate vertices of each clean face (default "
                                     "%(default)s)")
    p.set_defaults(func=_run_synth)

    p = subparsers.add_parser(
        "morph", help="generate a data set from a morphable-model file (ICT-FaceKit format)",
        description="Generate simulated scans of faces sampled from a morphable model: "
                    "identities neutral + sum_k w_k identity_modes[k], w ~ N(0, 1); named "
                    "expressions as weighted sums of blendshapes (strong ones with the mouth "
                    "open: open, surprise, shout, puff); the same scanner effects as synth.",
        epilog=_EPILOG)
    p.add_argument("--model", required=True, metavar="NPZ",
                   help="model file (.npz in the ICT-FaceKit face-region format)")
    _add_common(p, MORPH_EXPRESSIONS, generate_morph, STRONG_EXPRESSIONS)
    p.add_argument("--modes", type=int, default=param_default(generate_morph, "n_modes"),
                   metavar="K",
                   help="use only the first K identity modes (default all)")
    p.set_defaults(func=_run_morph)
