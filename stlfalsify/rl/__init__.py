"""Deep-RL controllers: gymnasium environments on the benchmark plants
(:mod:`stlfalsify.rl.envs`), Stable-Baselines3 training recipes and the training loop
(:mod:`stlfalsify.rl.recipes`, :mod:`stlfalsify.rl.train`) and the export of a trained
policy to the package's numpy weights (:mod:`stlfalsify.rl.export`).

This subpackage needs the ``train`` extra (torch, stable-baselines3, gymnasium); running a
DRL benchmark does not (see :mod:`stlfalsify.systems.agents`).
"""
