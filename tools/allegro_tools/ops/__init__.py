"""The operator programs: allegro-ctl (ctl.py, allegro-fw's state machine over LCM) and allegro-demo
(demo.py, a closed-loop experiment with every component in the rig). See README.md in this folder.
"""
