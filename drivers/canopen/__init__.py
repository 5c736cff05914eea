"""CANopen devices: CiA 402 drives and CiA 301/404 amplifiers through the `canopen` package.

The two protocols ``cia402`` (`Cia402Actuator`) and ``canopen-ai`` (`CanopenForceSensor`) are registered
in `drivers.device_protocols` by their entries in `drivers.canopen.config`; the `canopen` package is
imported only when a CANopen device is opened.
"""
