"""``jaxregolith dem materials``: write a scale's default DEM materials as a file to edit, and the
``--materials`` / micro-parameter options every DEM command shares."""

from __future__ import annotations

import argparse
import math

from jaxregolith.cli._common import check_output_file
from jaxregolith.errors import InputError
from jaxregolith.io.materials import Materials, read_materials, write_materials
from jaxregolith.scenes.scales import PRESETS, SCALES, scale_materials

__all__ = ["register", "add_materials_options", "materials_from_args"]


def register(dem_subparsers) -> None:
    p = dem_subparsers.add_parser(
        "materials",
        help="write the DEM materials of a preset at a scale (a file --materials reads)",
        description=(
            "Write every DEM material parameter (particle and tool moduli, Poisson ratios, "
            "densities, restitution, static and rolling friction, surface energy, per "
            "particle-particle and particle-wall pair) of a preset at a scale, as TOML (or JSON "
            "by the suffix .json), with the units in the key names. The cpu scale's "
            "coarse-graining changes (shear modulus / 4, surface energy x 2) are written out, so "
            "they can be read and edited; every DEM command reads the file with --materials."
        ),
    )
    p.add_argument("--preset", default="table5", choices=PRESETS,
                   help="table5: the paper's EDEM parameters in our SI reading (default)")
    p.add_argument("--scale", default="cpu", choices=tuple(SCALES),
                   help="the scale whose changes to apply (default: cpu)")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write (.toml or .json)")
    p.set_defaults(func=_materials)


def _materials(args) -> int:
    out = check_output_file(args.out, "--out", formats={"toml", "json"})
    m = scale_materials(args.scale, args.preset)
    write_materials(out, m)
    print(f"wrote {out}: {m.name}")
    return 0


def add_materials_options(parser: argparse.ArgumentParser) -> None:
    """``--materials FILE`` and the common micro-parameters, for every DEM command."""
    g = parser.add_argument_group("materials")
    g.add_argument("--materials", metavar="FILE",
                   help="DEM materials file (TOML or JSON; `jaxregolith dem materials` writes "
                        "one to start from); default: Table 5 at the --scale")
    g.add_argument("--surface-energy", type=float, metavar="J_M2",
                   help="JKR surface energy of every contact (particle-particle and "
                        "particle-wall) in J/m^2, overriding the materials'")
    g.add_argument("--static-friction", type=float, metavar="MU",
                   help="particle-particle static friction coefficient, overriding the materials'")
    g.add_argument("--rolling-friction", type=float, metavar="MU_R",
                   help="particle-particle rolling friction coefficient, overriding the materials'")


_OVERRIDES = {"surface_energy": "--surface-energy", "static_friction": "--static-friction",
              "rolling_friction": "--rolling-friction"}


def materials_from_args(args, scale: str) -> Materials:
    """The materials a DEM command runs with: ``--materials`` (or the scale's default), then
    the micro-parameter options on top."""
    m = read_materials(args.materials) if args.materials else scale_materials(scale)
    values = {k: getattr(args, k) for k in _OVERRIDES}
    for k, v in values.items():
        if v is not None and not math.isfinite(v):
            raise InputError(f"{_OVERRIDES[k]} {v}: must be a finite number")
    try:
        return m.with_contact(surface_energy_J_m2=values["surface_energy"],
                              static_friction=values["static_friction"],
                              rolling_friction=values["rolling_friction"])
    except InputError as exc:
        key = getattr(exc, "parameter", "") or ""
        for name, option in _OVERRIDES.items():
            if key.endswith(name) or key.endswith(name + "_J_m2"):
                raise InputError(f"{option} {exc.value:g} is outside the valid range "
                                 f"{exc.valid_range}") from None
        raise
