"""Firmware: the MKR WiFi 1010 sketch, its portable C++ core, the host binding, `amoebot flash`."""
