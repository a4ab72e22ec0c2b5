"""Hierarchical reinforcement learning of highway driving decisions, as a Stable-Baselines3 plugin.

Sub-packages: :mod:`hrl_highway.envs` (the scenarios, registered with gymnasium on import) and
:mod:`hrl_highway.agents` (the learners); ``hrl-highway --help`` lists the commands.
"""

#: The package's version, written only here (``pyproject.toml`` reads it: ``dynamic = ["version"]``).
__version__ = "0.1.0"
