"""PLACEHOLDER: physics-based four-way spool valve (being written)."""
from .base import ValveLaw


class HF(ValveLaw):
    name = "HF"
    explicit = False
