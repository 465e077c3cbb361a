"""Where the frame is in an observation space: the one lookup the learner-side wrappers share (RND, colour jitter)."""

from __future__ import annotations

from gymnasium import spaces

__all__ = ["image_space"]


def image_space(space: spaces.Space, key: str | None = None, *, who: str) -> tuple[spaces.Box, str | None]:
    """The observation's frame space and its Dict key (``None``: the observation is a Box, the frame itself).

    A Dict's frame is ``key``'s entry, or its first 3-D ``Box`` when ``key`` is None.

    :raises ValueError: naming ``who``: a Dict without a 3-D Box, or neither a Box nor a Dict.
    """
    if isinstance(space, spaces.Dict):
        key = key or next((k for k, s in space.spaces.items() if isinstance(s, spaces.Box) and len(s.shape) == 3),
                          None)
        if key is None:
            raise ValueError(f"{who} needs an image in the observation, got {space}")
        return space.spaces[key], key
    if not isinstance(space, spaces.Box):
        raise ValueError(f"{who} needs a Box or Dict observation, got {space}")
    return space, None
