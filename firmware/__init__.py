"""Firmware: the MKR WiFi 1010 sketch, its portable C++ core, the host binding and `amoebot flash`."""
