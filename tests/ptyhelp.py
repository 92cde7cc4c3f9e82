"""The dynamixel-sdk's port on the virtual bus's pseudo-terminal, with the reply timeout the
product itself uses there.

A bare ``PortHandler`` waits 34 ms for a reply (the FTDI default of 16 ms, twice, + 2):
on a loaded machine the virtual bus's process is not run for that long often enough
(5-21 % of pings beside ``stress-ng --cpu 4``), and a timed-out reply then lands in the next
exchange. A real adapter's latency does not depend on the host's load; the virtual bus's
does, so these end-to-end tests give it the product's pseudo-terminal slack.
"""

from __future__ import annotations

from dynamixel_sdk import PacketHandler

from animatronic.servo.dynamixel import PTY_SLACK_MS, _Port


def sdk_port(path: str, baud: int = 1_000_000, protocol: float = 2.0) -> tuple[_Port, PacketHandler]:
    """An open SDK port on ``path`` at ``baud`` (2 ms adapter latency + the pty slack) and
    its packet handler."""
    port = _Port(path, latency_ms=2.0, slack_ms=PTY_SLACK_MS)
    assert port.openPort() and port.setBaudRate(baud)
    return port, PacketHandler(protocol)
