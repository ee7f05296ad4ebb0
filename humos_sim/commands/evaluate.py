"""``humos-sim evaluate``: methods x motions x identities into tables and a report."""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("--motions", required=True,
                        help="comma-separated motion specs (deepmimic:walk,...); a file pattern such as "
                        "'samples/*.npy' stands for the files it matches, sorted")
    parser.add_argument("--identities", required=True, help="comma-separated identity presets/specs "
                        "(use ';' to separate key=value identities)")
    parser.add_argument("--methods", default="simple,simple-g",
                        help="simple,simple-g,source,simple-p,source-p,humos[:CKPT] (source: the motion on its own "
                             "source body; -p: feet planted on that body)")
    parser.add_argument("--out", required=True, help="output folder (resumable)")
    parser.add_argument("--source-identity", default="adult-male", help="identity of motions that carry none")
    parser.add_argument("--max-seconds", type=float, default=None, help="truncate motions to this duration")
    parser.add_argument("--no-sim", action="store_true", help="skip PD tracking")
    parser.add_argument("--assist-vertical-timeconst", type=float, default=None, metavar="S",
                        help="assisted tracking: time constant (s) of the assist's vertical axis (default: "
                             "stiff, as the other axes); a soft one, e.g. 0.2, lets the floor carry the weight")
    parser.add_argument("--shard", default="0/1", help="K/N: evaluate every N-th item starting at K")
    parser.add_argument("--no-report", action="store_true", help="skip report.html")


def split_specs(text: str) -> tuple[str, ...]:
    """Comma-separated specs; ';' separates them instead when any spec is key=value."""
    if "=" in text and ";" not in text:
        return (text.strip(),)
    sep = ";" if ";" in text else ","
    return tuple(s.strip() for s in text.split(sep) if s.strip())


def expand_motions(specs: tuple[str, ...]) -> tuple[str, ...]:
    """Motion specs with every file pattern (``*``, ``?``, ``[``) replaced by its sorted matches."""
    import glob  # noqa: PLC0415

    from humos_sim.errors import InputError  # noqa: PLC0415

    out: list[str] = []
    for spec in specs:
        if spec.startswith("deepmimic:") or not any(c in spec for c in "*?["):
            out.append(spec)
            continue
        matches = sorted(glob.glob(spec))
        if not matches:
            raise InputError(f"--motions: the pattern {spec!r} matches no file")
        out.extend(matches)
    return tuple(out)


def parse_shard(text: str) -> tuple[int, int]:
    from humos_sim.errors import InputError  # noqa: PLC0415

    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise InputError(f"--shard: expected K/N (e.g. 0/4), got {text!r}") from None
    return k, n


def run(args) -> int:
    from pathlib import Path  # noqa: PLC0415

    from eval.report import write_report  # noqa: PLC0415
    from eval.runner import EvalConfig, run_evaluation  # noqa: PLC0415

    config = EvalConfig(motions=expand_motions(split_specs(args.motions)), identities=split_specs(args.identities),
                        methods=split_specs(args.methods), source_identity=args.source_identity,
                        max_seconds=args.max_seconds, simulate=not args.no_sim,
                        assist_vertical_timeconst=args.assist_vertical_timeconst,
                        shard=parse_shard(args.shard)).validate()
    run_evaluation(config, args.out)
    print((Path(args.out) / "tables.md").read_text())
    if not args.no_report and config.shard[1] == 1:
        print(f"report: {write_report(args.out)}")
    return 0
