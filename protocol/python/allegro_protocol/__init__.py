"""Allegro Hand V4 CAN protocol: the Python codec, as specified in protocol/allegro_v4_can.md."""
