"""allegro-rig: run a command with a real SocketCAN vcan0 and cross-process LCM.

Natively (a fresh network namespace) when the kernel has CAN, else inside a QEMU TCG guest that
boots a Debian kernel with the host's root over 9p. See README.md in this folder.
"""
