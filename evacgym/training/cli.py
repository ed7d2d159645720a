"""Train RL agents: ``evacgym train <trainer> [options]``.

Each trainer lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``
and is listed in :data:`TRAINERS`; add ``design`` or ``door-control`` by adding a line there.
Trainer modules must import torch and stable-baselines3 inside functions only, so that building
the ``evacgym`` parser stays cheap.
"""

from __future__ import annotations

import argparse
import importlib

#: trainer -> (module, one-line help)
TRAINERS: dict[str, tuple[str, str]] = {
    "pedestrians": ("evacgym.training.train_pedestrians",
                    "parameter-shared PPO where every pedestrian is an agent (PettingZoo env)"),
    "design": ("evacgym.training.train_design", "PPO or SAC choosing the vestibule design (VestibuleDesign-v0)"),
    "door-control": ("evacgym.training.train_door_control", "PPO opening and closing the vestibule doors (DoorControl-v1)"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="trainer", metavar="TRAINER", parser_class=type(parser))
    for name, (module, help_) in TRAINERS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("evacgym"):
                continue  # trainer not built yet
            raise
        p = sub.add_parser(name, help=help_, description=help_)
        mod.add_arguments(p)
        p.set_defaults(_train=mod.run)
    parser.set_defaults(_train_parser=parser)


def run(args: argparse.Namespace) -> int:
    train = getattr(args, "_train", None)
    if train is None:
        args._train_parser.print_help()
        return 2
    return int(train(args) or 0)
