"""The objects the CANopen drivers ask of a node, by role (`drivers.canopen.mapping.Want`): what they map in
which order, and what the bench cannot run without. Plain data, shared by the drivers and the DBC."""

from __future__ import annotations

from drivers.canopen.mapping import Want

#: what the bench cannot run a CiA 402 drive without (besides the required PDO objects below)
REQUIRED = [
    Want(0x1017, 0, "producer_heartbeat", True, "the host supervises the drive's heartbeat"),
    Want(0x1018, 1, "vendor_id", True, "identity"),
]
#: TPDO objects, in placement order: statusword and position first (their TPDO completes a sample)
TX_WANTS = [
    Want(0x6041, 0, "statusword", True, "the CiA 402 state"),
    Want(0x6064, 0, "position_actual", True, "the position"),
    Want(0x6078, 0, "current_actual", False, "current_a is reported as 0 A"),
    Want(0x606C, 0, "velocity_actual", False, "velocity_mm_s from the position's change"),
    Want(0x60FD, 0, "digital_inputs", False, "the limit switches are reported open"),
]
#: TPDO objects a drive in cyclic synchronous position adds
CSP_TX_WANTS = [
    Want(0x60F4, 0, "following_error_actual", False,
         "the host does not see the following error (the drive's window 0x6065 still stops it)"),
]
#: RPDO objects (one not PDO-mappable is written over SDO with each command)
RX_WANTS = [
    Want(0x6040, 0, "controlword", True, "every command"),
    Want(0x607A, 0, "target_position", True, "move_to"),
    Want(0x6060, 0, "mode", True, "the mode of operation"),
    Want(0x60FF, 0, "target_velocity", False, "jog is refused (profile velocity mode)"),
    Want(0x6081, 0, "profile_velocity", True, "the speed of move_to"),
]


def tx_wants(c) -> list[Want]:
    """The amplifier's TPDO objects: the process value, and its AI status when configured."""
    tx = [Want(c.pv_index, c.pv_subindex, "process_value", True, "the force (pv_index, pv_subindex)")]
    if c.status_index:
        tx.append(Want(c.status_index, c.status_subindex, "ai_status", False,
                       "no validity / overload bits: the host's own overload check only"))
    return tx
