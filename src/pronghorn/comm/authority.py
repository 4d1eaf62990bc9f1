"""Who may command the robot: one operator lease at a time, replay protection, freshness.

After Boston Dynamics' lease service: a client *acquires* the lease when nobody holds it (or the
holder's keepalives stopped ``lease_timeout_s`` ago), keeps it with *keepalive* heartbeats,
*releases* it, or *takes it over* explicitly from another holder (logged). Every command carries
the lease it was issued under, a sequence number strictly increasing per client, and the
sender's timestamp; ``CommandGate.admit`` rejects, with a reason, a command

- whose lease is not the current one (a second console, or a stale lease after a takeover),
- whose sequence number is not above the last one accepted from that client for that kind of
  command (a replay; per kind because lease queries are answered at once while other commands
  wait for the next tick),
- stamped more than ``max_age_s`` ago or ``max_future_s`` ahead of the robot's clock.

An E-stop *trigger* is admitted from any client that passes the access check, lease or not:
anyone may stop the robot. Its reset needs the lease. When ``tokens`` is set, acquiring or taking
over the lease needs one of them (carried in the request's ``lease`` field): the console's
access token. The transport itself is authenticated by Zenoh (TLS or user/password, in its
config); this is the application-level check on top.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field

from pronghorn.comm.messages import Command

__all__ = ["CommandGate", "GateParams", "LeaseEvent"]

MISSION_CLIENT = "mission"  # the mission executor's client name (autonomous mode)


@dataclass
class GateParams:
    """Lease and freshness settings of a ``CommandGate``."""

    lease_timeout_s: float = 2.0  # a holder silent this long loses the lease
    max_age_s: float = 1.0  # commands older than this are rejected (velocity: their own expiry)
    max_future_s: float = 0.25  # clock skew tolerated ahead of the robot's clock
    tokens: tuple[str, ...] = ()  # access tokens for acquire/takeover (empty: none needed)

    def validate(self) -> None:
        """Raise ValueError on a non-positive duration."""
        for name in ("lease_timeout_s", "max_age_s", "max_future_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")


@dataclass(frozen=True)
class LeaseEvent:
    """A lease change, for the log."""

    time: float
    op: str
    client: str
    previous: str


@dataclass
class CommandGate:
    """Lease, replay and freshness checks; counts what it accepted and rejected and why."""

    params: GateParams = field(default_factory=GateParams)
    holder: str = ""
    lease: str = ""
    last_heartbeat: float = -1e9
    last_watch: float = -1e9  # a console's presence beat without the lease (``watch``)
    accepted: int = 0
    rejected: int = 0
    last_reason: str = ""
    events: list[LeaseEvent] = field(default_factory=list)
    _seq: dict[tuple[str, str], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.params.validate()

    # ---------------------------------------------------------------- lease
    def lease_request(self, cmd: Command, now: float) -> tuple[bool, str]:
        """Handle a lease request; returns (granted, the lease id or the reason it was refused)."""
        ok, why = self._fresh(cmd, now)
        if not ok:
            return self._reject(why)
        self._expire(now)
        op = cmd.op
        if op in ("acquire", "takeover") and self.params.tokens and cmd.lease not in self.params.tokens:
            return self._reject(f"{op} by '{cmd.client}' refused: bad access token")
        if op == "acquire":
            if self.holder and self.holder != cmd.client:
                return self._reject(f"lease held by '{self.holder}' (takeover is explicit)")
            return self._grant(cmd.client, now, "acquire")
        if op == "takeover":
            return self._grant(cmd.client, now, "takeover")
        if op == "watch":  # presence of a console that watches a mission: no authority
            if self.params.tokens and cmd.lease not in self.params.tokens:
                return self._reject(f"watch by '{cmd.client}' refused: bad access token")
            self.last_watch = now
            self.accepted += 1
            return True, ""
        if cmd.lease != self.lease or cmd.client != self.holder or not self.lease:
            return self._reject(f"{op} by '{cmd.client}' without the current lease")
        if op == "keepalive":
            self.last_heartbeat = now
            self.accepted += 1
            return True, self.lease
        self.events.append(LeaseEvent(now, "release", cmd.client, self.holder))
        self.holder, self.lease = "", ""
        self.accepted += 1
        return True, ""

    def grant_internal(self, client: str, now: float) -> str:
        """The lease for an on-board client (the mission executor) when nobody holds it."""
        self._expire(now)
        if self.holder and self.holder != client:
            raise PermissionError(f"lease held by '{self.holder}'")
        return self._grant(client, now, "acquire")[1]

    def operator_present(self, now: float) -> bool:
        """A console is there: the lease holder's keepalives or a watcher's beats are fresh."""
        return now - max(self.last_heartbeat, self.last_watch) <= self.params.lease_timeout_s

    def heartbeat_fresh(self, now: float) -> bool:
        """The lease holder's keepalives are fresh (the operator link is alive)."""
        return bool(self.holder) and now - self.last_heartbeat <= self.params.lease_timeout_s

    # ---------------------------------------------------------------- commands
    def admit(self, cmd: Command, now: float) -> tuple[bool, str]:
        """Check a command against the lease, replay and freshness rules."""
        ok, why = self._fresh(cmd, now)
        if not ok:
            return self._reject(why)
        estop_trigger = cmd.kind == "estop" and not cmd.reset
        if not estop_trigger:
            self._expire(now)
            if not self.lease or cmd.lease != self.lease or cmd.client != self.holder:
                return self._reject(f"{cmd.kind} command from '{cmd.client}' without the current lease")
        self.accepted += 1
        return True, ""

    # ---------------------------------------------------------------- internals
    def _fresh(self, cmd: Command, now: float) -> tuple[bool, str]:
        key = (cmd.client, cmd.kind)  # per kind: lease queries overtake queued commands
        last = self._seq.get(key, -1)
        if cmd.seq <= last:
            why = f"{cmd.kind} from '{cmd.client}' seq {cmd.seq} not above {last}: replayed or reordered"
            return False, why
        age = now - cmd.stamp
        limit = cmd.expiry_s if cmd.kind == "velocity" else self.params.max_age_s
        if age > limit:
            return False, f"{cmd.kind} from '{cmd.client}' is {age:.3f} s old (limit {limit} s)"
        if age < -self.params.max_future_s:
            return False, f"{cmd.kind} from '{cmd.client}' stamped {-age:.3f} s in the future"
        self._seq[key] = cmd.seq
        return True, ""

    def _expire(self, now: float) -> None:
        if self.holder and now - self.last_heartbeat > self.params.lease_timeout_s:
            self.events.append(LeaseEvent(now, "expired", "", self.holder))
            self.holder, self.lease = "", ""

    def _grant(self, client: str, now: float, op: str) -> tuple[bool, str]:
        self.events.append(LeaseEvent(now, op, client, self.holder))
        self.holder, self.lease, self.last_heartbeat = client, secrets.token_hex(8), now
        self.accepted += 1
        return True, self.lease

    def _reject(self, reason: str) -> tuple[bool, str]:
        self.rejected += 1
        self.last_reason = reason
        return False, reason
