"""
``kasumi attenuation``: Gamma_c(T, s) and the coefficients behind it
====================================================================

- :func:`add_parser`: registers the sub-command.
- :func:`run`: returns ``{"gamma": [r, g, b], "beta_rayleigh_550",
  "beta_mie_550" (m^-1), "visibility_km", "camera"}``; gamma is the 1 nm
  reference integral of Eq. 3.
- :func:`summary`: one human-readable line.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..options import add_arguments
from .main import SUBCOMMANDS, number

__all__ = ["add_parser", "run", "summary"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "attenuation",
        help=SUBCOMMANDS["attenuation"][1],
        description=(
            "Evaluate Eq. 3 of the paper (1 nm trapezoid integral over 380-780 nm of exp(-beta(lambda) s) "
            "against the camera's sensitivities) and report the Rayleigh/Mie coefficients at 550 nm and "
            "Koschmieder's visibility. Exit 2: bad input."
        ),
    )
    add_arguments(p, "attenuation", overrides={"turbidity": {"required": True}})
    p.add_argument("--distance", type=number, required=True, metavar="METRES", help="path length s (>= 0; inf allowed)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run, summary=summary)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from ..errors import KasumiInputError
    from ..scattering import (
        beta_mie,
        beta_rayleigh,
        check_height,
        check_turbidity,
        gamma_spectral,
        load_camera,
        visibility_km,
    )

    t = check_turbidity(args.turbidity)
    h = check_height(0.0 if args.height_m is None else args.height_m)
    s = float(args.distance)
    if math.isnan(s) or s < 0:
        raise KasumiInputError(f"--distance {args.distance}: expected a distance >= 0 metres (inf for the sky)")
    cam = load_camera(args.camera)
    g = gamma_spectral(t, s, h, cam)
    return {
        "gamma": [float(x) for x in g],
        "beta_rayleigh_550": beta_rayleigh(550e-9, h),
        "beta_mie_550": beta_mie(550e-9, t, h),
        "visibility_km": visibility_km(t, h),
        "camera": cam.name,
    }


def summary(result: dict[str, Any]) -> str:
    r, g, b = result["gamma"]
    return (
        f"Gamma = ({r:.6f}, {g:.6f}, {b:.6f})  beta_R(550) = {result['beta_rayleigh_550']:.4e} /m  "
        f"beta_M(550) = {result['beta_mie_550']:.4e} /m  visibility = {result['visibility_km']:.2f} km  "
        f"[{result['camera']}]"
    )
