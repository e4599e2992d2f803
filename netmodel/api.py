"""``netmodel.run``: one drying (or mechanics-only) run from Python, no files involved."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .result import Result
from .scene import Scene


def as_scene(scene: Scene | str | Path | dict | None = None, **overrides: Any) -> Scene:
    """A :class:`Scene` from a Scene, a scene file path, a resolved dict or None (defaults),
    with ``section__key=value`` overrides applied."""
    if isinstance(scene, Scene):
        base = scene
    elif isinstance(scene, dict):
        base = Scene(scene).override()  # checks the dict
    else:
        base = Scene.load(scene)
    return base.override(**overrides) if overrides else base


def run(scene: Scene | str | Path | dict | None = None, /, *, observers=(),
        **overrides: Any) -> Result:
    """Run a scene and return its :class:`~netmodel.result.Result`.

    ``scene``: a :class:`Scene`, a TOML path, a resolved dict, or None for the paper's
    default scene; keyword overrides use ``section__key`` names
    (``netmodel.run(None, network__nx=20, mechanics__model="paper")``).
    ``observers``: :class:`netmodel.drying.Observer` objects watching the run.
    A failing coupling raises :class:`netmodel.errors.NetmodelError`; a KeyboardInterrupt
    propagates. Bad scenes raise :class:`netmodel.errors.SceneError`.
    """
    s = as_scene(scene, **overrides)
    if s["run"]["mode"] == "mechanics":
        from .mechanics_run import run_mechanics

        return run_mechanics(s.values)
    from .drying import DryingModel

    return DryingModel(s.values, observers=observers).run()
