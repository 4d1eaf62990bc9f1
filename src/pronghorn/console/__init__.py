"""The operator side: ``ConsoleClient`` (scriptable) and the web console."""

from pronghorn.console.client import ConsoleClient, LeaseRefused

__all__ = ["ConsoleClient", "LeaseRefused"]
