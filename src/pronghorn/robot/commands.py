"""Operator commands on the robot: queued from any thread, decoded, gated and applied in the tick."""

from __future__ import annotations

import collections
import threading

import numpy as np

from pronghorn.comm.messages import Command, MessageError, decode_command, decode_twist

__all__ = ["CMD_VEL_CLIENT", "CMD_VEL_EXPIRY_S", "CommandHandler"]

CMD_VEL_CLIENT = "cmd_vel"  # the lease client that ``/cmd_vel`` drives as
CMD_VEL_EXPIRY_S = 0.5  # a Twist holds this long (as a console's velocity command)


class CommandHandler:
    """The node's command side: the queue, the lease, mode switches and actions.

    Mixed into ``RobotNode``, which provides ``gate``, ``safety``, ``walking``, ``prone``,
    ``teleop``, ``press``, ``mission``, ``mode`` and ``clock``.
    """

    def _init_commands(self) -> None:
        self._had_operator = False  # an operator held the lease and has not released it
        self._watched = False  # a console has held the lease or watched: its link can be lost
        self.ignored = 0
        self._queue: collections.deque[tuple[str, bytes]] = collections.deque(maxlen=256)
        self._lock = threading.Lock()
        self._gate_lock = threading.RLock()  # the gate and the mode, between ticks and queries
        self._vel = np.zeros(3)
        self._vel_until = -np.inf
        self.last_lease_reply = (False, "")
        # observer of every received message, e.g. a recorder: on_received(kind, payload) with kind
        # velocity | mode | action | estop | lease | haptic and the raw bytes, before any check, from
        # the receiving thread; an exception it raises is counted in hook_errors, never propagated
        self.on_received = None
        self.hook_errors = 0
        self.cmd_vel_enabled = False  # ``pronghorn robot --cmd-vel``: accept Twists on /cmd_vel
        self._cmd_vel_seq = 0

    # ---------------------------------------------------------------- input (any thread)
    def _received(self, kind: str, payload: bytes) -> None:
        hook = self.on_received
        if hook is not None:
            try:
                hook(kind, payload)
            except Exception:  # an observer's failure must never cost a command (an E-stop among them)
                self.hook_errors += 1

    def submit(self, kind: str, payload: bytes) -> None:
        """Queue a received command (CDR bytes) for the next tick."""
        payload = bytes(payload)
        with self._lock:
            self._queue.append((kind, payload))
        self._received(kind, payload)

    def submit_haptic(self, payload: bytes) -> None:
        """Queue a haptic device sample (``pronghorn_msgs/HapticCommand``) for the next tick."""
        self.submit("haptic", payload)

    def submit_cmd_vel(self, payload: bytes, encoding: str = "cdr") -> None:
        """Queue a ``geometry_msgs/Twist`` from ``/cmd_vel`` (``cdr``, or ``json`` from Foxglove)."""
        self.submit("cmd_vel" if encoding == "cdr" else f"cmd_vel_{encoding}", payload)

    def lease(self, payload: bytes) -> tuple[bool, str]:
        """Handle a lease request now (the network's query callback): (granted, lease or reason)."""
        payload = bytes(payload)
        self._received("lease", payload)
        try:
            cmd = decode_command("lease", payload)
        except MessageError as err:
            with self._gate_lock:
                self.gate.rejected += 1
                self.gate.last_reason = str(err)
            return False, str(err)
        with self._gate_lock:
            return self.handle(cmd, self.clock())

    # ---------------------------------------------------------------- in the tick
    def _drain(self, now: float) -> None:
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        with self._gate_lock:
            for kind, payload in items:
                if kind == "haptic":  # only in teleop, under a live lease
                    if self.mode != "teleop" or not self.gate.heartbeat_fresh(now):
                        self.ignored += 1
                    elif why := self.teleop.device.offer(payload):
                        self.gate.rejected += 1
                        self.warnings.append(why)
                    continue
                if kind.startswith("cmd_vel"):
                    self._cmd_vel(payload, kind[8:] or "cdr", now)
                    continue
                try:
                    cmd = decode_command(kind, payload)
                except MessageError as err:
                    self.gate.rejected += 1
                    self.gate.last_reason = str(err)
                    self.warnings.append(str(err))
                    continue
                self.handle(cmd, now)

    def handle(self, cmd, now: float) -> tuple[bool, str]:
        """Apply one decoded command (also the in-process API)."""
        if cmd.kind == "lease":
            return self._lease(cmd, now)
        ok, why = self.gate.admit(cmd, now)
        if not ok:
            self.warnings.append(why)
            return ok, why
        if cmd.kind == "estop":
            if cmd.reset:
                was = self.safety.state
                ok, why = self.safety.reset(now, self.gate.heartbeat_fresh(now))
                if ok and was != "ok":  # rise from where the base is now
                    height = float(np.clip(self._height_now, 0.15, self._base_height0))
                    self.planner.params.base_height = height
            else:
                self.safety.trigger_estop(cmd.category, now, f"from '{cmd.client}'")
            return ok, why
        if cmd.kind == "mode":
            self._switch(cmd.mode)
            return True, ""
        if cmd.kind == "velocity":
            if self.mode != "semi" or self.safety.stopped:
                self.ignored += 1
                return False, f"velocity ignored in mode '{self.mode}' / safety '{self.safety.state}'"
            self._vel = np.asarray(cmd.velocity, dtype=float)
            self._vel_until = cmd.stamp + cmd.expiry_s
            return True, ""
        return self._action(cmd)

    def _cmd_vel(self, payload: bytes, encoding: str, now: float) -> tuple[bool, str]:
        """A Twist from ``/cmd_vel``: a velocity command of the lease client ``cmd_vel``.

        A Twist carries no lease, sequence number or stamp, so this input is a lease client of
        its own: with ``cmd_vel_enabled``, in semi-autonomous mode and not stopped, it takes the
        lease when nobody holds it, each Twist is its keepalive (silent for ``lease_timeout_s``:
        the lease lapses), and while a console holds the lease its Twists are rejected (the
        console can take the lease over, explicitly, as from another console). Then the
        velocity command's checks: range, NaN, the gate, the mode and the safety state.
        Rejections are counted in the gate, Twists in another mode in ``ignored``.
        """
        gate = self.gate
        try:
            if not self.cmd_vel_enabled:
                raise MessageError("cmd_vel is off (pronghorn robot --cmd-vel)")
            vel = decode_twist(payload, encoding)
        except MessageError as err:
            gate.rejected += 1
            gate.last_reason = str(err)
            self.warnings.append(str(err))
            return False, str(err)
        if self.mode != "semi":
            self.ignored += 1
            return False, f"cmd_vel ignored in mode '{self.mode}'"
        lease = ""  # none: the gate refuses it, with the reason
        if gate.holder == CMD_VEL_CLIENT and gate.heartbeat_fresh(now):
            gate.last_heartbeat = now  # each Twist is its keepalive
            lease = gate.lease
        elif not self.safety.stopped:
            try:
                lease = gate.grant_internal(CMD_VEL_CLIENT, now)
            except PermissionError:  # a console holds it
                pass
        self._cmd_vel_seq += 1
        cmd = Command(
            kind="velocity",
            client=CMD_VEL_CLIENT,
            lease=lease,
            seq=self._cmd_vel_seq,
            stamp=now,
            expiry_s=CMD_VEL_EXPIRY_S,
            velocity=vel,
        )
        return self.handle(cmd, now)

    def _lease(self, cmd, now: float) -> tuple[bool, str]:
        ok, why = self.gate.lease_request(cmd, now)
        self._watched = self._watched or ok
        if ok and cmd.op in ("acquire", "takeover"):
            self._had_operator = True
            self.teleop.device.reset()  # a new operator session numbers its samples afresh
            if self.mode == "autonomous" and self.mission is not None:
                self.mission.pause("operator took the lease")
        if ok and cmd.op == "release":
            self._had_operator = False
            if self.mode == "autonomous" and self.mission is not None:
                self.mission.resume("operator released the lease")
        if not ok:
            self.warnings.append(why)
        self.last_lease_reply = (ok, why)
        return ok, why

    def _action(self, cmd) -> tuple[bool, str]:
        if cmd.name in ("pause", "resume"):
            if self.mission is None:
                self.ignored += 1
                return False, "no mission"
            (self.mission.pause if cmd.name == "pause" else self.mission.resume)(f"by '{cmd.client}'")
            return True, ""
        if self.mode == "teleop":
            self.ignored += 1
            return False, f"{cmd.name} ignored in teleop mode"
        try:
            if cmd.name == "gait":  # the gait to walk with (stand: stay standing)
                self.walking.set_gait(cmd.argument)
            elif cmd.name == "mu":
                self.planner.set(mu=cmd.value)
            elif cmd.name == "base_height":
                self.planner.set(base_height=cmd.value)
                self._base_height0 = cmd.value
            elif cmd.name == "mission":
                self.start_mission(cmd.argument)
            elif cmd.name == "lie_down":
                self.prone.request(0, stand_after=False)
            elif cmd.name == "stand_up":
                self.prone.stand_after = True
            elif cmd.name == "push":  # lie down if needed, push with both fore legs, stay down
                self.prone.request(max(1, int(round(cmd.value))), stand_after=False)
            elif cmd.name == "press":  # the target at a marker the cameras see
                self.start_press(cmd.argument or "estop_button")
            else:
                self.ignored += 1
                return False, f"action '{cmd.name}' not available yet"
        except (ValueError, OSError) as err:
            self.gate.rejected += 1
            self.warnings.append(str(err))
            return False, str(err)
        return True, ""

    def _switch(self, mode: str) -> None:
        if mode == self.mode:
            return
        self._vel_until = -np.inf  # the velocity ramps to zero through the planner
        if self.press is not None and self.press.state not in ("waiting", "done", "failed"):
            self.press.mode.stop()  # the foot goes back down; the new mode starts from a stand
        if self.mission is not None and mode == "autonomous":
            self.mission.resume("autonomous")
        elif self.mission is not None:
            self.mission.pause(f"mode {mode}")
        self.mode = mode
