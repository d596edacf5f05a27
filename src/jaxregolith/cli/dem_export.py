"""``jaxregolith dem export-liggghts SCENE.toml DIR``: an excavation scene as a LIGGGHTS deck.

Writes into DIR what :mod:`jaxregolith.scenes.liggghts_deck` makes of the scene: ``in.liggghts``,
``bed.data`` (the settled bed, the one our run digs), ``tool.stl`` (the scoop, metres) and
``export.json``; LIGGGHTS 3.8 then runs it with ``liggghts -in in.liggghts`` in DIR and writes
the sweep's torque to ``torque.txt``. What LIGGGHTS cannot run (JKR cohesion) is left out with a
warning on stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jaxregolith.cli._common import CLIError, check_output_dir
from jaxregolith.scenes.liggghts_deck import export_excavation
from jaxregolith.scenes.scene_file import read_scene

__all__ = ["register"]


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "export-liggghts",
        help="write an excavation scene as a LIGGGHTS 3.8 input deck (a second opinion)",
        description=(
            "Write an excavation scene file (kind = excavation; 'dem excavate ... --write-scene "
            "FILE' makes one) as a LIGGGHTS 3.8 run for the laws both codes share (Hertz with "
            "restitution damping, Mindlin history, the scene's rolling friction; JKR cohesion is "
            "skipped with a warning): the deck, the settled bed as a data file and the scoop as "
            "an STL, moved through the same schedule. Run it with 'liggghts -in in.liggghts' in "
            "DIR; the sweep's torque about the pivot lands in torque.txt, averaged over the same "
            "1-degree intervals as our torque.csv."
        ),
    )
    p.add_argument("scene", metavar="SCENE.toml", help="an excavation scene file")
    p.add_argument("out", metavar="DIR", help="output folder (new or empty)")
    p.add_argument("--bed-cache", metavar="DIR",
                   help="folder of cached beds, e.g. the checkpoint/ folder of a run of the same "
                        "scene (then LIGGGHTS digs the very bed ours dug); default DIR/bed-cache, "
                        "where the bed is poured if it is not there (minutes at the cpu scale)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar while pouring")
    p.set_defaults(func=_run)


def _run(args) -> int:
    scene = read_scene(args.scene)
    if scene.kind != "excavation":
        raise CLIError(f"{args.scene}: kind = {scene.kind!r}; export-liggghts exports an "
                       "excavation scene (kind = \"excavation\")")
    if args.bed_cache is not None and not Path(args.bed_cache).is_dir():
        raise CLIError(f"--bed-cache {args.bed_cache}: no such folder (give a run's checkpoint/ "
                       "folder, or leave it out to pour the bed)")
    check_output_dir(args.out, "DIR")
    info = export_excavation(scene.case, args.out, bed_cache=args.bed_cache,
                             progress=not args.no_progress)
    for note in info["warnings"]:
        print(f"warning: {note}", file=sys.stderr)
    print(f"wrote {args.out}: {info['atoms']} spheres ({info['bed_particles']} in the bed, tiled "
          f"{info['tiles_xy'][0]} x {info['tiles_xy'][1]} so the box holds the scoop), "
          f"{info['relax_steps'] + info['approach_steps'] + info['steps_per_sample'] * info['samples']}"
          f" steps; run it with: cd {args.out} && liggghts -in in.liggghts")
    return 0
