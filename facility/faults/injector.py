"""The fault injector: what the plants call, and only when a scenario has runtime faults.

Three hooks, each a no-op outside the faults' windows:

* ``sensors(meas, t_s)``: right after the plant has read the true sensor values into
  ``meas`` and before anything uses them. Every sensor is faulted on its own: noise on
  q or theta does not change tau_sensor (the plant computed it from the true spring
  before this call), and torque-sensor faults do not touch the encoders. Per sensor
  the order is fixed: additive noise and bias (in list order), then quantization, then
  a frozen channel, then a dead one. The torque sensor's rate (``tau_sensor_dot``, the
  joint-torque loop's derivative term) is left alone by noise and quantization (the
  LWR filters its rate estimate) and reads 0 on a frozen or dead channel. On rigid
  joints there is one encoder: theta is q after the faults.
* ``before_step(model, data, t_s)``: right before ``mj_step``: joint brakes (dry
  friction on the braked dofs) and the tool wrench (``xfrc_applied``).
* ``kuka_packet(k)``: at every KUKA send cycle k: is the packet lost, and how many extra
  command periods of delay it gets.
* ``ft(wrench, t_s)``: right after the facility has read the wrist F/T sensor (the
  wrench the tool exerts, sensor frame, [f (N), tau (Nm)]) and before the compensation
  and the base integrator use it: ``ft_noise`` (white Gaussian, per channel) and
  ``ft_bias`` (constant offset), in list order.

Randomness: one ``numpy.random.SeedSequence(seed)``; fault i of the list draws from its
own child stream i (``spawn``), in blocks of ``NOISE_BLOCK`` cycles of standard normals
(one row per active cycle) or one uniform per packet, so the same scenario and seed
give bit-identical traces, another seed another trace, and adding a fault does not
change what another fault draws.

Cost: one compiled call per cycle for all sensor faults (~1 us), a refill of a noise
block every ``NOISE_BLOCK`` active cycles (a few us), nothing allocated per cycle.
"""

from __future__ import annotations

import math

import numpy as np

from facility.faults.config import (
    EeWrenchFault,
    EncoderNoiseFault,
    EncoderQuantizationFault,
    FtBiasFault,
    FtNoiseFault,
    JointBrakeFault,
    KukaCommandDelayFault,
    KukaCommandDropFault,
    TorqueSensorDropoutFault,
    TorqueSensorFrozenFault,
    TorqueSensorNoiseFault,
    TorqueSensorQuantizationFault,
)
from facility.faults.kernels import (
    CH_Q,
    CH_QD,
    CH_TAU,
    CH_THETA,
    CH_THETAD,
    OP_FREEZE,
    OP_NOISE,
    OP_QUANTIZE,
    OP_ZERO,
    sensor_faults_into,
    tool_wrench_rows,
    warm_up,
)

__all__ = ["FaultInjector", "make_injector", "RUNTIME_FAULTS", "NOISE_BLOCK"]

_NEVER = 1 << 62
NOISE_BLOCK = 64  # cycles of noise drawn at once per fault
# A brake is dry friction that must not creep: MuJoCo's friction-loss constraint is soft,
# and with its default impedance (d = 0.9) a joint under torque tau slides at about
# 0.1 tau / (inertia b), b = 2 / timeconst, i.e. ~1e-2 rad/s here. The braked dofs get
# impedance 0.9999 and the stiffest safe time constant (2 steps), which cuts the creep
# by ~1e4; both are restored with the friction at the end of the window.
_BRAKE_TIMECONST_S = 0.002
_BRAKE_SOLIMP = np.array([0.9999, 0.9999, 0.001, 0.5, 2.0])
RUNTIME_FAULTS = (EncoderNoiseFault, TorqueSensorNoiseFault, EncoderQuantizationFault, TorqueSensorQuantizationFault,
                  TorqueSensorFrozenFault, TorqueSensorDropoutFault, KukaCommandDropFault, KukaCommandDelayFault,
                  JointBrakeFault, EeWrenchFault, FtNoiseFault, FtBiasFault)
# Application order of the sensor faults (stable: list order within a stage).
_STAGE = {OP_NOISE: 0, OP_QUANTIZE: 1, OP_FREEZE: 2, OP_ZERO: 3}


def _window(cfg, dt_s: float) -> tuple[int, int]:
    """[k0, k1) in cycles: the first cycle at or after t_s, for round(duration / dt) cycles."""
    k0 = int(math.ceil(cfg.t_s / dt_s - 1e-9))
    k1 = _NEVER if cfg.duration_s is None else k0 + max(1, int(round(cfg.duration_s / dt_s)))
    return k0, k1


class FaultInjector:
    """Applies a scenario's runtime faults to one plant.

    Args:
        faults: the scenario's fault list (model_mismatch entries are ignored: they act
            on the controller, see facility.faults.mismatch).
        seed: the scenario's seed.
        dt_s: the loop period [s].
        model: the plant's compiled MuJoCo model (for brakes and the tool wrench).
        lwr: the plant's ``LwrIO`` (dof addresses, torque limits, joint variant).
        tool_body: MuJoCo body id of the LWR's last link; ``tool_site``: site id of its tool point.
        R_world_inertial: rotation from the inertial axes to the scene's world axes
            (identity in orbit; the lab's mapping on the facility).
    """

    def __init__(self, faults, *, seed: int, dt_s: float, model, lwr, tool_body: int, tool_site: int,
                 R_world_inertial: np.ndarray | None = None) -> None:
        self.dt_s = float(dt_s)
        self._inv_dt = 1.0 / self.dt_s
        self.flexible = bool(lwr.flexible)
        streams = np.random.SeedSequence(int(seed)).spawn(len(faults))
        R = np.eye(3) if R_world_inertial is None else np.asarray(R_world_inertial, float).reshape(3, 3)
        windows, entries, noise_rngs = [], [], []  # sensor faults
        brakes, wrenches, drops, delays, ft, ft_client = [], [], [], [], [], []
        self.faults = []
        for i, f in enumerate(faults):
            if not isinstance(f, RUNTIME_FAULTS):
                continue
            k0, k1 = _window(f, self.dt_s)
            self.faults.append({"index": i, "type": f.type, "k0": k0, "k1": k1})
            rng = np.random.default_rng(streams[i])
            fs = len(windows)  # this fault's row in the sensor tables, if it is one
            if isinstance(f, (EncoderNoiseFault, TorqueSensorNoiseFault)):
                noise = self._noise_entries(f)
                entries += [(fs, OP_NOISE, c, j, std, bias, col) for col, (c, j, std, bias) in enumerate(noise)]
                noise_rngs.append((fs, len(noise), rng if any(e[2] for e in noise) else None))
                windows.append((k0, k1))
            elif isinstance(f, (EncoderQuantizationFault, TorqueSensorQuantizationFault)):
                if isinstance(f, EncoderQuantizationFault):
                    chans, step = self._position_channels(f.encoders), math.radians(f.step_deg)
                else:
                    chans, step = (CH_TAU,), f.resolution_Nm
                entries += [(fs, OP_QUANTIZE, c, j, step, 0.0, 0) for c in chans for j in f.joint_indices()]
                windows.append((k0, k1))
            elif isinstance(f, (TorqueSensorFrozenFault, TorqueSensorDropoutFault)):
                op = OP_FREEZE if isinstance(f, TorqueSensorFrozenFault) else OP_ZERO
                entries += [(fs, op, CH_TAU, j, 0.0, 0.0, 0) for j in f.joint_indices()]
                windows.append((k0, k1))
            elif isinstance(f, JointBrakeFault):
                js = list(f.joint_indices())
                adr = lwr.thd_adr if self.flexible else lwr.v_adr
                dofs = np.asarray(np.arange(model.nv)[adr][js], dtype=np.int64)
                hold = (np.full(len(js), f.holding_torque_Nm) if f.holding_torque_Nm is not None
                        else 2.0 * np.asarray(lwr.tau_limit_Nm)[js])
                solref = np.array([max(_BRAKE_TIMECONST_S, 2.0 * self.dt_s), 1.0])
                brakes.append([k0, k1, False, dofs, hold, solref, _BRAKE_SOLIMP,
                               model.dof_frictionloss[dofs].copy(), model.dof_solref[dofs].copy(),
                               model.dof_solimp[dofs].copy()])
            elif isinstance(f, EeWrenchFault):
                wrenches.append((k0, k1, R @ np.asarray(f.force_N, float), R @ np.asarray(f.torque_Nm, float)))
            elif isinstance(f, FtNoiseFault):
                std = np.array([f.force_std_N] * 3 + [f.torque_std_Nm] * 3)
                (ft if f.sensor == "wrist" else ft_client).append(
                    [k0, k1, std, None, rng, np.zeros((NOISE_BLOCK, 6)), NOISE_BLOCK])
            elif isinstance(f, FtBiasFault):
                (ft if f.sensor == "wrist" else ft_client).append(
                    [k0, k1, None, np.array([*f.force_N, *f.torque_Nm]), None, None, 0])
            elif isinstance(f, KukaCommandDropFault):
                drops.append((k0, k1, f.probability, rng if f.probability < 1.0 else None))
            elif isinstance(f, KukaCommandDelayFault):
                delays.append((k0, k1, int(f.extra_periods)))
        # --- sensor tables for the compiled pass (entries in application order)
        entries.sort(key=lambda e: _STAGE[e[1]])
        nf, ne = len(windows), len(entries)
        self._ftab = np.zeros((max(nf, 1), 5), dtype=np.int64)
        for f, (k0, k1) in enumerate(windows):
            self._ftab[f, :2] = (k0, k1)
        self._itab = np.array([[e[0], e[1], e[2], e[3], e[6]] for e in entries], dtype=np.int64).reshape(ne, 5)
        self._ptab = np.array([[e[4], e[5]] for e in entries], dtype=float).reshape(ne, 2)
        zcols = max([n for _, n, _ in noise_rngs], default=1)
        self._Z = np.zeros((max(nf, 1), NOISE_BLOCK, zcols))
        self._saved = np.zeros(max(ne, 1))
        # (fault row, its block of draws, its stream): drawn contiguous, copied into Z
        self._noise = [(f, np.zeros((NOISE_BLOCK, n)), rng) for f, n, rng in noise_rngs if rng is not None]
        for f, buf, rng in self._noise:
            self._ftab[f, 4] = 1
            self._refill(f, buf, rng)
        self._rigid = not self.flexible
        self._brakes = brakes
        self._wrenches = wrenches
        self._drops = drops
        self._delays = delays
        self._ft = ft
        self.has_ft_faults = bool(ft)
        self._ft_client = ft_client
        # The client KUKA's flange sensor (facility with a client): None without its faults.
        self.client_ft = _ClientFT(self) if ft_client else None
        self._tool_body = int(tool_body)
        self._tool_site = int(tool_site)
        self._wrench_on = False
        self.has_sensor_faults = ne > 0
        self.has_step_faults = bool(brakes or wrenches)
        self.has_kuka_faults = bool(drops or delays)
        self.max_extra_delay_periods = sum(d[2] for d in delays)
        self.packets_lost = 0
        warm_up()

    # ------------------------------------------------------------- set-up
    def _position_channels(self, encoders: str) -> tuple[int, ...]:
        link = encoders in ("link", "both")
        motor = encoders in ("motor", "both") and self.flexible  # rigid: the link encoder is the only one
        return ((CH_Q,) if link else ()) + ((CH_THETA,) if motor else ())

    def _noise_entries(self, f) -> list[tuple[int, int, float, float]]:
        """(channel, joint, std, bias) in SI units, one per noisy reading."""
        if isinstance(f, TorqueSensorNoiseFault):
            return [(CH_TAU, j, f.std_Nm, f.bias_Nm) for j in f.joint_indices()]
        pos = (math.radians(f.position_std_deg), math.radians(f.position_bias_deg))
        vel = (math.radians(f.velocity_std_deg_s), math.radians(f.velocity_bias_deg_s))
        out = []
        for c in self._position_channels(f.encoders):
            cv = CH_QD if c == CH_Q else CH_THETAD
            for j in f.joint_indices():
                if pos != (0.0, 0.0):
                    out.append((c, j, *pos))
                if vel != (0.0, 0.0):
                    out.append((cv, j, *vel))
        return out

    def _refill(self, f: int, buf: np.ndarray, rng) -> None:
        rng.standard_normal(out=buf)
        self._Z[f, :, :buf.shape[1]] = buf
        self._ftab[f, 3] = 0

    def cycle(self, t_s: float) -> int:
        """The loop cycle of simulated time t_s."""
        return int(t_s * self._inv_dt + 0.5)

    # -------------------------------------------------------------- hooks
    def sensors(self, meas, t_s: float) -> None:
        """Fault the sensor readings in ``meas`` (in place) at time t_s."""
        if sensor_faults_into(int(t_s * self._inv_dt + 0.5), meas.q_rad, meas.qd_radps, meas.theta_rad,
                              meas.thetad_radps, meas.tau_sensor_Nm, meas.tau_sensor_dot, self._ftab, self._itab,
                              self._ptab, self._Z, self._saved, self._rigid):
            for f, buf, rng in self._noise:  # a block used up: the next NOISE_BLOCK cycles of this stream
                if self._ftab[f, 3] >= NOISE_BLOCK:
                    self._refill(f, buf, rng)

    def before_step(self, model, data, t_s: float) -> None:
        """Brakes and the tool wrench for the step from t_s."""
        k = int(t_s * self._inv_dt + 0.5)
        for b in self._brakes:
            active = b[0] <= k < b[1]
            if active != b[2]:  # applied, or released: the joint's own friction again
                dofs, i = b[3], 4 if active else 7
                model.dof_frictionloss[dofs] = b[i]
                model.dof_solref[dofs] = b[i + 1]
                model.dof_solimp[dofs] = b[i + 2]
                b[2] = active
        if self._wrenches:
            on = False
            for k0, k1, force, torque in self._wrenches:
                if k0 <= k < k1:
                    tool_wrench_rows(data.xfrc_applied, data.site_xpos, data.xipos, self._tool_body,
                                     self._tool_site, force, torque, not on)
                    on = True
            if self._wrench_on and not on:
                data.xfrc_applied[self._tool_body] = 0.0
            self._wrench_on = on

    def ft(self, wrench: np.ndarray, t_s: float) -> None:
        """Fault the wrist F/T reading ``wrench`` (6,, sensor frame, in place) at time t_s."""
        self._fault_ft(self._ft, wrench, t_s)

    def ft_client(self, wrench: np.ndarray, t_s: float) -> None:
        """Fault the client flange F/T reading ``wrench`` (6,, sensor frame, in place) at time t_s."""
        self._fault_ft(self._ft_client, wrench, t_s)

    def _fault_ft(self, faults: list, wrench: np.ndarray, t_s: float) -> None:
        k = int(t_s * self._inv_dt + 0.5)
        for e in faults:
            if not e[0] <= k < e[1]:
                continue
            if e[2] is not None:  # noise: one row of six standard normals per active cycle
                if e[6] >= NOISE_BLOCK:
                    e[4].standard_normal(out=e[5])
                    e[6] = 0
                wrench += e[2] * e[5][e[6]]
                e[6] += 1
            else:
                wrench += e[3]

    def applied_wrench_into(self, k: int, force: np.ndarray, torque: np.ndarray) -> None:
        """The tool wrench the injector applies over step k (force at the tool point, torque;
        the scene's world axes), summed over the active ee_wrench faults; zeros if none."""
        force[:] = 0.0
        torque[:] = 0.0
        for k0, k1, f, t in self._wrenches:
            if k0 <= k < k1:
                force += f
                torque += t

    def kuka_packet(self, k: int) -> tuple[bool, int]:
        """(lost, extra delay in KUKA periods) of the packet sent at cycle k."""
        lost = False
        for k0, k1, p, rng in self._drops:
            if k0 <= k < k1:
                # one draw per packet in the window, whatever the other faults decide
                hit = rng is None or rng.random() < p
                lost = lost or hit
        if lost:
            self.packets_lost += 1
        extra = 0
        for k0, k1, e in self._delays:
            if k0 <= k < k1:
                extra += e
        return lost, extra

    def describe(self) -> list[dict]:
        """The runtime faults and their windows [s] (for a run's summary)."""
        return [{"index": f["index"], "type": f["type"], "t_s": f["k0"] * self.dt_s,
                 "end_s": None if f["k1"] == _NEVER else f["k1"] * self.dt_s} for f in self.faults]


def make_injector(faults, **kwargs) -> FaultInjector | None:
    """A FaultInjector if ``faults`` holds a runtime fault, else None (the plants then skip every hook)."""
    if not faults or not any(isinstance(f, RUNTIME_FAULTS) for f in faults):
        return None
    return FaultInjector(faults, **kwargs)


class _ClientFT:
    """The injector's faults of the client flange sensor, as FTSensor.read takes them (``ft``)."""

    __slots__ = ("ft",)

    def __init__(self, injector: FaultInjector) -> None:
        self.ft = injector.ft_client
