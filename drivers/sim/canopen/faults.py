"""CANopen fault injection (`rig.sim.inject(kind, ...)`, ``[[sim.faults]]``).

At run time (`arm_canopen`, from `drivers.sim.faults.FaultInjector`):

* ``heartbeat_loss`` (device): the node stops its heartbeat (until cleared / ``duration_s``);
* ``emcy`` (device, ``code``, optional ``register``): one EMCY message;
* (a drive falling into FAULT: the bench's ``driver_fault`` → CiA 402 FAULT with EMCY 0x5000;)
* ``nmt_state`` (device, ``state`` 4 | 127, default 127): the node leaves OPERATIONAL by itself.

At build time — they act during the host's start-up, before `[[sim.faults]]` are armed — so
`build_options` folds them into the emulator's options (also ``[sim.canopen.NAME]`` keys):

* ``sdo_abort`` (device, ``index``, ``subindex`` (-1: any), ``code``): SDO writes of that object abort;
* ``wrong_identity`` (device, ``vendor_id``, ``product_code``): 0x1018 reports these;
* ``stuck_preop`` (device): the node ignores NMT START.
"""

from __future__ import annotations

from common.errors import ConfigError

#: the CANopen kinds armed at run time / folded into the node's options when it is built (their
#: options: the `Options` dataclasses of drivers/sim/faults.py)
RUNTIME = frozenset({"heartbeat_loss", "emcy", "nmt_state"})
BUILD_TIME = frozenset({"sdo_abort", "wrong_identity", "stuck_preop"})


def build_options(name: str, options: dict, faults) -> dict:
    """The emulator options of device `name`: its ``[sim.canopen.NAME]`` table plus its build-time faults."""
    out = dict(options)
    for f in faults or ():
        if f.get("device") != name or f.get("kind") not in BUILD_TIME:
            continue
        kind = f["kind"]
        if kind == "sdo_abort":
            try:
                out["sdo_abort"] = [
                    int(f["index"]),
                    int(f.get("subindex", -1)),
                    int(f.get("code", 0x08000000)),
                ]
            except (KeyError, TypeError, ValueError):
                raise ConfigError(
                    f"sim fault 'sdo_abort' of {name!r}: needs index (and subindex, code) as "
                    f"integers, got {f!r}"
                ) from None
        elif kind == "wrong_identity":
            out["vendor_id"] = int(f.get("vendor_id", 0xDEAD))
            if "product_code" in f:
                out["product_code"] = int(f["product_code"])
        else:
            out["stuck_preop"] = True
    return out


def arm_canopen(injector, fault, kind: str, kw: dict) -> None:
    """Arm a CANopen fault on its emulated node (`fault` is the injector's `Fault` record)."""
    fw = injector.firmware(fault)
    if not hasattr(fw, "slave"):
        raise ConfigError(
            f"sim fault {kind!r}: device {kw.get('device')!r} is not a CANopen node "
            '(protocol = "cia402" / "canopen-ai")'
        )
    if kind in BUILD_TIME:  # applied when the node was built (build_options)
        fault.active = False
        return
    if kind == "heartbeat_loss":
        fw.heartbeat_loss(True)
        fault._on_clear.append(lambda: fw.heartbeat_loss(False))
        return
    fault.active = False
    if kind == "emcy":
        fw.slave.now = injector._bench.clock.now()
        fw.inject_emcy(int(kw["code"]), None if kw.get("register") is None else int(kw["register"]))
    else:
        state = int(kw.get("state", 127))
        fw.slave.now = injector._bench.clock.now()
        fw.leave_operational(state)
