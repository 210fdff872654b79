"""Tools around the hand: the vcan rig, the simulated hand, the recorder, the operator CLI."""
