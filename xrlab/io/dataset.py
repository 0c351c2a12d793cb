"""The testbed dataset layout (placeholder; see the full module)."""

__all__ = ["Recording", "discover", "recordings_table"]


class Recording:  # replaced below
    pass


def discover(root):
    raise NotImplementedError


def recordings_table(root):
    raise NotImplementedError
