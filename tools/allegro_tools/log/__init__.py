"""allegro-log: every run recorded to MCAP; inspection, salvage, replay and analysis from MCAP.

See README.md in this folder. Python API for analysis: `allegro_tools.log.load.load_run`.
"""
