"""pronghorn: whole-body loco-manipulation control for legged robots with variable autonomy."""

__version__ = "0.1.0"
