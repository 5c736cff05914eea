"""The composition root: backend modes (hardware, sim, replay) and the one place that opens a Rig."""
