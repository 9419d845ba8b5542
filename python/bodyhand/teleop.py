"""Streaming operator frames from Python into a live ``bodyhand teleop live`` runtime.

``Sender(address, key=None)`` sends canonical frames (Z up, metres) as XR packets over
UDP, signed with the link key when given; ``decode_packet`` reads a datagram back the way
the runtime does (for checking a sender).
"""

from ._bodyhand import Sender, decode_packet

__all__ = ["Sender", "decode_packet"]
