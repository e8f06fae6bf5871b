"""``sandreg scenarios``: list the bundled scenarios."""

from __future__ import annotations

import argparse

from sandreg.scenarios import list_scenarios, load_scenario

HELP = "list the bundled scenarios"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser


def run(args: argparse.Namespace) -> int:
    del args
    for name in list_scenarios():
        sc = load_scenario(name)
        h, w = sc.map.shape
        print(f"{name:17s} {w}x{h}  {len(sc.goals):2d} goals  {sc.description}")
    return 0
