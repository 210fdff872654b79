"""CDS/CMS grasp-stiffness planner: grasp model, optimisation, experiments."""
