"""``hsv study init`` and ``hsv study check``: write a complete study file to edit, read one as every command would."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from hsv_casadi.core.errors import OutputLocationError
from hsv_casadi.core.validation import check_output_file

from .boundary import EXIT_OK
from .study_args import DEFAULT_STUDY


def cmd_study_init(args) -> int:
    from sims.study import resolve_study
    if args.out != "-":
        check_output_file(args.out, "--out", (".toml",))
        if os.path.lexists(args.out):
            raise OutputLocationError(f"--out {args.out}: exists; study init writes a new file and never replaces one")
    study = resolve_study(args.source)
    path = study.save(Path(args.out)) if args.out != "-" else None
    if path is None:
        sys.stdout.write(study.to_toml())
    else:
        print(path)
    return EXIT_OK


def cmd_study_check(args) -> int:
    from sims.study import Study
    study = Study.load(args.file)
    o = study.options
    summary = {"file": args.file, "scenario": study.scenario.name, "runs": len(study.scenario.runs),
               "duration_s": study.scenario.duration, "controller": o.controller_kind,
               "sha256": study.sha256}
    print(json.dumps(summary) if args.json else
          f"{args.file}: valid study '{study.scenario.name}' ({len(study.scenario.runs)} run(s), "
          f"{study.scenario.duration:g} s, controller {o.controller_kind}); resolved sha256 {study.sha256}")
    return EXIT_OK


def add_study_parser(sub) -> None:
    """``hsv study init`` and ``hsv study check``."""
    p = sub.add_parser("study", help="write or check a study file (TOML: vehicle, aero, scenario, controller, "
                       "uncertainty)")
    studies = p.add_subparsers(dest="study_command", required=True)
    q = studies.add_parser("init", help="write a complete, commented study file to edit")
    q.add_argument("--from", dest="source", default=DEFAULT_STUDY, metavar="NAME|FILE",
                   help=f"the shipped study or study file it starts from (default {DEFAULT_STUDY})")
    q.add_argument("--out", required=True, metavar="FILE.toml", help="the new file (never overwritten; - prints it)")
    q.set_defaults(func=cmd_study_init)
    q = studies.add_parser("check", help="read a study file as every command would, and print its resolved hash")
    q.add_argument("file", metavar="FILE")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.set_defaults(func=cmd_study_check)
