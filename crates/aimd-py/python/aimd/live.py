"""aimd live: one agent of a live run over UDP, against ``aimd-cli serve`` (docs/live.md).

``Agent`` joins the control unit, reports its demand under its own key each step, acts on
the signed bits with the engine's own update and gives each new allocation through an
iterator or a callback; its cost never leaves the process. In lockstep its allocations are
those of the simulated run bit for bit.
"""

from ._aimd import Agent

__all__ = ["Agent"]
