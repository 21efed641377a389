"""The curiosity agent and the game it learns.

``policy`` owns the Gymnasium environment that follows the paper's Algorithm 1 with its time model
and reward, the baseline policies, the recurrent dueling double-DQN agent, its replay and
training, evaluation, and the shipped checkpoints. It never imports ``hil`` and never talks to
MAVLink or Zenoh.

Importing ``policy`` registers the environment as ``curiosity/Disk-v0`` (lazily: nothing heavy is
imported until ``gymnasium.make`` builds one).
"""
import gymnasium as _gym

ENV_ID = "curiosity/Disk-v0"
if ENV_ID not in _gym.registry:
    _gym.register(ENV_ID, entry_point="policy.env:CuriosityEnv")
