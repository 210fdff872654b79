"""allegro-sim: a simulated Allegro Hand V4 on the CAN bus (device state machine + MuJoCo physics).

Pure core: device.py (the V4 as a CAN state machine), encoder.py, faults.py, physics.py, scene.py,
grasp.py, model_export.py, simulator.py (all of it together, no I/O). Thin shell: runner.py
(python-can + LCM, real-time and lockstep timing), cli.py (`allegro-sim`). See README.md.
"""
