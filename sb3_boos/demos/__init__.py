"""Expert demonstrations: the ``Demonstrations`` container, shipped demos, collection and rendering."""

from sb3_boos.demos.container import Demonstrations, Episode

__all__ = ["Demonstrations", "Episode"]
